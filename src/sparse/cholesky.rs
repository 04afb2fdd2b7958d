//! Sparse Cholesky factorization LL^T of the SPD face system: faer's
//! supernodal factorization, ordered by our nested dissection
//! (`ordering`) where the unknowns' positions are known and by faer's AMD
//! otherwise. The symbolic part (ordering, elimination tree, supernodes) is
//! shared between factorizations of matrices with the same pattern.

use super::csr::Csr;
use super::ordering::nested_dissection;
use crate::error::{Error, Result};
use crate::tensor::Vec3;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::perm::PermRef;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, LltRef, SymbolicCholesky,
    SymmetricOrdering,
};
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par, Side};
use std::sync::Arc;

/// Factors with fewer entries are computed on one thread: faer's parallel
/// supernodal factorization was slower on them (2 cores: 512^2 quads 0.50-0.64
/// -> 0.35-0.36 s, 32^3 hexes 0.46-0.48 -> 0.36 s, 24^3 tets 0.67-0.92 ->
/// 0.56-0.59 s, 27-44M entries) and only even at 48^3 hexes.
const SEQUENTIAL_MAX_ENTRIES: usize = 64 << 20;

/// From this many unknowns on, the supernodal factorization is used whatever
/// faer's flop-ratio heuristic says: on 2D face systems ordered by nested
/// dissection the heuristic picks the simplicial one, which was 2x slower
/// (FVCA5 on 131k triangles: numeric 0.19-0.20 s against 0.10 s, symbolic
/// 0.072 against 0.034 s; 32k triangles 0.028 against 0.022 s). Below ~12k
/// unknowns the simplicial one was as fast or faster (docs/solvers.md).
const SUPERNODAL_MIN_UNKNOWNS: usize = 16_384;

/// Symbolic factorization, shared by the factorizations of one pattern.
pub type Symbolic = Arc<SymbolicCholesky<usize>>;

/// The numeric factor of one matrix.
pub struct Cholesky {
    symbolic: Symbolic,
    values: Vec<f64>,
}

/// The pattern of `a` with faer's index type (its CSR arrays are the CSC
/// arrays of the symmetric matrix).
fn faer_indices(a: &Csr) -> Vec<usize> {
    a.idx.iter().map(|&j| j as usize).collect()
}

/// Symbolic factorization of the pattern of `a`; nested dissection on
/// `coords` (one point per unknown) if given, else AMD.
pub fn analyse(a: &Csr, coords: Option<&[Vec3]>) -> Result<Symbolic> {
    let idx = faer_indices(a);
    let pattern = SymbolicSparseColMatRef::new_checked(a.n_rows, a.n_cols, &a.ptr, None, &idx);
    // Elimination order (position -> unknown) and its inverse.
    let order = coords.map(|coords| {
        let fwd = nested_dissection(&a.ptr, &a.idx, coords);
        let mut inv = vec![0; fwd.len()];
        for (k, &v) in fwd.iter().enumerate() {
            inv[v] = k;
        }
        (fwd, inv)
    });
    let ordering = match &order {
        Some((fwd, inv)) => SymmetricOrdering::Custom(PermRef::new_checked(fwd, inv, fwd.len())),
        None => SymmetricOrdering::Amd,
    };
    let params = CholeskySymbolicParams {
        supernodal_flop_ratio_threshold: if a.n_rows >= SUPERNODAL_MIN_UNKNOWNS {
            SupernodalThreshold::FORCE_SUPERNODAL
        } else {
            SupernodalThreshold::AUTO
        },
        ..Default::default()
    };
    let symbolic = factorize_symbolic_cholesky(pattern, Side::Lower, ordering, params)
        .map_err(|e| Error::Solver(format!("symbolic Cholesky failed: {e:?}")))?;
    Ok(Arc::new(symbolic))
}

impl Cholesky {
    /// Numeric factorization of `a` (pattern of `symbolic`).
    pub fn factorize(symbolic: Symbolic, a: &Csr) -> Result<Cholesky> {
        let idx = faer_indices(a);
        let pattern = SymbolicSparseColMatRef::new_checked(a.n_rows, a.n_cols, &a.ptr, None, &idx);
        let matrix = SparseColMatRef::new(pattern, &a.val);
        let mut values = vec![0.0; symbolic.len_val()];
        let par = if symbolic.len_val() < SEQUENTIAL_MAX_ENTRIES {
            Par::Seq
        } else {
            faer::get_global_parallelism()
        };
        let mut mem = MemBuffer::try_new(
            symbolic.factorize_numeric_llt_scratch::<f64>(par, Default::default()),
        )
        .map_err(|_| Error::Solver("out of memory for the Cholesky workspace".into()))?;
        symbolic
            .factorize_numeric_llt(
                &mut values,
                matrix,
                Side::Lower,
                Default::default(),
                par,
                MemStack::new(&mut mem),
                Default::default(),
            )
            .map_err(|e| {
                Error::Solver(format!(
                    "Cholesky of the hybridized system failed ({e:?}): not SPD"
                ))
            })?;
        Ok(Cholesky { symbolic, values })
    }

    pub fn symbolic(&self) -> &Symbolic {
        &self.symbolic
    }

    /// x = A^-1 b.
    pub fn solve(&self, b: &[f64]) -> Vec<f64> {
        let mut x = b.to_vec();
        let par = faer::get_global_parallelism();
        let mut mem = MemBuffer::new(self.symbolic.solve_in_place_scratch::<f64>(1, par));
        let n = x.len();
        LltRef::new(&self.symbolic, &self.values).solve_in_place_with_conj(
            Conj::No,
            MatMut::from_column_major_slice_mut(&mut x, n, 1),
            par,
            MemStack::new(&mut mem),
        );
        x
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ||b - A x|| / ||b||.
    fn relative_residual(a: &Csr, b: &[f64], x: &[f64]) -> f64 {
        let mut r = vec![0.0; a.n_rows];
        a.residual(b, x, &mut r);
        r.iter().map(|v| v * v).sum::<f64>().sqrt() / b.iter().map(|v| v * v).sum::<f64>().sqrt()
    }

    /// On the 7-point Laplacian of a 20^3 grid, the factors ordered by nested
    /// dissection and by AMD both solve the system to round-off.
    #[test]
    fn both_orderings_solve_to_round_off() {
        let m = 20;
        let a = Csr::laplacian(&[m, m, m]);
        let coords: Vec<Vec3> = (0..a.n_rows)
            .map(|k| Vec3::new((k % m) as f64, ((k / m) % m) as f64, (k / (m * m)) as f64))
            .collect();
        let b: Vec<f64> = (0..a.n_rows)
            .map(|i| ((i * 7919) % 13) as f64 - 6.0)
            .collect();
        for coords in [Some(&coords[..]), None] {
            let symbolic = analyse(&a, coords).unwrap();
            let x = Cholesky::factorize(symbolic, &a).unwrap().solve(&b);
            let rel = relative_residual(&a, &b, &x);
            assert!(rel < 1e-14, "relative residual {rel:e}");
        }
    }

    /// From `SUPERNODAL_MIN_UNKNOWNS` on the supernodal factorization is
    /// used even where faer's heuristic would pick the simplicial one (a 2D
    /// grid ordered by nested dissection), and it solves to round-off.
    #[test]
    fn large_2d_systems_are_factorized_supernodally() {
        let m = 130;
        let a = Csr::laplacian(&[m, m]);
        assert!(a.n_rows >= SUPERNODAL_MIN_UNKNOWNS);
        let coords: Vec<Vec3> = (0..a.n_rows)
            .map(|k| Vec3::new((k % m) as f64, (k / m) as f64, 0.0))
            .collect();
        let symbolic = analyse(&a, Some(&coords)).unwrap();
        assert!(matches!(
            symbolic.raw(),
            faer::sparse::linalg::cholesky::SymbolicCholeskyRaw::Supernodal(_)
        ));
        let b: Vec<f64> = (0..a.n_rows)
            .map(|i| ((i * 31) % 17) as f64 - 8.0)
            .collect();
        let x = Cholesky::factorize(symbolic, &a).unwrap().solve(&b);
        let rel = relative_residual(&a, &b, &x);
        assert!(rel < 1e-14, "relative residual {rel:e}");
    }

    #[test]
    fn indefinite_matrix_is_refused() {
        let mut a = Csr::laplacian(&[5, 5]);
        a.val[0] = -4.0;
        let symbolic = analyse(&a, None).unwrap();
        let e = Cholesky::factorize(symbolic, &a).err().unwrap().to_string();
        assert!(e.contains("not SPD"), "{e}");
    }
}
