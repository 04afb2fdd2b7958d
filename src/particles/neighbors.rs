//! Candidate contact pairs (Verlet list): all pairs closer than
//! r_i + r_j + skin. Size-ratio robust: particles are binned by radius into
//! levels (radius doubling from the smallest), each level has its own cell
//! grid sized for its largest particle, and each particle queries only the
//! levels at or below its own, over the cells its reach covers. Fines then
//! search 27 small cells, and only the few coarse particles search wide.
//! The output is sorted, so it does not depend on the thread count.

use super::vec3::V3;
use rayon::prelude::*;

struct Level {
    lo: V3,
    h: f64,
    dims: [usize; 3],
    start: Vec<u32>,
    items: Vec<u32>,
    rmax: f64,
}

impl Level {
    fn cell_of(&self, x: V3) -> [i64; 3] {
        std::array::from_fn(|k| ((x[k] - self.lo[k]) / self.h).floor() as i64)
    }
}

fn build_level(x: &[V3], r: &[f64], members: &[u32], skin: f64, n_total: usize) -> Level {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    let mut rmax: f64 = 0.0;
    for &i in members {
        let p = x[i as usize];
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
        rmax = rmax.max(r[i as usize]);
    }
    // Cells at least one largest-pair reach wide; coarser if the grid would
    // be much larger than the particle count (a particle far away).
    let mut h = (2.0 * rmax + skin).max(f64::MIN_POSITIVE);
    let dims = loop {
        let d: [usize; 3] = std::array::from_fn(|k| ((hi[k] - lo[k]) / h).floor() as usize + 1);
        if (d[0] as f64) * (d[1] as f64) * (d[2] as f64) <= (4 * n_total + 4096) as f64 {
            break d;
        }
        h *= 2.0;
    };
    let ncell = dims[0] * dims[1] * dims[2];
    let mut count = vec![0u32; ncell + 1];
    let cell = |p: V3| -> usize {
        let c: [usize; 3] =
            std::array::from_fn(|k| (((p[k] - lo[k]) / h).floor() as usize).min(dims[k] - 1));
        c[0] + dims[0] * (c[1] + dims[1] * c[2])
    };
    for &i in members {
        count[cell(x[i as usize]) + 1] += 1;
    }
    for c in 0..ncell {
        count[c + 1] += count[c];
    }
    let mut fill = count.clone();
    let mut items = vec![0u32; members.len()];
    for &i in members {
        let c = cell(x[i as usize]);
        items[fill[c] as usize] = i;
        fill[c] += 1;
    }
    Level {
        lo,
        h,
        dims,
        start: count,
        items,
        rmax,
    }
}

/// All pairs (i, j), i < j, with |x_i - x_j| < r_i + r_j + skin, sorted.
pub fn candidate_pairs(x: &[V3], r: &[f64], skin: f64) -> Vec<(u32, u32)> {
    let n = x.len();
    if n < 2 {
        return Vec::new();
    }
    let rmin = r.iter().copied().fold(f64::INFINITY, f64::min);
    let level_of = |ri: f64| ((ri / rmin).log2().floor().max(0.0) as usize).min(8);
    let nlev = r.iter().map(|&ri| level_of(ri)).max().unwrap_or(0) + 1;
    let mut members: Vec<Vec<u32>> = vec![Vec::new(); nlev];
    for i in 0..n {
        members[level_of(r[i])].push(i as u32);
    }
    let levels: Vec<Option<Level>> = members
        .iter()
        .map(|m| (!m.is_empty()).then(|| build_level(x, r, m, skin, n)))
        .collect();
    let mut pairs: Vec<(u32, u32)> = (0..n)
        .into_par_iter()
        .fold(Vec::new, |mut out, i| {
            let li = level_of(r[i]);
            let xi = x[i];
            for (lj, lev) in levels.iter().enumerate().take(li + 1) {
                let Some(lev) = lev else { continue };
                let reach = r[i] + lev.rmax + skin;
                let a = lev.cell_of([xi[0] - reach, xi[1] - reach, xi[2] - reach]);
                let b = lev.cell_of([xi[0] + reach, xi[1] + reach, xi[2] + reach]);
                let clamp = |v: i64, k: usize| v.clamp(0, lev.dims[k] as i64 - 1) as usize;
                if (0..3).any(|k| b[k] < 0 || a[k] >= lev.dims[k] as i64) {
                    continue;
                }
                for cz in clamp(a[2], 2)..=clamp(b[2], 2) {
                    for cy in clamp(a[1], 1)..=clamp(b[1], 1) {
                        let row = lev.dims[0] * (cy + lev.dims[1] * cz);
                        let s = lev.start[row + clamp(a[0], 0)] as usize;
                        let e = lev.start[row + clamp(b[0], 0) + 1] as usize;
                        for &j in &lev.items[s..e] {
                            let j = j as usize;
                            if lj == li && j <= i {
                                continue;
                            }
                            let d = [x[j][0] - xi[0], x[j][1] - xi[1], x[j][2] - xi[2]];
                            let cut = r[i] + r[j] + skin;
                            if d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < cut * cut {
                                out.push(((i.min(j)) as u32, (i.max(j)) as u32));
                            }
                        }
                    }
                }
            }
            out
        })
        .reduce(Vec::new, |mut a, mut b| {
            a.append(&mut b);
            a
        });
    pairs.par_sort_unstable();
    pairs
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_brute_force_with_a_size_ratio_of_ten() {
        let mut rng = crate::rng::Rng::new(5);
        let mut u = || rng.uniform();
        let n = 600;
        let x: Vec<V3> = (0..n).map(|_| [u(), u(), u() * 2.0]).collect();
        let r: Vec<f64> = (0..n)
            .map(|i| {
                if i % 10 == 0 {
                    0.05 + 0.01 * u()
                } else {
                    0.005 + 0.005 * u()
                }
            })
            .collect();
        let skin = 0.002;
        let got = candidate_pairs(&x, &r, skin);
        let mut want = Vec::new();
        for i in 0..n {
            for j in i + 1..n {
                let d2: f64 = (0..3).map(|k| (x[i][k] - x[j][k]).powi(2)).sum();
                if d2 < (r[i] + r[j] + skin).powi(2) {
                    want.push((i as u32, j as u32));
                }
            }
        }
        assert_eq!(got, want);
    }
}
