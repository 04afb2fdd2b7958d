//! Hybridized mixed solve [S1]: fluxes are broken per cell and continuity is
//! enforced by face multipliers lambda (face pressures). Each cell's fluxes and
//! pressure are eliminated locally, leaving an SPD system for lambda on the
//! faces without a pressure condition, solved by sparse Cholesky; fluxes and
//! pressures are then recovered cell by cell. Gives the saddle-point solution
//! of [E2] (to round-off; tested) at a fraction of the cost.
//!
//! Per cell, with local outward fluxes F, M F - 1 p + lambda = G and 1^T F = f:
//!   p = (f - 1^T a + w^T lambda) / alpha,   F = F0 - S lambda,
//!   a = M^-1 G, w = M^-1 1, alpha = 1^T w, S = M^-1 - w w^T / alpha,
//!   F0 = a + w (f - 1^T a) / alpha,
//! and continuity sum_K F_Kf = g_f (0 inside, the outward flux on flux faces)
//! gives  sum_K S_K lambda = sum_K F0_K - g.
//!
//! With large pressure offsets and tensor contrasts, fluxes computed from
//! lambda lose digits; iterative refinement on the full hybrid system (local
//! equations, balance and continuity) restores the balance to round-off.

use crate::discretization::{local_mass, LocalWarnings, Method};
use crate::error::{Error, Result};
use crate::problem::{FaceCondition, Problem};
use crate::tensor::Vec3;
use faer::prelude::*;
use faer::sparse::{linalg::solvers::Llt, SparseColMat, Triplet};
use faer::Side;
use nalgebra::{DMatrix, DVector};

/// One cell's local matrices.
struct Local {
    m: DMatrix<f64>,
    minv: DMatrix<f64>,
    w: DVector<f64>,
    alpha: f64,
}

impl Local {
    /// S lambda = M^-1 lambda - w (w . lambda) / alpha.
    fn s_times(&self, lam: &DVector<f64>) -> DVector<f64> {
        &self.minv * lam - &self.w * (self.w.dot(lam) / self.alpha)
    }
}

/// The factorized hybrid system of one problem.
struct Hybrid {
    index: Vec<usize>,
    n: usize,
    cells: Vec<Local>,
    matrix: SparseColMat<usize, f64>,
    llt: Llt<usize, f64>,
}

/// Right-hand side of the hybrid system.
struct Rhs {
    /// Per cell, per local face.
    g_local: Vec<DVector<f64>>,
    /// Per cell.
    f: Vec<f64>,
    /// Per face: outward flux on faces without a pressure condition.
    g_face: Vec<f64>,
    /// Per face: lambda on pressure faces.
    lambda_d: Vec<f64>,
}

/// Broken fluxes, pressures and face pressures.
struct State {
    flux: Vec<DVector<f64>>,
    p: Vec<f64>,
    lambda: Vec<f64>,
}

impl Hybrid {
    fn new(problem: &Problem, method: Method, warnings: &mut LocalWarnings) -> Result<Hybrid> {
        let mesh = problem.mesh;
        let nf = mesh.n_faces();
        let mut index = vec![usize::MAX; nf];
        let mut n = 0;
        for f in 0..nf {
            if !matches!(problem.face_condition[f], Some(FaceCondition::Pressure(_))) {
                index[f] = n;
                n += 1;
            }
        }
        if n == nf {
            return Err(Error::problem(
                "no pressure boundary condition: the pressure would be determined only up to a constant",
            ));
        }
        let mut trip: Vec<Triplet<usize, usize, f64>> = Vec::with_capacity(mesh.n_cells() * 36);
        let mut cells = Vec::with_capacity(mesh.n_cells());
        for c in 0..mesh.n_cells() {
            let m = local_mass(
                mesh,
                c,
                &problem.permeability[c],
                problem.fluid.viscosity,
                method,
                warnings,
            )?;
            let minv = m.clone().cholesky().map(|ch| ch.inverse()).ok_or_else(|| {
                Error::Solver(format!(
                    "local mass matrix of cell {c} is not positive definite (degenerate cell?)"
                ))
            })?;
            let w: DVector<f64> = minv.column_sum();
            let alpha = w.sum();
            let faces = mesh.cell_faces(c);
            for (i, &(fi, _)) in faces.iter().enumerate() {
                if index[fi] == usize::MAX {
                    continue;
                }
                for (j, &(fj, _)) in faces.iter().enumerate() {
                    if index[fj] != usize::MAX {
                        let s = minv[(i, j)] - w[i] * w[j] / alpha;
                        trip.push(Triplet::new(index[fi], index[fj], s));
                    }
                }
            }
            cells.push(Local { m, minv, w, alpha });
        }
        let matrix = SparseColMat::try_new_from_triplets(n, n, &trip)
            .map_err(|e| Error::Solver(format!("sparse assembly failed: {e:?}")))?;
        let llt = matrix.sp_cholesky(Side::Lower).map_err(|e| {
            Error::Solver(format!(
                "Cholesky of the hybridized system failed ({e:?}): not SPD"
            ))
        })?;
        Ok(Hybrid {
            index,
            n,
            cells,
            matrix,
            llt,
        })
    }

    fn lambda_of(&self, problem: &Problem, c: usize, lambda: &[f64]) -> DVector<f64> {
        let faces = problem.mesh.cell_faces(c);
        DVector::from_iterator(faces.len(), faces.iter().map(|&(f, _)| lambda[f]))
    }

    /// Solves the hybrid system for one right-hand side.
    fn solve(&self, problem: &Problem, rhs: &Rhs) -> State {
        let mesh = problem.mesh;
        let nc = mesh.n_cells();
        let mut b = vec![0.0; self.n];
        for f in 0..mesh.n_faces() {
            if self.index[f] != usize::MAX {
                b[self.index[f]] -= rhs.g_face[f];
            }
        }
        let mut f0s = Vec::with_capacity(nc);
        let mut p0s = Vec::with_capacity(nc);
        for c in 0..nc {
            let e = &self.cells[c];
            let a = &e.minv * &rhs.g_local[c];
            let p0 = (rhs.f[c] - a.sum()) / e.alpha;
            let f0 = a + &e.w * p0;
            // Known lambda on pressure faces enters as -S lambda_D.
            let lam_d = DVector::from_iterator(
                f0.len(),
                mesh.cell_faces(c).iter().map(|&(f, _)| {
                    if self.index[f] == usize::MAX {
                        rhs.lambda_d[f]
                    } else {
                        0.0
                    }
                }),
            );
            let sd = e.s_times(&lam_d);
            for (i, &(f, _)) in mesh.cell_faces(c).iter().enumerate() {
                if self.index[f] != usize::MAX {
                    b[self.index[f]] += f0[i] - sd[i];
                }
            }
            f0s.push(f0);
            p0s.push(p0);
        }
        let x = self.llt.solve(&Mat::from_fn(self.n, 1, |i, _| b[i]));
        let lambda: Vec<f64> = (0..mesh.n_faces())
            .map(|f| match self.index[f] {
                usize::MAX => rhs.lambda_d[f],
                i => x[(i, 0)],
            })
            .collect();
        let mut flux = Vec::with_capacity(nc);
        let mut p = Vec::with_capacity(nc);
        for c in 0..nc {
            let e = &self.cells[c];
            let lam = self.lambda_of(problem, c, &lambda);
            p.push(p0s[c] + e.w.dot(&lam) / e.alpha);
            flux.push(&f0s[c] - e.s_times(&lam));
        }
        State { flux, p, lambda }
    }

    /// Residual of the full hybrid system at `s`, as a right-hand side.
    fn residual(&self, problem: &Problem, rhs: &Rhs, s: &State) -> Rhs {
        let mesh = problem.mesh;
        let mut g_face = rhs.g_face.clone();
        let mut g_local = Vec::with_capacity(mesh.n_cells());
        let mut f = Vec::with_capacity(mesh.n_cells());
        for c in 0..mesh.n_cells() {
            let e = &self.cells[c];
            let lam = self.lambda_of(problem, c, &s.lambda);
            let r1 = &rhs.g_local[c] - &e.m * &s.flux[c] + DVector::repeat(lam.len(), s.p[c]) - lam;
            g_local.push(r1);
            f.push(rhs.f[c] - s.flux[c].sum());
            for (i, &(fc, _)) in mesh.cell_faces(c).iter().enumerate() {
                // Pressure faces have no continuity equation.
                if self.index[fc] != usize::MAX {
                    g_face[fc] -= s.flux[c][i];
                }
            }
        }
        Rhs {
            g_local,
            f,
            g_face,
            lambda_d: vec![0.0; mesh.n_faces()],
        }
    }
}

fn rhs_norm(r: &Rhs) -> f64 {
    let a: f64 = r.g_local.iter().map(|v| v.norm_squared()).sum();
    let b: f64 = r.f.iter().map(|x| x * x).sum();
    let c: f64 = r.g_face.iter().map(|x| x * x).sum();
    (a + b + c).sqrt()
}

/// Output of the hybridized solve.
pub struct HybridOutput {
    pub flux: Vec<f64>,
    pub pressure: Vec<f64>,
    pub face_pressure: Vec<f64>,
    pub refinement_steps: usize,
    pub unknowns: usize,
    pub nonzeros: usize,
    pub warnings: LocalWarnings,
    pub t_assemble_s: f64,
}

/// Solves `problem` by hybridization and sparse Cholesky, with up to
/// `refinement_steps` steps of iterative refinement.
pub fn solve_hybrid(
    problem: &Problem,
    method: Method,
    refinement_steps: usize,
) -> Result<HybridOutput> {
    let t0 = std::time::Instant::now();
    let mesh = problem.mesh;
    let mut warnings = LocalWarnings::default();
    let rho_g = Vec3::from(problem.fluid.gravity) * problem.fluid.density;
    let g_local: Vec<DVector<f64>> = (0..mesh.n_cells())
        .map(|c| {
            let xc = mesh.cell_centroid(c);
            let faces = mesh.cell_faces(c);
            DVector::from_iterator(
                faces.len(),
                faces
                    .iter()
                    .map(|&(f, _)| rho_g.dot(&(mesh.face_centroid(f) - xc))),
            )
        })
        .collect();
    let mut g_face = vec![0.0; mesh.n_faces()];
    let mut lambda_d = vec![0.0; mesh.n_faces()];
    for f in 0..mesh.n_faces() {
        match problem.face_condition[f] {
            Some(FaceCondition::Pressure(p)) => lambda_d[f] = p,
            Some(FaceCondition::OutwardFlux(q)) => g_face[f] = q,
            None => {}
        }
    }
    let rhs = Rhs {
        g_local,
        f: problem.cell_source.clone(),
        g_face,
        lambda_d,
    };
    let h = Hybrid::new(problem, method, &mut warnings)?;
    let t_assemble_s = t0.elapsed().as_secs_f64();
    let mut state = h.solve(problem, &rhs);
    let scale = rhs_norm(&rhs).max(f64::MIN_POSITIVE);
    let mut r = h.residual(problem, &rhs, &state);
    let mut rn = rhs_norm(&r);
    let mut steps = 0;
    while steps < refinement_steps && rn > 1e-15 * scale {
        let d = h.solve(problem, &r);
        let trial = State {
            flux: state.flux.iter().zip(&d.flux).map(|(a, b)| a + b).collect(),
            p: state.p.iter().zip(&d.p).map(|(a, b)| a + b).collect(),
            lambda: state
                .lambda
                .iter()
                .zip(&d.lambda)
                .map(|(a, b)| a + b)
                .collect(),
        };
        let rt = h.residual(problem, &rhs, &trial);
        let rtn = rhs_norm(&rt);
        steps += 1;
        if !(rtn < rn) {
            break;
        }
        let stalled = rtn > 0.5 * rn;
        state = trial;
        r = rt;
        rn = rtn;
        if stalled {
            break; // at round-off
        }
    }
    let mut flux_sum = vec![0.0; mesh.n_faces()];
    let mut count = vec![0u8; mesh.n_faces()];
    for c in 0..mesh.n_cells() {
        for (i, &(f, s)) in mesh.cell_faces(c).iter().enumerate() {
            flux_sum[f] += s * state.flux[c][i];
            count[f] += 1;
        }
    }
    // Both cells' fluxes agree to the refined residual; average them.
    let mut flux: Vec<f64> = flux_sum
        .iter()
        .zip(&count)
        .map(|(q, &k)| q / k as f64)
        .collect();
    // Prescribed boundary fluxes (no-flow included) are known exactly.
    for f in mesh.boundary_faces() {
        if h.index[f] != usize::MAX {
            flux[f] = rhs.g_face[f];
        }
    }
    Ok(HybridOutput {
        flux,
        pressure: state.p,
        face_pressure: state.lambda,
        refinement_steps: steps,
        unknowns: h.n,
        nonzeros: h.matrix.as_ref().val().len(),
        warnings,
        t_assemble_s,
    })
}
