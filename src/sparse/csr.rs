//! The crate's sparse matrix: compressed sparse rows with 32-bit column
//! indices, and the kernels the solvers share (products in a fixed
//! summation order, so results do not depend on the thread count).

use crate::parallel::split_rows;
use rayon::prelude::*;

/// Column index type of `Csr`: 32 bits, so that a matrix-vector product moves
/// 12 instead of 16 bytes per nonzero (these loops are memory-bound).
pub type Col = u32;

/// Matrix value types: f64, and f32 for the matrices of the V-cycle.
pub trait Value: Copy + Send + Sync + Into<f64> {}
impl Value for f64 {}
impl Value for f32 {}

/// sum_k v_k x[c_k - offset] in double precision, with four partial sums
/// (a fixed order, so still deterministic): a single running sum would make
/// every product wait for the previous addition.
#[inline]
pub(super) fn gather_dot<V: Value>(cols: &[Col], vals: &[V], x: &[f64], offset: usize) -> f64 {
    let mut acc = [0.0f64; 4];
    let (c4, v4) = (cols.chunks_exact(4), vals.chunks_exact(4));
    let (cr, vr) = (c4.remainder(), v4.remainder());
    for (c, v) in c4.zip(v4) {
        for t in 0..4 {
            acc[t] += v[t].into() * x[c[t] as usize - offset];
        }
    }
    let mut s = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    for (&c, &v) in cr.iter().zip(vr) {
        s += v.into() * x[c as usize - offset];
    }
    s
}

/// 2^-shift v, rounded to single precision (rows in parallel).
pub(super) fn single_values(val: &[f64], shift: i32) -> Vec<f32> {
    let s = 2f64.powi(-shift);
    val.par_iter()
        .with_min_len(4096)
        .map(|&v| (v * s) as f32)
        .collect()
}

/// Compressed sparse rows with sorted column indices.
#[derive(Debug, Clone)]
pub struct Csr<T = f64> {
    pub n_rows: usize,
    pub n_cols: usize,
    pub ptr: Vec<usize>,
    pub idx: Vec<Col>,
    pub val: Vec<T>,
}

impl<T: Value> Csr<T> {
    pub fn nnz(&self) -> usize {
        self.val.len()
    }
    pub(super) fn row(&self, i: usize) -> (&[Col], &[T]) {
        let (a, b) = (self.ptr[i], self.ptr[i + 1]);
        (&self.idx[a..b], &self.val[a..b])
    }
    /// (A x)_i with A's pattern and the values `val` (A's own or a filtered
    /// copy on the same pattern), summed in a fixed order in double precision.
    pub(super) fn row_times<V: Value>(&self, val: &[V], i: usize, x: &[f64]) -> f64 {
        let (a, b) = (self.ptr[i], self.ptr[i + 1]);
        gather_dot(&self.idx[a..b], &val[a..b], x, 0)
    }
    /// y_i = f(i, (A x)_i) for rows in parallel, A with values `val`.
    pub(super) fn rows_apply<V: Value>(
        &self,
        val: &[V],
        x: &[f64],
        y: &mut [f64],
        f: impl Fn(usize, f64, &mut f64) + Sync,
    ) {
        let rows = Rows {
            ptr: &self.ptr,
            idx: &self.idx,
            val,
        };
        rows.rows_apply(x, y, f);
    }
    /// y = A x, rows in parallel (each row summed in a fixed order).
    pub fn matvec(&self, x: &[f64], y: &mut [f64]) {
        self.rows_apply(&self.val, x, y, |_, ax, yi| *yi = ax);
    }
    /// r = b - A x.
    pub fn residual(&self, b: &[f64], x: &[f64], r: &mut [f64]) {
        self.rows_apply(&self.val, x, r, |i, ax, ri| *ri = b[i] - ax);
    }
    /// y += A x.
    pub fn matvec_add(&self, x: &[f64], y: &mut [f64]) {
        self.rows_apply(&self.val, x, y, |_, ax, yi| *yi += ax);
    }
}

impl Csr {
    /// The (2d+1)-point finite-difference Laplacian (Dirichlet) on a grid with
    /// `dims` points per axis, 1D to 3D: the standard AMG test matrix.
    pub fn laplacian(dims: &[usize]) -> Csr {
        let n: usize = dims.iter().product();
        let mut stride = vec![1usize; dims.len()];
        for a in 1..dims.len() {
            stride[a] = stride[a - 1] * dims[a - 1];
        }
        let mut ptr = Vec::with_capacity(n + 1);
        ptr.push(0);
        let mut idx = Vec::with_capacity((2 * dims.len() + 1) * n);
        let mut val = Vec::with_capacity((2 * dims.len() + 1) * n);
        for k in 0..n {
            let mut row = vec![(k, 2.0 * dims.len() as f64)];
            for (a, &s) in stride.iter().enumerate() {
                let coord = (k / s) % dims[a];
                if coord > 0 {
                    row.push((k - s, -1.0));
                }
                if coord + 1 < dims[a] {
                    row.push((k + s, -1.0));
                }
            }
            row.sort_by_key(|e| e.0);
            for (c, v) in row {
                idx.push(c as Col);
                val.push(v);
            }
            ptr.push(idx.len());
        }
        Csr {
            n_rows: n,
            n_cols: n,
            ptr,
            idx,
            val,
        }
    }

    pub fn diagonal(&self) -> Vec<f64> {
        self.diagonal_of(&self.val)
    }
    /// The power of two nearest the largest entry's magnitude (0 if none).
    pub(super) fn magnitude_shift(&self) -> i32 {
        let max = self.val.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        if max > 0.0 && max.is_finite() {
            max.log2().round() as i32
        } else {
            0
        }
    }
    /// The matrix 2^-shift A (an exact scaling) rounded to single precision,
    /// its pattern moved, not copied. With `magnitude_shift` the values lie
    /// near 1, far from f32's under- and overflow, whatever the units.
    pub(super) fn into_single(self, shift: i32) -> Csr<f32> {
        let val = single_values(&self.val, shift);
        Csr {
            n_rows: self.n_rows,
            n_cols: self.n_cols,
            ptr: self.ptr,
            idx: self.idx,
            val,
        }
    }
    /// `into_single` of a matrix that stays in double precision too.
    #[cfg(test)]
    pub(super) fn to_single(&self, shift: i32) -> Csr<f32> {
        Csr {
            n_rows: self.n_rows,
            n_cols: self.n_cols,
            ptr: self.ptr.clone(),
            idx: self.idx.clone(),
            val: single_values(&self.val, shift),
        }
    }
    /// Diagonal of the matrix with A's pattern and the values `val`.
    pub(super) fn diagonal_of(&self, val: &[f64]) -> Vec<f64> {
        (0..self.n_rows)
            .into_par_iter()
            .with_min_len(4096)
            .map(|i| {
                let (a, b) = (self.ptr[i], self.ptr[i + 1]);
                self.idx[a..b]
                    .iter()
                    .position(|&j| j as usize == i)
                    .map_or(0.0, |k| val[a + k])
            })
            .collect()
    }
    pub fn transpose(&self) -> Csr {
        let mut count = vec![0usize; self.n_cols + 1];
        for &j in &self.idx {
            count[j as usize + 1] += 1;
        }
        for j in 0..self.n_cols {
            count[j + 1] += count[j];
        }
        let ptr = count.clone();
        let mut next = count;
        let mut idx = vec![0; self.nnz()];
        let mut val = vec![0.0; self.nnz()];
        for i in 0..self.n_rows {
            let (c, v) = self.row(i);
            for (&j, &a) in c.iter().zip(v) {
                let j = j as usize;
                idx[next[j]] = i as Col;
                val[next[j]] = a;
                next[j] += 1;
            }
        }
        Csr {
            n_rows: self.n_cols,
            n_cols: self.n_rows,
            ptr,
            idx,
            val,
        }
    }
    /// C = A B (Gustavson), rows of C in parallel. Each row is summed in the
    /// order of A's row and B's rows, so C does not depend on the thread count;
    /// the dense accumulator is allocated once per chunk of rows (a few per
    /// thread), not per row. A symbolic pass counts each row first, so C is
    /// written once into its final arrays: growing per-chunk buffers and
    /// concatenating them had made the vertex level's R (A P) at 100^3 hexes
    /// (27M entries) take 1.09 s on one thread or two (page faults and
    /// copies), now 0.29-0.38 s; A P 0.52 -> 0.29 s.
    pub fn matmul(&self, b: &Csr) -> Csr {
        self.product(b, true)
    }
    /// `matmul` with each row's columns left in the order they first appear
    /// (not a proper `Csr`): for the intermediate A P of a Galerkin product,
    /// which only the next product reads. R (A P) sums each of its entries
    /// in the order of R's row whatever the order inside A P's rows, so it
    /// is the same bit for bit, and 9.3M entries are not sorted for nothing
    /// at 64^3 hexahedra.
    pub(super) fn matmul_unsorted(&self, b: &Csr) -> Csr {
        self.product(b, false)
    }
    fn product(&self, b: &Csr, sorted: bool) -> Csr {
        let chunks = (4 * rayon::current_num_threads()).max(1);
        let chunk = self.n_rows.div_ceil(chunks).max(1);
        // Symbolic pass: the length of every row of C.
        let mut len = vec![0usize; self.n_rows];
        len.par_chunks_mut(chunk)
            .enumerate()
            .for_each(|(ci, lens)| {
                let mut mark = vec![usize::MAX; b.n_cols];
                for (k, l) in lens.iter_mut().enumerate() {
                    let i = ci * chunk + k;
                    for &j in self.row(i).0 {
                        for &c in b.row(j as usize).0 {
                            if mark[c as usize] != i {
                                mark[c as usize] = i;
                                *l += 1;
                            }
                        }
                    }
                }
            });
        let mut ptr = Vec::with_capacity(self.n_rows + 1);
        ptr.push(0);
        for l in &len {
            ptr.push(ptr.last().unwrap() + l);
        }
        drop(len);
        let nnz = *ptr.last().unwrap();
        let mut idx: Vec<Col> = vec![0; nnz];
        let mut val = vec![0.0; nnz];
        // Numeric pass into the rows' places, chunk by chunk.
        let bounds: Vec<usize> = (0..=self.n_rows.div_ceil(chunk))
            .map(|ci| ptr[(ci * chunk).min(self.n_rows)])
            .collect();
        split_rows(&mut idx, &bounds)
            .into_par_iter()
            .zip(split_rows(&mut val, &bounds))
            .enumerate()
            .for_each(|(ci, (idx, val))| {
                let mut mark = vec![usize::MAX; b.n_cols];
                let mut acc = vec![0.0; b.n_cols];
                let rows = ci * chunk..((ci + 1) * chunk).min(self.n_rows);
                let base = ptr[rows.start];
                for i in rows {
                    let (s, e) = (ptr[i] - base, ptr[i + 1] - base);
                    let mut at = s;
                    let (ca, va) = self.row(i);
                    for (&k, &a) in ca.iter().zip(va) {
                        let (cb, vb) = b.row(k as usize);
                        for (&j, &bv) in cb.iter().zip(vb) {
                            let ju = j as usize;
                            if mark[ju] != i {
                                mark[ju] = i;
                                acc[ju] = 0.0;
                                idx[at] = j;
                                at += 1;
                            }
                            acc[ju] += a * bv;
                        }
                    }
                    if sorted {
                        idx[s..e].sort_unstable();
                    }
                    for (v, &j) in val[s..e].iter_mut().zip(&idx[s..e]) {
                        *v = acc[j as usize];
                    }
                }
            });
        Csr {
            n_rows: self.n_rows,
            n_cols: b.n_cols,
            ptr,
            idx,
            val,
        }
    }
}

/// A matrix in `Csr`'s layout with its pattern and values borrowed: a
/// level's single-precision matrix as the V-cycle reads it (`Level::matrix`),
/// or a `Csr`'s pattern with other values (`Csr::rows_apply`).
#[derive(Clone, Copy)]
pub(super) struct Rows<'a, V = f32> {
    pub(super) ptr: &'a [usize],
    pub(super) idx: &'a [Col],
    pub(super) val: &'a [V],
}

impl<'a> Rows<'a> {
    /// Values `val` on `pattern`, or on `fine`'s pattern if `None`.
    pub(super) fn new(
        pattern: &'a Option<(Vec<usize>, Vec<Col>)>,
        val: &'a [f32],
        fine: &'a Csr,
    ) -> Self {
        let (ptr, idx) = pattern
            .as_ref()
            .map_or((&fine.ptr[..], &fine.idx[..]), |(p, i)| (&p[..], &i[..]));
        Rows { ptr, idx, val }
    }
}

impl<'a, V: Value> Rows<'a, V> {
    pub(super) fn n_rows(&self) -> usize {
        self.ptr.len() - 1
    }
    pub(super) fn row(&self, i: usize) -> (&'a [Col], &'a [V]) {
        let (a, b) = (self.ptr[i], self.ptr[i + 1]);
        (&self.idx[a..b], &self.val[a..b])
    }
    /// y_i = f(i, (A x)_i), rows in parallel (each summed in a fixed order).
    pub(super) fn rows_apply(
        &self,
        x: &[f64],
        y: &mut [f64],
        f: impl Fn(usize, f64, &mut f64) + Sync,
    ) {
        y.par_iter_mut()
            .enumerate()
            .with_min_len(4096)
            .for_each(|(i, yi)| {
                let (c, v) = self.row(i);
                f(i, gather_dot(c, v, x, 0), yi)
            });
    }
}

#[cfg(test)]
impl Csr<f32> {
    pub(super) fn rows(&self) -> Rows<'_> {
        Rows {
            ptr: &self.ptr,
            idx: &self.idx,
            val: &self.val,
        }
    }
}
