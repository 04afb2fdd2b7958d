//! From face fluxes to cell velocities, and error norms against exact solutions.

use crate::error::{Error, Result};
use crate::mesh::Mesh;
use crate::quadrature;
use crate::tensor::Vec3;
use rayon::prelude::*;

/// Cell Darcy velocity u_K = (1/|K|) sum_f s_Kf q_f (x_f - x_K) \[P1]: the exact
/// cell mean of any RT0 or MVEM field with these fluxes and constant divergence
/// (divergence theorem applied to u = grad(x) u).
pub fn cell_velocities(mesh: &Mesh, flux: &[f64]) -> Vec<Vec3> {
    (0..mesh.n_cells())
        .map(|c| {
            let xc = mesh.cell_centroid(c);
            let mut u = Vec3::zeros();
            for &(f, s) in mesh.cell_faces(c) {
                u += (mesh.face_centroid(f) - xc) * (s * flux[f]);
            }
            u / mesh.cell_volume(c)
        })
        .collect()
}

/// The RT0 velocity at a point x of a simplex cell c \[P1]:
/// u(x) = sum_f s_cf q_f (x - p_f) / (d |c|), p_f the vertex opposite face f
/// (Raviart and Thomas 1977; Brezzi and Fortin 1991, section III.3.1): the
/// lowest-order Raviart-Thomas field with these face fluxes, affine in the
/// cell, with normal flux q_f through face f and none through the others'
/// opposite vertices; at the centroid it is `cell_velocities`' mean. A cell
/// that is not a triangle or tetrahedron is an error naming it.
pub fn rt0_velocity_at(mesh: &Mesh, flux: &[f64], c: usize, x: &Vec3) -> Result<Vec3> {
    let kind = mesh.cell_kind(c);
    if !matches!(
        kind,
        crate::mesh::CellKind::Triangle | crate::mesh::CellKind::Tet
    ) {
        return Err(Error::problem(format!(
            "cell {c} is a {kind:?}: the RT0 field at a point is defined on triangles and tetrahedra"
        )));
    }
    Ok(rt0_in_simplex(mesh, flux, c, x))
}

/// `rt0_velocity_at` on a cell known to be a simplex.
pub(crate) fn rt0_in_simplex(mesh: &Mesh, flux: &[f64], c: usize, x: &Vec3) -> Vec3 {
    let nodes = mesh.cell_nodes(c);
    let mut u = Vec3::zeros();
    for &(f, s) in mesh.cell_faces(c) {
        let on_face = mesh.face_nodes(f);
        let opposite = nodes
            .iter()
            .find(|n| !on_face.contains(n))
            .expect("a simplex has one vertex off each face");
        u += (x - mesh.nodes()[*opposite]) * (s * flux[f]);
    }
    u / (mesh.dim() as f64 * mesh.cell_volume(c))
}

/// Net outward volume flux [m^3/s] through the boundary faces of each tag
/// (faces without one under "untagged"), from face fluxes along the
/// boundary faces' outward normals. Panics unless `flux` holds one value per
/// face; `outflow_through_tag` checks its arguments.
pub fn outflow_per_tag(mesh: &Mesh, flux: &[f64]) -> std::collections::BTreeMap<String, f64> {
    let mut out = std::collections::BTreeMap::new();
    for (tag, q) in boundary_fluxes(mesh, flux) {
        let key = tag.unwrap_or("untagged").to_string();
        *out.entry(key).or_insert(0.0) += q;
    }
    out
}

/// Net outward volume flux [m^3/s] through the boundary faces tagged `tag`:
/// the sum of their face fluxes, each along the face's outward normal
/// (positive out of the domain). Refuses a flux vector that is not one
/// value per face, a tag the mesh does not have (naming the tags it has) and
/// a tag with no boundary face.
///
/// The uniform Darcy flux q = (1, 2, 3) m/s through the unit cube leaves by
/// x = 1 at 1 m^3/s and enters by y = 0 at 2 m^3/s:
///
/// ```
/// use seepage::mesh::generate::{structured, Distortion, Filling};
/// use seepage::postprocess::outflow_through_tag;
/// use seepage::Vector3;
///
/// let mesh = structured(&[3, 3, 3], &[0.0; 3], &[1.0; 3], Filling::Simplices, Distortion::None)?;
/// let q = Vector3::new(1.0, 2.0, 3.0);
/// let flux: Vec<f64> = (0..mesh.n_faces())
///     .map(|f| mesh.face_area(f) * q.dot(&mesh.face_normal(f)))
///     .collect();
/// assert!((outflow_through_tag(&mesh, &flux, "xmax")? - 1.0).abs() < 1e-14);
/// assert!((outflow_through_tag(&mesh, &flux, "ymin")? + 2.0).abs() < 1e-14);
/// assert!(outflow_through_tag(&mesh, &flux, "top").is_err());
/// assert!(outflow_through_tag(&mesh, &flux[1..], "xmax").is_err());
/// # Ok::<(), seepage::Error>(())
/// ```
pub fn outflow_through_tag(mesh: &Mesh, flux: &[f64], tag: &str) -> Result<f64> {
    if flux.len() != mesh.n_faces() {
        return Err(Error::problem(format!(
            "{} face fluxes for {} faces",
            flux.len(),
            mesh.n_faces()
        )));
    }
    if !mesh.tag_names().iter().any(|n| n == tag) {
        return Err(Error::problem(format!(
            "the mesh has no boundary tag '{tag}' (tags: {:?})",
            mesh.tag_names()
        )));
    }
    let mut faces = 0;
    let mut sum = 0.0;
    for (t, q) in boundary_fluxes(mesh, flux) {
        if t == Some(tag) {
            faces += 1;
            sum += q;
        }
    }
    if faces == 0 {
        return Err(Error::problem(format!(
            "tag '{tag}' is on no boundary face"
        )));
    }
    Ok(sum)
}

/// (tag, outward flux) of every boundary face: the one place where the
/// boundary outflow is read from face fluxes (a boundary face's normal
/// points out of its only cell, docs/conventions.md).
fn boundary_fluxes<'a>(
    mesh: &'a Mesh,
    flux: &'a [f64],
) -> impl Iterator<Item = (Option<&'a str>, f64)> + 'a {
    mesh.boundary_faces()
        .map(move |f| (mesh.face_tag(f), flux[f]))
}

/// Interstitial (pore) velocity u / phi \[P2]; porosity must lie in (0, 1].
pub fn interstitial_velocities(velocity: &[Vec3], porosity: &[f64]) -> Result<Vec<Vec3>> {
    if velocity.len() != porosity.len() {
        return Err(Error::problem(format!(
            "{} porosities for {} cells",
            porosity.len(),
            velocity.len()
        )));
    }
    velocity
        .iter()
        .zip(porosity)
        .enumerate()
        .map(|(c, (u, &phi))| {
            if phi > 0.0 && phi <= 1.0 {
                Ok(u / phi)
            } else {
                Err(Error::problem(format!(
                    "porosity {phi} of cell {c} is not in (0, 1]"
                )))
            }
        })
        .collect()
}

/// Relative discrete L2 errors of a computed solution.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct Errors {
    /// Pressure at cell centroids, volume weighted.
    pub pressure: f64,
    /// Face fluxes against exact face integrals, as normal velocities weighted by
    /// the face's share of the adjacent cell volumes.
    pub flux: f64,
    /// Cell velocities against the exact velocity at the centroid, volume weighted.
    pub velocity: f64,
}

/// Errors of (`flux`, `pressure`) against exact `p` and Darcy velocity `u`.
pub fn errors(
    mesh: &Mesh,
    flux: &[f64],
    pressure: &[f64],
    p: impl Fn(&Vec3) -> f64,
    u: impl Fn(&Vec3) -> Vec3 + Sync,
) -> Errors {
    let (mut ep, mut np) = (0.0, 0.0);
    let (mut ev, mut nv) = (0.0, 0.0);
    let vel = cell_velocities(mesh, flux);
    let mut face_weight = vec![0.0; mesh.n_faces()];
    for c in 0..mesh.n_cells() {
        let vol = mesh.cell_volume(c);
        let x = mesh.cell_centroid(c);
        let pe = p(&x);
        ep += vol * (pressure[c] - pe).powi(2);
        np += vol * pe * pe;
        let ue = u(&x);
        ev += vol * (vel[c] - ue).norm_squared();
        nv += vol * ue.norm_squared();
        let faces = mesh.cell_faces(c);
        for &(f, _) in faces {
            face_weight[f] += vol / faces.len() as f64;
        }
    }
    let exact_flux: Vec<f64> = (0..mesh.n_faces())
        .into_par_iter()
        .map(|f| quadrature::face_flux(mesh, f, &u))
        .collect();
    let (mut ef, mut nf) = (0.0, 0.0);
    for f in 0..mesh.n_faces() {
        let exact = exact_flux[f];
        let a = mesh.face_area(f);
        ef += face_weight[f] * ((flux[f] - exact) / a).powi(2);
        nf += face_weight[f] * (exact / a).powi(2);
    }
    let rel = |e: f64, n: f64| if n > 0.0 { (e / n).sqrt() } else { e.sqrt() };
    Errors {
        pressure: rel(ep, np),
        flux: rel(ef, nf),
        velocity: rel(ev, nv),
    }
}
