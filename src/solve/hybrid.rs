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

use super::amg::{pcg_from, Amg, AmgParams, Col, Csr, Preconditioner};
use crate::discretization::{
    local_mass_into, with_scratch, LocalWarnings, Method, CONDITION_REFUSE, CONDITION_WARN,
};
use crate::error::{Error, Result};
use crate::mesh::Mesh;
use crate::parallel::{split_rows, sum_fixed};
use crate::problem::{FaceCondition, Problem};
use faer::prelude::*;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{SparseColMat, SymbolicSparseColMat};
use faer::Side;
use rayon::prelude::*;

const NONE: usize = usize::MAX;

/// Where each cell's local data lives in the flat arrays: cell c's n_c local
/// faces (in `Mesh::cell_faces` order) are the slots `slot[c]..slot[c + 1]`,
/// its n_c x n_c matrices (row-major) the entries `square[c]..square[c + 1]`.
struct Layout {
    slot: Vec<usize>,
    square: Vec<usize>,
    /// Per face, the slots of its one or two cells (`NONE` if absent), in the
    /// order of `Mesh::face_cells`.
    face_slots: Vec<[usize; 2]>,
}

impl Layout {
    fn new(mesh: &Mesh) -> Layout {
        let nc = mesh.n_cells();
        let mut slot = Vec::with_capacity(nc + 1);
        let mut square = Vec::with_capacity(nc + 1);
        slot.push(0);
        square.push(0);
        for c in 0..nc {
            let n = mesh.cell_faces(c).len();
            slot.push(slot[c] + n);
            square.push(square[c] + n * n);
        }
        let face_slots = (0..mesh.n_faces())
            .into_par_iter()
            .map(|f| {
                mesh.face_cells(f).map(|c| {
                    if c >= nc {
                        return NONE;
                    }
                    let i = mesh.cell_faces(c).iter().position(|&(g, _)| g == f);
                    i.map_or(NONE, |i| slot[c] + i)
                })
            })
            .collect();
        Layout {
            slot,
            square,
            face_slots,
        }
    }
    fn n_slots(&self) -> usize {
        *self.slot.last().unwrap_or(&0)
    }
    /// (slot, cell, local index, sign) of the one or two sides of face `f`.
    fn face_sides<'a>(
        &'a self,
        mesh: &'a Mesh,
        f: usize,
    ) -> impl Iterator<Item = (usize, usize, usize, f64)> + 'a {
        let cells = mesh.face_cells(f);
        self.face_slots[f]
            .into_iter()
            .zip(cells)
            .filter(|&(k, _)| k != NONE)
            .map(move |(k, c)| {
                let i = k - self.slot[c];
                (k, c, i, mesh.cell_faces(c)[i].1)
            })
    }
}

/// Local matrices of all cells, flat (see `Layout`): M, M^-1, w = M^-1 1,
/// alpha = 1^T w.
struct Locals {
    m: Vec<f64>,
    minv: Vec<f64>,
    w: Vec<f64>,
    alpha: Vec<f64>,
}

/// One cell's local matrices, borrowed from `Locals`.
struct CellBlock<'a> {
    m: &'a [f64],
    minv: &'a [f64],
    w: &'a [f64],
    alpha: f64,
}

impl Locals {
    fn cell(&self, lay: &Layout, c: usize) -> CellBlock<'_> {
        let sq = lay.square[c]..lay.square[c + 1];
        CellBlock {
            m: &self.m[sq.clone()],
            minv: &self.minv[sq],
            w: &self.w[lay.slot[c]..lay.slot[c + 1]],
            alpha: self.alpha[c],
        }
    }
}

impl CellBlock<'_> {
    /// out = S x with S = M^-1 - w w^T / alpha.
    fn s_times(&self, x: &[f64], out: &mut [f64]) {
        s_times(self.minv, self.w, self.alpha, x, out)
    }
}

/// out = S x with S = M^-1 - w w^T / alpha (one cell).
fn s_times(minv: &[f64], w: &[f64], alpha: f64, x: &[f64], out: &mut [f64]) {
    let n = x.len();
    let wx: f64 = w.iter().zip(x).map(|(a, b)| a * b).sum::<f64>() / alpha;
    for i in 0..n {
        let row = &minv[i * n..(i + 1) * n];
        out[i] = row.iter().zip(x).map(|(a, b)| a * b).sum::<f64>() - w[i] * wx;
    }
}

/// In-place inverse of the SPD n x n matrix `m` (row-major) into `inv` by
/// Cholesky; false if `m` is not numerically positive definite.
fn spd_inverse(m: &[f64], inv: &mut [f64]) -> bool {
    let n = (m.len() as f64).sqrt().round() as usize;
    with_scratch(n * n, |l| {
        for i in 0..n {
            for j in 0..=i {
                let mut s = m[i * n + j];
                for k in 0..j {
                    s -= l[i * n + k] * l[j * n + k];
                }
                if i == j {
                    if !(s > 0.0) {
                        return false;
                    }
                    l[i * n + i] = s.sqrt();
                } else {
                    l[i * n + j] = s / l[j * n + j];
                }
            }
        }
        // Column j of M^-1: solve L y = e_j, then L^T x = y.
        for j in 0..n {
            let col = |i: usize| i * n + j;
            for i in 0..n {
                let mut s = if i == j { 1.0 } else { 0.0 };
                for k in 0..i {
                    s -= l[i * n + k] * inv[col(k)];
                }
                inv[col(i)] = s / l[i * n + i];
            }
            for i in (0..n).rev() {
                let mut s = inv[col(i)];
                for k in i + 1..n {
                    s -= l[k * n + i] * inv[col(k)];
                }
                inv[col(i)] = s / l[i * n + i];
            }
        }
        // Exactly symmetric.
        for i in 0..n {
            for j in 0..i {
                let v = 0.5 * (inv[i * n + j] + inv[j * n + i]);
                inv[i * n + j] = v;
                inv[j * n + i] = v;
            }
        }
        true
    })
}

fn norm1(a: &[f64]) -> f64 {
    let n = (a.len() as f64).sqrt().round() as usize;
    (0..n)
        .map(|j| (0..n).map(|i| a[i * n + j].abs()).sum::<f64>())
        .fold(0.0, f64::max)
}

/// Local matrices of every cell, in parallel (values independent of the thread
/// count: each cell is computed alone).
fn local_matrices(
    problem: &Problem,
    method: Method,
    layout: &Layout,
) -> Result<(Locals, LocalWarnings)> {
    let mesh = problem.mesh;
    let nc = mesh.n_cells();
    let mut m = vec![0.0; *layout.square.last().unwrap_or(&0)];
    let mut minv = vec![0.0; m.len()];
    let mut w = vec![0.0; layout.n_slots()];
    let mut alpha = vec![0.0; nc];
    let per_cell: Vec<Result<(usize, f64)>> = split_rows(&mut m, &layout.square)
        .into_par_iter()
        .zip(split_rows(&mut minv, &layout.square))
        .zip(split_rows(&mut w, &layout.slot))
        .zip(alpha.par_iter_mut())
        .enumerate()
        .map(|(c, (((mc, minvc), wc), ac))| {
            let mut warn = LocalWarnings::default();
            local_mass_into(
                mesh,
                c,
                &problem.permeability[c],
                problem.fluid.viscosity,
                method,
                &mut warn,
                mc,
            )?;
            if !spd_inverse(mc, minvc) {
                return Err(Error::Solver(format!(
                    "local mass matrix of cell {c} is not positive definite (degenerate cell?)"
                )));
            }
            let n = wc.len();
            for i in 0..n {
                wc[i] = minvc[i * n..(i + 1) * n].iter().sum();
            }
            *ac = wc.iter().sum();
            let cond = norm1(mc) * norm1(minvc);
            if !(cond <= CONDITION_REFUSE) {
                return Err(Error::Solver(format!(
                    "cell {c} is too degenerate to solve accurately: local mass matrix condition {cond:.1e} \
                     (aspect ratio {:.1e}); fix or refine the mesh there",
                    mesh.cell_aspect_ratio(c)
                )));
            }
            Ok((warn.tpfa_nonpositive_half_transmissibilities, cond))
        })
        .collect();
    let mut warnings = LocalWarnings::default();
    for (c, r) in per_cell.into_iter().enumerate() {
        let (k, cond) = r?;
        warnings.tpfa_nonpositive_half_transmissibilities += k;
        if cond > warnings.max_local_condition {
            warnings.max_local_condition = cond;
            warnings.worst_condition_cell = c;
        }
        if cond > CONDITION_WARN {
            warnings.ill_conditioned_cells += 1;
        }
    }
    Ok((Locals { m, minv, w, alpha }, warnings))
}

/// Right-hand side of the hybrid system.
struct Rhs {
    /// Per slot (cell, local face).
    g_local: Vec<f64>,
    /// Per cell.
    f: Vec<f64>,
    /// Per face: outward flux on faces without a pressure condition.
    g_face: Vec<f64>,
    /// Per face: lambda on pressure faces.
    lambda_d: Vec<f64>,
}

/// Broken fluxes (per slot), pressures and face pressures.
struct State {
    flux: Vec<f64>,
    p: Vec<f64>,
    lambda: Vec<f64>,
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
        /// The current matrix.
        matrix: Csr,
        /// Set after `update_reusing_preconditioner`: `llt` belongs to an older
        /// matrix and preconditions CG on `matrix`.
        stale: bool,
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

/// The face matrix for faer (symmetric with full storage: its CSR arrays are
/// CSC), with faer's index type; a copy, made only on the Cholesky path.
fn faer_matrix(a: &Csr) -> SparseColMat<usize, f64> {
    let idx: Vec<usize> = a.idx.iter().map(|&j| j as usize).collect();
    let sym = SymbolicSparseColMat::new_checked(a.n_rows, a.n_cols, a.ptr.clone(), None, idx);
    SparseColMat::new(sym, a.val.clone())
}

impl FaceSolver {
    fn build(
        kind: FaceSolverKind,
        matrix: Csr,
        previous: Option<FaceSolver>,
    ) -> Result<FaceSolver> {
        match kind {
            FaceSolverKind::Cholesky => {
                let owned = faer_matrix(&matrix);
                let view = owned.as_ref();
                let symbolic = match previous {
                    // Same pattern: the symbolic factorization carries over.
                    Some(FaceSolver::Cholesky { symbolic, .. }) => symbolic,
                    _ => SymbolicLlt::try_new(view.symbolic(), Side::Lower)
                        .map_err(|e| Error::Solver(format!("symbolic Cholesky failed: {e:?}")))?,
                };
                let llt = Llt::try_new_with_symbolic(symbolic.clone(), view, Side::Lower).map_err(
                    |e| {
                        Error::Solver(format!(
                            "Cholesky of the hybridized system failed ({e:?}): not SPD"
                        ))
                    },
                )?;
                Ok(FaceSolver::Cholesky {
                    symbolic,
                    llt,
                    matrix,
                    stale: false,
                })
            }
            FaceSolverKind::AmgCg { rtol, max_iter } => {
                drop(previous); // release the old hierarchy first
                let amg = Box::new(Amg::new(matrix, &AmgParams::default())?);
                Ok(FaceSolver::AmgCg {
                    operator: None,
                    amg,
                    rtol,
                    max_iter,
                })
            }
        }
    }

    /// The current face matrix.
    fn matrix(&self) -> &Csr {
        match self {
            FaceSolver::Cholesky { matrix, .. } => matrix,
            FaceSolver::AmgCg { operator, amg, .. } => {
                operator.as_ref().unwrap_or_else(|| amg.fine_matrix())
            }
        }
    }

    /// Solves the face system from the initial guess `x0` (zero if `None`);
    /// returns the CG iterations (0 for Cholesky). A correction (iterative
    /// refinement) needs only a few digits: CG then stops at `CORRECTION_RTOL`.
    fn solve(&self, b: &[f64], x0: Option<&[f64]>, correction: bool) -> Result<(Vec<f64>, usize)> {
        match self {
            FaceSolver::Cholesky {
                llt, stale: false, ..
            } => {
                let x = llt.solve(&Mat::from_fn(b.len(), 1, |i, _| b[i]));
                Ok(((0..b.len()).map(|i| x[(i, 0)]).collect(), 0))
            }
            FaceSolver::Cholesky { llt, matrix, .. } => {
                let tol = if correction { CORRECTION_RTOL } else { 1e-12 };
                let (x, info) = pcg_from(matrix, b, x0, &LltPreconditioner(llt), tol, 500)?;
                Ok((x, info.iterations))
            }
            FaceSolver::AmgCg {
                amg,
                rtol,
                max_iter,
                ..
            } => {
                let tol = if correction {
                    rtol.max(CORRECTION_RTOL)
                } else {
                    *rtol
                };
                let (x, info) = pcg_from(self.matrix(), b, x0, amg.as_ref(), tol, *max_iter)?;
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

/// The hybridized system of one mesh, method and set of pressure faces,
/// factorized; `update` refactorizes for new tensors or boundary values reusing
/// the sparsity pattern and the symbolic Cholesky factorization.
pub struct HybridSolver {
    method: Method,
    /// Face -> row of the face system (`NONE` on pressure faces).
    index: Vec<usize>,
    /// Row of the face system -> face.
    face_of: Vec<usize>,
    layout: Layout,
    locals: Locals,
    face: Option<FaceSolver>,
    warnings: LocalWarnings,
}

/// Sparsity pattern of the face system: row r couples with every free face of
/// the cells around face `face_of[r]` (sorted, full symmetric storage).
fn face_pattern(mesh: &Mesh, index: &[usize], face_of: &[usize]) -> (Vec<usize>, Vec<Col>) {
    let rows: Vec<Vec<Col>> = face_of
        .par_iter()
        .with_min_len(1024)
        .map(|&f| {
            let mut cols = Vec::with_capacity(16);
            for c in mesh.face_cells(f) {
                if c < mesh.n_cells() {
                    cols.extend(
                        mesh.cell_faces(c)
                            .iter()
                            .map(|&(g, _)| index[g])
                            .filter(|&r| r != NONE)
                            .map(|r| r as Col),
                    );
                }
            }
            cols.sort_unstable();
            cols.dedup();
            cols
        })
        .collect();
    let mut ptr = Vec::with_capacity(rows.len() + 1);
    ptr.push(0);
    for r in &rows {
        ptr.push(ptr.last().unwrap() + r.len());
    }
    let mut idx = Vec::with_capacity(*ptr.last().unwrap());
    for r in rows {
        idx.extend(r);
    }
    (ptr, idx)
}

impl HybridSolver {
    /// Builds the pattern, eliminates all cells and factorizes.
    pub fn new(problem: &Problem, method: Method, kind: FaceSolverKind) -> Result<HybridSolver> {
        let mesh = problem.mesh;
        problem.require_pressure_condition()?;
        let mut index = vec![NONE; mesh.n_faces()];
        let mut face_of = Vec::new();
        for (f, slot) in index.iter_mut().enumerate() {
            if !matches!(problem.face_condition[f], Some(FaceCondition::Pressure(_))) {
                *slot = face_of.len();
                face_of.push(f);
            }
        }
        if face_of.len() > Col::MAX as usize {
            return Err(Error::problem(format!(
                "{} face unknowns exceed the {}-unknown limit of the face system's 32-bit indices",
                face_of.len(),
                Col::MAX
            )));
        }
        let layout = Layout::new(mesh);
        let (ptr, idx) = face_pattern(mesh, &index, &face_of);
        let (locals, warnings) = local_matrices(problem, method, &layout)?;
        let mut solver = HybridSolver {
            method,
            index,
            face_of,
            layout,
            locals,
            face: None,
            warnings,
        };
        let n = solver.face_of.len();
        let val = solver.fill_values(mesh, &ptr, &idx);
        let matrix = Csr {
            n_rows: n,
            n_cols: n,
            ptr,
            idx,
            val,
        };
        solver.face = Some(FaceSolver::build(kind, matrix, None)?);
        Ok(solver)
    }

    fn face(&self) -> &FaceSolver {
        self.face.as_ref().expect("face solver is built in new()")
    }

    /// Values of the face matrix sum_K S_K on the pattern (`ptr`, `idx`), rows
    /// in parallel, each entry summed over the cells in `Mesh::face_cells` order.
    fn fill_values(&self, mesh: &Mesh, ptr: &[usize], idx: &[Col]) -> Vec<f64> {
        let mut val = vec![0.0; idx.len()];
        let l = &self.locals;
        split_rows(&mut val, ptr)
            .into_par_iter()
            .with_min_len(1024)
            .enumerate()
            .for_each(|(r, row)| {
                let f = self.face_of[r];
                let cols = &idx[ptr[r]..ptr[r + 1]];
                for (_, c, i, _) in self.layout.face_sides(mesh, f) {
                    let faces = mesh.cell_faces(c);
                    let n = faces.len();
                    let e = l.cell(&self.layout, c);
                    for (j, &(g, _)) in faces.iter().enumerate() {
                        let rg = self.index[g];
                        if rg == NONE {
                            continue;
                        }
                        let pos = cols
                            .binary_search(&(rg as Col))
                            .expect("pattern covers the cell");
                        row[pos] += e.minv[i * n + j] - e.w[i] * e.w[j] / e.alpha;
                    }
                }
            });
        val
    }

    /// New tensors, fluid or boundary values on the same mesh with the same set
    /// of pressure faces: recomputes local matrices and the numeric factorization.
    pub fn update(&mut self, problem: &Problem) -> Result<()> {
        let matrix = self.refill(problem)?;
        let kind = self.face().kind();
        let previous = self.face.take();
        self.face = Some(FaceSolver::build(kind, matrix, previous)?);
        Ok(())
    }

    /// Like `update`, but keeps the factorization (or AMG hierarchy) of the
    /// previous matrix and uses it to precondition CG on the new one: much
    /// cheaper when tensors change moderately between solves (the erosion
    /// loop), and still solved to the same tolerance.
    pub fn update_reusing_preconditioner(&mut self, problem: &Problem) -> Result<()> {
        let new = self.refill(problem)?;
        match self.face.as_mut().expect("built in new()") {
            FaceSolver::Cholesky { matrix, stale, .. } => {
                *matrix = new;
                *stale = true;
            }
            FaceSolver::AmgCg { operator, .. } => *operator = Some(new),
        }
        Ok(())
    }

    /// Checks the boundary pattern, recomputes cell matrices and refills the face matrix.
    fn refill(&mut self, problem: &Problem) -> Result<Csr> {
        let mesh = problem.mesh;
        if let Some(f) = (0..mesh.n_faces()).find(|&f| {
            let is_p = matches!(problem.face_condition[f], Some(FaceCondition::Pressure(_)));
            is_p != (self.index[f] == NONE)
        }) {
            return Err(Error::problem(format!(
                "face {f} changed between pressure and flux condition: build a new solver"
            )));
        }
        let (locals, warnings) = local_matrices(problem, self.method, &self.layout)?;
        self.locals = locals;
        self.warnings = warnings;
        let old = self.face().matrix();
        let (ptr, idx) = (old.ptr.clone(), old.idx.clone());
        let val = self.fill_values(mesh, &ptr, &idx);
        Ok(Csr {
            n_rows: old.n_rows,
            n_cols: old.n_cols,
            ptr,
            idx,
            val,
        })
    }

    /// Unknowns and stored nonzeros of the face system.
    pub fn size(&self) -> (usize, usize) {
        let a = self.face().matrix();
        (a.n_rows, a.nnz())
    }

    /// Solves the hybrid system for one right-hand side, from the face-pressure
    /// guess `guess` (per face) if given.
    fn solve(
        &self,
        mesh: &Mesh,
        rhs: &Rhs,
        guess: Option<&[f64]>,
        correction: bool,
    ) -> Result<(State, usize)> {
        let l = &self.locals;
        let lay = &self.layout;
        let ns = lay.n_slots();
        // Per cell: F0 = a + w p0 with a = M^-1 G, p0 = (f - 1^T a) / alpha, and
        // its contribution F0 - S lambda_D to the face right-hand side.
        let mut f0 = vec![0.0; ns];
        let mut t = vec![0.0; ns];
        let mut p0 = vec![0.0; mesh.n_cells()];
        split_rows(&mut f0, &lay.slot)
            .into_par_iter()
            .zip(split_rows(&mut t, &lay.slot))
            .zip(p0.par_iter_mut())
            .enumerate()
            .with_min_len(256)
            .for_each(|(c, ((f0c, tc), p0c))| {
                let (s0, n) = (lay.slot[c], f0c.len());
                let e = l.cell(lay, c);
                let g = &rhs.g_local[s0..s0 + n];
                for i in 0..n {
                    f0c[i] = e.minv[i * n..(i + 1) * n]
                        .iter()
                        .zip(g)
                        .map(|(a, b)| a * b)
                        .sum();
                }
                *p0c = (rhs.f[c] - f0c.iter().sum::<f64>()) / e.alpha;
                for i in 0..n {
                    f0c[i] += e.w[i] * *p0c;
                }
                with_scratch(2 * n, |buf| {
                    let (lam_d, sd) = buf.split_at_mut(n);
                    for (i, &(f, _)) in mesh.cell_faces(c).iter().enumerate() {
                        lam_d[i] = if self.index[f] == NONE {
                            rhs.lambda_d[f]
                        } else {
                            0.0
                        };
                    }
                    e.s_times(lam_d, sd);
                    for i in 0..n {
                        tc[i] = f0c[i] - sd[i];
                    }
                });
            });
        let b: Vec<f64> = self
            .face_of
            .par_iter()
            .with_min_len(4096)
            .map(|&f| {
                lay.face_sides(mesh, f)
                    .fold(-rhs.g_face[f], |acc, (k, _, _, _)| acc + t[k])
            })
            .collect();
        drop(t);
        let x0: Option<Vec<f64>> = guess.map(|g| self.face_of.iter().map(|&f| g[f]).collect());
        let (x, iterations) = self.face().solve(&b, x0.as_deref(), correction)?;
        let lambda: Vec<f64> = (0..mesh.n_faces())
            .into_par_iter()
            .with_min_len(4096)
            .map(|f| match self.index[f] {
                NONE => rhs.lambda_d[f],
                i => x[i],
            })
            .collect();
        // Recovery per cell: p = p0 + w^T lambda / alpha, F = F0 - S lambda.
        let mut flux = f0;
        let p: Vec<f64> = split_rows(&mut flux, &lay.slot)
            .into_par_iter()
            .enumerate()
            .with_min_len(256)
            .map(|(c, fc)| {
                let n = fc.len();
                let e = l.cell(lay, c);
                with_scratch(2 * n, |buf| {
                    let (lam, sl) = buf.split_at_mut(n);
                    for (i, &(f, _)) in mesh.cell_faces(c).iter().enumerate() {
                        lam[i] = lambda[f];
                    }
                    e.s_times(lam, sl);
                    for i in 0..n {
                        fc[i] -= sl[i];
                    }
                    p0[c] + e.w.iter().zip(lam.iter()).map(|(a, b)| a * b).sum::<f64>() / e.alpha
                })
            })
            .collect();
        Ok((State { flux, p, lambda }, iterations))
    }

    /// Residual of the full hybrid system at `s`, as a right-hand side.
    fn residual(&self, mesh: &Mesh, rhs: &Rhs, s: &State) -> Rhs {
        let l = &self.locals;
        let lay = &self.layout;
        let mut g_local = vec![0.0; lay.n_slots()];
        let f: Vec<f64> = split_rows(&mut g_local, &lay.slot)
            .into_par_iter()
            .enumerate()
            .with_min_len(256)
            .map(|(c, gc)| {
                let (s0, n) = (lay.slot[c], gc.len());
                let m = l.cell(lay, c).m;
                let flux = &s.flux[s0..s0 + n];
                for (i, &(fc, _)) in mesh.cell_faces(c).iter().enumerate() {
                    let mf: f64 = m[i * n..(i + 1) * n]
                        .iter()
                        .zip(flux)
                        .map(|(a, b)| a * b)
                        .sum();
                    gc[i] = rhs.g_local[s0 + i] - mf + s.p[c] - s.lambda[fc];
                }
                rhs.f[c] - flux.iter().sum::<f64>()
            })
            .collect();
        // Pressure faces have no continuity equation.
        let g_face: Vec<f64> = (0..mesh.n_faces())
            .into_par_iter()
            .with_min_len(4096)
            .map(|fc| {
                if self.index[fc] == NONE {
                    rhs.g_face[fc]
                } else {
                    lay.face_sides(mesh, fc)
                        .fold(rhs.g_face[fc], |acc, (k, _, _, _)| acc - s.flux[k])
                }
            })
            .collect();
        Rhs {
            g_local,
            f,
            g_face,
            lambda_d: vec![0.0; mesh.n_faces()],
        }
    }

    /// Largest relative cell imbalance that averaging the broken fluxes of `s`
    /// would leave, given its residual `r`.
    fn imbalance(&self, problem: &Problem, r: &Rhs, s: &State) -> f64 {
        let mesh = problem.mesh;
        (0..mesh.n_cells())
            .into_par_iter()
            .with_min_len(1024)
            .map(|c| {
                let mut err = r.f[c].abs();
                let mut scale = problem.cell_source[c].abs();
                let s0 = self.layout.slot[c];
                for (i, &(f, _)) in mesh.cell_faces(c).iter().enumerate() {
                    if self.index[f] != NONE && !mesh.is_boundary_face(f) {
                        err += 0.5 * r.g_face[f].abs();
                    }
                    scale += s.flux[s0 + i].abs();
                }
                if scale > 0.0 {
                    err / scale
                } else {
                    0.0
                }
            })
            .reduce(|| 0.0, f64::max)
    }
}

fn rhs_norm(r: &Rhs) -> f64 {
    let sq = |v: &[f64]| sum_fixed(v.len(), |i| v[i] * v[i]);
    (sq(&r.g_local) + sq(&r.f) + sq(&r.g_face)).sqrt()
}

fn add(a: &[f64], b: &[f64]) -> Vec<f64> {
    a.par_iter()
        .zip(b)
        .with_min_len(4096)
        .map(|(x, y)| x + y)
        .collect()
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
        self.solve_problem_from(problem, refinement_steps, None)
    }

    /// `solve_problem` with CG started from the face pressures `guess` (one per
    /// face, e.g. `face_pressure` of the previous solve in a time loop); the
    /// direct solver ignores it.
    pub fn solve_problem_from(
        &self,
        problem: &Problem,
        refinement_steps: usize,
        guess: Option<&[f64]>,
    ) -> Result<HybridOutput> {
        let h = self;
        let mesh = problem.mesh;
        if let Some(g) = guess {
            if g.len() != mesh.n_faces() {
                return Err(Error::problem(format!(
                    "initial guess has {} face pressures for {} faces",
                    g.len(),
                    mesh.n_faces()
                )));
            }
        }
        let mut g_local = vec![0.0; h.layout.n_slots()];
        split_rows(&mut g_local, &h.layout.slot)
            .into_par_iter()
            .enumerate()
            .with_min_len(1024)
            .for_each(|(c, gc)| {
                for (gi, &(f, _)) in gc.iter_mut().zip(mesh.cell_faces(c)) {
                    *gi = problem.gravity_load(c, f);
                }
            });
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
        let (mut state, mut iterations) = h.solve(mesh, &rhs, guess, false)?;
        let scale = rhs_norm(&rhs).max(f64::MIN_POSITIVE);
        let mut r = h.residual(mesh, &rhs, &state);
        let mut rn = rhs_norm(&r);
        let mut steps = 0;
        // Refine while the averaged fluxes would leave a cell out of balance
        // (continuity residual) by more than round-off, or the whole residual is large.
        while steps < refinement_steps
            && (h.imbalance(problem, &r, &state) > 1e-14 || rn > 1e-12 * scale)
        {
            let (d, it) = h.solve(mesh, &r, None, true)?;
            iterations += it;
            let trial = State {
                flux: add(&state.flux, &d.flux),
                p: add(&state.p, &d.p),
                lambda: add(&state.lambda, &d.lambda),
            };
            let rt = h.residual(mesh, &rhs, &trial);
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
        // Both cells' fluxes agree to the refined residual; average them.
        // Prescribed boundary fluxes (no-flow included) are known exactly.
        let flux: Vec<f64> = (0..mesh.n_faces())
            .into_par_iter()
            .with_min_len(4096)
            .map(|f| {
                if mesh.is_boundary_face(f) && h.index[f] != NONE {
                    return rhs.g_face[f];
                }
                let (sum, count) = h
                    .layout
                    .face_sides(mesh, f)
                    .fold((0.0, 0.0), |(q, k), (slot, _, _, s)| {
                        (q + s * state.flux[slot], k + 1.0)
                    });
                sum / count
            })
            .collect();
        let (unknowns, nonzeros) = h.size();
        Ok(HybridOutput {
            flux,
            pressure: state.p,
            face_pressure: state.lambda,
            refinement_steps: steps,
            cg_iterations: iterations,
            unknowns,
            nonzeros,
            warnings: h.warnings.clone(),
            t_assemble_s: 0.0,
        })
    }
}
