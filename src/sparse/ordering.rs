//! Fill-reducing ordering for the sparse Cholesky factorization of the face
//! system: nested dissection by coordinate bisection (George, "Nested
//! dissection of a regular finite element mesh", SIAM J. Numer. Anal. 10,
//! 1973; the geometric variant as in Gilbert, Miller and Teng, "Geometric
//! mesh partitioning", SIAM J. Sci. Comput. 19, 1998).
//!
//! The unknowns are split at the median coordinate along the longest extent
//! of their bounding box; the separator is the smaller of the two one-sided
//! boundaries (the unknowns of one half coupled to the other half). On a
//! structured grid that is exactly the line (plane) of faces on the cut, the
//! smallest separator there is; a one-sided boundary taken blindly can be
//! three times larger (it then holds the faces of the cells next to the cut as
//! well). Each half is ordered recursively and the separator goes last.

use super::csr::Col;
use crate::tensor::Vec3;
use std::sync::atomic::{AtomicU32, Ordering::Relaxed};

/// Subsets of at most this many unknowns are not dissected further.
const LEAF: usize = 64;
/// Halves of at least this many unknowns are ordered in parallel.
const PARALLEL_MIN: usize = 20_000;

/// Elimination order (position -> unknown) of the symmetric pattern
/// `ptr`/`idx` (full storage; the diagonal may be present), whose unknown `i`
/// sits at `coords[i]`.
pub fn nested_dissection(ptr: &[usize], idx: &[Col], coords: &[Vec3]) -> Vec<usize> {
    let n = coords.len();
    assert_eq!(ptr.len(), n + 1, "pattern and coordinates disagree");
    let mut order: Vec<usize> = (0..n).collect();
    let dissection = Dissection {
        ptr,
        idx,
        coords,
        label: (0..n).map(|_| AtomicU32::new(0)).collect(),
        next_label: AtomicU32::new(1),
    };
    dissection.order(&mut order);
    order
}

struct Dissection<'a> {
    ptr: &'a [usize],
    idx: &'a [Col],
    coords: &'a [Vec3],
    /// The half an unknown was last put in (labels are never reused, so a
    /// neighbour outside the current subset never matches). Halves ordered in
    /// parallel touch disjoint unknowns; the atomics only make that safe, and
    /// the order does not depend on which thread drew which label.
    label: Vec<AtomicU32>,
    next_label: AtomicU32,
}

impl Dissection<'_> {
    /// Orders `set` in place: first half, second half, separator.
    fn order(&self, set: &mut [usize]) {
        let m = set.len();
        if m <= LEAF {
            set.sort_unstable();
            return;
        }
        let axis = self.longest_axis(set);
        let x = |v: usize| self.coords[v][axis];
        // Split by value at the median so that unknowns with equal
        // coordinates (a grid line of faces) stay on one side.
        set.select_nth_unstable_by(m / 2, |&a, &b| x(a).total_cmp(&x(b)));
        let pivot = x(set[m / 2]);
        let mut n_low = partition(set, |v| x(v) < pivot);
        if n_low == 0 {
            n_low = m / 2; // all equal along the axis: split by position
        }
        let (low, high) = (self.fresh_label(), self.fresh_label());
        for (k, &v) in set.iter().enumerate() {
            self.label[v].store(if k < n_low { low } else { high }, Relaxed);
        }
        let touches = |v: usize, other: u32| {
            self.idx[self.ptr[v]..self.ptr[v + 1]]
                .iter()
                .any(|&u| self.label[u as usize].load(Relaxed) == other)
        };
        // Per unknown: does it touch the other half? (its one-sided boundary)
        let boundary: Vec<bool> = set
            .iter()
            .enumerate()
            .map(|(k, &v)| touches(v, if k < n_low { high } else { low }))
            .collect();
        let low_boundary = boundary[..n_low].iter().filter(|&&b| b).count();
        let high_boundary = boundary[n_low..].iter().filter(|&&b| b).count();
        // Separator from the low side (its unknowns touching the high side)
        // or from the high side, whichever is smaller.
        let from_low = low_boundary <= high_boundary;
        let in_separator = |k: usize| boundary[k] && (k < n_low) == from_low;
        let mut arranged = Vec::with_capacity(m);
        let mut separator = Vec::with_capacity(low_boundary.min(high_boundary));
        let mut first_len = 0;
        for (k, &v) in set.iter().enumerate() {
            if in_separator(k) {
                separator.push(v);
            } else {
                arranged.push(v);
                if k < n_low {
                    first_len += 1;
                }
            }
        }
        let rest = arranged.len();
        separator.sort_unstable();
        arranged.extend(separator);
        set.copy_from_slice(&arranged);
        let (halves, _) = set.split_at_mut(rest);
        let (first, second) = halves.split_at_mut(first_len);
        if first.len().min(second.len()) >= PARALLEL_MIN {
            rayon::join(|| self.order(first), || self.order(second));
        } else {
            self.order(first);
            self.order(second);
        }
    }

    fn fresh_label(&self) -> u32 {
        self.next_label.fetch_add(1, Relaxed) + 1
    }

    fn longest_axis(&self, set: &[usize]) -> usize {
        let mut lo = Vec3::repeat(f64::INFINITY);
        let mut hi = Vec3::repeat(f64::NEG_INFINITY);
        for &v in set {
            lo = lo.inf(&self.coords[v]);
            hi = hi.sup(&self.coords[v]);
        }
        let ext = hi - lo;
        (0..3).fold(0, |a, k| if ext[k] > ext[a] { k } else { a })
    }
}

/// Moves the elements satisfying `low` to the front; returns their count.
fn partition(set: &mut [usize], low: impl Fn(usize) -> bool) -> usize {
    let mut n_low = 0;
    for k in 0..set.len() {
        if low(set[k]) {
            set.swap(n_low, k);
            n_low += 1;
        }
    }
    n_low
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Pattern of the 5-point stencil on an nx x ny grid of points.
    fn grid(nx: usize, ny: usize) -> (Vec<usize>, Vec<Col>, Vec<Vec3>) {
        let id = |i: usize, j: usize| i + nx * j;
        let (mut ptr, mut idx, mut coords) = (vec![0], Vec::new(), Vec::new());
        for j in 0..ny {
            for i in 0..nx {
                let mut row = vec![id(i, j)];
                if i > 0 {
                    row.push(id(i - 1, j));
                }
                if i + 1 < nx {
                    row.push(id(i + 1, j));
                }
                if j > 0 {
                    row.push(id(i, j - 1));
                }
                if j + 1 < ny {
                    row.push(id(i, j + 1));
                }
                row.sort_unstable();
                idx.extend(row.iter().map(|&c| c as Col));
                ptr.push(idx.len());
                coords.push(Vec3::new(i as f64, j as f64, 0.0));
            }
        }
        (ptr, idx, coords)
    }

    #[test]
    fn order_is_a_permutation_with_the_top_separator_last() {
        let (nx, ny) = (101, 40);
        let (ptr, idx, coords) = grid(nx, ny);
        let order = nested_dissection(&ptr, &idx, &coords);
        let mut seen = vec![false; nx * ny];
        for &v in &order {
            assert!(!seen[v], "unknown {v} twice");
            seen[v] = true;
        }
        assert!(seen.iter().all(|&s| s));
        // The first cut is across the long (x) axis at the median x = 50:
        // the last ny unknowns are exactly one grid line next to it (both
        // one-sided boundaries are a column of ny here).
        let top = &order[order.len() - ny..];
        let cut = coords[top[0]].x;
        assert!(cut == 49.0 || cut == 50.0, "{cut}");
        assert!(top.iter().all(|&v| coords[v].x == cut), "{top:?}");
        // Nothing eliminated before the separator couples the two halves.
        let before = &order[..order.len() - ny];
        for &v in before {
            for &u in &idx[ptr[v]..ptr[v + 1]] {
                let u = u as usize;
                if !top.contains(&u) {
                    assert_eq!(coords[u].x < cut, coords[v].x < cut, "{v} - {u}");
                }
            }
        }
    }

    /// The halves are ordered in parallel; the order is the same on one thread.
    #[test]
    fn order_does_not_depend_on_the_thread_count() {
        let (ptr, idx, coords) = grid(300, 300);
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let serial = one.install(|| nested_dissection(&ptr, &idx, &coords));
        let four = rayon::ThreadPoolBuilder::new()
            .num_threads(4)
            .build()
            .unwrap();
        assert_eq!(
            serial,
            four.install(|| nested_dissection(&ptr, &idx, &coords))
        );
    }
}
