//! Dense, statistically isotropic, polydisperse random packings of balls in a
//! walled box, without gravity: the collective-rearrangement family of
//! Jodrey & Tory (1985, Phys. Rev. A 32, 2347) and the force-biased algorithm
//! of Mościński, Bargieł, Rycerz & Jacobs (1989, Mol. Simul. 3, 201), where
//! all overlapping balls are pushed apart along their lines of centres at
//! once until no overlap is left.
//!
//! Radii are drawn uniformly in `[min, max]` and scaled by one common factor
//! so that the ball volumes sum to exactly `solid_fraction` x box volume
//! (max/min is kept); centres are drawn uniformly where the ball fits in the
//! box. The overlaps are then removed by minimising the harmonic overlap
//! energy sum(overlap^2)/2 over pairs and walls at the final radii (O'Hern,
//! Silbert, Liu & Nagel 2003, Phys. Rev. E 68, 011306) with FIRE (Bitzek et
//! al. 2006, Phys. Rev. Lett. 97, 170201): each step pushes every ball along
//! the lines of centres of its overlaps, like the Jacobi moves of the
//! force-biased algorithm, plus an inertia that FIRE damps and resets.
//! Measured on 5000 spheres at 0.60: plain Jacobi half-overlap moves need
//! about 18000 iterations, FIRE about 1000; growing the radii from a third of
//! the target fraction instead of starting at it cost 1.4-1.7x more
//! iterations and jammed at the same fraction. No direction is preferred
//! anywhere, so the result is isotropic up to the layering at the walls.
//!
//! Walls lower the fraction a box can hold: the random jamming point (no
//! overlap-free state nearby) was about 0.61-0.62 for 5000 spheres of size
//! ratio 1.75 in a cube (about 16 diameters wide), above 0.62 for 40000;
//! 2D, 3000 disks: between 0.82 and 0.84. Near it the relaxation slows down;
//! a jammed run stops with an error that gives the overlap reached.
//!
//! Deterministic: one seeded generator; every ball's force is summed in a
//! fixed order by one thread and the global sums over fixed chunks in order,
//! so the output is bit-identical for any number of rayon threads.

use crate::error::{Error, Result};
use crate::rng::Rng;
use nalgebra::SVector;
use rayon::prelude::*;

/// Default `overlap_tol`: overlaps below 1e-3 mean radii.
pub const DEFAULT_OVERLAP_TOL: f64 = 1e-3;

/// Relaxation iterations after which `compacted_random` gives up.
pub const MAX_ITERATIONS: usize = 20_000;

/// A run is declared jammed when its largest overlap shrank by less than 5%
/// over this many iterations (an overlap-free state is not reachable nearby).
const STALL_WINDOW: usize = 1000;

/// Balls per parallel work item; fixed, so that sums run in a fixed order.
const CHUNK: usize = 1024;

/// Verlet skin, in largest radii: neighbour lists are rebuilt once some ball
/// moved half of it.
const SKIN: f64 = 0.3;

/// FIRE parameters (Bitzek et al. 2006), time in units where a unit overlap
/// gives a unit force on a unit mass. The largest step 0.5 stays below the
/// stability limit of about 2/sqrt(2 x contacts) for typical contact numbers;
/// 0.7 was faster in 3D but slower with walls and monodisperse balls.
const DT_START: f64 = 0.1;
const DT_MAX: f64 = 0.5;
const ALPHA_START: f64 = 0.1;

/// What to pack.
#[derive(Debug, Clone, PartialEq)]
pub struct PackingSpec<const D: usize> {
    /// Number of balls.
    pub count: usize,
    /// Radii are drawn uniformly in `[min, max]` before the common scaling
    /// (only the ratio max/min survives it).
    pub radius: [f64; 2],
    /// Container box, with walls on all faces.
    pub lo: SVector<f64, D>,
    pub hi: SVector<f64, D>,
    /// Target solid fraction: 3D in (0, 0.66], 2D in (0, 0.86]; see the
    /// module comment for what a box can actually hold.
    pub solid_fraction: f64,
    pub seed: u64,
    /// Stop once every overlap (pair: r_i + r_j - d_ij; wall: r - distance)
    /// is at most `overlap_tol` x mean radius.
    pub overlap_tol: f64,
}

/// A packing: balls in the spec's box, in the order of a cell grid.
#[derive(Debug, Clone, PartialEq)]
pub struct RandomPacking<const D: usize> {
    pub centers: Vec<SVector<f64, D>>,
    pub radii: Vec<f64>,
    /// Sum of ball volumes / box volume (the target up to rounding).
    pub solid_fraction: f64,
    /// Largest pair overlap or wall penetration, in mean radii.
    pub max_overlap: f64,
    /// Relaxation iterations used.
    pub iterations: usize,
}

fn bad(msg: String) -> Error {
    Error::Particles(format!("packing: {msg}"))
}

/// Volume of the unit ball in D dimensions (D = 2 or 3).
fn unit_ball<const D: usize>() -> Result<f64> {
    match D {
        2 => Ok(std::f64::consts::PI),
        3 => Ok(4.0 / 3.0 * std::f64::consts::PI),
        _ => Err(bad(format!("dimension {D} (only 2 and 3)"))),
    }
}

fn validate<const D: usize>(spec: &PackingSpec<D>) -> Result<()> {
    let [rmin, rmax] = spec.radius;
    if spec.count == 0 || spec.count > u32::MAX as usize {
        return Err(bad(format!("count {} must be in 1..2^32", spec.count)));
    }
    if !(rmin.is_finite() && rmax.is_finite() && rmin > 0.0) {
        return Err(bad(format!(
            "radius [{rmin}, {rmax}] must be finite and positive"
        )));
    }
    if rmin > rmax {
        return Err(bad(format!("radius [{rmin}, {rmax}]: min > max")));
    }
    for k in 0..D {
        let (a, b) = (spec.lo[k], spec.hi[k]);
        if !(a.is_finite() && b.is_finite() && b > a) {
            return Err(bad(format!(
                "box lo[{k}] = {a}, hi[{k}] = {b} is empty or not finite"
            )));
        }
    }
    let max_fraction = if D == 2 { 0.86 } else { 0.66 };
    if !(spec.solid_fraction > 0.0 && spec.solid_fraction <= max_fraction) {
        return Err(bad(format!(
            "solid_fraction {} outside (0, {max_fraction}] in {D}D",
            spec.solid_fraction
        )));
    }
    if !(spec.overlap_tol.is_finite() && spec.overlap_tol > 0.0) {
        return Err(bad(format!(
            "overlap_tol {} must be finite and positive",
            spec.overlap_tol
        )));
    }
    Ok(())
}

/// Uniform grid of cells at least `h` wide over the box.
struct Grid<const D: usize> {
    lo: SVector<f64, D>,
    h: f64,
    dims: [usize; D],
}

impl<const D: usize> Grid<D> {
    /// Cells are widened where `h` would give many more cells than balls
    /// (dilute or flat boxes); that only costs distance tests.
    fn new(lo: SVector<f64, D>, size: SVector<f64, D>, h: f64, n: usize) -> Self {
        let mut h = h.max((size.product() / n as f64).powf(1.0 / D as f64));
        loop {
            let dims = std::array::from_fn(|k| ((size[k] / h).ceil() as usize).max(1));
            if dims.iter().product::<usize>() <= 4 * n + 64 {
                return Grid { lo, h, dims };
            }
            h *= 2.0;
        }
    }

    /// Clamped: a ball outside the box belongs to the nearest boundary cell,
    /// which still holds all balls within reach of it.
    fn coords(&self, x: &SVector<f64, D>) -> [usize; D] {
        std::array::from_fn(|k| {
            (((x[k] - self.lo[k]) / self.h).max(0.0) as usize).min(self.dims[k] - 1)
        })
    }

    /// Linear index, axis 0 fastest.
    fn index(&self, c: &[usize; D]) -> usize {
        (0..D).rev().fold(0, |acc, k| acc * self.dims[k] + c[k])
    }
}

/// Verlet neighbour lists in compressed rows: for each ball, every other ball
/// whose surface was within `skin` of its own when the lists were built.
struct Neighbours {
    start: Vec<usize>,
    list: Vec<u32>,
}

impl Neighbours {
    fn of(&self, i: usize) -> &[u32] {
        &self.list[self.start[i]..self.start[i + 1]]
    }
}

fn neighbours<const D: usize>(
    grid: &Grid<D>,
    x: &[SVector<f64, D>],
    r: &[f64],
    skin: f64,
) -> Neighbours {
    // Counting sort by cell into copies, so that a row of three adjacent
    // cells along axis 0 is one contiguous run.
    let cell: Vec<usize> = x.iter().map(|p| grid.index(&grid.coords(p))).collect();
    let mut first = vec![0usize; grid.dims.iter().product::<usize>() + 1];
    for &c in &cell {
        first[c + 1] += 1;
    }
    for c in 1..first.len() {
        first[c] += first[c - 1];
    }
    let mut sorted = vec![(SVector::<f64, D>::zeros(), 0.0, 0u32); x.len()];
    let mut fill = first.clone();
    for (i, &c) in cell.iter().enumerate() {
        sorted[fill[c]] = (x[i], r[i], i as u32);
        fill[c] += 1;
    }
    // Each ball scans the 3^(D-1) rows around its cell. Chunks run in
    // parallel and are joined in order: the lists do not depend on scheduling.
    let rows: Vec<(Vec<usize>, Vec<u32>)> = x
        .par_chunks(CHUNK)
        .enumerate()
        .map(|(chunk, xs)| {
            let mut len = Vec::with_capacity(xs.len());
            let mut list = Vec::new();
            for (k, xi) in xs.iter().enumerate() {
                let i = chunk * CHUNK + k;
                let before = list.len();
                let c = grid.coords(xi);
                'rows: for row in 0..3usize.pow(D as u32 - 1) {
                    let mut rc = c;
                    let mut code = row;
                    for a in 1..D {
                        // c[a] - 1 + {0, 1, 2}, wrapping below 0 to skip it.
                        rc[a] = (c[a] + code % 3).wrapping_sub(1);
                        code /= 3;
                        if rc[a] >= grid.dims[a] {
                            continue 'rows;
                        }
                    }
                    rc[0] = c[0].saturating_sub(1);
                    let from = first[grid.index(&rc)];
                    rc[0] = (c[0] + 1).min(grid.dims[0] - 1);
                    let to = first[grid.index(&rc) + 1];
                    for &(xj, rj, j) in &sorted[from..to] {
                        let reach = r[i] + rj + skin;
                        if j as usize != i && (xj - xi).norm_squared() < reach * reach {
                            list.push(j);
                        }
                    }
                }
                len.push(list.len() - before);
            }
            (len, list)
        })
        .collect();
    let mut start = Vec::with_capacity(x.len() + 1);
    start.push(0);
    let mut list = Vec::with_capacity(rows.iter().map(|(_, l)| l.len()).sum());
    for (len, l) in rows {
        for m in len {
            start.push(start.last().unwrap() + m);
        }
        list.extend_from_slice(&l);
    }
    Neighbours { start, list }
}

/// Overlap forces (unit stiffness) into `force`; returns the largest overlap
/// or wall penetration and the FIRE sums (v.F, |F|^2, |v|^2).
fn forces<const D: usize>(
    x: &[SVector<f64, D>],
    r: &[f64],
    v: &[SVector<f64, D>],
    nb: &Neighbours,
    lo: &SVector<f64, D>,
    hi: &SVector<f64, D>,
    force: &mut [SVector<f64, D>],
) -> [f64; 4] {
    let partial: Vec<[f64; 4]> = force
        .par_chunks_mut(CHUNK)
        .enumerate()
        .map(|(chunk, fs)| {
            let mut s = [0.0f64; 4];
            for (k, out) in fs.iter_mut().enumerate() {
                let i = chunk * CHUNK + k;
                let (xi, ri) = (x[i], r[i]);
                let mut f = SVector::<f64, D>::zeros();
                for &j in nb.of(i) {
                    let j = j as usize;
                    let d = x[j] - xi;
                    let sum = ri + r[j];
                    // Branch-free (most listed pairs do not overlap, at
                    // random): a zero overlap adds nothing.
                    let dist = d.norm();
                    let overlap = (sum - dist).max(0.0);
                    s[0] = s[0].max(overlap);
                    if dist > 0.0 {
                        f -= d * (overlap / dist);
                    } else {
                        // Coincident centres: opposite ways along axis 0.
                        f[0] += if i < j { -overlap } else { overlap };
                    }
                }
                // Walls are soft too: clamping balls onto a wall plane would
                // trap them in a 2D layer whose in-plane forces never lift
                // them off (seen as jamming of monodisperse spheres at 0.60).
                for a in 0..D {
                    let below = ri - (xi[a] - lo[a]);
                    let above = ri - (hi[a] - xi[a]);
                    f[a] += below.max(0.0) - above.max(0.0);
                    s[0] = s[0].max(below).max(above);
                }
                *out = f;
                s[1] += v[i].dot(&f);
                s[2] += f.norm_squared();
                s[3] += v[i].norm_squared();
            }
            s
        })
        .collect();
    partial.iter().fold([0.0; 4], |t, s| {
        [t[0].max(s[0]), t[1] + s[1], t[2] + s[2], t[3] + s[3]]
    })
}

/// Packs `spec.count` balls (see the module comment). Errors on invalid input
/// and when no overlap-free packing was reached: jammed, or `MAX_ITERATIONS`.
pub fn compacted_random<const D: usize>(spec: &PackingSpec<D>) -> Result<RandomPacking<D>> {
    let omega = unit_ball::<D>()?;
    validate(spec)?;
    let n = spec.count;
    let (lo, hi) = (spec.lo, spec.hi);
    let size = hi - lo;
    let volume = size.product();
    let ball = |r: f64| omega * r.powi(D as i32);

    let mut rng = Rng::new(spec.seed);
    let [rmin, rmax] = spec.radius;
    let raw: Vec<f64> = (0..n).map(|_| rng.range(rmin, rmax)).collect();
    let raw_volume: f64 = raw.iter().map(|&r| ball(r)).sum();
    let scale = (spec.solid_fraction * volume / raw_volume).powf(1.0 / D as f64);
    let r_max = rmax * scale;
    if 2.0 * r_max > size.min() {
        return Err(bad(format!(
            "radius: the largest ball, radius {r_max:.3e} once scaled to the \
             solid_fraction, does not fit in the box"
        )));
    }
    let radii: Vec<f64> = raw.iter().map(|r| r * scale).collect();
    let x: Vec<SVector<f64, D>> = radii
        .iter()
        .map(|&r| SVector::from_fn(|k, _| lo[k] + r + (size[k] - 2.0 * r) * rng.uniform()))
        .collect();

    let skin = SKIN * r_max;
    let grid = Grid::new(lo, size, 2.0 * r_max + skin, n);
    // Relabel the balls in cell order, so that neighbours are near in memory
    // (a random relabelling: the statistics do not change).
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by_key(|&i| grid.index(&grid.coords(&x[i])));
    let mut x: Vec<_> = order.iter().map(|&i| x[i]).collect();
    let radii: Vec<f64> = order.iter().map(|&i| radii[i]).collect();
    let r_mean = radii.iter().sum::<f64>() / n as f64;
    let tol = spec.overlap_tol * r_mean;

    let mut nb = neighbours(&grid, &x, &radii, skin);
    let mut x_built = x.clone();
    let mut moved = 0.0f64;
    let mut v = vec![SVector::<f64, D>::zeros(); n];
    let mut force = v.clone();
    let (mut dt, mut alpha, mut downhill) = (DT_START, ALPHA_START, 0usize);
    let mut window_worst = f64::INFINITY;
    let (mut worst, mut iterations) = (f64::INFINITY, 0);
    for iteration in 0..MAX_ITERATIONS {
        iterations = iteration + 1;
        // A pair missing from the lists was more than `skin` apart, and each
        // of its balls has moved at most `moved` since.
        if 2.0 * moved >= skin {
            nb = neighbours(&grid, &x, &radii, skin);
            x_built.clone_from(&x);
        }
        let [w, power, f2, v2] = forces(&x, &radii, &v, &nb, &lo, &hi, &mut force);
        worst = w;
        if worst <= tol {
            return Ok(RandomPacking {
                centers: x,
                solid_fraction: radii.iter().map(|&r| ball(r)).sum::<f64>() / volume,
                radii,
                max_overlap: worst / r_mean,
                iterations: iteration,
            });
        }
        if iteration % STALL_WINDOW == 0 {
            if iteration > 0 && worst > 0.95 * window_worst {
                break;
            }
            window_worst = worst;
        }
        // FIRE: while moving downhill (v.F > 0), steer v towards F and speed
        // up; on going uphill, stop dead and shorten the step.
        let (keep, steer) = if power > 0.0 {
            downhill += 1;
            let steer = if f2 > 0.0 {
                alpha * (v2 / f2).sqrt()
            } else {
                0.0
            };
            let keep = 1.0 - alpha;
            if downhill > 5 {
                dt = (dt * 1.1).min(DT_MAX);
                alpha *= 0.99;
            }
            (keep, steer)
        } else {
            (downhill, dt, alpha) = (0, 0.5 * dt, ALPHA_START);
            (0.0, 0.0)
        };
        // Semi-implicit Euler step; returns how far balls went since the
        // lists were built (max is exact, so the order does not matter).
        moved = x
            .par_chunks_mut(CHUNK)
            .zip(v.par_chunks_mut(CHUNK))
            .enumerate()
            .map(|(chunk, (xs, vs))| {
                let mut m = 0.0f64;
                for (k, (xi, vi)) in xs.iter_mut().zip(vs.iter_mut()).enumerate() {
                    let i = chunk * CHUNK + k;
                    *vi = keep * *vi + (steer + dt) * force[i];
                    *xi += dt * *vi;
                    m = m.max((*xi - x_built[i]).norm_squared());
                }
                m
            })
            .reduce(|| 0.0, f64::max)
            .sqrt();
    }
    Err(bad(format!(
        "solid_fraction {} not reached: after {iterations} iterations (limit \
         {MAX_ITERATIONS}) the balls at that fraction still overlap by {:.2e} \
         mean radii > overlap_tol {} (jammed: lower the fraction, or use more balls)",
        spec.solid_fraction,
        worst / r_mean,
        spec.overlap_tol
    )))
}
