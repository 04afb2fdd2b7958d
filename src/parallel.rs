//! Parallel loops whose results do not depend on the thread count: per-row
//! mutable views of flat arrays, and sums over fixed chunks added in order.

use rayon::prelude::*;

/// Splits `data` into the rows `off[r]..off[r + 1]` (`off` ascending, starting
/// at 0 and ending at `data.len()`), for a parallel loop over rows.
pub fn split_rows<'a, T>(data: &'a mut [T], off: &[usize]) -> Vec<&'a mut [T]> {
    let mut rows = Vec::with_capacity(off.len().saturating_sub(1));
    let mut rest = data;
    for w in off.windows(2) {
        let (row, tail) = std::mem::take(&mut rest).split_at_mut(w[1] - w[0]);
        rows.push(row);
        rest = tail;
    }
    rows
}

/// Chunk length of `sum_fixed` (and of loops that fuse a sum into an update
/// with the same rounding, `chunked_sum`).
pub const CHUNK: usize = 8192;

/// sum over the fixed chunks of `CHUNK` elements of `f(chunk index, the
/// chunk of data)`, chunks in parallel and their sums added in order: for an
/// `f` that sums its chunk in index order, the same rounding as `sum_fixed`,
/// while `f` also updates the chunk (one pass instead of two).
pub fn chunked_sum<T: Send>(data: &mut [T], f: impl Fn(usize, &mut [T]) -> f64 + Sync) -> f64 {
    let parts: Vec<f64> = data
        .par_chunks_mut(CHUNK)
        .enumerate()
        .map(|(b, chunk)| f(b, chunk))
        .collect();
    parts.iter().sum()
}

/// sum_i f(i) for i < n: chunks of fixed length summed in parallel, then the
/// chunk sums in order, so the rounding is the same for any thread count.
pub fn sum_fixed(n: usize, f: impl Fn(usize) -> f64 + Sync) -> f64 {
    let parts: Vec<f64> = (0..n.div_ceil(CHUNK))
        .into_par_iter()
        .map(|b| (b * CHUNK..((b + 1) * CHUNK).min(n)).map(&f).sum())
        .collect();
    parts.iter().sum()
}

/// a . b with `sum_fixed`.
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    sum_fixed(a.len(), |i| a[i] * b[i])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_and_sums() {
        let mut v: Vec<usize> = (0..10).collect();
        let rows = split_rows(&mut v, &[0, 3, 3, 10]);
        assert_eq!(rows.len(), 3);
        assert_eq!(rows[0], &[0, 1, 2]);
        assert!(rows[1].is_empty());
        assert_eq!(rows[2].len(), 7);
        let n = 100_003;
        let s = sum_fixed(n, |i| i as f64);
        assert_eq!(s, (n * (n - 1) / 2) as f64);
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let x: Vec<f64> = (0..n).map(|i| (i as f64).sin()).collect();
        let single = one.install(|| dot(&x, &x));
        assert_eq!(single.to_bits(), dot(&x, &x).to_bits());
    }
}
