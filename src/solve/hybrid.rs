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

use super::amg::{pcg, Amg, AmgParams, Csr, Preconditioner};
use crate::discretization::{local_mass, LocalWarnings, Method, CONDITION_REFUSE, CONDITION_WARN};
use crate::error::{Error, Result};
use crate::problem::{FaceCondition, Problem};
use faer::prelude::*;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{Argsort, Pair, SparseColMat, SymbolicSparseColMat};
use faer::Side;
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;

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

/// The hybridized system of one mesh, method and set of pressure faces,
/// factorized; `update` refactorizes for new tensors or boundary values reusing
/// the sparsity pattern and the symbolic Cholesky factorization.
pub struct HybridSolver {
    method: Method,
    index: Vec<usize>,
    n: usize,
    cells: Vec<Local>,
    symbolic: SymbolicSparseColMat<usize>,
    argsort: Argsort<usize>,
    /// For each pattern entry (in triplet order), the cell and local (i, j).
    entries: Vec<(u32, u8, u8)>,
    /// Stored nonzeros of the face matrix (the matrix itself lives in the
    /// factorization or, for AMG-CG, as the CG operator).
    nonzeros: usize,
    face: FaceSolver,
    warnings: LocalWarnings,
}

/// How the face system is solved.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FaceSolverKind {
    /// Sparse Cholesky (fill-reducing ordering; symbolic part reused).
    Cholesky,
    /// Conjugate gradients preconditioned by smoothed-aggregation AMG [S2], [S3].
    AmgCg { rtol: f64, max_iter: usize },
}

/// An older Cholesky factorization used as the preconditioner of a newer matrix.
struct LltPreconditioner<'a>(&'a Llt<usize, f64>);

impl Preconditioner for LltPreconditioner<'_> {
    fn apply(&self, r: &[f64], z: &mut [f64]) {
        let x = self.0.solve(&Mat::from_fn(r.len(), 1, |i, _| r[i]));
        for (i, zi) in z.iter_mut().enumerate() {
            *zi = x[(i, 0)];
        }
    }
}

/// Relative CG tolerance of a refinement correction: each step gains 4 digits.
const CORRECTION_RTOL: f64 = 1e-4;

enum FaceSolver {
    Cholesky {
        symbolic: SymbolicLlt<usize>,
        llt: Llt<usize, f64>,
        /// Set after `update_reusing_preconditioner`: the current matrix, solved
        /// by CG with the (older) factorization as preconditioner.
        stale: Option<Csr>,
    },
    AmgCg {
        /// The CG operator when it differs from the hierarchy's finest matrix
        /// (after `update_reusing_preconditioner`); `None`: that matrix itself.
        operator: Option<Csr>,
        amg: Box<Amg>,
        rtol: f64,
        max_iter: usize,
    },
}

impl FaceSolver {
    fn build(
        kind: FaceSolverKind,
        matrix: &SparseColMat<usize, f64>,
        previous: Option<&FaceSolver>,
    ) -> Result<FaceSolver> {
        match kind {
            FaceSolverKind::Cholesky => {
                let symbolic = match previous {
                    // Same pattern: the symbolic factorization carries over.
                    Some(FaceSolver::Cholesky { symbolic, .. }) => symbolic.clone(),
                    _ => SymbolicLlt::try_new(matrix.symbolic(), Side::Lower)
                        .map_err(|e| Error::Solver(format!("symbolic Cholesky failed: {e:?}")))?,
                };
                let llt = Llt::try_new_with_symbolic(symbolic.clone(), matrix.rb(), Side::Lower)
                    .map_err(|e| {
                        Error::Solver(format!(
                            "Cholesky of the hybridized system failed ({e:?}): not SPD"
                        ))
                    })?;
                Ok(FaceSolver::Cholesky {
                    symbolic,
                    llt,
                    stale: None,
                })
            }
            FaceSolverKind::AmgCg { rtol, max_iter } => {
                let amg = Box::new(Amg::new(
                    Csr::from_symmetric_csc(matrix),
                    &AmgParams::default(),
                )?);
                Ok(FaceSolver::AmgCg {
                    operator: None,
                    amg,
                    rtol,
                    max_iter,
                })
            }
        }
    }

    /// Solves the face system; returns the CG iterations (0 for Cholesky).
    /// A correction (iterative refinement) needs only a few digits: CG then
    /// stops at `CORRECTION_RTOL`.
    fn solve(&self, b: &[f64], correction: bool) -> Result<(Vec<f64>, usize)> {
        match self {
            FaceSolver::Cholesky {
                llt, stale: None, ..
            } => {
                let x = llt.solve(&Mat::from_fn(b.len(), 1, |i, _| b[i]));
                Ok(((0..b.len()).map(|i| x[(i, 0)]).collect(), 0))
            }
            FaceSolver::Cholesky {
                llt,
                stale: Some(csr),
                ..
            } => {
                let tol = if correction { CORRECTION_RTOL } else { 1e-12 };
                let (x, info) = pcg(csr, b, &LltPreconditioner(llt), tol, 500)?;
                Ok((x, info.iterations))
            }
            FaceSolver::AmgCg {
                operator,
                amg,
                rtol,
                max_iter,
            } => {
                let tol = if correction {
                    rtol.max(CORRECTION_RTOL)
                } else {
                    *rtol
                };
                let a = operator.as_ref().unwrap_or_else(|| amg.fine_matrix());
                let (x, info) = pcg(a, b, amg.as_ref(), tol, *max_iter)?;
                Ok((x, info.iterations))
            }
        }
    }

    fn kind(&self) -> FaceSolverKind {
        match self {
            FaceSolver::Cholesky { .. } => FaceSolverKind::Cholesky,
            FaceSolver::AmgCg { rtol, max_iter, .. } => FaceSolverKind::AmgCg {
                rtol: *rtol,
                max_iter: *max_iter,
            },
        }
    }
}

/// Local matrices of every cell, in parallel (order and values independent of
/// the thread count).
fn local_matrices(problem: &Problem, method: Method) -> Result<(Vec<Local>, LocalWarnings)> {
    let mesh = problem.mesh;
    let out: Vec<Result<(Local, usize, f64)>> = (0..mesh.n_cells())
        .into_par_iter()
        .map(|c| {
            let mut w = LocalWarnings::default();
            let m = local_mass(
                mesh,
                c,
                &problem.permeability[c],
                problem.fluid.viscosity,
                method,
                &mut w,
            )?;
            let minv = m.clone().cholesky().map(|ch| ch.inverse()).ok_or_else(|| {
                Error::Solver(format!(
                    "local mass matrix of cell {c} is not positive definite (degenerate cell?)"
                ))
            })?;
            let wv: DVector<f64> = minv.column_sum();
            let alpha = wv.sum();
            let norm1 = |a: &DMatrix<f64>| a.column_iter().map(|c| c.abs().sum()).fold(0.0, f64::max);
            let cond = norm1(&m) * norm1(&minv);
            if !(cond <= CONDITION_REFUSE) {
                return Err(Error::Solver(format!(
                    "cell {c} is too degenerate to solve accurately: local mass matrix condition {cond:.1e} \
                     (aspect ratio {:.1e}); fix or refine the mesh there",
                    mesh.cell_aspect_ratio(c)
                )));
            }
            Ok((
                Local {
                    m,
                    minv,
                    w: wv,
                    alpha,
                },
                w.tpfa_nonpositive_half_transmissibilities,
                cond,
            ))
        })
        .collect();
    let mut cells = Vec::with_capacity(out.len());
    let mut warnings = LocalWarnings::default();
    for (c, r) in out.into_iter().enumerate() {
        let (l, k, cond) = r?;
        warnings.tpfa_nonpositive_half_transmissibilities += k;
        if cond > warnings.max_local_condition {
            warnings.max_local_condition = cond;
            warnings.worst_condition_cell = c;
        }
        if cond > CONDITION_WARN {
            warnings.ill_conditioned_cells += 1;
        }
        cells.push(l);
    }
    Ok((cells, warnings))
}

impl HybridSolver {
    /// Builds the pattern, eliminates all cells and factorizes.
    pub fn new(problem: &Problem, method: Method, kind: FaceSolverKind) -> Result<HybridSolver> {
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
        problem.require_pressure_condition()?;
        let mut pairs = Vec::with_capacity(mesh.n_cells() * 36);
        let mut entries = Vec::with_capacity(mesh.n_cells() * 36);
        for c in 0..mesh.n_cells() {
            let faces = mesh.cell_faces(c);
            for (i, &(fi, _)) in faces.iter().enumerate() {
                if index[fi] == usize::MAX {
                    continue;
                }
                for (j, &(fj, _)) in faces.iter().enumerate() {
                    if index[fj] != usize::MAX {
                        pairs.push(Pair::new(index[fi], index[fj]));
                        entries.push((c as u32, i as u8, j as u8));
                    }
                }
            }
        }
        let (symbolic, argsort) = SymbolicSparseColMat::try_new_from_indices(n, n, &pairs)
            .map_err(|e| Error::Solver(format!("sparse pattern failed: {e:?}")))?;
        let (cells, warnings) = local_matrices(problem, method)?;
        let matrix = Self::fill(&cells, &entries, &symbolic, &argsort)?;
        let face = FaceSolver::build(kind, &matrix, None)?;
        let nonzeros = matrix.as_ref().val().len();
        Ok(HybridSolver {
            method,
            index,
            n,
            cells,
            symbolic,
            argsort,
            entries,
            nonzeros,
            face,
            warnings,
        })
    }

    fn fill(
        cells: &[Local],
        entries: &[(u32, u8, u8)],
        symbolic: &SymbolicSparseColMat<usize>,
        argsort: &Argsort<usize>,
    ) -> Result<SparseColMat<usize, f64>> {
        let values: Vec<f64> = entries
            .par_iter()
            .map(|&(c, i, j)| {
                let e = &cells[c as usize];
                let (i, j) = (i as usize, j as usize);
                e.minv[(i, j)] - e.w[i] * e.w[j] / e.alpha
            })
            .collect();
        let matrix = SparseColMat::new_from_argsort(symbolic.clone(), argsort, &values)
            .map_err(|e| Error::Solver(format!("sparse refill failed: {e:?}")))?;
        Ok(matrix)
    }

    /// New tensors, fluid or boundary values on the same mesh with the same set
    /// of pressure faces: recomputes local matrices and the numeric factorization.
    pub fn update(&mut self, problem: &Problem) -> Result<()> {
        let matrix = self.refill(problem)?;
        self.face = FaceSolver::build(self.face.kind(), &matrix, Some(&self.face))?;
        Ok(())
    }

    /// Like `update`, but keeps the factorization (or AMG hierarchy) of the
    /// previous matrix and uses it to precondition CG on the new one: much
    /// cheaper when tensors change moderately between solves (the erosion
    /// loop), and still solved to the same tolerance.
    pub fn update_reusing_preconditioner(&mut self, problem: &Problem) -> Result<()> {
        let matrix = self.refill(problem)?;
        match &mut self.face {
            FaceSolver::Cholesky { stale, .. } => *stale = Some(Csr::from_symmetric_csc(&matrix)),
            FaceSolver::AmgCg { operator, .. } => {
                *operator = Some(Csr::from_symmetric_csc(&matrix))
            }
        }
        Ok(())
    }

    /// Checks the boundary pattern, recomputes cell matrices and refills the face matrix.
    fn refill(&mut self, problem: &Problem) -> Result<SparseColMat<usize, f64>> {
        for f in 0..problem.mesh.n_faces() {
            let is_p = matches!(problem.face_condition[f], Some(FaceCondition::Pressure(_)));
            if is_p != (self.index[f] == usize::MAX) {
                return Err(Error::problem(format!(
                    "face {f} changed between pressure and flux condition: build a new solver"
                )));
            }
        }
        let (cells, warnings) = local_matrices(problem, self.method)?;
        let matrix = Self::fill(&cells, &self.entries, &self.symbolic, &self.argsort)?;
        self.cells = cells;
        self.warnings = warnings;
        Ok(matrix)
    }

    /// Unknowns and stored nonzeros of the face system.
    pub fn size(&self) -> (usize, usize) {
        (self.n, self.nonzeros)
    }

    fn lambda_of(&self, problem: &Problem, c: usize, lambda: &[f64]) -> DVector<f64> {
        let faces = problem.mesh.cell_faces(c);
        DVector::from_iterator(faces.len(), faces.iter().map(|&(f, _)| lambda[f]))
    }

    /// Solves the hybrid system for one right-hand side.
    fn solve(&self, problem: &Problem, rhs: &Rhs, correction: bool) -> Result<(State, usize)> {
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
        let (x, iterations) = self.face.solve(&b, correction)?;
        let lambda: Vec<f64> = (0..mesh.n_faces())
            .map(|f| match self.index[f] {
                usize::MAX => rhs.lambda_d[f],
                i => x[i],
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
        Ok((State { flux, p, lambda }, iterations))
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

impl HybridSolver {
    /// Largest relative cell imbalance that averaging the broken fluxes of `s`
    /// would leave, given its residual `r`.
    fn imbalance(&self, problem: &Problem, r: &Rhs, s: &State) -> f64 {
        let mesh = problem.mesh;
        (0..mesh.n_cells())
            .map(|c| {
                let mut err = r.f[c].abs();
                let mut scale = problem.cell_source[c].abs();
                for (i, &(f, _)) in mesh.cell_faces(c).iter().enumerate() {
                    if self.index[f] != usize::MAX && !mesh.is_boundary_face(f) {
                        err += 0.5 * r.g_face[f].abs();
                    }
                    scale += s.flux[c][i].abs();
                }
                if scale > 0.0 {
                    err / scale
                } else {
                    0.0
                }
            })
            .fold(0.0, f64::max)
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
    /// Total CG iterations over the solve and its refinement steps (0 for Cholesky).
    pub cg_iterations: usize,
    pub unknowns: usize,
    pub nonzeros: usize,
    pub warnings: LocalWarnings,
    pub t_assemble_s: f64,
}

/// Solves `problem` by hybridization and the face solver `kind`, with up to
/// `refinement_steps` steps of iterative refinement.
pub fn solve_hybrid(
    problem: &Problem,
    method: Method,
    kind: FaceSolverKind,
    refinement_steps: usize,
) -> Result<HybridOutput> {
    let t0 = std::time::Instant::now();
    let h = HybridSolver::new(problem, method, kind)?;
    let t_assemble_s = t0.elapsed().as_secs_f64();
    let mut out = h.solve_problem(problem, refinement_steps)?;
    out.t_assemble_s = t_assemble_s;
    Ok(out)
}

impl HybridSolver {
    /// Solves for the boundary values and sources of `problem` (whose tensors
    /// must be those of the last `new`/`update`).
    pub fn solve_problem(
        &self,
        problem: &Problem,
        refinement_steps: usize,
    ) -> Result<HybridOutput> {
        let h = self;
        let mesh = problem.mesh;
        let g_local: Vec<DVector<f64>> = (0..mesh.n_cells())
            .map(|c| {
                let faces = mesh.cell_faces(c);
                DVector::from_iterator(
                    faces.len(),
                    faces.iter().map(|&(f, _)| problem.gravity_load(c, f)),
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
        let (mut state, mut iterations) = h.solve(problem, &rhs, false)?;
        let scale = rhs_norm(&rhs).max(f64::MIN_POSITIVE);
        let mut r = h.residual(problem, &rhs, &state);
        let mut rn = rhs_norm(&r);
        let mut steps = 0;
        // Refine while the averaged fluxes would leave a cell out of balance
        // (continuity residual) by more than round-off, or the whole residual is large.
        while steps < refinement_steps
            && (h.imbalance(problem, &r, &state) > 1e-14 || rn > 1e-12 * scale)
        {
            let (d, it) = h.solve(problem, &r, true)?;
            iterations += it;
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
            cg_iterations: iterations,
            unknowns: h.n,
            nonzeros: h.nonzeros,
            warnings: h.warnings.clone(),
            t_assemble_s: 0.0,
        })
    }
}
