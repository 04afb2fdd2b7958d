//! Assembly of the symmetric saddle-point system \[E2]
//!
//! ```text
//! [ M   -B^T ] [q]   [ g ]
//! [ -B   0   ] [p] = [ -f ]
//! ```
//!
//! with M_fg = sum_K s_Kf s_Kg (M_K)_fg, B_Kf = s_Kf (signed incidence: the
//! discrete divergence), g_f = -s_f p_D(f) on pressure faces plus the gravity term
//! sum_K s_Kf rho g . (x_f - x_K) (exact for hydrostatic states on every method),
//! and f_K = int_K f. Faces with a prescribed flux are eliminated symmetrically:
//! their row becomes the identity and their column moves to the right-hand side.
//! A pure Neumann problem \[E3] fixes the pressure of cell 0 at 0 the same
//! way (its balance row, implied by the others for compatible data, becomes
//! p_0 = 0); the solver then shifts the pressures to zero mean.

use crate::discretization::{local_mass, local_mass_into, with_scratch, LocalWarnings, Method};
use crate::error::{Error, Result};
use crate::parallel::split_rows;
use crate::problem::{FaceCondition, PressureLevel, Problem};
use faer::sparse::{SparseColMat, Triplet};

/// The assembled system; unknowns are [q_0..q_{nf-1}, p_0..p_{nc-1}].
pub struct SaddlePointSystem {
    pub matrix: SparseColMat<usize, f64>,
    pub rhs: Vec<f64>,
    pub n_faces: usize,
    pub n_cells: usize,
    pub warnings: LocalWarnings,
    /// Pure Neumann \[E3]: the cell whose pressure is fixed at 0 (its
    /// balance row replaced by p = 0).
    pub pinned_cell: Option<usize>,
}

/// The prescribed outward flux of every boundary face without a pressure
/// condition (no condition means no flow: in the mixed form a flux condition is
/// essential and must be imposed explicitly, else the face would silently get
/// p = 0); `None` elsewhere.
pub fn known_fluxes(problem: &Problem) -> Result<Vec<Option<f64>>> {
    let mesh = problem.mesh();
    (0..mesh.n_faces())
        .map(
            |f| match (problem.face_conditions()[f], mesh.is_boundary_face(f)) {
                (Some(FaceCondition::OutwardFlux(g)), true) => Ok(Some(g)),
                (Some(FaceCondition::OutwardFlux(_)), false) => Err(Error::problem(format!(
                    "flux condition on interior face {f}"
                ))),
                (None, true) => Ok(Some(0.0)),
                _ => Ok(None),
            },
        )
        .collect()
}

/// Assembles the mixed system for `problem` with `method`.
pub fn assemble(problem: &Problem, method: Method) -> Result<SaddlePointSystem> {
    let mesh = problem.mesh();
    let (nf, nc) = (mesh.n_faces(), mesh.n_cells());
    let pinned_cell = match problem.pressure_level()? {
        PressureLevel::Boundary => None,
        PressureLevel::ZeroMean => Some(0),
    };
    let known_flux = known_fluxes(problem)?;
    let mu = problem.fluid().viscosity;
    let mut warnings = LocalWarnings::default();
    let mut rhs = vec![0.0; nf + nc];
    let mut trip: Vec<Triplet<usize, usize, f64>> = Vec::with_capacity(nc * 48);

    for c in 0..nc {
        let faces = mesh.cell_faces(c);
        let m = local_mass(
            mesh,
            c,
            &problem.permeability()[c],
            mu,
            method,
            &mut warnings,
        )?;
        for (i, &(f, sf)) in faces.iter().enumerate() {
            if known_flux[f].is_some() {
                continue;
            }
            for (j, &(g, sg)) in faces.iter().enumerate() {
                let v = sf * sg * m[(i, j)];
                match known_flux[g] {
                    Some(q) => rhs[f] -= v * q,
                    None => trip.push(Triplet::new(f, g, v)),
                }
            }
            rhs[f] += sf * problem.gravity_load(c, f);
            if Some(c) != pinned_cell {
                trip.push(Triplet::new(f, nf + c, -sf));
                trip.push(Triplet::new(nf + c, f, -sf));
            }
        }
        rhs[nf + c] -= problem.cell_sources()[c];
        for &(g, sg) in faces {
            if let Some(q) = known_flux[g] {
                rhs[nf + c] += sg * q;
            }
        }
    }
    if let Some(c) = pinned_cell {
        trip.push(Triplet::new(nf + c, nf + c, 1.0));
        rhs[nf + c] = 0.0;
    }
    for f in 0..nf {
        match (problem.face_conditions()[f], known_flux[f]) {
            (_, Some(q)) => {
                trip.push(Triplet::new(f, f, 1.0));
                rhs[f] = q;
            }
            (Some(FaceCondition::Pressure(p)), None) => {
                if !mesh.is_boundary_face(f) {
                    return Err(Error::problem(format!(
                        "pressure condition on interior face {f}"
                    )));
                }
                // s_f = +1: a boundary face's normal points out of its only cell.
                rhs[f] -= p;
            }
            _ => {}
        }
    }
    let matrix = SparseColMat::try_new_from_triplets(nf + nc, nf + nc, &trip)
        .map_err(|e| Error::Solver(format!("sparse assembly failed: {e:?}")))?;
    Ok(SaddlePointSystem {
        matrix,
        rhs,
        n_faces: nf,
        n_cells: nc,
        warnings,
        pinned_cell,
    })
}

/// y = A x for a CSC matrix.
pub fn matvec(a: &SparseColMat<usize, f64>, x: &[f64]) -> Vec<f64> {
    let r = a.as_ref();
    let sym = r.symbolic();
    let col_ptr = sym.col_ptr();
    let row_idx = sym.row_idx();
    let val = r.val();
    let mut y = vec![0.0; sym.nrows()];
    for (j, &xj) in x.iter().enumerate() {
        for k in col_ptr[j]..col_ptr[j + 1] {
            y[row_idx[k]] += val[k] * xj;
        }
    }
    y
}

/// ||b - A x|| and ||b|| of the saddle-point system \[E2] for x = [q, p],
/// computed cell by cell without assembling A (same definition as
/// `assemble`: known-flux columns moved to b, their rows q_f = g_f).
pub fn residual_norms(
    problem: &Problem,
    method: Method,
    flux: &[f64],
    pressure: &[f64],
) -> Result<(f64, f64)> {
    let r = residual_parts(problem, method, flux, pressure)?;
    Ok((r.flux_rows.hypot(r.balance_rows), r.rhs))
}

/// `ResidualParts::relative` of the fluxes and pressures.
pub fn relative_residual(
    problem: &Problem,
    method: Method,
    flux: &[f64],
    pressure: &[f64],
) -> Result<f64> {
    Ok(residual_parts(problem, method, flux, pressure)?.relative())
}

/// The residual of \[E2] split by rows: the face rows of unknown fluxes
/// (Darcy's law, in pressure units) and the cell rows with the rows of
/// prescribed fluxes (balance, in flux units), ||b||, and each block's scale:
/// the norm over its rows of |b_i| + sum_j |a_ij x_j| (the size of the terms
/// the row balances).
#[derive(Debug, Clone, Copy)]
pub struct ResidualParts {
    pub flux_rows: f64,
    pub balance_rows: f64,
    pub rhs: f64,
    pub flux_scale: f64,
    pub balance_scale: f64,
}

impl ResidualParts {
    /// The residual relative to its terms, block by block \[E2]:
    /// max(||r_face|| / scale_face, ||r_cell|| / scale_cell). Each ratio is
    /// dimensionless, so the measure does not depend on the units (||r|| /
    /// ||b|| mixes pressures with fluxes: in SI units with K ~ 1e-8 m^2 it
    /// reported 3.5e-8 for a TPFA solve exact to round-off).
    pub fn relative(&self) -> f64 {
        let ratio = |r: f64, s: f64| if s > 0.0 { r / s } else { r };
        ratio(self.flux_rows, self.flux_scale).max(ratio(self.balance_rows, self.balance_scale))
    }
}

/// `residual_norms` by rows.
pub fn residual_parts(
    problem: &Problem,
    method: Method,
    flux: &[f64],
    pressure: &[f64],
) -> Result<ResidualParts> {
    let mesh = problem.mesh();
    let mu = problem.fluid().viscosity;
    residual_parts_with(problem, flux, pressure, |c, m| {
        let mut w = LocalWarnings::default();
        local_mass_into(mesh, c, &problem.permeability()[c], mu, method, &mut w, m)
    })
}

/// `residual_parts` with cell c's local mass matrix (n_c x n_c, row-major,
/// `Mesh::cell_faces` order) written into its second argument by `local`
/// (a solver that keeps them need not recompute them). Cells are processed
/// in parallel chunks and scattered in a fixed order.
pub fn residual_parts_with(
    problem: &Problem,
    flux: &[f64],
    pressure: &[f64],
    local: impl Fn(usize, &mut [f64]) -> Result<()> + Sync,
) -> Result<ResidualParts> {
    use rayon::prelude::*;
    let mesh = problem.mesh();
    let (nf, nc) = (mesh.n_faces(), mesh.n_cells());
    let known = known_fluxes(problem)?;
    // Per slot (cell, local face): the cell's contribution to the face row,
    // (A x, b), in parallel; then each face sums its sides in
    // `Mesh::face_cells` order, which is ascending cell order.
    let mut slot = Vec::with_capacity(nc + 1);
    slot.push(0);
    for c in 0..nc {
        slot.push(slot[c] + mesh.cell_faces(c).len());
    }
    let mut part = vec![(0.0, 0.0, 0.0); slot[nc]];
    split_rows(&mut part, &slot)
        .into_par_iter()
        .enumerate()
        .with_min_len(1024)
        .try_for_each(|(c, out)| {
            let faces = mesh.cell_faces(c);
            let n = faces.len();
            with_scratch(n * n, |m| {
                local(c, m)?;
                for (i, &(f, sf)) in faces.iter().enumerate() {
                    if known[f].is_some() {
                        continue;
                    }
                    let mut a = -sf * pressure[c];
                    let mut bb = sf * problem.gravity_load(c, f);
                    let mut size = a.abs() + bb.abs();
                    for (j, &(g, sg)) in faces.iter().enumerate() {
                        let v = sf * sg * m[i * n + j];
                        let term = match known[g] {
                            Some(q) => {
                                bb -= v * q;
                                v * q
                            }
                            None => {
                                a += v * flux[g];
                                v * flux[g]
                            }
                        };
                        size += term.abs();
                    }
                    out[i] = (a, bb, size);
                }
                Ok::<(), Error>(())
            })
        })?;
    let face_rows: Vec<(f64, f64, f64)> = (0..nf)
        .into_par_iter()
        .with_min_len(4096)
        .map(|f| {
            let mut sum = (0.0, 0.0, 0.0);
            for c in mesh.face_cells(f) {
                if c < nc {
                    let i = mesh.cell_faces(c).iter().position(|&(g, _)| g == f);
                    let (a, bb, size) = part[slot[c] + i.expect("face of its cell")];
                    sum = (sum.0 + a, sum.1 + bb, sum.2 + size);
                }
            }
            sum
        })
        .collect();
    drop(part);
    let cell_rows: Vec<(f64, f64, f64)> = (0..nc)
        .into_par_iter()
        .with_min_len(4096)
        .map(|c| {
            let (mut a, mut bb) = (0.0, -problem.cell_sources()[c]);
            let mut size = bb.abs();
            for &(g, sg) in mesh.cell_faces(c) {
                match known[g] {
                    Some(q) => bb += sg * q,
                    None => a -= sg * flux[g],
                }
                size += known[g].unwrap_or(flux[g]).abs();
            }
            (a, bb, size)
        })
        .collect();
    let mut rows: Vec<(f64, f64, f64)> = face_rows.into_iter().chain(cell_rows).collect();
    // Rows of prescribed fluxes are flux rows: they join the balance block.
    let mut prescribed = vec![false; nf];
    for f in 0..nf {
        match (problem.face_conditions()[f], known[f]) {
            (_, Some(q)) => {
                rows[f] = (flux[f], q, flux[f].abs() + q.abs());
                prescribed[f] = true;
            }
            (Some(FaceCondition::Pressure(p)), None) => {
                rows[f].1 -= p;
                rows[f].2 += p.abs();
            }
            _ => {}
        }
    }
    let (mut r_face, mut s_face, mut r_bal, mut s_bal, mut b2) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for (i, &(ax, b, size)) in rows.iter().enumerate() {
        b2 += b * b;
        if i < nf && !prescribed[i] {
            r_face += (b - ax) * (b - ax);
            s_face += size * size;
        } else {
            r_bal += (b - ax) * (b - ax);
            s_bal += size * size;
        }
    }
    Ok(ResidualParts {
        flux_rows: r_face.sqrt(),
        balance_rows: r_bal.sqrt(),
        rhs: b2.sqrt(),
        flux_scale: s_face.sqrt(),
        balance_scale: s_bal.sqrt(),
    })
}
