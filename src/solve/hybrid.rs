//! Hybridized mixed solve \[S1]: fluxes are broken per cell and continuity is
//! enforced by face multipliers lambda (face pressures). Each cell's fluxes and
//! pressure are eliminated locally, leaving an SPD system for lambda on the
//! faces without a pressure condition, solved by sparse Cholesky or AMG-CG;
//! fluxes and pressures are then recovered cell by cell. Gives the saddle-point solution
//! of \[E2] (to round-off; tested) at a fraction of the cost.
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
//! After AMG-CG the balance is instead restored exactly by a correction along
//! a spanning forest (`balance`, \[S1b]), refined only if Darcy's law then
//! misses `CORRECTED_RESIDUAL_TARGET`.
//!
//! A pure Neumann problem (no pressure face) \[E3] fixes the face pressure of
//! one boundary face at 0, which makes the face system SPD; its continuity
//! row, left out, holds for compatible data because the rows sum to the
//! compatibility condition. The pressures are then shifted to zero mean.

use super::balance::BalanceForest;
use super::vertex_level;
use crate::assembly::{residual_parts_with, ResidualParts};
use crate::discretization::{
    local_mass_into, with_scratch, LocalWarnings, Method, CONDITION_REFUSE, CONDITION_WARN,
};
use crate::error::{Error, Result};
use crate::mesh::Mesh;
use crate::parallel::split_rows;
use crate::problem::{FaceCondition, PressureLevel, Problem};
use crate::sparse::amg::{Amg, AmgParams};
use crate::sparse::cholesky::{self, Cholesky};
use crate::sparse::{pcg_from, Col, Csr, Preconditioner};
use crate::tensor::Permeability;
use crate::tensor::Vec3;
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
    /// out = S x with S = M^-1 - w w^T / alpha; returns w^T x / alpha.
    ///
    /// S annihilates constants (S 1 = w - w alpha / alpha = 0), so x is first
    /// shifted by its mean c: face pressures carry a common offset (p = 1 + ...
    /// in FVCA6) that would otherwise cancel in M^-1 x - w (w^T x) / alpha and
    /// cost digits in the recovered fluxes. Likewise w^T x / alpha = c +
    /// w^T (x - c) / alpha, since w^T 1 = alpha.
    fn s_times(&self, x: &[f64], out: &mut [f64]) -> f64 {
        let n = x.len();
        let c = x.iter().sum::<f64>() / n as f64;
        let wx: f64 = self.w.iter().zip(x).map(|(a, b)| a * (b - c)).sum::<f64>() / self.alpha;
        for i in 0..n {
            let row = &self.minv[i * n..(i + 1) * n];
            out[i] = row.iter().zip(x).map(|(a, b)| a * (b - c)).sum::<f64>() - self.w[i] * wx;
        }
        c + wx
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

/// Per-cell diagnostics of the local matrices, kept so that a partial update
/// (only some cells' tensors changed) can rebuild `LocalWarnings` exactly.
#[derive(Clone, Copy, Default)]
struct CellStats {
    tpfa_nonpositive: u32,
    condition: f64,
}

/// Local matrices of cell `c` into its slices of `Locals` (M, M^-1, w, alpha).
fn cell_locals(
    problem: &Problem,
    method: Method,
    c: usize,
    mc: &mut [f64],
    minvc: &mut [f64],
    wc: &mut [f64],
    ac: &mut f64,
) -> Result<CellStats> {
    let mesh = problem.mesh();
    let mut warn = LocalWarnings::default();
    local_mass_into(
        mesh,
        c,
        &problem.permeability()[c],
        problem.fluid().viscosity,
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
    let condition = norm1(mc) * norm1(minvc);
    if !(condition <= CONDITION_REFUSE) {
        return Err(Error::Solver(format!(
            "cell {c} is too degenerate to solve accurately: local mass matrix condition {condition:.1e} \
             (aspect ratio {:.1e}); fix or refine the mesh there",
            mesh.cell_aspect_ratio(c)
        )));
    }
    Ok(CellStats {
        tpfa_nonpositive: warn.tpfa_nonpositive_half_transmissibilities as u32,
        condition,
    })
}

/// Local matrices of every cell, in parallel (values independent of the thread
/// count: each cell is computed alone).
fn local_matrices(
    problem: &Problem,
    method: Method,
    layout: &Layout,
) -> Result<(Locals, Vec<CellStats>)> {
    let nc = problem.mesh().n_cells();
    let mut m = vec![0.0; *layout.square.last().unwrap_or(&0)];
    let mut minv = vec![0.0; m.len()];
    let mut w = vec![0.0; layout.n_slots()];
    let mut alpha = vec![0.0; nc];
    let stats: Vec<Result<CellStats>> = split_rows(&mut m, &layout.square)
        .into_par_iter()
        .zip(split_rows(&mut minv, &layout.square))
        .zip(split_rows(&mut w, &layout.slot))
        .zip(alpha.par_iter_mut())
        .enumerate()
        .map(|(c, (((mc, minvc), wc), ac))| cell_locals(problem, method, c, mc, minvc, wc, ac))
        .collect();
    // Sequentially, so that the first failing cell is the one reported.
    let stats: Result<Vec<CellStats>> = stats.into_iter().collect();
    Ok((Locals { m, minv, w, alpha }, stats?))
}

/// Recomputes the local matrices of the cells `cells` only (in parallel into
/// scratch, then copied into place; the first failing cell in `cells` order is
/// reported).
fn update_local_matrices(
    problem: &Problem,
    method: Method,
    layout: &Layout,
    cells: &[usize],
    locals: &mut Locals,
    stats: &mut [CellStats],
) -> Result<()> {
    type CellData = (Vec<f64>, Vec<f64>, Vec<f64>, f64, CellStats);
    let fresh: Vec<Result<CellData>> = cells
        .par_iter()
        .with_min_len(64)
        .map(|&c| {
            let n = layout.slot[c + 1] - layout.slot[c];
            let (mut m, mut minv, mut w, mut a) =
                (vec![0.0; n * n], vec![0.0; n * n], vec![0.0; n], 0.0);
            let st = cell_locals(problem, method, c, &mut m, &mut minv, &mut w, &mut a)?;
            Ok((m, minv, w, a, st))
        })
        .collect();
    let fresh: Result<Vec<CellData>> = fresh.into_iter().collect();
    for (&c, (m, minv, w, a, st)) in cells.iter().zip(fresh?) {
        let sq = layout.square[c]..layout.square[c + 1];
        locals.m[sq.clone()].copy_from_slice(&m);
        locals.minv[sq].copy_from_slice(&minv);
        locals.w[layout.slot[c]..layout.slot[c + 1]].copy_from_slice(&w);
        locals.alpha[c] = a;
        stats[c] = st;
    }
    Ok(())
}

/// The solve-wide warnings from the per-cell diagnostics (first worst cell).
fn warnings_of(stats: &[CellStats]) -> LocalWarnings {
    let mut warnings = LocalWarnings::default();
    for (c, st) in stats.iter().enumerate() {
        warnings.tpfa_nonpositive_half_transmissibilities += st.tpfa_nonpositive as usize;
        if st.condition > warnings.max_local_condition {
            warnings.max_local_condition = st.condition;
            warnings.worst_condition_cell = c;
        }
        if st.condition > CONDITION_WARN {
            warnings.ill_conditioned_cells += 1;
        }
    }
    warnings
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
    /// Conjugate gradients preconditioned by smoothed-aggregation AMG \[S2], \[S3].
    AmgCg { rtol: f64, max_iter: usize },
}

/// CG tolerance on the face system when an older Cholesky factorization
/// preconditions a newer matrix.
pub const STALE_CHOLESKY_RTOL: f64 = 1e-12;

/// An older Cholesky factorization used as the preconditioner of a newer matrix.
struct LltPreconditioner<'a>(&'a Cholesky);

impl Preconditioner for LltPreconditioner<'_> {
    fn apply(&self, r: &[f64], z: &mut [f64]) {
        z.copy_from_slice(&self.0.solve(r));
    }
}

/// Refinement goes on until averaging the two sides' fluxes leaves every cell
/// balanced to this relative level ...
const BALANCE_TARGET: f64 = 1e-14;
/// ... and the local equations hold to this componentwise backward error.
const LOCAL_BACKWARD_ERROR_TARGET: f64 = 1e-14;
/// AMG-CG's fluxes, made conservative by the balance forest, are accepted
/// if Darcy's law (the face rows of [E2]) holds at them to this relative
/// residual (10x below the 1e-10 for AMG-CG, 100x below the
/// refusal threshold of `SolverParams::max_relative_residual`); otherwise
/// they are refined to round-off first.
const CORRECTED_RESIDUAL_TARGET: f64 = 1e-11;

enum FaceSolver {
    Cholesky {
        llt: Cholesky,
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

impl FaceSolver {
    /// The face solver of `kind` for `matrix`; `symbolic` is the symbolic
    /// Cholesky factorization of a previous matrix with the same pattern,
    /// `coords` the unknowns' positions (for the nested-dissection ordering)
    /// and `vertices` the vertex-level prolongator of the AMG hierarchy.
    fn build(
        kind: FaceSolverKind,
        matrix: Csr,
        symbolic: Option<cholesky::Symbolic>,
        coords: Option<&[Vec3]>,
        vertices: Option<Csr>,
    ) -> Result<FaceSolver> {
        match kind {
            FaceSolverKind::Cholesky => {
                let symbolic = match symbolic {
                    Some(symbolic) => symbolic,
                    None => cholesky::analyse(&matrix, coords)?,
                };
                let llt = Cholesky::factorize(symbolic, &matrix)?;
                Ok(FaceSolver::Cholesky {
                    llt,
                    matrix,
                    stale: false,
                })
            }
            FaceSolverKind::AmgCg { rtol, max_iter } => {
                let params = AmgParams::default();
                let amg = Box::new(Amg::with_first_prolongator(matrix, vertices, &params)?);
                Ok(FaceSolver::AmgCg {
                    operator: None,
                    amg,
                    rtol,
                    max_iter,
                })
            }
        }
    }

    /// The current face matrix and the symbolic Cholesky factorization (its
    /// pattern's), releasing the factorization or hierarchy.
    fn into_parts(self) -> (Csr, Option<cholesky::Symbolic>) {
        match self {
            FaceSolver::Cholesky { matrix, llt, .. } => (matrix, Some(llt.symbolic().clone())),
            FaceSolver::AmgCg {
                operator: Some(a), ..
            } => (a, None),
            FaceSolver::AmgCg { amg, .. } => (amg.into_fine_matrix(), None),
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
    /// refinement) needs only the digits its caller asks for: CG then stops at
    /// that relative tolerance (never tighter than the solver's own).
    fn solve(
        &self,
        b: &[f64],
        x0: Option<&[f64]>,
        correction: Option<f64>,
    ) -> Result<(Vec<f64>, usize)> {
        match self {
            FaceSolver::Cholesky {
                llt, stale: false, ..
            } => Ok((llt.solve(b), 0)),
            FaceSolver::Cholesky { llt, matrix, .. } => {
                let tol = correction.unwrap_or(STALE_CHOLESKY_RTOL);
                let (x, info) = pcg_from(matrix, b, x0, &LltPreconditioner(llt), tol, 500)?;
                Ok((x, info.iterations))
            }
            FaceSolver::AmgCg {
                amg,
                rtol,
                max_iter,
                ..
            } => {
                let tol = correction.map_or(*rtol, |c| c.max(*rtol));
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
/// factorized (or with its AMG hierarchy); `update` recomputes the cells whose
/// tensor changed and refactorizes, reusing the sparsity pattern and the
/// symbolic Cholesky factorization.
pub struct HybridSolver {
    method: Method,
    /// Face -> row of the face system (`NONE` on pressure faces).
    index: Vec<usize>,
    /// Row of the face system -> face.
    face_of: Vec<usize>,
    layout: Layout,
    locals: Locals,
    stats: Vec<CellStats>,
    /// The tensors and viscosity the local matrices were computed from: an
    /// update recomputes only the cells whose tensor changed.
    tensors: Vec<Permeability>,
    viscosity: f64,
    face: Option<FaceSolver>,
    /// Spanning forest from the pressure faces that makes AMG-CG's averaged
    /// fluxes balance every cell (`balance`); `None` for a factorization
    /// (refined to round-off instead) or if a cell cannot reach one.
    forest: Option<BalanceForest>,
    /// Pure Neumann problem [E3]: the boundary face whose face pressure is
    /// fixed at 0 (treated as a pressure face: its continuity row, implied
    /// by the others for compatible data, is left out); the pressures are
    /// shifted to zero mean after each solve.
    pinned: Option<usize>,
}

/// Above this fraction of changed cells an update recomputes every cell and
/// refills every row (cheaper than gathering the affected rows).
const PARTIAL_UPDATE_MAX_FRACTION: f64 = 0.25;

/// Sparsity pattern of the face system: row r couples with every free face of
/// the cells around face `face_of[r]` (sorted, full symmetric storage).
fn face_pattern(mesh: &Mesh, index: &[usize], face_of: &[usize]) -> (Vec<usize>, Vec<Col>) {
    // Chunks of rows, each into one flat buffer (no allocation per row).
    let chunks: Vec<(Vec<usize>, Vec<Col>)> = face_of
        .par_chunks(2048)
        .map(|faces| {
            let mut lens = Vec::with_capacity(faces.len());
            let mut cols: Vec<Col> = Vec::with_capacity(faces.len() * 12);
            for &f in faces {
                let start = cols.len();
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
                cols[start..].sort_unstable();
                let mut end = start;
                for k in start..cols.len() {
                    if end == start || cols[k] != cols[end - 1] {
                        cols[end] = cols[k];
                        end += 1;
                    }
                }
                cols.truncate(end);
                lens.push(end - start);
            }
            (lens, cols)
        })
        .collect();
    let mut ptr = Vec::with_capacity(face_of.len() + 1);
    ptr.push(0);
    for len in chunks.iter().flat_map(|(lens, _)| lens) {
        ptr.push(ptr.last().unwrap() + len);
    }
    let mut idx = Vec::with_capacity(*ptr.last().unwrap());
    for (_, cols) in chunks {
        idx.extend(cols);
    }
    (ptr, idx)
}

/// The vertex-level prolongator of the AMG hierarchy (`vertex_level`) for
/// the free faces `face_of`: on 3D meshes only; in 2D aggregating the face
/// system itself was as fast or faster (512^2 quads 28 against 30 CG
/// iterations).
fn vertex_level(mesh: &Mesh, face_of: &[usize], kind: FaceSolverKind) -> Option<Csr> {
    if !matches!(kind, FaceSolverKind::AmgCg { .. }) || mesh.dim() != 3 {
        return None;
    }
    let (p, _) = vertex_level::prolongator(mesh, face_of);
    // A level less than half as large is no coarsening worth its set-up
    // (a thin layer of cells has more vertices than free faces).
    (2 * p.n_cols <= p.n_rows).then_some(p)
}

impl HybridSolver {
    /// Builds the pattern, eliminates all cells and factorizes.
    pub fn new(problem: &Problem, method: Method, kind: FaceSolverKind) -> Result<HybridSolver> {
        let mesh = problem.mesh();
        let pinned = match problem.pressure_level()? {
            PressureLevel::Boundary => None,
            PressureLevel::ZeroMean => mesh.boundary_faces().next(),
        };
        let mut index = vec![NONE; mesh.n_faces()];
        let mut face_of = Vec::new();
        for (f, slot) in index.iter_mut().enumerate() {
            let fixed = matches!(
                problem.face_conditions()[f],
                Some(FaceCondition::Pressure(_))
            ) || Some(f) == pinned;
            if !fixed {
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
        // The balance forest and the vertex level (AMG-CG only) are
        // sequential passes over the mesh: a thread of their own builds them
        // while the calling thread eliminates cells (with the pool). The
        // elimination stays on the calling thread, whose allocator already
        // holds the memory the mesh set-up released.
        let amg = matches!(kind, FaceSolverKind::AmgCg { .. });
        let forest_and_vertices = || {
            let forest = BalanceForest::new(mesh, |f| index[f] == NONE);
            (forest, vertex_level(mesh, &face_of, kind))
        };
        let (locals, (forest, vertices)) = if amg {
            std::thread::scope(|scope| {
                let other = scope.spawn(forest_and_vertices);
                let locals = local_matrices(problem, method, &layout);
                (locals, other.join().expect("forest thread panicked"))
            })
        } else {
            (local_matrices(problem, method, &layout), (None, None))
        };
        let (locals, stats) = locals?;
        let mut solver = HybridSolver {
            method,
            index,
            face_of,
            layout,
            locals,
            stats,
            tensors: problem.permeability().to_vec(),
            viscosity: problem.fluid().viscosity,
            face: None,
            forest,
            pinned,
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
        // Nested dissection on the face centroids orders the Cholesky
        // factorization. In 3D: 2-2.5x less fill than AMD and 1.8-2.2x faster
        // numeric factorizations (32^3 hexes: 17.7M against 43.4M entries in
        // L). In 2D it leaves more fill than AMD (27.4M against 21.6M at 512^2
        // quads) but factorizes as fast and is ordered in half the time
        // (docs/solvers.md).
        let coords: Option<Vec<Vec3>> = matches!(kind, FaceSolverKind::Cholesky).then(|| {
            solver
                .face_of
                .iter()
                .map(|&f| mesh.face_centroid(f))
                .collect()
        });
        solver.face = Some(FaceSolver::build(
            kind,
            matrix,
            None,
            coords.as_deref(),
            vertices,
        )?);
        Ok(solver)
    }

    /// The face solver; missing only after an update whose factorization or
    /// AMG set-up failed (that update reported why).
    fn face(&self) -> Result<&FaceSolver> {
        self.face.as_ref().ok_or_else(|| {
            Error::Solver("the last update of this solver failed: build a new solver".into())
        })
    }

    /// Values of the face matrix sum_K S_K on the pattern (`ptr`, `idx`), rows
    /// in parallel.
    fn fill_values(&self, mesh: &Mesh, ptr: &[usize], idx: &[Col]) -> Vec<f64> {
        let mut val = vec![0.0; idx.len()];
        split_rows(&mut val, ptr)
            .into_par_iter()
            .with_min_len(1024)
            .enumerate()
            .for_each(|(r, row)| self.fill_row(mesh, r, &idx[ptr[r]..ptr[r + 1]], row));
        val
    }

    /// Row r of the face matrix on its columns `cols`: each entry summed over
    /// the cells of face r in `Mesh::face_cells` order.
    fn fill_row(&self, mesh: &Mesh, r: usize, cols: &[Col], row: &mut [f64]) {
        row.fill(0.0);
        for (_, c, i, _) in self.layout.face_sides(mesh, self.face_of[r]) {
            let faces = mesh.cell_faces(c);
            let n = faces.len();
            let e = self.locals.cell(&self.layout, c);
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
    }

    /// Refills the rows `rows` of `a` (all rows if `None`) from the current
    /// local matrices, in parallel.
    fn refill_rows(&self, mesh: &Mesh, a: &mut Csr, rows: Option<&[usize]>) {
        let Some(rows) = rows else {
            a.val = self.fill_values(mesh, &a.ptr, &a.idx);
            return;
        };
        let (ptr, idx) = (&a.ptr, &a.idx);
        let fresh: Vec<Vec<f64>> = rows
            .par_iter()
            .with_min_len(256)
            .map(|&r| {
                let mut row = vec![0.0; ptr[r + 1] - ptr[r]];
                self.fill_row(mesh, r, &idx[ptr[r]..ptr[r + 1]], &mut row);
                row
            })
            .collect();
        for (&r, row) in rows.iter().zip(fresh) {
            a.val[ptr[r]..ptr[r + 1]].copy_from_slice(&row);
        }
    }

    /// New tensors, fluid or boundary values on the same mesh with the same set
    /// of pressure faces: recomputes the local matrices of the cells whose
    /// tensor changed (all cells if the viscosity did) and the numeric
    /// factorization or AMG hierarchy, reusing the pattern and the symbolic
    /// Cholesky factorization.
    pub fn update(&mut self, problem: &Problem) -> Result<()> {
        let kind = self.face()?.kind();
        let rows = self.refresh_locals(problem)?;
        let face = self.face.take().expect("checked above");
        let (mut matrix, symbolic) = face.into_parts();
        self.refill_rows(problem.mesh(), &mut matrix, rows.as_deref());
        let vertices = vertex_level(problem.mesh(), &self.face_of, kind);
        self.face = Some(FaceSolver::build(kind, matrix, symbolic, None, vertices)?);
        Ok(())
    }

    /// Like `update`, but keeps the factorization (or AMG hierarchy) of the
    /// previous matrix and uses it to precondition CG on the new one: much
    /// cheaper when tensors change moderately between solves (the erosion
    /// loop), and still solved to the same tolerance.
    pub fn update_reusing_preconditioner(&mut self, problem: &Problem) -> Result<()> {
        self.face()?;
        let rows = self.refresh_locals(problem)?;
        if rows.as_ref().is_some_and(|r| r.is_empty()) {
            return Ok(()); // only boundary values or sources changed
        }
        let mut face = self.face.take().expect("checked above");
        let matrix = match &mut face {
            FaceSolver::Cholesky { matrix, stale, .. } => {
                *stale = true;
                matrix
            }
            FaceSolver::AmgCg { operator, amg, .. } => {
                operator.get_or_insert_with(|| amg.fine_matrix().clone())
            }
        };
        self.refill_rows(problem.mesh(), matrix, rows.as_deref());
        self.face = Some(face);
        Ok(())
    }

    /// Checks that `problem` fits this solver (same mesh size and pressure
    /// faces), recomputes the local matrices of the changed cells and returns
    /// the face-system rows to refill (`None`: all of them).
    fn refresh_locals(&mut self, problem: &Problem) -> Result<Option<Vec<usize>>> {
        let mesh = problem.mesh();
        if mesh.n_cells() != self.tensors.len() || mesh.n_faces() != self.index.len() {
            return Err(Error::problem(format!(
                "problem has {} cells and {} faces, the solver was built for {} and {}",
                mesh.n_cells(),
                mesh.n_faces(),
                self.tensors.len(),
                self.index.len()
            )));
        }
        if let Some(f) = (0..mesh.n_faces()).find(|&f| {
            let is_p = matches!(
                problem.face_conditions()[f],
                Some(FaceCondition::Pressure(_))
            ) || Some(f) == self.pinned;
            is_p != (self.index[f] == NONE)
        }) {
            return Err(Error::problem(format!(
                "face {f} changed between pressure and flux condition: build a new solver"
            )));
        }
        let changed: Vec<usize> = if problem.fluid().viscosity != self.viscosity {
            (0..mesh.n_cells()).collect()
        } else {
            (0..mesh.n_cells())
                .into_par_iter()
                .with_min_len(4096)
                .filter(|&c| problem.permeability()[c] != self.tensors[c])
                .collect()
        };
        let full = changed.len() as f64 > PARTIAL_UPDATE_MAX_FRACTION * mesh.n_cells() as f64;
        let rows = if full {
            let (locals, stats) = local_matrices(problem, self.method, &self.layout)?;
            self.locals = locals;
            self.stats = stats;
            None
        } else {
            update_local_matrices(
                problem,
                self.method,
                &self.layout,
                &changed,
                &mut self.locals,
                &mut self.stats,
            )?;
            let mut rows: Vec<usize> = changed
                .iter()
                .flat_map(|&c| mesh.cell_faces(c).iter().map(|&(f, _)| self.index[f]))
                .filter(|&r| r != NONE)
                .collect();
            rows.sort_unstable();
            rows.dedup();
            Some(rows)
        };
        if full {
            self.tensors.clear();
            self.tensors.extend_from_slice(problem.permeability());
        } else {
            for &c in &changed {
                self.tensors[c] = problem.permeability()[c];
            }
        }
        self.viscosity = problem.fluid().viscosity;
        Ok(rows)
    }

    /// (rows, nonzeros) of each level of the AMG hierarchy, finest first
    /// (`None` for the Cholesky solver).
    pub fn amg_level_sizes(&self) -> Result<Option<Vec<(usize, usize)>>> {
        Ok(match self.face()? {
            FaceSolver::AmgCg { amg, .. } => Some(amg.level_sizes()),
            FaceSolver::Cholesky { .. } => None,
        })
    }

    /// Unknowns and stored nonzeros of the face system.
    pub fn size(&self) -> Result<(usize, usize)> {
        let a = self.face()?.matrix();
        Ok((a.n_rows, a.nnz()))
    }

    /// Solves the hybrid system for one right-hand side, from the face-pressure
    /// guess `guess` (per face) if given.
    fn solve(
        &self,
        mesh: &Mesh,
        rhs: &Rhs,
        guess: Option<&[f64]>,
        correction: Option<f64>,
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
        // A pure Neumann solve's guess (face pressures of zero mean) is
        // moved to the pinned face's level.
        let x0: Option<Vec<f64>> = guess.map(|g| {
            let base = self.pinned.map_or(0.0, |f| g[f]);
            self.face_of.iter().map(|&f| g[f] - base).collect()
        });
        let (x, iterations) = self.face()?.solve(&b, x0.as_deref(), correction)?;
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
                    let mean = e.s_times(lam, sl);
                    for i in 0..n {
                        fc[i] -= sl[i];
                    }
                    p0[c] + mean
                })
            })
            .collect();
        Ok((State { flux, p, lambda }, iterations))
    }

    /// Residual of the full hybrid system at `s`, as a right-hand side, and
    /// the largest componentwise backward error of the local equations,
    /// |r_i| / (|G_i| + sum_j |M_ij F_j| + |p| + |lambda_i|) (Oettli-Prager;
    /// Higham, Accuracy and Stability of Numerical Algorithms, 2002, thm 7.3):
    /// with a pressure offset (p ~ 1 while M F ~ h) the residual itself cannot
    /// drop below eps |p|, whatever the solver does.
    fn residual(&self, mesh: &Mesh, rhs: &Rhs, s: &State) -> (Rhs, f64) {
        let l = &self.locals;
        let lay = &self.layout;
        let mut g_local = vec![0.0; lay.n_slots()];
        let per_cell: Vec<(f64, f64)> = split_rows(&mut g_local, &lay.slot)
            .into_par_iter()
            .enumerate()
            .with_min_len(256)
            .map(|(c, gc)| {
                let (s0, n) = (lay.slot[c], gc.len());
                let m = l.cell(lay, c).m;
                let flux = &s.flux[s0..s0 + n];
                let mut berr = 0.0f64;
                for (i, &(fc, _)) in mesh.cell_faces(c).iter().enumerate() {
                    let row = &m[i * n..(i + 1) * n];
                    let mf: f64 = row.iter().zip(flux).map(|(a, b)| a * b).sum();
                    let size: f64 = row.iter().zip(flux).map(|(a, b)| (a * b).abs()).sum();
                    gc[i] = rhs.g_local[s0 + i] - mf + s.p[c] - s.lambda[fc];
                    let scale =
                        rhs.g_local[s0 + i].abs() + size + s.p[c].abs() + s.lambda[fc].abs();
                    if scale > 0.0 {
                        berr = berr.max(gc[i].abs() / scale);
                    }
                }
                (rhs.f[c] - flux.iter().sum::<f64>(), berr)
            })
            .collect();
        let local_berr = per_cell.iter().fold(0.0f64, |a, &(_, b)| a.max(b));
        let f: Vec<f64> = per_cell.into_iter().map(|(f, _)| f).collect();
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
        let r = Rhs {
            g_local,
            f,
            g_face,
            lambda_d: vec![0.0; mesh.n_faces()],
        };
        (r, local_berr)
    }

    /// Largest relative cell imbalance that averaging the broken fluxes of `s`
    /// would leave, given its residual `r`.
    fn imbalance(&self, problem: &Problem, r: &Rhs, s: &State) -> f64 {
        let mesh = problem.mesh();
        (0..mesh.n_cells())
            .into_par_iter()
            .with_min_len(1024)
            .map(|c| {
                let mut err = r.f[c].abs();
                let mut scale = problem.cell_sources()[c].abs();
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

impl HybridSolver {
    /// Iterative refinement on the full hybrid system until averaging the
    /// fluxes balances every cell to `BALANCE_TARGET` and the local equations
    /// hold to `LOCAL_BACKWARD_ERROR_TARGET` (or a step stops helping);
    /// returns the steps taken.
    fn refine_to_round_off(
        &self,
        problem: &Problem,
        rhs: &Rhs,
        state: &mut State,
        iterations: &mut usize,
        refinement_steps: usize,
    ) -> Result<usize> {
        if refinement_steps == 0 {
            return Ok(0);
        }
        let mesh = problem.mesh();
        let mut steps = 0;
        let (mut r, mut berr) = self.residual(mesh, rhs, state);
        let mut imbalance = self.imbalance(problem, &r, state);
        // How far from round-off: averaged fluxes balancing every cell, local
        // equations satisfied to their componentwise round-off level.
        let merit = |imbalance: f64, berr: f64| {
            (imbalance / BALANCE_TARGET).max(berr / LOCAL_BACKWARD_ERROR_TARGET)
        };
        while steps < refinement_steps && merit(imbalance, berr) > 1.0 {
            // The imbalance falls with the face residual: CG needs only the
            // digits it lacks, with one to spare.
            let rtol = (0.1 * BALANCE_TARGET / imbalance).clamp(1e-8, 1e-2);
            let (d, it) = self.solve(mesh, &r, None, Some(rtol))?;
            *iterations += it;
            let trial = State {
                flux: add(&state.flux, &d.flux),
                p: add(&state.p, &d.p),
                lambda: add(&state.lambda, &d.lambda),
            };
            let (rt, bt) = self.residual(mesh, rhs, &trial);
            let it_imbalance = self.imbalance(problem, &rt, &trial);
            steps += 1;
            let (before, after) = (merit(imbalance, berr), merit(it_imbalance, bt));
            if !(after < before) {
                break;
            }
            *state = trial;
            r = rt;
            berr = bt;
            imbalance = it_imbalance;
            if after > 0.5 * before {
                break; // at round-off
            }
        }
        Ok(steps)
    }

    /// The residual of [E2] by rows at single-valued fluxes and cell
    /// pressures, from the stored local matrices (those [E2] is made of; the
    /// tensors of `problem` must be those of the last `new` / `update`).
    fn residual_parts(
        &self,
        problem: &Problem,
        flux: &[f64],
        pressure: &[f64],
    ) -> Result<ResidualParts> {
        residual_parts_with(problem, flux, pressure, |c, m| {
            m.copy_from_slice(self.locals.cell(&self.layout, c).m);
            Ok(())
        })
    }

    /// One flux per face: the mean of its cells' broken fluxes (they agree
    /// to the face residual); prescribed boundary fluxes (no-flow included)
    /// are known exactly.
    fn averaged_flux(&self, mesh: &Mesh, rhs: &Rhs, state: &State) -> Vec<f64> {
        (0..mesh.n_faces())
            .into_par_iter()
            .with_min_len(4096)
            .map(|f| {
                if mesh.is_boundary_face(f) && self.index[f] != NONE {
                    return rhs.g_face[f];
                }
                let (sum, count) = self
                    .layout
                    .face_sides(mesh, f)
                    .fold((0.0, 0.0), |(q, k), (slot, _, _, s)| {
                        (q + s * state.flux[slot], k + 1.0)
                    });
                sum / count
            })
            .collect()
    }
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
    /// ||b - A x|| / ||b|| of the saddle-point system \[E2] at the returned
    /// fluxes and pressures, where the solve computed it (AMG-CG, whose
    /// refinement it decides); `None` after a factorization.
    pub relative_residual: Option<f64>,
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
        let mesh = problem.mesh();
        if h.pinned.is_some() {
            problem.neumann_compatibility()?;
        }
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
            match problem.face_conditions()[f] {
                Some(FaceCondition::Pressure(p)) => lambda_d[f] = p,
                Some(FaceCondition::OutwardFlux(q)) => g_face[f] = q,
                None => {}
            }
        }
        let rhs = Rhs {
            g_local,
            f: problem.cell_sources().to_vec(),
            g_face,
            lambda_d,
        };
        let (mut state, mut iterations) = h.solve(mesh, &rhs, guess, None)?;
        let mut steps = 0;
        // A stale factorization preconditioning CG is refined like a fresh one.
        let forest = match h.face()? {
            FaceSolver::AmgCg { .. } => h.forest.as_ref(),
            FaceSolver::Cholesky { .. } => None,
        };
        // AMG-CG: the fluxes are as accurate as the tolerance and the forest
        // makes them balance every cell; accepted if Darcy's law at the
        // corrected fluxes meets `CORRECTED_RESIDUAL_TARGET`. Refining to
        // round-off always took a second solve of about half the first's
        // iterations (38 against 24 at 197k tetrahedra, 28 against 18 at
        // 64^3 hexahedra). The balance rows hold by construction (their
        // residual is the fluxes' round-off, in flux units): judged by
        // Darcy's law, the face rows; the whole residual is reported.
        let mut accepted = None;
        if let Some(forest) = forest {
            let mut flux = h.averaged_flux(mesh, &rhs, &state);
            forest.correct(mesh, problem.cell_sources(), &mut flux);
            let r = h.residual_parts(problem, &flux, &state.p)?;
            let darcy = if r.flux_scale > 0.0 {
                r.flux_rows / r.flux_scale
            } else {
                r.flux_rows
            };
            if darcy <= CORRECTED_RESIDUAL_TARGET || refinement_steps == 0 {
                accepted = Some((flux, Some(r.relative())));
            }
        }
        // Otherwise refined to round-off and averaged, as after a
        // factorization. Where the correction missed the target (strong
        // anisotropy magnifies it), refining until the corrected fluxes met
        // it took more iterations than this (rotated anisotropy 1e3 on 16^3
        // hexahedra: 155 + 53 against 155 + 43), and correcting the refined
        // fluxes still raised the residual (3.3e-12 -> 9.3e-12; at 1e5 past
        // the refusal threshold).
        let (flux, relative_residual) = match accepted {
            Some(accepted) => accepted,
            None => {
                steps = h.refine_to_round_off(
                    problem,
                    &rhs,
                    &mut state,
                    &mut iterations,
                    refinement_steps,
                )?;
                (h.averaged_flux(mesh, &rhs, &state), None)
            }
        };
        let (unknowns, nonzeros) = h.size()?;
        let (mut pressure, mut face_pressure) = (state.p, state.lambda);
        if h.pinned.is_some() {
            // [E3] Zero mean; fluxes and the [E2] residual do not change
            // (no pressure face: B^T 1 vanishes on the rows of [E2]).
            let mean = problem.shift_to_zero_mean(&mut pressure);
            face_pressure.iter_mut().for_each(|l| *l -= mean);
        }
        Ok(HybridOutput {
            flux,
            pressure,
            face_pressure,
            refinement_steps: steps,
            cg_iterations: iterations,
            relative_residual,
            unknowns,
            nonzeros,
            warnings: warnings_of(&h.stats),
            t_assemble_s: 0.0,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::generate;
    use crate::problem::Fluid;

    /// FVCA6 test 1's tensor on `mesh`, with a smooth pressure on the
    /// boundary and a source (built here: `cases` sits above `solve`).
    fn anisotropic(mesh: &Mesh) -> Problem<'_> {
        let k = Permeability::from_row_major(3, &[1.0, 0.5, 0.0, 0.5, 1.0, 0.5, 0.0, 0.5, 1.0])
            .unwrap();
        let mut pb = Problem::new(mesh, vec![k; mesh.n_cells()], Fluid::default()).unwrap();
        pb.set_pressure_everywhere(|x| 1.0 + (3.0 * x.x).sin() * (2.0 * x.y + 0.5).cos() + x.z)
            .unwrap();
        pb.set_source(|x| x.x * x.y - x.z).unwrap();
        pb
    }

    /// The residual the AMG path judges, from the stored local matrices,
    /// is the one recomputed from the tensors, and the reported one.
    #[test]
    fn residual_from_stored_local_matrices_equals_the_recomputed_one() {
        use crate::assembly::residual_parts;
        let mesh = generate::named("hex-perturbed", 3, 6).unwrap();
        let pb = anisotropic(&mesh);
        let kind = FaceSolverKind::AmgCg {
            rtol: 1e-6,
            max_iter: 200,
        };
        let h = HybridSolver::new(&pb, Method::Mvem, kind).unwrap();
        let out = h.solve_problem(&pb, 0).unwrap();
        let stored = h.residual_parts(&pb, &out.flux, &out.pressure).unwrap();
        let fresh = residual_parts(&pb, Method::Mvem, &out.flux, &out.pressure).unwrap();
        assert!(stored.flux_rows > 1e-12 * stored.flux_scale, "{stored:?}");
        assert_eq!(stored.flux_rows, fresh.flux_rows);
        assert_eq!(stored.balance_rows, fresh.balance_rows);
        assert_eq!(stored.rhs, fresh.rhs);
        assert_eq!(stored.flux_scale, fresh.flux_scale);
        assert_eq!(stored.balance_scale, fresh.balance_scale);
        let reported = out.relative_residual.expect("computed on the AMG path");
        assert_eq!(reported, stored.relative());
    }

    /// The vertex level is what the AMG hierarchy of a 3D face system starts
    /// from, and it needs fewer CG iterations than aggregating the face
    /// system directly (FVCA6 test 1, 16^3 hexes, rtol 1e-10: 12 against 15),
    /// for the same face pressures to the CG tolerance.
    #[test]
    fn vertex_level_saves_cg_iterations_on_hexahedra() {
        let mesh = generate::named("hex", 3, 16).unwrap();
        let pb = anisotropic(&mesh);
        let kind = FaceSolverKind::AmgCg {
            rtol: 1e-10,
            max_iter: 200,
        };
        let h = HybridSolver::new(&pb, Method::Mvem, kind).unwrap();
        let Some(FaceSolver::AmgCg { amg, .. }) = &h.face else {
            panic!("not an AMG solver");
        };
        let vertices = vertex_level(&mesh, &h.face_of, kind).expect("a 3D AMG solver");
        assert_eq!(amg.level_sizes()[1].0, vertices.n_cols);
        let matrix = h.face().unwrap().matrix().clone();
        let b: Vec<f64> = (0..matrix.n_rows)
            .map(|i| ((i * 7919) % 23) as f64 - 11.0)
            .collect();
        let with = FaceSolver::build(kind, matrix.clone(), None, None, Some(vertices)).unwrap();
        let without = FaceSolver::build(kind, matrix, None, None, None).unwrap();
        let (x1, it_with) = with.solve(&b, None, None).unwrap();
        let (x2, it_without) = without.solve(&b, None, None).unwrap();
        println!("CG iterations: {it_with} with the vertex level, {it_without} without");
        assert!(it_with < it_without, "{it_with} vs {it_without} iterations");
        let xmax = x2.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let dx = x1
            .iter()
            .zip(&x2)
            .fold(0.0f64, |m, (p, q)| m.max((p - q).abs()));
        assert!(
            dx <= 1e-7 * xmax,
            "face pressures differ by {dx:e} (max {xmax:e})"
        );
    }

    /// The 3D face systems are ordered by nested dissection because it leaves
    /// far less fill than AMD there (on the 7-point Laplacian the two are
    /// within 10 % of each other; the face systems couple every face of two
    /// cells, and AMD does poorly on them).
    #[test]
    fn nested_dissection_beats_amd_on_3d_face_systems() {
        for (kind, method) in [("hex", Method::Mvem), ("tet", Method::Rt0)] {
            let mesh = generate::named(kind, 3, 16).unwrap();
            let k = Permeability::from_row_major(3, &[1.0, 0.5, 0.0, 0.5, 1.0, 0.5, 0.0, 0.5, 1.0])
                .unwrap();
            let mut pb = Problem::new(&mesh, vec![k; mesh.n_cells()], Fluid::default()).unwrap();
            pb.set_pressure_everywhere(|x| x.x).unwrap();
            let h = HybridSolver::new(&pb, method, FaceSolverKind::Cholesky).unwrap();
            let Some(FaceSolver::Cholesky { llt, matrix, .. }) = &h.face else {
                panic!("not a Cholesky solver");
            };
            let nd = llt.symbolic().len_val();
            let amd = cholesky::analyse(matrix, None).unwrap().len_val();
            assert!((nd as f64) < 0.8 * amd as f64, "{kind}: {nd} vs AMD {amd}");
        }
    }
}
