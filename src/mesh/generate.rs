//! Mesh generators: Cartesian boxes, their simplex splits, randomly perturbed
//! and smoothly or Kershaw-type distorted versions, 2D unstructured
//! triangulations of polygons (spade's constrained Delaunay with refinement),
//! and tetrahedral cylinders (the fluid mesh of a suffusion specimen).
//!
//! Structured meshes tag their boundary faces `xmin`, `xmax`, `ymin`, `ymax`
//! (and `zmin`, `zmax` in 3D); distortions keep boundary nodes on the box planes.

use super::{simplex_signed_volume, CellKind, CellSpec, Mesh};
use crate::error::{Error, Result};
use crate::tensor::Vec3;
use rayon::prelude::*;
use std::f64::consts::PI;

/// How the nodes of a structured grid are moved.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Distortion {
    /// Uniform grid.
    None,
    /// Interior nodes moved by `alpha * h` times a uniform random number in
    /// [-1, 1] per axis (deterministic in `seed`); boundary nodes stay.
    Random { alpha: f64, seed: u64 },
    /// x -> x + a sin(2 pi u) sin(2 pi v) [sin(2 pi w)] in every component, on
    /// coordinates normalised to the unit box (a classic smooth distortion).
    Smooth { a: f64 },
    /// Kershaw-type piecewise-linear zigzag distortion that does not vanish
    /// under refinement (3D; in 2D only the first two coordinates are used).
    Kershaw,
}

/// Which cells fill each grid box.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Filling {
    /// Quadrilaterals (2D) or hexahedra (3D).
    Boxes,
    /// Two triangles per square (2D) or six tetrahedra per cube (3D, Kuhn split).
    Simplices,
}

/// Deterministic per-index noise in [-1, 1) (`rng::hash`, so independent of
/// the order in which nodes are visited).
fn unit_noise(seed: u64, i: u64) -> f64 {
    crate::rng::unit(crate::rng::hash(seed, i)) * 2.0 - 1.0
}

/// Zigzag in [-1, 1] with kinks at multiples of 1/4 (value 1 at 0, 1/2, 1).
fn zigzag(t: f64) -> f64 {
    let s = (2.0 * t).rem_euclid(1.0);
    (2.0 * s - 1.0).abs() * 2.0 - 1.0
}

fn distort(d: Distortion, dim: usize, u: Vec3, on_boundary: bool, idx: u64, h: &Vec3) -> Vec3 {
    match d {
        Distortion::None => u,
        Distortion::Random { alpha, seed } => {
            if on_boundary {
                return u;
            }
            let mut v = u;
            for k in 0..dim {
                v[k] += alpha * h[k] * unit_noise(seed, idx * 3 + k as u64);
            }
            v
        }
        Distortion::Smooth { a } => {
            let mut s = (2.0 * PI * u.x).sin() * (2.0 * PI * u.y).sin();
            if dim == 3 {
                s *= (2.0 * PI * u.z).sin();
            }
            let mut v = u;
            for k in 0..dim {
                v[k] += a * s;
            }
            v
        }
        Distortion::Kershaw => {
            // (u, v, w) -> (u, v + 0.8 z(u) v (1 - v), w + 0.8 z(v) w (1 - w)):
            // monotone in each moved coordinate (derivative >= 0.2), so invertible,
            // and the identity on the box faces.
            let mut v = u;
            v.y = u.y + 0.8 * zigzag(u.x) * u.y * (1.0 - u.y);
            if dim == 3 {
                v.z = u.z + 0.8 * zigzag(u.y) * u.z * (1.0 - u.z);
            }
            v
        }
    }
}

/// A structured grid of `n` cells per axis over the box [lo, hi]; `n.len()` is the dimension.
pub fn structured(
    n: &[usize],
    lo: &[f64],
    hi: &[f64],
    filling: Filling,
    distortion: Distortion,
) -> Result<Mesh> {
    let dim = n.len();
    if !(dim == 2 || dim == 3) || lo.len() != dim || hi.len() != dim {
        return Err(Error::mesh(
            "structured grid needs 2 or 3 counts and matching extents",
        ));
    }
    if n.contains(&0) {
        return Err(Error::mesh(format!(
            "cell counts must be positive, got {n:?}"
        )));
    }
    for k in 0..dim {
        if !(hi[k] > lo[k]) || !lo[k].is_finite() || !hi[k].is_finite() {
            return Err(Error::mesh(format!(
                "box extent along axis {k} is empty: [{}, {}]",
                lo[k], hi[k]
            )));
        }
    }
    let nz = if dim == 3 { n[2] } else { 0 };
    let (nx, ny) = (n[0], n[1]);
    let node_id = |i: usize, j: usize, k: usize| i + (nx + 1) * (j + (ny + 1) * k);
    let mut h_unit = Vec3::zeros();
    for k in 0..dim {
        h_unit[k] = 1.0 / n[k] as f64;
    }
    // Nodes and cells layer by layer in parallel, collected in order.
    let nodes: Vec<Vec3> = (0..(nx + 1) * (ny + 1) * (nz + 1))
        .into_par_iter()
        .with_min_len(4096)
        .map(|id| {
            let (i, j, k) = (
                id % (nx + 1),
                id / (nx + 1) % (ny + 1),
                id / ((nx + 1) * (ny + 1)),
            );
            let u = Vec3::new(
                i as f64 / nx as f64,
                j as f64 / ny as f64,
                if dim == 3 { k as f64 / nz as f64 } else { 0.0 },
            );
            let on_b = i == 0 || i == nx || j == 0 || j == ny || (dim == 3 && (k == 0 || k == nz));
            let v = distort(distortion, dim, u, on_b, id as u64, &h_unit);
            let mut x = Vec3::zeros();
            for a in 0..dim {
                x[a] = lo[a] + (hi[a] - lo[a]) * v[a];
            }
            x
        })
        .collect();
    // The cells of box (i, j, k) (k = 0 in 2D), appended to `out`.
    let box_cells = |i: usize, j: usize, k: usize, out: &mut Vec<CellSpec>| {
        if dim == 2 {
            let q = [
                node_id(i, j, 0),
                node_id(i + 1, j, 0),
                node_id(i + 1, j + 1, 0),
                node_id(i, j + 1, 0),
            ];
            match filling {
                Filling::Boxes => out.push(CellSpec::new(CellKind::Quad, q.to_vec())),
                Filling::Simplices => {
                    out.push(CellSpec::new(CellKind::Triangle, vec![q[0], q[1], q[2]]));
                    out.push(CellSpec::new(CellKind::Triangle, vec![q[0], q[2], q[3]]));
                }
            }
            return;
        }
        let c = |a: usize, b: usize, d: usize| node_id(i + a, j + b, k + d);
        match filling {
            Filling::Boxes => {
                let hex = [
                    c(0, 0, 0),
                    c(1, 0, 0),
                    c(1, 1, 0),
                    c(0, 1, 0),
                    c(0, 0, 1),
                    c(1, 0, 1),
                    c(1, 1, 1),
                    c(0, 1, 1),
                ];
                out.push(CellSpec::new(CellKind::Hex, hex.to_vec()))
            }
            Filling::Simplices => {
                // Kuhn split along the main diagonal: one tetrahedron per axis permutation.
                const PERMS: [[usize; 3]; 6] = [
                    [0, 1, 2],
                    [0, 2, 1],
                    [1, 0, 2],
                    [1, 2, 0],
                    [2, 0, 1],
                    [2, 1, 0],
                ];
                for p in PERMS {
                    let mut corner = [0usize; 3];
                    let mut tet = vec![c(0, 0, 0)];
                    for axis in p {
                        corner[axis] = 1;
                        tet.push(c(corner[0], corner[1], corner[2]));
                    }
                    let s = [nodes[tet[0]], nodes[tet[1]], nodes[tet[2]], nodes[tet[3]]];
                    if simplex_signed_volume(3, &s) < 0.0 {
                        tet.swap(2, 3);
                    }
                    out.push(CellSpec::new(CellKind::Tet, tet));
                }
            }
        }
    };
    // One row of boxes (fixed j and k) per task, in order.
    let rows = if dim == 2 { ny } else { ny * nz };
    let cells: Vec<CellSpec> = (0..rows)
        .into_par_iter()
        .flat_map_iter(|row| {
            let (j, k) = (row % ny, row / ny);
            let mut out = Vec::new();
            for i in 0..nx {
                box_cells(i, j, k, &mut out);
            }
            out
        })
        .collect();
    let mut mesh = Mesh::new(dim, nodes, cells)?;
    tag_box_faces(&mut mesh, lo, hi)?;
    Ok(mesh)
}

/// Tags boundary faces lying on the planes of the box [lo, hi] as xmin ... zmax.
pub fn tag_box_faces(mesh: &mut Mesh, lo: &[f64], hi: &[f64]) -> Result<()> {
    const NAMES: [[&str; 2]; 3] = [["xmin", "xmax"], ["ymin", "ymax"], ["zmin", "zmax"]];
    for k in 0..mesh.dim() {
        let tol = 1e-10 * (hi[k] - lo[k]);
        let (a, b) = (lo[k], hi[k]);
        mesh.tag_boundary_where(NAMES[k][0], |x| (x[k] - a).abs() <= tol)?;
        mesh.tag_boundary_where(NAMES[k][1], |x| (x[k] - b).abs() <= tol)?;
    }
    Ok(())
}

/// Unstructured triangulation of a simple polygon (counter-clockwise or not)
/// by constrained Delaunay refinement to triangles of area <= `max_area`.
/// Boundary edges are tagged `edge0`, `edge1`, ... after the polygon side they lie on.
pub fn unstructured_polygon(polygon: &[[f64; 2]], max_area: f64) -> Result<Mesh> {
    use spade::{ConstrainedDelaunayTriangulation, Point2, RefinementParameters, Triangulation};
    if polygon.len() < 3 {
        return Err(Error::mesh("polygon needs at least 3 vertices"));
    }
    if !(max_area > 0.0) {
        return Err(Error::mesh(format!(
            "target triangle area must be positive, got {max_area}"
        )));
    }
    let pts: Vec<Point2<f64>> = polygon.iter().map(|p| Point2::new(p[0], p[1])).collect();
    let m = pts.len();
    let edges: Vec<[usize; 2]> = (0..m).map(|i| [i, (i + 1) % m]).collect();
    if let Some(i) = polygon
        .iter()
        .position(|p| !(p[0].is_finite() && p[1].is_finite()))
    {
        return Err(Error::mesh(format!("polygon vertex {i} is not finite")));
    }
    let mut conflict = None;
    let mut cdt =
        ConstrainedDelaunayTriangulation::<Point2<f64>>::try_bulk_load_cdt(pts, edges, |e| {
            conflict.get_or_insert(e);
        })
        .map_err(|e| Error::mesh(format!("polygon triangulation failed: {e:?}")))?;
    if let Some([a, b]) = conflict {
        return Err(Error::mesh(format!(
            "polygon side {a}-{b} crosses another side (the polygon must be simple)"
        )));
    }
    if cdt.num_vertices() != m {
        return Err(Error::mesh("polygon has duplicate vertices"));
    }
    // The triangles the area bound asks for (shoelace area / max_area): a
    // polygon that needs more than the machine holds is refused before
    // refining, and the refinement's vertex budget follows the count, so that
    // sliver corners (refined for their angles) fail in seconds, not hours.
    let area = 0.5
        * (0..m)
            .map(|i| {
                let (p, q) = (polygon[i], polygon[(i + 1) % m]);
                p[0] * q[1] - q[0] * p[1]
            })
            .sum::<f64>()
            .abs();
    let expected = area / max_area;
    const MAX_TRIANGLES: f64 = 2.0e7;
    if !(expected <= MAX_TRIANGLES) {
        return Err(Error::TooLarge(format!(
            "polygon of area {area:.4e} in triangles of at most {max_area:.4e}: about {expected:.3e} triangles, more than {MAX_TRIANGLES:.0e}"
        )));
    }
    let budget = (4.0 * expected + 1.0e5) as usize;
    let result = cdt.refine(
        RefinementParameters::<f64>::new()
            .with_max_allowed_area(max_area)
            .exclude_outer_faces(true)
            .with_max_additional_vertices(budget),
    );
    if !result.refinement_complete {
        return Err(Error::mesh(format!(
            "mesh refinement did not complete: {budget} vertices added for about {expected:.0} triangles of area <= {max_area:.4e} (a sliver corner of the polygon?)"
        )));
    }
    let excluded: std::collections::HashSet<usize> =
        result.excluded_faces.iter().map(|f| f.index()).collect();
    let nodes: Vec<Vec3> = cdt
        .vertices()
        .map(|v| Vec3::new(v.position().x, v.position().y, 0.0))
        .collect();
    let mut used = vec![false; nodes.len()];
    let mut cells = Vec::new();
    for face in cdt.inner_faces() {
        if excluded.contains(&face.fix().index()) {
            continue;
        }
        let v = face.vertices().map(|v| v.fix().index());
        for &i in &v {
            used[i] = true;
        }
        cells.push(CellSpec::new(CellKind::Triangle, v.to_vec()));
    }
    // Drop vertices outside the domain (none for a simple polygon, but be safe).
    let mut remap = vec![usize::MAX; nodes.len()];
    let mut kept = Vec::new();
    for (i, p) in nodes.iter().enumerate() {
        if used[i] {
            remap[i] = kept.len();
            kept.push(*p);
        }
    }
    for c in cells.iter_mut() {
        for n in c.nodes.iter_mut() {
            *n = remap[*n];
        }
    }
    let mut mesh = Mesh::new(2, kept, cells)?;
    for i in 0..m {
        let a = Vec3::new(polygon[i][0], polygon[i][1], 0.0);
        let b = Vec3::new(polygon[(i + 1) % m][0], polygon[(i + 1) % m][1], 0.0);
        let len = (b - a).norm();
        mesh.tag_boundary_where(&format!("edge{i}"), |x| {
            let t = (x - a).dot(&(b - a)) / (len * len);
            let d = (x - a - (b - a) * t).norm();
            (-1e-9..=1.0 + 1e-9).contains(&t) && d <= 1e-9 * len
        })?;
    }
    Ok(mesh)
}

/// Tetrahedral mesh of the cylinder x^2 + y^2 <= radius^2, 0 <= z <= height
/// (axis z, base centred on the origin), tagged `bottom` (z = 0), `top`
/// (z = height) and `side`.
///
/// The axis is the vertical line through (`axis[0]`, `axis[1]`).
/// Cross-section: a centre node and `rings` concentric rings, ring k (k = 1
/// ..= rings) holding 6k nodes at radius k h and angles 2 pi j / (6k), with
/// h = radius / rings. Consecutive rings are joined by a strip of triangles,
/// walking both rings by angle (ring k-1 advances first on a tie, so the six
/// sextants are triangulated alike). That makes
/// 1 + 3 rings (rings + 1) nodes and 6 rings^2 triangles whose edges are all
/// close to h (radial steps h, arcs 2 pi k h / (6k) = (pi/3) h).
///
/// The mesh is inscribed: the boundary nodes lie on the circle (to round-off), so
/// the cross-section is the regular polygon of n = 6 rings sides, of area
/// (n/2) radius^2 sin(2 pi / n), short of pi radius^2 by the relative amount
/// 1 - sin(x)/x <= x^2/6 with x = 2 pi / n (Taylor).
///
/// The disk is extruded into `layers` equal layers of prisms and each prism
/// is split into 3 tetrahedra: with its bottom nodes a < b < c (global
/// numbers, the top node over i being i', numbered higher than every bottom
/// node), (a, b, c, c'), (a, b, b', c') and (a, a', b', c'). Each quad face
/// is then cut along the diagonal from its lowest node (Dompierre et al.,
/// "How to subdivide pyramids, prisms and hexahedra into tetrahedra", 1999),
/// a rule that depends on the face alone, so neighbouring prisms cut a shared
/// face alike and the mesh is conforming. Cells of aspect near 1 need
/// height / layers close to h: layers ~ height rings / radius, for which the
/// smallest 6 sqrt(2) V / L_max^3 (1 for the regular tetrahedron) measured
/// 0.29 and the smallest dihedral angle 34.9 degrees over rings <= 8
/// (tests/cylinder_mesh.rs).
///
/// Tetrahedra, not prisms, so that RT0 \[D1] and MVEM \[D2] apply and are
/// exact for linear pressures with a full tensor; TPFA \[D3] is not
/// consistent on them (their faces are not K-orthogonal in general).
pub fn cylinder(
    axis: [f64; 2],
    radius: f64,
    height: f64,
    rings: usize,
    layers: usize,
) -> Result<Mesh> {
    if !axis.iter().all(|v| v.is_finite()) {
        return Err(Error::mesh(format!("cylinder axis {axis:?} is not finite")));
    }
    for (name, v) in [("radius", radius), ("height", height)] {
        if !(v > 0.0 && v.is_finite()) {
            return Err(Error::mesh(format!(
                "cylinder {name} must be positive and finite, got {v}"
            )));
        }
    }
    for (name, v) in [("rings", rings), ("layers", layers)] {
        if v == 0 {
            return Err(Error::mesh(format!(
                "cylinder {name} must be at least 1, got 0"
            )));
        }
    }
    // Nodes per cross-section, 1 + 3 rings (rings + 1), and in all at most
    // the u32::MAX that the face matching of `Mesh::new` numbers.
    let per_layer = (|| {
        let n = rings
            .checked_add(1)?
            .checked_mul(rings)?
            .checked_mul(3)?
            .checked_add(1)?;
        (n.checked_mul(layers.checked_add(1)?)? <= u32::MAX as usize).then_some(n)
    })()
    .ok_or_else(|| {
        Error::mesh(format!(
            "cylinder with rings = {rings} and layers = {layers} has more than {} nodes",
            u32::MAX
        ))
    })?;
    // First node of ring k (the centre is node 0).
    let ring_start = |k: usize| 1 + 3 * k * (k - 1);
    let mut disk = vec![[0.0, 0.0]];
    for k in 1..=rings {
        let r = k as f64 / rings as f64 * radius;
        for j in 0..6 * k {
            let t = 2.0 * PI * j as f64 / (6 * k) as f64;
            disk.push([r * t.cos(), r * t.sin()]);
        }
    }
    let mut triangles = Vec::with_capacity(6 * rings * rings);
    for k in 1..=rings {
        // Ring k-1 has m nodes (none to walk for the centre), ring k has n.
        let (m, n) = (6 * (k - 1), 6 * k);
        let inner = |i: usize| if k == 1 { 0 } else { ring_start(k - 1) + i % m };
        let outer = |j: usize| ring_start(k) + j % n;
        let (mut i, mut j) = (0, 0);
        while i < m || j < n {
            // Ring k-1 advances if its next angle 2 pi (i+1)/m is not past
            // ring k's, 2 pi (j+1)/n (compared in integers).
            if i < m && (j == n || (i + 1) * n <= (j + 1) * m) {
                triangles.push([inner(i), inner(i + 1), outer(j)]);
                i += 1;
            } else {
                triangles.push([inner(i), outer(j), outer(j + 1)]);
                j += 1;
            }
        }
    }
    let mut nodes = Vec::with_capacity(per_layer * (layers + 1));
    for l in 0..=layers {
        let z = l as f64 / layers as f64 * height;
        nodes.extend(
            disk.iter()
                .map(|p| Vec3::new(axis[0] + p[0], axis[1] + p[1], z)),
        );
    }
    let mut cells = Vec::with_capacity(3 * triangles.len() * layers);
    for l in 0..layers {
        for t in &triangles {
            let mut v = t.map(|i| i + l * per_layer);
            v.sort_unstable();
            let [a, b, c] = v;
            let up = |i: usize| i + per_layer;
            for mut tet in [
                [a, b, c, up(c)],
                [a, b, up(b), up(c)],
                [a, up(a), up(b), up(c)],
            ] {
                if simplex_signed_volume(3, &tet.map(|i| nodes[i])) < 0.0 {
                    tet.swap(2, 3);
                }
                cells.push(CellSpec::new(CellKind::Tet, tet.to_vec()));
            }
        }
    }
    let mut mesh = Mesh::new(3, nodes, cells)?;
    // Side faces lie on the polygon's sides, at distance radius cos(pi/n)
    // (the apothem) or more from the axis at their centroids; interior faces
    // have a node at radius - h or less, so reach at most radius - h/3 there,
    // short of the apothem as 1 - cos(pi/n) <= (pi/n)^2/2 < 1/(3 rings).
    let tol = 1e-10 * height;
    let apothem = radius * (PI / (6 * rings) as f64).cos() * (1.0 - 1e-10);
    mesh.tag_boundary_where("bottom", |x| x.z.abs() <= tol)?;
    mesh.tag_boundary_where("top", |x| (x.z - height).abs() <= tol)?;
    mesh.tag_boundary_where("side", |x| {
        x.z.abs() > tol
            && (x.z - height).abs() > tol
            && (x.x - axis[0]).hypot(x.y - axis[1]) >= apothem
    })?;
    Ok(mesh)
}

/// Named mesh families for the CLI and the benchmarks, on the unit square/cube.
pub fn named(kind: &str, dim: usize, n: usize) -> Result<Mesh> {
    let nn = vec![n; dim];
    let lo = vec![0.0; dim];
    let hi = vec![1.0; dim];
    let (filling, distortion) = match kind {
        "quad" | "hex" => (Filling::Boxes, Distortion::None),
        "tri" | "tet" => (Filling::Simplices, Distortion::None),
        "quad-perturbed" | "hex-perturbed" => (Filling::Boxes, Distortion::Random { alpha: 0.2, seed: 7 }),
        "tri-perturbed" | "tet-perturbed" => (Filling::Simplices, Distortion::Random { alpha: 0.15, seed: 7 }),
        "quad-distorted" | "hex-distorted" => (Filling::Boxes, Distortion::Smooth { a: 0.1 }),
        "tri-distorted" | "tet-distorted" => (Filling::Simplices, Distortion::Smooth { a: 0.1 }),
        "quad-kershaw" | "hex-kershaw" => (Filling::Boxes, Distortion::Kershaw),
        "tet-kershaw" | "tri-kershaw" => (Filling::Simplices, Distortion::Kershaw),
        "tri-unstructured" => {
            if dim != 2 {
                return Err(Error::mesh("tri-unstructured is a 2D mesh"));
            }
            let h = 1.0 / n as f64;
            let mut m = unstructured_polygon(&[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]], 0.5 * h * h)?;
            tag_box_faces(&mut m, &lo, &hi)?;
            return Ok(m);
        }
        other => return Err(Error::mesh(format!("unknown mesh kind '{other}' (quad, tri, hex, tet, with -perturbed, -distorted or -kershaw; tri-unstructured)"))),
    };
    let is2d = kind.starts_with("quad") || kind.starts_with("tri");
    if is2d != (dim == 2) {
        return Err(Error::mesh(format!(
            "mesh kind '{kind}' does not fit a {dim}D case"
        )));
    }
    structured(&nn, &lo, &hi, filling, distortion)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn volumes_sum_to_the_box() {
        for (n, fill, dist) in [
            (vec![3, 4], Filling::Boxes, Distortion::None),
            (
                vec![3, 4],
                Filling::Simplices,
                Distortion::Random {
                    alpha: 0.2,
                    seed: 1,
                },
            ),
            (vec![2, 3, 4], Filling::Boxes, Distortion::Kershaw),
            (
                vec![2, 3, 4],
                Filling::Simplices,
                Distortion::Smooth { a: 0.1 },
            ),
            (
                vec![4, 4, 4],
                Filling::Boxes,
                Distortion::Random {
                    alpha: 0.2,
                    seed: 3,
                },
            ),
        ] {
            let lo = vec![0.0; n.len()];
            let hi: Vec<f64> = (0..n.len()).map(|k| 1.0 + k as f64).collect();
            let m = structured(&n, &lo, &hi, fill, dist).unwrap();
            let v: f64 = (0..m.n_cells()).map(|c| m.cell_volume(c)).sum();
            let expect: f64 = hi.iter().product();
            assert!(
                (v - expect).abs() < 1e-12 * expect,
                "{n:?} {fill:?} {dist:?}: {v}"
            );
            let per = if fill == Filling::Boxes {
                1
            } else if n.len() == 2 {
                2
            } else {
                6
            };
            assert_eq!(m.n_cells(), n.iter().product::<usize>() * per);
            let tagged: usize = ["xmin", "xmax", "ymin", "ymax", "zmin", "zmax"]
                .iter()
                .map(|t| m.faces_with_tag(t).len())
                .sum();
            assert_eq!(tagged, m.boundary_faces().count());
        }
    }

    #[test]
    fn bad_polygons_are_errors_not_panics() {
        let bowtie = [[0.0, 0.0], [1.0, 1.0], [1.0, 0.0], [0.0, 1.0]];
        let e = unstructured_polygon(&bowtie, 0.01).unwrap_err().to_string();
        assert!(e.contains("crosses"), "{e}");
        let dup = [[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [0.0, 1.0]];
        assert!(unstructured_polygon(&dup, 0.01).is_err());
    }

    #[test]
    fn unstructured_square_covers_the_domain() {
        let m =
            unstructured_polygon(&[[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [0.0, 1.0]], 0.01).unwrap();
        let v: f64 = (0..m.n_cells()).map(|c| m.cell_volume(c)).sum();
        assert!((v - 2.0).abs() < 1e-12);
        assert!(m.n_cells() >= 200);
        assert!((0..m.n_cells()).all(|c| m.cell_volume(c) <= 0.01 + 1e-12));
        let tagged: usize = (0..4)
            .map(|i| m.faces_with_tag(&format!("edge{i}")).len())
            .sum();
        assert_eq!(tagged, m.boundary_faces().count());
    }
}
