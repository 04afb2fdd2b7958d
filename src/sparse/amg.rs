//! Smoothed-aggregation algebraic multigrid \[S2] as a preconditioner for
//! conjugate gradients \[S3] on SPD systems (the hybridized face system).
//!
//! Setup (Vanek, Mandel & Brezina 1996): strength of connection
//! |a_ij| >= theta sqrt(a_ii a_jj); greedy aggregation in three passes;
//! tentative prolongator = normalised constants per aggregate; smoothed
//! prolongator P = (I - omega/rho D^-1 A) P_tent with omega = 4/3 and rho the
//! spectral radius of D^-1 A (power iteration); Galerkin coarse operators
//! A_c = P^T A P; coarsest level by dense Cholesky. Optionally the first
//! coarse level is given instead of aggregated (`Amg::with_first_prolongator`:
//! the vertex level of the hybridized face systems in 3D). One V-cycle with
//! symmetric Gauss-Seidel (forward before, backward after the coarse
//! correction) is a symmetric preconditioner. The V-cycle's matrices are
//! stored in single precision (vectors and sums in double; see `Level`), CG
//! runs on the double-precision matrix.
//!
//! Everything is deterministic: the same input gives bitwise the same
//! hierarchy and iterates whatever the thread count.

use super::cg::Preconditioner;
use super::csr::{gather_dot, single_values, Col, Csr, Rows};
use crate::error::{Error, Result};
use crate::parallel::{dot, split_rows};
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;

/// Number of smoother blocks (fixed, so results do not depend on the thread
/// count). Fewer, larger blocks leave fewer rows coupled across blocks (where
/// the hybrid sweep is Jacobi): 64^3 hexahedra 18 -> 16 CG iterations, 197k
/// tetrahedra 24 -> 23 with 16 instead of 64; the smoother then uses at most
/// 16 threads.
const SMOOTHER_BLOCKS: usize = 16;
/// Power iterations for rho(D^-1 A_F).
const POWER_ITERATIONS: usize = 8;
/// Smaller blocks than this are not worth a task.
const MIN_BLOCK_ROWS: usize = 8192;

/// AMG parameters.
#[derive(Debug, Clone, Copy)]
pub struct AmgParams {
    /// Strength threshold theta on the finest level.
    pub strength: f64,
    /// Strength threshold on the coarser levels.
    pub coarse_strength: f64,
    /// Couplings of the coarse operators below this relative size are lumped
    /// onto the diagonal (`sparsified`); 0 keeps the Galerkin operators.
    pub coarse_drop: f64,
    /// Stop coarsening at this many unknowns.
    pub max_coarse: usize,
    pub max_levels: usize,
    /// Prolongator smoothing weight (times 1/rho(D^-1 A)).
    pub omega: f64,
    /// Gauss-Seidel sweeps before and after each coarse correction.
    pub sweeps: usize,
}

impl Default for AmgParams {
    fn default() -> Self {
        AmgParams {
            strength: 0.08,
            coarse_strength: 0.01,
            coarse_drop: 0.01,
            max_coarse: 400,
            max_levels: 25,
            omega: 4.0 / 3.0,
            sweeps: 1,
        }
    }
}

/// One level of the V-cycle. Its matrices are stored in single precision
/// (two thirds of the bytes per nonzero; vectors and sums stay double): the
/// preconditioner is then a V-cycle for a rounded operator, still symmetric
/// positive definite, since the l1 smoother keeps M + M^T - A positive
/// definite for any matrix with a positive diagonal; CG itself runs on the
/// double-precision matrix, so the solution's accuracy is unchanged.
struct Level {
    /// The pattern of 2^-shift A (`None` on the finest level, which reads the
    /// double-precision matrix's: 12 of the 20 bytes per nonzero of a second
    /// copy, 40 MB at 64^3 hexahedra) ...
    pattern: Option<(Vec<usize>, Vec<Col>)>,
    /// ... and its values, rounded.
    val: Vec<f32>,
    shift: i32,
    smoother: Smoother,
    p: Csr<f32>,
    r: Csr<f32>,
}

impl Level {
    /// This level's matrix; `fine` is the hierarchy's finest matrix.
    fn matrix<'a>(&'a self, fine: &'a Csr) -> Rows<'a> {
        Rows::new(&self.pattern, &self.val, fine)
    }
}

/// The hybrid l1 Gauss-Seidel smoother of one level (`Amg::smoother`),
/// 10 bytes per row: every sweep reads it whole, and on the face systems of
/// tetrahedra (7 nonzeros per row) 20 bytes had been a quarter of a sweep's
/// traffic. Single precision for the scaling is as safe as for the level's
/// matrix (the V-cycle stays symmetric, and the l1 term's margin in
/// M + M^T - A dwarfs a relative rounding of 6e-8; docs/theory.md [S2]).
struct Smoother {
    /// Per row: 1 / (a_ii + sum of |a_ij| outside the row's block), rounded.
    scale: Vec<f32>,
    /// Per row: the offsets from the row's start where its columns enter its
    /// block, reach the diagonal's column and leave the block.
    split: Vec<[u16; 3]>,
    /// The couplings across blocks, for the residual after the pre-smoothing.
    outside: Outside,
}

/// The entries of a level's matrix outside their row's smoother block, copied
/// apart (7 % of the nonzeros of the face level of 64^3 hexahedra, 16 % of
/// its vertex level): the residual after the pre-smoothing sweep needs only
/// these from the rows once the sweep is done (`Amg::forward_sweep_and_residual`),
/// and reading them from the rows would touch most of the rows' cache lines.
struct Outside {
    /// Rows with such entries, ascending.
    rows: Vec<u32>,
    /// Where each smoother block's rows start in `rows` (one more entry).
    block_start: Vec<usize>,
    /// The entries of `rows[k]` are `idx[ptr[k]..ptr[k + 1]]`, `val[..]`.
    ptr: Vec<usize>,
    idx: Vec<Col>,
    val: Vec<f32>,
}

impl Smoother {
    /// Row i's split offsets (`split`).
    #[inline]
    fn split(&self, i: usize) -> [usize; 3] {
        self.split[i].map(usize::from)
    }
    /// Row i's l1 scaling (`scale`).
    #[inline]
    fn scale(&self, i: usize) -> f64 {
        f64::from(self.scale[i])
    }
}

/// The V-cycle's vectors on one level, kept between applications (fresh
/// vectors of this size cost page faults at every application).
struct LevelWork {
    /// Residual on this level.
    r: Vec<f64>,
    /// The iterate before a sweep (the hybrid sweep reads other blocks' old values).
    old: Vec<f64>,
    /// Right-hand side and correction on the next coarser level.
    bc: Vec<f64>,
    xc: Vec<f64>,
}

/// A smoothed-aggregation hierarchy.
pub struct Amg {
    /// The matrix the hierarchy was built for (double precision).
    fine: Csr,
    levels: Vec<Level>,
    sweeps: usize,
    coarse_a: Csr,
    coarse: nalgebra::Cholesky<f64, nalgebra::Dyn>,
    /// The V-cycle's vectors; an application that finds them in use (two
    /// threads sharing the hierarchy) allocates its own.
    work: std::sync::Mutex<Vec<LevelWork>>,
}

/// The matrix whose row i `fill(i, cols, vals)` writes into the first k
/// entries of buffers of `bound[i + 1] - bound[i]` entries, returning k
/// (rows in parallel, then compacted in parallel): no allocation per row.
/// Values of type `()` make a pattern only (no value storage at all).
fn csr_from_bounded_rows<V: Copy + Default + Send + Sync>(
    n_cols: usize,
    bound: &[usize],
    fill: impl Fn(usize, &mut [Col], &mut [V]) -> usize + Sync,
) -> Csr<V> {
    let n_rows = bound.len() - 1;
    let mut bidx: Vec<Col> = vec![0; bound[n_rows]];
    let mut bval = vec![V::default(); bound[n_rows]];
    let counts: Vec<usize> = split_rows(&mut bidx, bound)
        .into_par_iter()
        .zip(split_rows(&mut bval, bound))
        .enumerate()
        .with_min_len(1024)
        .map(|(i, (c, v))| fill(i, c, v))
        .collect();
    let mut ptr = Vec::with_capacity(n_rows + 1);
    ptr.push(0);
    for k in &counts {
        ptr.push(ptr.last().unwrap() + k);
    }
    let mut idx: Vec<Col> = vec![0; ptr[n_rows]];
    let mut val = vec![V::default(); ptr[n_rows]];
    split_rows(&mut idx, &ptr)
        .into_par_iter()
        .zip(split_rows(&mut val, &ptr))
        .enumerate()
        .with_min_len(1024)
        .for_each(|(i, (c, v))| {
            let b = bound[i];
            c.copy_from_slice(&bidx[b..b + c.len()]);
            v.copy_from_slice(&bval[b..b + v.len()]);
        });
    Csr {
        n_rows,
        n_cols,
        ptr,
        idx,
        val,
    }
}

/// Greedy three-pass aggregation on the strength graph; returns aggregate ids.
fn aggregate(a: &Csr, diag: &[f64], theta: f64) -> (Vec<usize>, usize) {
    let n = a.n_rows;
    // The strong neighbours of each row: a pattern without values.
    let strong = csr_from_bounded_rows::<()>(n, &a.ptr, |i, cols, _| {
        let (c, v) = a.row(i);
        let mut k = 0;
        for (&j, &x) in c.iter().zip(v) {
            let ju = j as usize;
            if ju != i && x.abs() >= theta * (diag[i] * diag[ju]).abs().sqrt() {
                cols[k] = j;
                k += 1;
            }
        }
        k
    });
    let nbrs = |i: usize| {
        strong.idx[strong.ptr[i]..strong.ptr[i + 1]]
            .iter()
            .map(|&j| j as usize)
    };
    const NONE: usize = usize::MAX;
    let mut agg = vec![NONE; n];
    let mut count = 0;
    // Pass 1: seeds whose whole strong neighbourhood is free.
    for i in 0..n {
        if agg[i] == NONE && nbrs(i).all(|j| agg[j] == NONE) {
            agg[i] = count;
            for j in nbrs(i) {
                agg[j] = count;
            }
            count += 1;
        }
    }
    // Pass 2: join a neighbouring aggregate from pass 1.
    let pass1 = agg.clone();
    for i in 0..n {
        if agg[i] == NONE {
            if let Some(j) = nbrs(i).find(|&j| pass1[j] != NONE) {
                agg[i] = pass1[j];
            }
        }
    }
    // Pass 3: whatever is left forms its own aggregates.
    for i in 0..n {
        if agg[i] == NONE {
            agg[i] = count;
            for j in nbrs(i) {
                if agg[j] == NONE {
                    agg[j] = count;
                }
            }
            count += 1;
        }
    }
    (agg, count)
}

/// Values of A_F, the matrix A with couplings weaker than theta removed and
/// added to the diagonal, on A's pattern (rows in parallel, written once:
/// a copy of A's values to filter in place had cost a sequential pass, 20 ms
/// at the vertex level of 64^3 hexahedra).
fn filtered_values(a: &Csr, diag: &[f64], theta: f64) -> Vec<f64> {
    let mut val = vec![0.0; a.nnz()];
    split_rows(&mut val, &a.ptr)
        .into_par_iter()
        .enumerate()
        .with_min_len(4096)
        .for_each(|(i, row)| {
            let (cols, vals) = a.row(i);
            let mut lumped = 0.0;
            let mut dpos = None;
            for (k, (&j, &v)) in cols.iter().zip(vals).enumerate() {
                let j = j as usize;
                if j == i {
                    dpos = Some(k);
                    row[k] = v;
                } else if theta > 0.0 && v.abs() < theta * (diag[i] * diag[j]).abs().sqrt() {
                    lumped += v;
                } else {
                    row[k] = v;
                }
            }
            // Lump only where the diagonal stays safely positive (entries of
            // either sign appear in these face systems); elsewhere just drop them.
            if let Some(k) = dpos {
                if row[k] + lumped > 0.1 * row[k] {
                    row[k] += lumped;
                }
            }
        });
    val
}

/// The Galerkin coarse operator with its weakest couplings, |a_ij| < theta
/// sqrt(a_ii a_jj), removed and added to the diagonal (a non-Galerkin coarse
/// level; Falgout & Schroder, SIAM J. Sci. Comput. 36, 2014). The criterion is
/// symmetric and lumping keeps row sums, so the result is symmetric and the
/// constants stay in its near-null space. The smoothed prolongator's wide
/// stencil makes these operators dense (70 nonzeros per row on the second
/// level of 100^3 hexahedra); theta = 0.01 removes about 60 % of them for two
/// more CG iterations. If lumping would take a diagonal below half its value
/// (strongly non-M-matrix rows), the level is kept as it is.
fn sparsified(a: Csr, theta: f64) -> Csr {
    if theta == 0.0 {
        return a;
    }
    let diag = a.diagonal();
    // A row without a diagonal entry, or whose diagonal lumping would halve,
    // keeps the whole level as it is.
    let kept_as_is = std::sync::atomic::AtomicBool::new(false);
    let sparse = csr_from_bounded_rows(a.n_cols, &a.ptr, |i, cols, vals| {
        let (c, v) = a.row(i);
        let mut len = 0;
        let mut lumped = 0.0;
        let mut dpos = None;
        for (&j, &x) in c.iter().zip(v) {
            let ju = j as usize;
            if ju == i {
                dpos = Some(len);
            } else if x.abs() < theta * (diag[i] * diag[ju]).abs().sqrt() {
                lumped += x;
                continue;
            }
            cols[len] = j;
            vals[len] = x;
            len += 1;
        }
        match dpos {
            Some(k) if vals[k] + lumped > 0.5 * diag[i] => vals[k] += lumped,
            _ => kept_as_is.store(true, std::sync::atomic::Ordering::Relaxed),
        }
        len
    });
    if kept_as_is.into_inner() {
        return a;
    }
    sparse
}

/// Smoothed prolongator P = P_t - w D_F^-1 A_F P_t for the tentative
/// prolongator of aggregates `agg` with weights `tent` (one nonzero per row),
/// row by row: row i of A_F P_t gathers a_F,ij tent_j into column agg_j.
fn smoothed_prolongator(
    a: &Csr,
    af: &[f64],
    dinv: &[f64],
    agg: &[usize],
    tent: &[f64],
    n_agg: usize,
    w: f64,
) -> Csr {
    // Row i has at most one entry per nonzero of A's row i, plus its own
    // aggregate's; entries are kept sorted by column as they are added.
    let bound: Vec<usize> = (0..=a.n_rows).map(|i| a.ptr[i] + i).collect();
    csr_from_bounded_rows(n_agg, &bound, |i, cols, vals| {
        let mut len = 0;
        let mut add = |g: usize, v: f64| {
            let g = g as Col;
            let k = cols[..len].partition_point(|&c| c < g);
            if k < len && cols[k] == g {
                vals[k] += v;
            } else {
                cols.copy_within(k..len, k + 1);
                vals.copy_within(k..len, k + 1);
                cols[k] = g;
                vals[k] = v;
                len += 1;
            }
        };
        for k in a.ptr[i]..a.ptr[i + 1] {
            let j = a.idx[k] as usize;
            add(agg[j], -w * dinv[i] * af[k] * tent[j]);
        }
        add(agg[i], tent[i]);
        len
    })
}

/// Spectral radius of D^-1 A by power iteration (deterministic start), A with
/// the pattern of `a` and the values `val`.
fn spectral_radius_dinv_a(a: &Csr, val: &[f64], dinv: &[f64]) -> f64 {
    let n = a.n_rows;
    let mut x: Vec<f64> = (0..n)
        .map(|i| 1.0 + ((i * 7919) % 101) as f64 / 101.0)
        .collect();
    let mut y = vec![0.0; n];
    let mut rho = 0.0;
    for _ in 0..POWER_ITERATIONS {
        let nx = x.iter().map(|v| v * v).sum::<f64>().sqrt();
        x.iter_mut().for_each(|v| *v /= nx);
        a.rows_apply(val, &x, &mut y, |i, ax, yi| *yi = ax * dinv[i]);
        rho = y.iter().map(|v| v * v).sum::<f64>().sqrt();
        std::mem::swap(&mut x, &mut y);
    }
    rho
}

impl Amg {
    /// Builds the hierarchy for the SPD matrix `a`.
    pub fn new(fine: Csr, params: &AmgParams) -> Result<Amg> {
        Self::with_first_prolongator(fine, None, params)
    }

    /// Builds the hierarchy with `first`, if given, as the prolongator from
    /// the second level to the finest instead of a smoothed aggregation: an
    /// auxiliary coarse space (Xu, Computing 56, 1996), here the vertex values
    /// of conforming P1/Q1 functions under the face system
    /// (`vertex_level::prolongator`). Its Galerkin operator is then coarsened
    /// by smoothed aggregation as if it were the finest matrix. `first` must
    /// have full column rank; where it does not (the coarse levels are then
    /// singular and their set-up fails), the hierarchy is aggregated from the
    /// finest level as by `new`.
    pub fn with_first_prolongator(
        fine: Csr,
        first: Option<Csr>,
        params: &AmgParams,
    ) -> Result<Amg> {
        match Self::build(fine, first, params) {
            Ok(amg) => Ok(amg),
            Err((_, Some(fine))) => Self::build(*fine, None, params).map_err(|(e, _)| e),
            Err((e, None)) => Err(e),
        }
    }

    /// `with_first_prolongator` without the fallback; on failure returns the
    /// error and, if `first` was given, the fine matrix for another try.
    fn build(
        fine: Csr,
        mut first: Option<Csr>,
        params: &AmgParams,
    ) -> std::result::Result<Amg, (Error, Option<Box<Csr>>)> {
        let retry = first.is_some();
        let fail = |e: Error, fine: Csr| Err((e, retry.then(|| Box::new(fine))));
        let mut levels = Vec::new();
        // Whether a level was aggregated yet: the first aggregation gets the
        // finest level's strength threshold.
        let mut aggregated = false;
        // The double-precision matrix of the current level below the finest.
        let mut coarser: Option<Csr> = None;
        loop {
            let a = coarser.as_ref().unwrap_or(&fine);
            if a.n_rows <= params.max_coarse || levels.len() + 1 >= params.max_levels {
                break;
            }
            let diag = a.diagonal();
            if let Some(i) = diag.iter().position(|&d| !(d > 0.0)) {
                let e = Error::Solver(format!(
                    "AMG: diagonal entry {i} of level {} is {} (matrix not SPD)",
                    levels.len(),
                    diag[i]
                ));
                return fail(e, fine);
            }
            let (p, r, ac) = if let Some(p) = first.take() {
                let r = p.transpose();
                let ac = r.matmul(&a.matmul_unsorted(&p));
                (p, r, ac)
            } else {
                // The finest level's threshold makes aggregates follow strong
                // (anisotropic) couplings; on the coarser, denser levels a small
                // one drops only the weakest couplings, which keeps aggregates
                // from swallowing whole neighbourhoods (theta = 0 coarsened 90k
                // -> 858 unknowns at 64^3 hexes and needed 48 CG iterations,
                // 0.01 gives 90k -> 2.6k and 36) without raising the operator
                // complexity much.
                let theta = if aggregated {
                    params.coarse_strength
                } else {
                    params.strength
                };
                aggregated = true;
                let stalled = |nagg: usize| 5 * nagg >= 4 * a.n_rows;
                let (mut agg, mut nagg) = aggregate(a, &diag, theta);
                if stalled(nagg) && theta > 0.0 {
                    // Too few strong couplings: aggregate on the whole graph.
                    (agg, nagg) = aggregate(a, &diag, 0.0);
                }
                if stalled(nagg) {
                    break; // no useful coarsening: the direct solve takes over
                }
                let mut size = vec![0usize; nagg];
                for &g in &agg {
                    size[g] += 1;
                }
                // Tentative prolongator: normalised constants per aggregate.
                let tent: Vec<f64> = agg.iter().map(|&g| 1.0 / (size[g] as f64).sqrt()).collect();
                // Smooth with the filtered matrix A_F: weak couplings dropped and
                // lumped onto the diagonal (Vanek et al. 1996), so that the
                // prolongator does not smear across weak (anisotropic) directions.
                let af = filtered_values(a, &diag, theta);
                let dinv: Vec<f64> = a.diagonal_of(&af).iter().map(|d| 1.0 / d).collect();
                let rho = spectral_radius_dinv_a(a, &af, &dinv);
                let p = smoothed_prolongator(a, &af, &dinv, &agg, &tent, nagg, params.omega / rho);
                drop(af);
                let r = p.transpose();
                let ap = a.matmul_unsorted(&p);
                let ac = sparsified(r.matmul(&ap), params.coarse_drop);
                (p, r, ac)
            };
            let shift = a.magnitude_shift();
            // Below the finest level the double-precision matrix is not kept;
            // the finest level shares its pattern.
            let (pattern, val) = match coarser.take() {
                Some(c) => (Some((c.ptr, c.idx)), single_values(&c.val, shift)),
                None => (None, single_values(&fine.val, shift)),
            };
            let smoother = match Self::smoother(Rows::new(&pattern, &val, &fine)) {
                Ok(smoother) => smoother,
                Err(e) => return fail(e, fine),
            };
            levels.push(Level {
                pattern,
                val,
                shift,
                smoother,
                p: p.into_single(0),
                r: r.into_single(0),
            });
            coarser = Some(ac);
        }
        let a = coarser.unwrap_or_else(|| fine.clone());
        let n = a.n_rows;
        let mut dense = DMatrix::zeros(n, n);
        for i in 0..n {
            let (c, v) = a.row(i);
            for (&j, &x) in c.iter().zip(v) {
                dense[(i, j as usize)] = x;
            }
        }
        let Some(coarse) = dense.cholesky() else {
            let e = Error::Solver("AMG: coarsest matrix is not positive definite".into());
            return fail(e, fine);
        };
        let work = std::sync::Mutex::new(Self::new_work(&levels));
        Ok(Amg {
            fine,
            levels,
            sweeps: params.sweeps,
            coarse_a: a,
            coarse,
            work,
        })
    }

    /// (rows, nonzeros) of each level, finest first.
    pub fn level_sizes(&self) -> Vec<(usize, usize)> {
        let mut v: Vec<(usize, usize)> = self
            .levels
            .iter()
            .map(|l| (l.smoother.scale.len(), l.val.len()))
            .collect();
        v.push((self.coarse_a.n_rows, self.coarse_a.nnz()));
        v
    }

    /// The matrix the hierarchy was built for.
    pub fn fine_matrix(&self) -> &Csr {
        &self.fine
    }

    /// The matrix the hierarchy was built for, dropping the hierarchy.
    pub fn into_fine_matrix(self) -> Csr {
        self.fine
    }

    pub fn n_levels(&self) -> usize {
        self.levels.len() + 1
    }

    /// Operator complexity: total nonzeros of all levels over those of the finest.
    pub fn operator_complexity(&self) -> f64 {
        let fine = self
            .levels
            .first()
            .map(|l| l.val.len())
            .unwrap_or(self.coarse_a.nnz()) as f64;
        let total: usize =
            self.levels.iter().map(|l| l.val.len()).sum::<usize>() + self.coarse_a.nnz();
        total as f64 / fine
    }

    /// Row blocks of the hybrid smoother for n rows (a fixed count, independent
    /// of the thread count).
    fn smoother_block(n: usize) -> usize {
        n.div_ceil(SMOOTHER_BLOCKS).max(MIN_BLOCK_ROWS)
    }

    /// The hybrid smoother of `a`, fixed per level (computed once in the
    /// set-up): per row, the l1 scaling 1 / (a_ii + sum_{j outside i's block}
    /// |a_ij|) and where its sorted columns enter and leave the row's block.
    fn smoother(a: Rows) -> Result<Smoother> {
        let n = a.n_rows();
        if let Some(i) = (0..n).find(|&i| a.ptr[i + 1] - a.ptr[i] > u16::MAX as usize) {
            return Err(Error::Solver(format!(
                "AMG: row {i} of a level of {} rows has {} nonzeros, more than the smoother's {}",
                n,
                a.ptr[i + 1] - a.ptr[i],
                u16::MAX
            )));
        }
        let block = Self::smoother_block(n);
        let per_row: Vec<(f32, [u16; 3])> = (0..n)
            .into_par_iter()
            .with_min_len(4096)
            .map(|i| {
                let (start, end) = (i / block * block, (i / block + 1) * block);
                let (c, v) = a.row(i);
                let lo = c.partition_point(|&j| (j as usize) < start);
                let mid = lo + c[lo..].partition_point(|&j| (j as usize) < i);
                let hi = mid + c[mid..].partition_point(|&j| (j as usize) < end);
                let l1: f64 = v[..lo]
                    .iter()
                    .chain(&v[hi..])
                    .map(|&x| f64::from(x).abs())
                    .sum();
                // The diagonal, if present, is where the block's columns reach i.
                let d = if mid < hi && c[mid] as usize == i {
                    v[mid].into()
                } else {
                    0.0
                };
                ((1.0 / (d + l1)) as f32, [lo as u16, mid as u16, hi as u16])
            })
            .collect();
        let (scale, split): (Vec<f32>, Vec<[u16; 3]>) = per_row.into_iter().unzip();
        // The rows with entries outside their block, then their entries.
        let out_of_block = |i: usize| {
            let [lo, _, hi] = split[i].map(usize::from);
            lo + (a.ptr[i + 1] - a.ptr[i] - hi)
        };
        let rows: Vec<u32> = (0..n as u32)
            .into_par_iter()
            .with_min_len(4096)
            .filter(|&i| out_of_block(i as usize) > 0)
            .collect();
        let mut ptr = Vec::with_capacity(rows.len() + 1);
        ptr.push(0);
        for &i in &rows {
            ptr.push(ptr.last().unwrap() + out_of_block(i as usize));
        }
        let mut idx: Vec<Col> = vec![0; *ptr.last().unwrap()];
        let mut val = vec![0.0f32; idx.len()];
        split_rows(&mut idx, &ptr)
            .into_par_iter()
            .zip(split_rows(&mut val, &ptr))
            .zip(&rows)
            .with_min_len(1024)
            .for_each(|((ci, vi), &i)| {
                let (c, v) = a.row(i as usize);
                let [lo, _, hi] = split[i as usize].map(usize::from);
                let after = c.len() - hi;
                ci[..lo].copy_from_slice(&c[..lo]);
                ci[lo..].copy_from_slice(&c[hi..]);
                vi[..lo].copy_from_slice(&v[..lo]);
                vi[lo..lo + after].copy_from_slice(&v[hi..]);
            });
        let block_start = (0..=n.div_ceil(block))
            .map(|bi| rows.partition_point(|&i| (i as usize) < bi * block))
            .collect();
        let outside = Outside {
            rows,
            block_start,
            ptr,
            idx,
            val,
        };
        Ok(Smoother {
            scale,
            split,
            outside,
        })
    }

    /// Hybrid l1 Gauss-Seidel on A x = b_scale b: rows are cut into a fixed
    /// number of contiguous blocks (independent of the thread count);
    /// Gauss-Seidel inside a block, l1-scaled Jacobi (values from before the
    /// sweep) across blocks: x_i += (b_scale b_i - sum_j a_ij y_j) scale_i,
    /// with y_j the current value inside the block and the old one outside. Blocks run in parallel and the result
    /// is the same for any number of threads. The backward sweep is the
    /// transpose of the forward one, so a forward pre-smoothing and backward
    /// post-smoothing keep the V-cycle symmetric. Each row's (before, inside,
    /// after) split at its block bounds comes from the set-up.
    #[allow(clippy::too_many_arguments)]
    fn gauss_seidel(
        a: Rows,
        sm: &Smoother,
        b: &[f64],
        b_scale: f64,
        x: &mut [f64],
        old: &mut [f64],
        forward: bool,
    ) {
        let block = Self::smoother_block(a.n_rows());
        old.par_chunks_mut(block)
            .zip(x.par_chunks(block))
            .for_each(|(o, x)| o.copy_from_slice(x));
        let old = &*old;
        let step = |xb: &mut [f64], start: usize, i: usize| {
            let (c, v) = a.row(i);
            let [lo, _, hi] = sm.split(i);
            let outside =
                gather_dot(&c[..lo], &v[..lo], old, 0) + gather_dot(&c[hi..], &v[hi..], old, 0);
            let inside = gather_dot(&c[lo..hi], &v[lo..hi], xb, start);
            xb[i - start] += (b[i] * b_scale - outside - inside) * sm.scale(i);
        };
        x.par_chunks_mut(block).enumerate().for_each(|(bi, xb)| {
            let start = bi * block;
            let rows = start..start + xb.len();
            if forward {
                rows.for_each(|i| step(xb, start, i));
            } else {
                rows.rev().for_each(|i| step(xb, start, i));
            }
        });
    }

    /// The backward sweep of `gauss_seidel` from the iterate `old`, written
    /// into `x` (whose previous contents are not read): a row reads `old`
    /// for its columns outside the block, below the diagonal and on it (not
    /// yet updated in a backward sweep) and `x` for the block's upper part
    /// (already updated), so the iterate needs no copy before the sweep.
    /// Returns sum_i b_i x_i (blocks in order, each summed in its sweep
    /// order), which preconditioned CG needs next (r^T z).
    fn backward_sweep_from(
        a: Rows,
        sm: &Smoother,
        b: &[f64],
        b_scale: f64,
        old: &[f64],
        x: &mut [f64],
    ) -> f64 {
        let block = Self::smoother_block(a.n_rows());
        let parts: Vec<f64> = x
            .par_chunks_mut(block)
            .enumerate()
            .map(|(bi, xb)| {
                let start = bi * block;
                let mut bx = 0.0;
                for i in (start..start + xb.len()).rev() {
                    let (c, v) = a.row(i);
                    let [_, mid, hi] = sm.split(i);
                    let up = if mid < hi && c[mid] as usize == i {
                        mid + 1
                    } else {
                        mid
                    };
                    let from_old = gather_dot(&c[..up], &v[..up], old, 0)
                        + gather_dot(&c[hi..], &v[hi..], old, 0);
                    let from_new = gather_dot(&c[up..hi], &v[up..hi], xb, start);
                    let xi = old[i] + (b[i] * b_scale - from_old - from_new) * sm.scale(i);
                    xb[i - start] = xi;
                    bx += b[i] * xi;
                }
                bx
            })
            .collect();
        parts.iter().sum()
    }

    /// The forward sweep of `gauss_seidel` from x = 0: every column outside
    /// the row's block and at or after the diagonal inside it is still zero,
    /// so only the block's strictly lower part is read (half the row).
    fn forward_sweep_from_zero(a: Rows, sm: &Smoother, b: &[f64], b_scale: f64, x: &mut [f64]) {
        let block = Self::smoother_block(a.n_rows());
        x.par_chunks_mut(block).enumerate().for_each(|(bi, xb)| {
            let start = bi * block;
            for i in start..start + xb.len() {
                let (c, v) = a.row(i);
                let [lo, mid, _] = sm.split(i);
                let inside = gather_dot(&c[lo..mid], &v[lo..mid], xb, start);
                xb[i - start] = (b[i] * b_scale - inside) * sm.scale(i);
            }
        });
    }

    /// `forward_sweep_from_zero` and the residual r = b_scale b - A x after
    /// it, with one pass over the rows: row i leaves s_i = b_scale b_i -
    /// sum_{j < i in the block} a_ij x_j, so r_i = s_i - a_ii x_i minus the
    /// block's upper part and the columns outside the block. The upper part
    /// is the transpose of the lower part (symmetric A), so each row's lower
    /// entries, read for the sweep anyway, subtract a_ij x_i from the
    /// earlier rows' r_j; the entries outside the blocks (`Outside`) follow
    /// once every block's x is final. Where A is symmetric only to rounding
    /// (Galerkin products, then single precision), this is the residual of
    /// the symmetric completion of its lower part, which the forward and
    /// backward sweeps, a transposed pair only for symmetric A, assume as
    /// well. Deterministic: each block in row order, then each row's outside
    /// entries in a fixed order.
    fn forward_sweep_and_residual(
        a: Rows,
        sm: &Smoother,
        b: &[f64],
        b_scale: f64,
        x: &mut [f64],
        r: &mut [f64],
    ) {
        let block = Self::smoother_block(a.n_rows());
        x.par_chunks_mut(block)
            .zip(r.par_chunks_mut(block))
            .enumerate()
            .for_each(|(bi, (xb, rb))| {
                let start = bi * block;
                for i in start..start + xb.len() {
                    let (c, v) = a.row(i);
                    let [lo, mid, hi] = sm.split(i);
                    let (lower, lower_val) = (&c[lo..mid], &v[lo..mid]);
                    let s = b[i] * b_scale - gather_dot(lower, lower_val, xb, start);
                    let xi = s * sm.scale(i);
                    xb[i - start] = xi;
                    let d = if mid < hi && c[mid] as usize == i {
                        f64::from(v[mid])
                    } else {
                        0.0
                    };
                    rb[i - start] = s - d * xi;
                    for (&j, &aij) in lower.iter().zip(lower_val) {
                        rb[j as usize - start] -= f64::from(aij) * xi;
                    }
                }
            });
        let o = &sm.outside;
        let x = &*x;
        r.par_chunks_mut(block).enumerate().for_each(|(bi, rb)| {
            let start = bi * block;
            for k in o.block_start[bi]..o.block_start[bi + 1] {
                let i = o.rows[k] as usize;
                let (from, to) = (o.ptr[k], o.ptr[k + 1]);
                rb[i - start] -= gather_dot(&o.idx[from..to], &o.val[from..to], x, 0);
            }
        });
    }

    /// The V-cycle's vectors for `levels`.
    fn new_work(levels: &[Level]) -> Vec<LevelWork> {
        levels
            .iter()
            .map(|l| LevelWork {
                r: vec![0.0; l.p.n_rows],
                old: vec![0.0; l.p.n_rows],
                bc: vec![0.0; l.r.n_rows],
                xc: vec![0.0; l.r.n_rows],
            })
            .collect()
    }

    /// One V-cycle x = M^-1 b; returns b^T x.
    fn vcycle(&self, level: usize, b: &[f64], x: &mut [f64], work: &mut [LevelWork]) -> f64 {
        if level == self.levels.len() {
            let sol = self.coarse.solve(&DVector::from_column_slice(b));
            x.copy_from_slice(sol.as_slice());
            return dot(b, x);
        }
        let l = &self.levels[level];
        let a = l.matrix(&self.fine);
        // This level's matrix is 2^-shift A: smooth on 2^-shift A x = 2^-shift b.
        let down = 2f64.powi(-l.shift);
        let (w, coarser) = work.split_first_mut().expect("one work entry per level");
        let sm = &l.smoother;
        match self.sweeps {
            0 => {
                x.iter_mut().for_each(|v| *v = 0.0);
                w.r.iter_mut().zip(b).for_each(|(r, b)| *r = b * down);
            }
            1 => Self::forward_sweep_and_residual(a, sm, b, down, x, &mut w.r),
            _ => {
                Self::forward_sweep_from_zero(a, sm, b, down, x);
                for _ in 1..self.sweeps {
                    Self::gauss_seidel(a, sm, b, down, x, &mut w.old, true);
                }
                a.rows_apply(x, &mut w.r, |i, ax, ri| *ri = b[i] * down - ax);
            }
        }
        let up = 2f64.powi(l.shift);
        l.r.rows_apply(&l.r.val, &w.r, &mut w.bc, |_, rr, y| *y = rr * up);
        self.vcycle(level + 1, &w.bc, &mut w.xc, coarser);
        if self.sweeps == 1 {
            // The corrected iterate goes to `old`, the sweep writes x from it.
            l.p.rows_apply(&l.p.val, &w.xc, &mut w.old, |i, pxc, o| *o = x[i] + pxc);
            return Self::backward_sweep_from(a, sm, b, down, &w.old, x);
        }
        l.p.matvec_add(&w.xc, x);
        for _ in 0..self.sweeps {
            Self::gauss_seidel(a, sm, b, down, x, &mut w.old, false);
        }
        dot(b, x)
    }
}

impl Preconditioner for Amg {
    fn apply(&self, r: &[f64], z: &mut [f64]) {
        self.apply_dot(r, z);
    }
    fn apply_dot(&self, r: &[f64], z: &mut [f64]) -> f64 {
        match self.work.try_lock() {
            Ok(mut work) => self.vcycle(0, r, z, &mut work),
            Err(_) => self.vcycle(0, r, z, &mut Self::new_work(&self.levels)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sparse::pcg;

    fn laplacian(m: usize) -> Csr {
        Csr::laplacian(&[m, m])
    }

    #[test]
    fn sparsified_coarse_operator_keeps_symmetry_and_row_sums() {
        // A Galerkin operator of the Poisson matrix: dense enough to have weak couplings.
        let a = laplacian(40);
        let amg = Amg::new(
            a.clone(),
            &AmgParams {
                coarse_drop: 0.0,
                ..AmgParams::default()
            },
        )
        .unwrap();
        let l = &amg.levels[0];
        let p = Csr {
            n_rows: l.p.n_rows,
            n_cols: l.p.n_cols,
            ptr: l.p.ptr.clone(),
            idx: l.p.idx.clone(),
            val: l.p.val.iter().map(|&v| v as f64).collect(),
        };
        let ac = p.transpose().matmul(&a.matmul(&p));
        let theta = 0.05;
        let sp = sparsified(ac.clone(), theta);
        assert!(sp.nnz() < ac.nnz(), "{} vs {}", sp.nnz(), ac.nnz());
        let d = ac.diagonal();
        let dense = |m: &Csr| {
            let mut x = vec![vec![0.0; m.n_cols]; m.n_rows];
            for i in 0..m.n_rows {
                let (c, v) = m.row(i);
                for (&j, &y) in c.iter().zip(v) {
                    x[i][j as usize] = y;
                }
            }
            x
        };
        let (full, kept) = (dense(&ac), dense(&sp));
        for i in 0..ac.n_rows {
            let (s0, s1): (f64, f64) = (full[i].iter().sum(), kept[i].iter().sum());
            assert!((s0 - s1).abs() <= 1e-12 * d[i], "row {i}: sum {s0} vs {s1}");
            for j in 0..ac.n_cols {
                assert_eq!(kept[i][j], kept[j][i], "({i}, {j})");
                let weak = full[i][j].abs() < theta * (d[i] * d[j]).sqrt();
                if i != j {
                    assert_eq!(kept[i][j], if weak { 0.0 } else { full[i][j] });
                }
            }
        }
    }

    #[test]
    fn amg_cg_solves_poisson_in_few_iterations() {
        let a = laplacian(100);
        let b: Vec<f64> = (0..a.n_rows).map(|i| ((i % 17) as f64) - 8.0).collect();
        let amg = Amg::new(a.clone(), &AmgParams::default()).unwrap();
        assert!(amg.n_levels() >= 3);
        let (x, info) = pcg(&a, &b, &amg, 1e-10, 100).unwrap();
        let mut ax = vec![0.0; a.n_rows];
        a.matvec(&x, &mut ax);
        let res = ax
            .iter()
            .zip(&b)
            .map(|(p, q)| (p - q).powi(2))
            .sum::<f64>()
            .sqrt()
            / dot(&b, &b).sqrt();
        assert!(res <= 1e-10, "{res}");
        assert!(info.iterations <= 25, "{} iterations", info.iterations);
    }

    /// The forward sweep from zero (which skips the columns still zero) is the
    /// general forward sweep started from x = 0, to round-off, on a matrix
    /// with several smoother blocks, and the residual read from the rest of
    /// each row is the directly computed one.
    #[test]
    fn sweep_from_zero_equals_the_general_sweep() {
        let a = laplacian(300);
        let single = a.to_single(a.magnitude_shift());
        let sm = Amg::smoother(single.rows()).unwrap();
        assert!(Amg::smoother_block(a.n_rows) < a.n_rows, "one block only");
        let b: Vec<f64> = (0..a.n_rows)
            .map(|i| ((i * 31) % 17) as f64 - 8.0)
            .collect();
        let mut general = vec![0.0; a.n_rows];
        let mut old = vec![0.0; a.n_rows];
        Amg::gauss_seidel(single.rows(), &sm, &b, 0.25, &mut general, &mut old, true);
        let mut from_zero = vec![1.0; a.n_rows]; // overwritten, not read
        Amg::forward_sweep_from_zero(single.rows(), &sm, &b, 0.25, &mut from_zero);
        let scale = general.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for (i, (x, y)) in general.iter().zip(&from_zero).enumerate() {
            assert!((x - y).abs() <= 1e-14 * scale, "row {i}: {x} vs {y}");
        }
        // The sweep with its residual gives the same iterate, and b/4 - A x.
        let mut with_residual = vec![1.0; a.n_rows];
        let mut fused = vec![1.0; a.n_rows];
        Amg::forward_sweep_and_residual(
            single.rows(),
            &sm,
            &b,
            0.25,
            &mut with_residual,
            &mut fused,
        );
        assert_eq!(with_residual, from_zero);
        let mut direct = vec![0.0; a.n_rows];
        single.rows_apply(&single.val, &from_zero, &mut direct, |i, ax, r| {
            *r = 0.25 * b[i] - ax
        });
        let bscale = b.iter().fold(0.0f64, |m, v| m.max(0.25 * v.abs()));
        let rscale = direct.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(rscale > 0.1 * bscale, "a sweep does not solve the system");
        for (i, (x, y)) in direct.iter().zip(&fused).enumerate() {
            assert!((x - y).abs() <= 1e-14 * bscale, "row {i}: {x} vs {y}");
        }
    }

    /// A given first prolongator replaces the first aggregation; one with a
    /// zero column (a singular coarse level) falls back to aggregation.
    #[test]
    fn first_prolongator_is_used_or_falls_back_when_singular() {
        let a = laplacian(64);
        // Piecewise-constant interpolation from 2x2 blocks of grid points.
        let block_prolongator = |skip_first_block: bool| {
            let (m, mc) = (64, 32);
            let mut ptr = vec![0];
            let mut idx = Vec::new();
            let mut val = Vec::new();
            for k in 0..m * m {
                let c = (k / m / 2) * mc + (k % m) / 2;
                // Rows of block 0 interpolate from block 1: column 0 is empty.
                idx.push(if skip_first_block && c == 0 {
                    1
                } else {
                    c as Col
                });
                val.push(1.0);
                ptr.push(idx.len());
            }
            Csr {
                n_rows: m * m,
                n_cols: mc * mc,
                ptr,
                idx,
                val,
            }
        };
        let b: Vec<f64> = (0..a.n_rows).map(|i| ((i % 13) as f64) - 6.0).collect();
        let params = AmgParams::default();
        let given = Amg::with_first_prolongator(a.clone(), Some(block_prolongator(false)), &params)
            .unwrap();
        assert_eq!(given.levels[0].p.n_cols, 1024);
        assert!(given.levels[0].p.val.iter().all(|&v| v == 1.0));
        let (_, info) = pcg(&a, &b, &given, 1e-10, 200).unwrap();
        assert!(info.relative_residual <= 1e-10);
        let singular =
            Amg::with_first_prolongator(a.clone(), Some(block_prolongator(true)), &params).unwrap();
        let plain = Amg::new(a.clone(), &params).unwrap();
        assert_eq!(singular.level_sizes(), plain.level_sizes());
        let (_, info) = pcg(&a, &b, &singular, 1e-10, 200).unwrap();
        assert!(info.relative_residual <= 1e-10);
    }

    #[test]
    fn matmul_and_transpose_agree_with_dense() {
        let a = laplacian(4);
        let at = a.transpose();
        let c = a.matmul(&at);
        let dense = |m: &Csr| {
            let mut d = DMatrix::zeros(m.n_rows, m.n_cols);
            for i in 0..m.n_rows {
                for k in m.ptr[i]..m.ptr[i + 1] {
                    d[(i, m.idx[k] as usize)] = m.val[k];
                }
            }
            d
        };
        let da = dense(&a);
        assert!((dense(&c) - &da * da.transpose()).abs().max() < 1e-12);
    }
}
