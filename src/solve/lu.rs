//! The saddle-point system [E2] assembled whole and solved by faer's sparse
//! LU with partial pivoting, with iterative refinement: the reference solver
//! the hybridized ones are checked against.

use super::{mass_balance, norm, SolverParams};
use crate::assembly::{assemble, matvec};
use crate::discretization::{LocalWarnings, Method};
use crate::error::{Error, Result};
use crate::problem::Problem;
use faer::prelude::*;
use std::time::Instant;

/// Fluxes followed by cell pressures, and what the solve did.
pub(super) struct LuOutput {
    pub x: Vec<f64>,
    pub unknowns: usize,
    pub nonzeros: usize,
    pub refinement_steps: usize,
    pub warnings: LocalWarnings,
    pub t_assemble_s: f64,
}

/// Assembles and solves `problem` by sparse LU.
pub(super) fn solve_lu(
    problem: &Problem,
    method: Method,
    params: &SolverParams,
) -> Result<LuOutput> {
    let t0 = Instant::now();
    let nf = problem.mesh().n_faces();
    let max_mb = |x: &[f64]| {
        mass_balance(problem, &x[..nf])
            .into_iter()
            .fold(0.0f64, f64::max)
    };
    let sys = assemble(problem, method)?;
    let n = sys.rhs.len();
    let bnorm = norm(&sys.rhs).max(f64::MIN_POSITIVE);
    let residual = |x: &[f64]| -> Vec<f64> {
        let ax = matvec(&sys.matrix, x);
        sys.rhs.iter().zip(ax).map(|(b, a)| b - a).collect()
    };
    let t_assemble_s = t0.elapsed().as_secs_f64();
    let lu = sys
        .matrix
        .sp_lu()
        .map_err(|e| Error::Solver(format!("sparse LU factorization failed: {e:?}")))?;
    let b = Mat::from_fn(n, 1, |i, _| sys.rhs[i]);
    let sol = lu.solve(&b);
    let mut x: Vec<f64> = (0..n).map(|i| sol[(i, 0)]).collect();
    // Iterative refinement, judged by the global residual and by the
    // per-cell mass balance (cell rows are small next to pressure rows, so a
    // tiny global residual alone does not put the balance at round-off).
    let mut r = residual(&x);
    let mut rel = norm(&r) / bnorm;
    let mut mb = max_mb(&x);
    let mut steps = 0;
    while steps < params.refinement_steps && (rel > 1e-15 || mb > 1e-14) && rel.is_finite() {
        let rm = Mat::from_fn(n, 1, |i, _| r[i]);
        let dx = lu.solve(&rm);
        let trial: Vec<f64> = (0..n).map(|i| x[i] + dx[(i, 0)]).collect();
        let rt = residual(&trial);
        let relt = norm(&rt) / bnorm;
        let mbt = max_mb(&trial);
        steps += 1;
        if !(relt < rel || (mbt < mb && relt <= 2.0 * rel)) {
            break;
        }
        x = trial;
        r = rt;
        rel = relt;
        mb = mbt;
    }
    if sys.pinned_cell.is_some() {
        // [E3] Zero mean pressure; the session judges the residual of [E2]
        // itself, the balance row of the pinned cell included.
        problem.shift_to_zero_mean(&mut x[nf..]);
    }
    Ok(LuOutput {
        x,
        unknowns: n,
        nonzeros: sys.matrix.as_ref().val().len(),
        refinement_steps: steps,
        warnings: sys.warnings.clone(),
        t_assemble_s,
    })
}
