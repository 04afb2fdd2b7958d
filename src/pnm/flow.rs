//! Network-flow permeability \[N11] (beyond the paper; what YADE's PFV and
//! OpenPNM compute): Poiseuille conductances on the pipes, pore pressures
//! solved on the network, and the upscaled tensor from the mean flux.
//!
//! For each axis a, the pores near the boundary of a box get the linear
//! pressure p = -x_a (a unit macroscopic gradient, the "uniform pressure
//! gradient" boundary condition of homogenization), the pores inside are
//! solved for mass balance, sum_j g_ij (p_i - p_j) = 0, and the mean flux
//! over the inner box is its volume average of the network's flux, each pipe
//! a line carrying Q_ij: \<q> = (1/V) sum_pipes Q_ij s_ij, s_ij the part of
//! the segment from pore i to pore j inside the box. At unit viscosity \<q> is
//! column a of K (exact on a lattice: K = g / h for conductance g, spacing h).
//! K is symmetrized; its asymmetry is reported.

use super::network::{find, Network};
use crate::error::{Error, Result};
use crate::sparse::amg::{Amg, AmgParams};
use crate::sparse::cholesky::{analyse, Cholesky};
use crate::sparse::{pcg_from, Col, Csr};
use crate::tensor::Vec3;
use nalgebra::{Matrix3, SVector};

/// What the network-flow solve gives (`"network_flow"` in the JSON).
#[derive(Debug, Clone, serde::Serialize)]
pub struct NetworkFlow {
    /// Symmetrized tensor (2D: the upper-left 2x2 block), m^2.
    #[serde(skip)]
    pub k: Matrix3<f64>,
    /// The same as D rows of D entries (the JSON's `k`).
    #[serde(rename = "k")]
    pub k_rows: Vec<Vec<f64>>,
    /// ||K - K^T||_F / ||K||_F before symmetrizing.
    pub asymmetry: f64,
    /// Largest |net inflow| of an interior pore over the largest throughput
    /// of a pore.
    pub mass_balance: f64,
    /// Interior pores (unknowns) and pores held at the boundary pressure.
    pub pores: usize,
    pub boundary_pores: usize,
    /// Pipes that touch an interior pore.
    pub pipes: usize,
    /// Interior pores in clusters that reach no boundary pore (left out).
    pub isolated_pores: usize,
    /// Pipes whose two pores were joined into one (see `box_permeability`).
    pub contracted_pipes: usize,
    /// Size of the inner box over which the flux was averaged.
    pub extent: [f64; 3],
    pub solver: &'static str,
    pub t_s: f64,
}

/// Pipes with a conductance below this fraction of the largest count as closed.
const CLOSED: f64 = 1e-8;

/// Unknowns up to this many are solved by sparse Cholesky, above by AMG-CG.
const CHOLESKY_MAX: usize = 300_000;

/// The network-flow tensor of the box [lo, hi]. A face of the box across
/// which the network continues (it has pores beyond the face, at least half
/// as many as inside within `margin`) holds the boundary pores beyond it; a
/// face where the network ends (the packing's hull, a wall) holds those
/// within `margin` inside it.
pub fn permeability<const D: usize>(
    net: &Network<D>,
    lo: &SVector<f64, D>,
    hi: &SVector<f64, D>,
    margin: f64,
) -> Result<NetworkFlow> {
    let x: Vec<SVector<f64, D>> = net.pores.iter().map(|p| p.center).collect();
    let pipes: Vec<(u32, u32, f64)> = net
        .pipes
        .iter()
        .map(|p| (p.pores[0], p.pores[1], p.conductance))
        .collect();
    box_permeability(&x, &pipes, lo, hi, margin)
}

/// The network-flow tensor of every cell of the Cartesian grid [lo, hi] with
/// `n` cells (x fastest), each from the pores of its own and its neighbouring
/// cells (`permeability` on the cell's box), in parallel.
pub fn cell_permeabilities<const D: usize>(
    net: &Network<D>,
    lo: &[f64; 3],
    hi: &[f64; 3],
    n: &[usize; 3],
    margin: f64,
) -> Vec<Result<NetworkFlow>> {
    use rayon::prelude::*;
    let h: [f64; 3] = std::array::from_fn(|k| {
        if k < D {
            (hi[k] - lo[k]) / n[k] as f64
        } else {
            1.0
        }
    });
    let index = |p: &SVector<f64, D>| -> [i64; 3] {
        std::array::from_fn(|k| {
            if k < D {
                ((p[k] - lo[k]) / h[k]).floor() as i64
            } else {
                0
            }
        })
    };
    // Pores bucketed by cell (pores outside the grid go to the nearest cell).
    let nc: usize = n[..D].iter().product();
    let flat = |i: [i64; 3]| -> usize {
        let c: [usize; 3] = std::array::from_fn(|k| i[k].clamp(0, n[k] as i64 - 1) as usize);
        c[0] + n[0] * (c[1] + n[1] * c[2])
    };
    let mut bucket: Vec<Vec<u32>> = vec![Vec::new(); nc];
    for (i, p) in net.pores.iter().enumerate() {
        bucket[flat(index(&p.center))].push(i as u32);
    }
    // Pipes of each pore.
    let mut adj: Vec<Vec<u32>> = vec![Vec::new(); net.pores.len()];
    for (k, p) in net.pipes.iter().enumerate() {
        adj[p.pores[0] as usize].push(k as u32);
        adj[p.pores[1] as usize].push(k as u32);
    }
    (0..nc)
        .into_par_iter()
        .map(|c| {
            let ci = [c % n[0], (c / n[0]) % n[1], c / (n[0] * n[1])];
            let mut local: Vec<u32> = Vec::new();
            let reach = |k: usize| if k < D { -1i64..=1 } else { 0..=0 };
            for dz in reach(2) {
                for dy in reach(1) {
                    for dx in reach(0) {
                        let q = [ci[0] as i64 + dx, ci[1] as i64 + dy, ci[2] as i64 + dz];
                        if (0..3).all(|k| q[k] >= 0 && q[k] < n[k] as i64) {
                            local.extend(&bucket[flat(q)]);
                        }
                    }
                }
            }
            local.sort_unstable();
            let at = |g: u32| local.binary_search(&g).ok();
            let x: Vec<SVector<f64, D>> = local
                .iter()
                .map(|&g| net.pores[g as usize].center)
                .collect();
            let mut pipes = Vec::new();
            for (a, &g) in local.iter().enumerate() {
                for &k in &adj[g as usize] {
                    let p = &net.pipes[k as usize];
                    let other = if p.pores[0] == g {
                        p.pores[1]
                    } else {
                        p.pores[0]
                    };
                    if other > g {
                        if let Some(b) = at(other) {
                            pipes.push((a as u32, b as u32, p.conductance));
                        }
                    }
                }
            }
            let blo = SVector::<f64, D>::from_fn(|k, _| lo[k] + h[k] * ci[k] as f64);
            let bhi = SVector::<f64, D>::from_fn(|k, _| lo[k] + h[k] * (ci[k] + 1) as f64);
            box_permeability(&x, &pipes, &blo, &bhi, margin)
                .map_err(|e| Error::Pnm(format!("cell {c}: {e}")))
        })
        .collect()
}

/// `permeability` of the pores `x` joined by `pipes` (pore, pore, conductance).
///
/// Pores joined by a pipe far more conductive than the typical one (above
/// `STRONG` x the median: near-coincident pores, whose pipe length tends to
/// 0) are one pore for the flow: their pressures would agree to 1/STRONG of
/// the typical drop, and leaving them apart gives the system a conductance
/// contrast of 1e8 (10^5 spheres: 80 AMG-CG iterations, a solve 3.4x the
/// network's build). A group sits at the position of its lowest-numbered pore.
fn box_permeability<const D: usize>(
    x: &[SVector<f64, D>],
    all_pipes: &[(u32, u32, f64)],
    lo: &SVector<f64, D>,
    hi: &SVector<f64, D>,
    margin: f64,
) -> Result<NetworkFlow> {
    let t0 = std::time::Instant::now();
    let mut g: Vec<f64> = all_pipes.iter().map(|p| p.2).filter(|&g| g > 0.0).collect();
    let median = if g.is_empty() {
        0.0
    } else {
        let mid = g.len() / 2;
        *g.select_nth_unstable_by(mid, f64::total_cmp).1
    };
    let mut parent: Vec<u32> = (0..x.len() as u32).collect();
    let mut contracted = 0usize;
    for &(i, j, g) in all_pipes {
        if g > STRONG * median {
            let (a, b) = (find(&mut parent, i), find(&mut parent, j));
            if a != b {
                parent[a.max(b) as usize] = a.min(b);
                contracted += 1;
            }
        }
    }
    if contracted == 0 {
        return box_permeability_core(x, all_pipes, lo, hi, margin, t0, 0);
    }
    let reps: Vec<u32> = (0..x.len() as u32).map(|i| find(&mut parent, i)).collect();
    let pipes: Vec<(u32, u32, f64)> = all_pipes
        .iter()
        .filter(|&&(i, j, _)| reps[i as usize] != reps[j as usize])
        .map(|&(i, j, g)| (reps[i as usize], reps[j as usize], g))
        .collect();
    box_permeability_core(x, &pipes, lo, hi, margin, t0, contracted)
}

/// Relative residual of the AMG-CG pore-pressure solves: the tensor is a
/// linear functional of the pressures, so its relative error is of this
/// order, far below the sampling noise of any packing (10^5 spheres: the
/// tensor differs from the one at 1e-9 by 1.0e-6 of its largest entry, in 20
/// instead of 44 iterations per axis).
const CG_RTOL: f64 = 1e-6;

/// Conductances above this multiple of the median join their pores.
const STRONG: f64 = 1e4;

/// `box_permeability` after the contraction (pores that are no group's
/// representative have no pipes left and are ignored).
fn box_permeability_core<const D: usize>(
    x: &[SVector<f64, D>],
    all_pipes: &[(u32, u32, f64)],
    lo: &SVector<f64, D>,
    hi: &SVector<f64, D>,
    margin: f64,
    t0: std::time::Instant,
    contracted: usize,
) -> Result<NetworkFlow> {
    if !(margin >= 0.0) || (0..D).any(|k| !(hi[k] > lo[k])) {
        return Err(Error::Pnm(format!(
            "network flow: box {:?}-{:?} or margin {margin} invalid",
            lo.as_slice(),
            hi.as_slice()
        )));
    }
    let tie = 1e-9 * (0..D).map(|k| hi[k] - lo[k]).fold(0.0, f64::max);
    let lateral = |p: &SVector<f64, D>, a: usize| {
        (0..D).all(|k| k == a || (p[k] >= lo[k] - tie && p[k] <= hi[k] + tie))
    };
    // The inner box: each face moved in by `margin` unless the network goes on.
    let (mut ilo, mut ihi) = (*lo, *hi);
    for a in 0..D {
        for high in [false, true] {
            let face = if high { hi[a] } else { lo[a] };
            let s = if high { 1.0 } else { -1.0 };
            let (mut beyond, mut inside) = (0usize, 0usize);
            for p in x.iter().filter(|p| lateral(p, a)) {
                let t = s * (p[a] - face); // > 0 beyond the face
                if t > tie && t <= margin + tie {
                    beyond += 1;
                } else if t <= tie && t > -margin + tie {
                    inside += 1;
                }
            }
            if 2 * beyond < inside || beyond == 0 {
                if high {
                    ihi[a] = hi[a] - margin;
                } else {
                    ilo[a] = lo[a] + margin;
                }
            }
        }
        if !(ihi[a] > ilo[a]) {
            return Err(Error::Pnm(format!(
                "network flow: the box is thinner than twice the margin {margin} along axis {a}"
            )));
        }
    }
    // A pore on an inner face (to `tie`: lattices put whole layers there) is
    // a boundary pore, whatever its round-off.
    let interior_pore =
        |p: &SVector<f64, D>| (0..D).all(|k| p[k] > ilo[k] + tie && p[k] < ihi[k] - tie);
    const FREE: u32 = u32::MAX;
    let n = x.len();
    let interior: Vec<bool> = x.iter().map(interior_pore).collect();
    let pipes: Vec<(usize, usize, f64)> = all_pipes
        .iter()
        .map(|&(i, j, g)| (i as usize, j as usize, g))
        .filter(|&(i, j, _)| interior[i] || interior[j])
        .collect();
    if let Some(&(i, j, _)) = pipes.iter().find(|p| !(p.2 >= 0.0) || !p.2.is_finite()) {
        return Err(Error::Pnm(format!(
            "network flow: pipe between pores {i} and {j} has a conductance that is negative or not finite"
        )));
    }
    // A closed throat (touching or overlapping balls: no void in the facet,
    // or a conductance below `CLOSED` of the largest, which the factorization
    // does not resolve) carries no flow and connects nothing.
    let g_max = pipes.iter().map(|p| p.2).fold(0.0, f64::max);
    let pipes: Vec<(usize, usize, f64)> =
        pipes.into_iter().filter(|p| p.2 > CLOSED * g_max).collect();
    let mut is_boundary = vec![false; n];
    for &(i, j, _) in &pipes {
        for (u, v) in [(i, j), (j, i)] {
            if interior[u] && !interior[v] {
                is_boundary[v] = true;
            }
        }
    }
    // Interior clusters that reach no boundary pore carry no flow: drop them.
    let mut parent: Vec<u32> = (0..n as u32).collect();
    for &(i, j, _) in &pipes {
        let (a, b) = (find(&mut parent, i as u32), find(&mut parent, j as u32));
        parent[a as usize] = b;
    }
    let mut grounded = vec![false; n];
    for i in (0..n).filter(|&i| is_boundary[i]) {
        grounded[find(&mut parent, i as u32) as usize] = true;
    }
    let mut isolated = 0;
    let mut ids = vec![FREE; n];
    let mut m = 0usize;
    let mut piped = vec![false; n];
    for &(i, j, _) in &pipes {
        piped[i] = true;
        piped[j] = true;
    }
    for i in 0..n {
        if interior[i] {
            if grounded[find(&mut parent, i as u32) as usize] {
                ids[i] = m as u32;
                m += 1;
            } else if piped[i] {
                isolated += 1;
            }
        }
    }
    if m == 0 {
        return Err(Error::Pnm(format!(
            "network flow: no interior pore in the box {:?}-{:?} is connected to its boundary",
            ilo.as_slice(),
            ihi.as_slice()
        )));
    }
    let pipes: Vec<(usize, usize, f64)> = pipes
        .into_iter()
        .filter(|&(i, j, _)| ids[i] != FREE || ids[j] != FREE)
        .collect();
    // The Laplacian of the interior pores (full symmetric storage).
    let mut rows: Vec<Vec<(Col, f64)>> = vec![Vec::new(); m];
    for &(i, j, g) in &pipes {
        let (a, b) = (ids[i], ids[j]);
        if a != FREE {
            rows[a as usize].push((a, g));
        }
        if b != FREE {
            rows[b as usize].push((b, g));
        }
        if a != FREE && b != FREE {
            rows[a as usize].push((b, -g));
            rows[b as usize].push((a, -g));
        }
    }
    let mut ptr = Vec::with_capacity(m + 1);
    let mut idx = Vec::new();
    let mut val = Vec::new();
    ptr.push(0);
    for row in &mut rows {
        row.sort_unstable_by_key(|e| e.0);
        let mut last = FREE;
        for &(c, v) in row.iter() {
            if c == last {
                *val.last_mut().unwrap() += v;
            } else {
                idx.push(c);
                val.push(v);
                last = c;
            }
        }
        ptr.push(idx.len());
    }
    drop(rows);
    let a = Csr {
        n_rows: m,
        n_cols: m,
        ptr,
        idx,
        val,
    };
    // Right-hand sides: sum over boundary neighbours of g p_b, p_b = -x_b[axis].
    let rhs: Vec<Vec<f64>> = (0..D)
        .map(|axis| {
            let mut b = vec![0.0; m];
            for &(i, j, g) in &pipes {
                if ids[i] != FREE && ids[j] == FREE {
                    b[ids[i] as usize] -= g * x[j][axis];
                }
                if ids[j] != FREE && ids[i] == FREE {
                    b[ids[j] as usize] -= g * x[i][axis];
                }
            }
            b
        })
        .collect();
    let (sol, solver) = solve_all(&a, &rhs, x, &ids)?;
    let volume: f64 = (0..D).map(|k| ihi[k] - ilo[k]).product();
    let mut kmat = Matrix3::zeros();
    let mut balance = 0.0f64;
    for axis in 0..D {
        let p = |i: usize| -> f64 {
            if ids[i] != FREE {
                sol[axis][ids[i] as usize]
            } else {
                -x[i][axis]
            }
        };
        // Every pipe's flux counts where it runs inside the inner box (also a
        // pipe between two boundary pores that cuts a corner of it); pipes of
        // isolated clusters carry none.
        let mut mean = SVector::<f64, D>::zeros();
        for &(i, j, g) in all_pipes {
            let (i, j) = (i as usize, j as usize);
            if (interior[i] && ids[i] == FREE) || (interior[j] && ids[j] == FREE) {
                continue;
            }
            let s = clipped(&x[i], &x[j], &ilo, &ihi, tie);
            if s != SVector::<f64, D>::zeros() {
                mean += s * (g * (p(i) - p(j)));
            }
        }
        let mut net_in = vec![0.0; m];
        let mut through = vec![0.0; m];
        for &(i, j, g) in &pipes {
            let q = g * (p(i) - p(j)); // from i to j
            for (u, s) in [(i, -1.0), (j, 1.0)] {
                if ids[u] != FREE {
                    net_in[ids[u] as usize] += s * q;
                    through[ids[u] as usize] += q.abs();
                }
            }
        }
        // Relative to the largest throughput: dead-end pores carry round-off.
        let scale = through.iter().copied().fold(0.0, f64::max);
        for a in &net_in {
            balance = balance.max(a.abs() / scale);
        }
        for k in 0..D {
            kmat[(k, axis)] = mean[k] / volume;
        }
    }
    let asym = (kmat - kmat.transpose()).norm() / kmat.norm();
    let k = (kmat + kmat.transpose()) * 0.5;
    if !k.iter().all(|v| v.is_finite()) {
        return Err(Error::Pnm("network flow: the tensor is not finite".into()));
    }
    Ok(NetworkFlow {
        k,
        k_rows: (0..D)
            .map(|i| (0..D).map(|j| k[(i, j)]).collect())
            .collect(),
        asymmetry: asym,
        mass_balance: balance,
        pores: m,
        boundary_pores: is_boundary.iter().filter(|&&b| b).count(),
        pipes: pipes.len(),
        isolated_pores: isolated,
        contracted_pipes: contracted,
        extent: std::array::from_fn(|k| if k < D { ihi[k] - ilo[k] } else { 0.0 }),
        solver,
        t_s: t0.elapsed().as_secs_f64(),
    })
}

/// The part inside the box [lo, hi] of the segment from a to b, as a vector
/// (Liang-Barsky clipping), halved for each face of
/// the box the segment lies on: such a pipe stands for a strip of the network
/// that is half inside (as a lattice whose layers the box faces cut).
fn clipped<const D: usize>(
    a: &SVector<f64, D>,
    b: &SVector<f64, D>,
    lo: &SVector<f64, D>,
    hi: &SVector<f64, D>,
    tie: f64,
) -> SVector<f64, D> {
    let d = b - a;
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    let mut weight = 1.0;
    for k in 0..D {
        if d[k].abs() <= tie {
            if a[k] < lo[k] - tie || a[k] > hi[k] + tie {
                return SVector::zeros();
            }
            if (a[k] - lo[k]).abs() <= tie || (a[k] - hi[k]).abs() <= tie {
                weight *= 0.5;
            }
            continue;
        }
        let (ta, tb) = ((lo[k] - a[k]) / d[k], (hi[k] - a[k]) / d[k]);
        t0 = t0.max(ta.min(tb));
        t1 = t1.min(ta.max(tb));
    }
    if t1 > t0 {
        d * ((t1 - t0) * weight)
    } else {
        SVector::zeros()
    }
}

/// Solves A p = b for each right-hand side: sparse Cholesky (nested
/// dissection on the pore centres) up to `CHOLESKY_MAX` unknowns, AMG-CG to
/// a relative residual of `CG_RTOL` above.
fn solve_all<const D: usize>(
    a: &Csr,
    rhs: &[Vec<f64>],
    x: &[SVector<f64, D>],
    ids: &[u32],
) -> Result<(Vec<Vec<f64>>, &'static str)> {
    if a.n_rows <= CHOLESKY_MAX {
        let mut coords = vec![Vec3::zeros(); a.n_rows];
        for (i, &u) in ids.iter().enumerate() {
            if u != u32::MAX {
                for k in 0..D {
                    coords[u as usize][k] = x[i][k];
                }
            }
        }
        let chol = Cholesky::factorize(analyse(a, Some(&coords))?, a)?;
        Ok((rhs.iter().map(|b| chol.solve(b)).collect(), "cholesky"))
    } else {
        let amg = Amg::new(a.clone(), &AmgParams::default())?;
        let mut out = Vec::new();
        let mut guess = vec![0.0; a.n_rows];
        for (axis, b) in rhs.iter().enumerate() {
            // The macroscopic field -x_a is the solution up to the pore-scale
            // fluctuation: starting there saves the iterations that would
            // build it from zero.
            for (i, &u) in ids.iter().enumerate() {
                if u != u32::MAX {
                    guess[u as usize] = -x[i][axis];
                }
            }
            let (p, _) = pcg_from(a, b, Some(&guess), &amg, CG_RTOL, 500)?;
            out.push(p);
        }
        Ok((out, "amg-cg"))
    }
}
