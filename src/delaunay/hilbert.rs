//! Insertion order for incremental Delaunay: a biased randomized insertion
//! order (BRIO, Amenta, Choi & Rote 2003) whose rounds are each sorted along a
//! 3D Hilbert curve, so that consecutive points are close (short walks) while
//! the rounds keep the expected cost of random insertion.

/// Hilbert index of a point with `BITS` bits per axis, by Skilling's
/// transpose algorithm (J. Skilling, "Programming the Hilbert curve", 2004).
fn hilbert_key(mut x: [u32; 3]) -> u64 {
    const BITS: u32 = 21;
    let m = 1u32 << (BITS - 1);
    // Inverse undo of the excess work.
    let mut q = m;
    while q > 1 {
        let p = q - 1;
        for i in 0..3 {
            if x[i] & q != 0 {
                x[0] ^= p;
            } else {
                let t = (x[0] ^ x[i]) & p;
                x[0] ^= t;
                x[i] ^= t;
            }
        }
        q >>= 1;
    }
    // Gray encode.
    for i in 1..3 {
        x[i] ^= x[i - 1];
    }
    let mut t = 0;
    let mut q = m;
    while q > 1 {
        if x[2] & q != 0 {
            t ^= q - 1;
        }
        q >>= 1;
    }
    for v in &mut x {
        *v ^= t;
    }
    // Interleave the transposed bits, most significant first.
    let mut key = 0u64;
    for b in (0..BITS).rev() {
        for v in &x {
            key = (key << 1) | u64::from((v >> b) & 1);
        }
    }
    key
}

/// BRIO order of `points`: shuffled, split into rounds of doubling size (the
/// last round is half of all points), each round sorted by Hilbert index.
pub fn brio_order(points: &[[f64; 3]]) -> Vec<u32> {
    let n = points.len();
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in points {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let ext = (0..3).map(|k| hi[k] - lo[k]).fold(0.0, f64::max);
    let scale = if ext > 0.0 {
        ((1u32 << 21) - 1) as f64 / ext
    } else {
        0.0
    };
    let keys: Vec<u64> = points
        .iter()
        .map(|p| hilbert_key([0, 1, 2].map(|k| ((p[k] - lo[k]) * scale) as u32)))
        .collect();
    let mut order: Vec<u32> = (0..n as u32).collect();
    // A fixed seed: the order, and so the run, is reproducible.
    crate::rng::Rng::new(0).shuffle(&mut order);
    let mut end = n;
    while end > 0 {
        let start = if end > 64 { end / 2 } else { 0 };
        order[start..end].sort_unstable_by_key(|&i| keys[i as usize]);
        end = start;
    }
    order
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hilbert_curve_steps_between_adjacent_cells() {
        // On a 2^2 per axis sub-grid (the top two bits), consecutive Hilbert
        // indices must be face neighbours: the defining property of the curve.
        let mut cells: Vec<(u64, [u32; 3])> = Vec::new();
        for i in 0..4u32 {
            for j in 0..4u32 {
                for k in 0..4u32 {
                    let s = 1 << 19;
                    cells.push((hilbert_key([i * s, j * s, k * s]), [i, j, k]));
                }
            }
        }
        cells.sort();
        for w in cells.windows(2) {
            let d: u32 = (0..3).map(|k| w[0].1[k].abs_diff(w[1].1[k])).sum();
            assert_eq!(d, 1, "{:?} -> {:?}", w[0].1, w[1].1);
        }
    }
}
