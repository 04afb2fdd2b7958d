//! Preconditioned conjugate gradients \[S3] on `Csr` matrices.

use super::csr::Csr;
use crate::error::{Error, Result};
use crate::parallel::{chunked_sum, dot, CHUNK};
use rayon::prelude::*;

/// Result of a CG solve.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct CgInfo {
    pub iterations: usize,
    pub relative_residual: f64,
}

/// A symmetric positive definite approximation of A^-1.
pub trait Preconditioner: Sync {
    /// z = M^-1 r.
    fn apply(&self, r: &[f64], z: &mut [f64]);
    /// z = M^-1 r, returning r^T z (a preconditioner that meets r and z
    /// anyway can sum it without another pass over both).
    fn apply_dot(&self, r: &[f64], z: &mut [f64]) -> f64 {
        self.apply(r, z);
        dot(r, z)
    }
}

/// Preconditioned conjugate gradients \[S3] from x = 0, stopping at
/// ||b - A x|| <= rtol ||b||. Fails with the reached residual after `max_iter`.
pub fn pcg(
    a: &Csr,
    b: &[f64],
    amg: &dyn Preconditioner,
    rtol: f64,
    max_iter: usize,
) -> Result<(Vec<f64>, CgInfo)> {
    pcg_from(a, b, None, amg, rtol, max_iter)
}

/// `pcg` from the initial guess `x0` (zero if `None`); the stopping test is
/// still relative to ||b||. Vector operations run in parallel with sums over
/// fixed chunks, so iterates do not depend on the thread count.
pub fn pcg_from(
    a: &Csr,
    b: &[f64],
    x0: Option<&[f64]>,
    amg: &dyn Preconditioner,
    rtol: f64,
    max_iter: usize,
) -> Result<(Vec<f64>, CgInfo)> {
    const MIN: usize = 4096;
    let n = b.len();
    let bnorm = dot(b, b).sqrt();
    let mut x = x0.map_or_else(|| vec![0.0; n], |g| g.to_vec());
    if bnorm == 0.0 {
        return Ok((
            vec![0.0; n],
            CgInfo {
                iterations: 0,
                relative_residual: 0.0,
            },
        ));
    }
    let mut r = b.to_vec();
    if x0.is_some() {
        let mut ax = vec![0.0; n];
        a.matvec(&x, &mut ax);
        r.par_iter_mut()
            .zip(&ax)
            .with_min_len(MIN)
            .for_each(|(r, q)| *r -= q);
        let rel = dot(&r, &r).sqrt() / bnorm;
        if rel <= rtol {
            return Ok((
                x,
                CgInfo {
                    iterations: 0,
                    relative_residual: rel,
                },
            ));
        }
    }
    let mut z = vec![0.0; n];
    let mut rz = amg.apply_dot(&r, &mut z);
    let mut p = z.clone();
    let mut q = vec![0.0; n];
    // Fused passes over the vectors (the solve is memory-bound): q = A p with
    // p^T q, r updated with r^T r (both with `dot`'s rounding), r^T z from
    // the preconditioner, and x updated in the pass that updates p.
    for it in 1..=max_iter {
        let pq = chunked_sum(&mut q, |b, qc| {
            let start = b * CHUNK;
            let mut s = 0.0;
            for (k, qi) in qc.iter_mut().enumerate() {
                *qi = a.row_times(&a.val, start + k, &p);
                s += p[start + k] * *qi;
            }
            s
        });
        if !(pq > 0.0) {
            return Err(Error::Solver(format!(
                "CG breakdown at iteration {it} (p^T A p = {pq:e}): matrix not SPD"
            )));
        }
        let alpha = rz / pq;
        let rr = chunked_sum(&mut r, |b, rc| {
            let q = &q[b * CHUNK..];
            let mut s = 0.0;
            for (ri, qi) in rc.iter_mut().zip(q) {
                *ri -= alpha * qi;
                s += *ri * *ri;
            }
            s
        });
        let rel = rr.sqrt() / bnorm;
        if rel <= rtol {
            x.par_iter_mut()
                .zip(&p)
                .with_min_len(MIN)
                .for_each(|(x, p)| *x += alpha * p);
            return Ok((
                x,
                CgInfo {
                    iterations: it,
                    relative_residual: rel,
                },
            ));
        }
        let rz_new = amg.apply_dot(&r, &mut z);
        let beta = rz_new / rz;
        rz = rz_new;
        x.par_iter_mut()
            .zip(p.par_iter_mut())
            .zip(&z)
            .with_min_len(MIN)
            .for_each(|((x, p), z)| {
                *x += alpha * *p;
                *p = z + beta * *p;
            });
    }
    let rel = dot(&r, &r).sqrt() / bnorm;
    Err(Error::NotConverged(format!(
        "AMG-CG did not reach {rtol:e} in {max_iter} iterations (relative residual {rel:e})"
    )))
}
