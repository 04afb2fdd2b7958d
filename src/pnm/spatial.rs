//! A uniform bucket grid over the network points, to find the balls near a
//! pore (its emptiness check, \[N10]).

use nalgebra::SVector;

/// Points bucketed in a uniform grid of about two points per bucket.
pub struct BallGrid<'a, const D: usize> {
    x: &'a [SVector<f64, D>],
    lo: SVector<f64, D>,
    h: f64,
    n: [usize; 3],
    /// Bucket b holds the points order[start[b]..start[b + 1]].
    start: Vec<u32>,
    order: Vec<u32>,
}

impl<'a, const D: usize> BallGrid<'a, D> {
    pub fn new(x: &'a [SVector<f64, D>]) -> Self {
        let mut lo = SVector::<f64, D>::repeat(f64::INFINITY);
        let mut hi = SVector::<f64, D>::repeat(f64::NEG_INFINITY);
        for p in x {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
        let ext = hi - lo;
        let vol: f64 = ext.iter().map(|e| e.max(f64::MIN_POSITIVE)).product();
        let mut h = (2.0 * vol / x.len().max(1) as f64).powf(1.0 / D as f64);
        // Never more buckets than ~4 per point, whatever the aspect ratio.
        let count = |h: f64| -> f64 { ext.iter().map(|e| (e / h).floor() + 1.0).product() };
        while count(h) > 4.0 * x.len() as f64 + 8.0 {
            h *= 1.5;
        }
        let mut n = [1usize; 3];
        for k in 0..D {
            n[k] = (ext[k] / h).floor() as usize + 1;
        }
        let bucket_of = |p: &SVector<f64, D>| -> usize {
            let mut b = 0;
            for k in (0..D).rev() {
                let i = (((p[k] - lo[k]) / h) as usize).min(n[k] - 1);
                b = b * n[k] + i;
            }
            b
        };
        let nb = n[..D].iter().product::<usize>();
        let mut start = vec![0u32; nb + 1];
        let buckets: Vec<usize> = x.iter().map(bucket_of).collect();
        for &b in &buckets {
            start[b + 1] += 1;
        }
        for b in 0..nb {
            start[b + 1] += start[b];
        }
        let mut fill = start.clone();
        let mut order = vec![0u32; x.len()];
        for (i, &b) in buckets.iter().enumerate() {
            order[fill[b] as usize] = i as u32;
            fill[b] += 1;
        }
        BallGrid {
            x,
            lo,
            h,
            n,
            start,
            order,
        }
    }

    /// Calls `f(i)` for every point within distance `reach` of `c` (and
    /// possibly a few more: the buckets overlapping the box around `c`).
    pub fn near(&self, c: &SVector<f64, D>, reach: f64, mut f: impl FnMut(usize)) {
        let mut a = [0usize; 3];
        let mut b = [0usize; 3];
        for k in 0..D {
            let lo = ((c[k] - reach - self.lo[k]) / self.h).floor();
            let hi = ((c[k] + reach - self.lo[k]) / self.h).floor();
            if hi < 0.0 || lo >= self.n[k] as f64 || !(lo <= hi) {
                return;
            }
            a[k] = lo.max(0.0) as usize;
            b[k] = (hi as usize).min(self.n[k] - 1);
        }
        let (kz0, kz1) = if D == 3 { (a[2], b[2]) } else { (0, 0) };
        for kz in kz0..=kz1 {
            for j in a[1]..=b[1] {
                for i in a[0]..=b[0] {
                    let bucket = i + self.n[0] * (j + self.n[1] * kz);
                    let (s, e) = (self.start[bucket], self.start[bucket + 1]);
                    for &p in &self.order[s as usize..e as usize] {
                        if (self.x[p as usize] - c).norm() <= reach {
                            f(p as usize);
                        }
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn finds_exactly_the_points_within_reach() {
        // Quasi-random points (the additive R3 sequence), in a flat box.
        let a = [
            0.819_172_513_396_164_4,
            0.671_043_606_703_789_2,
            0.549_700_477_901_970_4,
        ];
        let pt = |i: usize| {
            let f = |k: usize| (0.5 + a[k] * i as f64).fract();
            Vector3::new(f(0), 3.0 * f(1), 0.1 * f(2))
        };
        let x: Vec<Vector3<f64>> = (0..500).map(pt).collect();
        let g = BallGrid::new(&x);
        for q in 0..50 {
            let c = pt(1000 + 37 * q);
            let reach = 0.05 + 0.3 * (q as f64 / 50.0);
            let mut got = Vec::new();
            g.near(&c, reach, |i| got.push(i));
            got.sort_unstable();
            let want: Vec<usize> = (0..x.len())
                .filter(|&i| (x[i] - c).norm() <= reach)
                .collect();
            assert_eq!(got, want);
        }
    }
}
