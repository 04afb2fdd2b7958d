//! Linear solve of the mixed system, behind a params / info / error interface
//! (as faer's) so that further solvers (AMG-preconditioned CG) plug in.
//! A solve never returns garbage silently: the relative residual is computed
//! from the assembled matrix and the solve fails if it exceeds the tolerance or
//! anything is not finite; per-cell mass balance is reported. Whatever the
//! solver, the residual is that of the saddle-point system \[E2], so solvers are
//! judged on the same scale.

pub mod balance;
pub mod hybrid;
mod lu;
pub mod session;
pub mod vertex_level;

use crate::discretization::{LocalWarnings, Method};
use crate::error::{Error, Result};
use crate::problem::Problem;
use rayon::prelude::*;
pub use session::{Session, SessionOptions};

/// Available linear solvers. Each has one name, the same in scenes, on the
/// command line and in the JSON summaries (`name`): `sparse-lu`,
/// `hybrid-cholesky`, `amg-cg`, `auto`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LinearSolver {
    /// `sparse-lu`: faer's sparse LU with partial pivoting on the saddle-point system.
    SparseLu,
    /// `hybrid-cholesky`: hybridization to an SPD face-pressure system and
    /// faer's sparse Cholesky \[S1].
    HybridCholesky,
    /// `amg-cg`: hybridization and AMG-preconditioned conjugate gradients \[S1]-\[S3].
    #[serde(rename = "amg-cg")]
    HybridAmgCg,
    /// `auto`: hybridized; Cholesky in 2D and for small 3D systems, AMG-CG for larger
    /// 3D ones, falling back to Cholesky up to `AUTO_DIRECT_MAX_3D` faces when
    /// CG does not converge (strong anisotropy).
    Auto,
}

/// Largest 3D face system that `LinearSolver::Auto` factorizes directly
/// (fill grows like n^(4/3); 48^3 hexes, 339k faces: 6.5 s and 1.4 GB with
/// the nested-dissection ordering; see docs/solvers.md).
pub const AUTO_DIRECT_MAX_3D: usize = 400_000;

/// 3D meshes with more faces than this go to AMG-CG first under `Auto`: the
/// two break even near 25,000 faces (20^3 hexes), and AMG-CG is 1.3-1.6x
/// faster at 43-51k faces (docs/solvers.md).
pub const AUTO_AMG_MIN_3D: usize = 30_000;

/// CG iterations an `Auto` AMG-CG attempt may take before the Cholesky fallback.
const AUTO_CG_MAX_ITER: usize = 300;

impl LinearSolver {
    /// Every solver, in the order the error messages list them.
    pub const ALL: [LinearSolver; 4] = [
        LinearSolver::Auto,
        LinearSolver::HybridCholesky,
        LinearSolver::HybridAmgCg,
        LinearSolver::SparseLu,
    ];

    /// The solver's one name (scenes, CLI, JSON).
    pub fn name(self) -> &'static str {
        match self {
            LinearSolver::SparseLu => "sparse-lu",
            LinearSolver::HybridCholesky => "hybrid-cholesky",
            LinearSolver::HybridAmgCg => "amg-cg",
            LinearSolver::Auto => "auto",
        }
    }
}

impl std::fmt::Display for LinearSolver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for LinearSolver {
    type Err = Error;
    /// The solver of this name; no other spellings.
    fn from_str(s: &str) -> Result<Self> {
        LinearSolver::ALL
            .into_iter()
            .find(|l| l.name() == s)
            .ok_or_else(|| {
                Error::problem(format!(
                    "unknown solver '{s}' (auto, hybrid-cholesky, amg-cg, sparse-lu)"
                ))
            })
    }
}

/// Solver parameters.
#[derive(Debug, Clone, Copy)]
pub struct SolverParams {
    pub solver: LinearSolver,
    /// Fail if ||A x - b|| / ||b|| exceeds this after refinement.
    pub max_relative_residual: f64,
    /// Maximum steps of iterative refinement with the factorization.
    pub refinement_steps: usize,
    /// Relative residual at which AMG-CG stops on the face system.
    pub cg_rtol: f64,
    pub cg_max_iter: usize,
}

impl Default for SolverParams {
    fn default() -> Self {
        SolverParams {
            solver: LinearSolver::Auto,
            max_relative_residual: 1e-9,
            refinement_steps: 3,
            cg_rtol: 1e-12,
            cg_max_iter: 1000,
        }
    }
}

/// What the solve did and how good the result is.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct SolveInfo {
    pub method: Method,
    pub solver: LinearSolver,
    /// Unknowns and nonzeros of the system the solver factorized.
    pub unknowns: usize,
    pub nonzeros: usize,
    /// ||A x - b|| / ||b|| of the saddle-point system \[E2].
    pub relative_residual: f64,
    /// The solve is refused above this relative residual (the parameters'
    /// `max_relative_residual`, relaxed for an inexact session solve).
    pub max_relative_residual: f64,
    pub refinement_steps: usize,
    /// Conjugate-gradient iterations (AMG-CG, or a reused Cholesky factor
    /// preconditioning CG).
    pub cg_iterations: usize,
    /// Relative residual at which CG stopped on the face system (`None`: a
    /// direct solve).
    pub cg_rtol: Option<f64>,
    /// CG started from the previous solve's face pressures (a session's
    /// `warm_start`).
    pub warm_start: bool,
    /// The preconditioner was built for older tensors (a session's
    /// `reuse_preconditioner`).
    pub reused_preconditioner: bool,
    /// max over cells of |sum_f s q_f - int f| / max(sum_f |q_f|, |int f|).
    pub mass_balance_max: f64,
    pub t_assemble_s: f64,
    pub t_solve_s: f64,
    pub warnings: LocalWarnings,
    /// Set when `Auto` tried AMG-CG, it did not converge, and Cholesky was
    /// used instead: why AMG-CG failed.
    pub auto_fallback: Option<String>,
}

/// Face fluxes (along face normals) and cell pressures.
#[derive(Debug, Clone)]
pub struct Solution {
    pub flux: Vec<f64>,
    pub pressure: Vec<f64>,
    pub info: SolveInfo,
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// Per-cell relative mass imbalance of a flux field (see `SolveInfo::mass_balance_max`).
pub fn mass_balance(problem: &Problem, flux: &[f64]) -> Vec<f64> {
    let mesh = problem.mesh();
    (0..mesh.n_cells())
        .into_par_iter()
        .with_min_len(4096)
        .map(|c| {
            let mut div = 0.0;
            let mut scale: f64 = problem.cell_sources()[c].abs();
            let mut sum_abs = 0.0;
            for &(f, s) in mesh.cell_faces(c) {
                div += s * flux[f];
                sum_abs += flux[f].abs();
            }
            scale = scale.max(sum_abs);
            if scale == 0.0 {
                0.0
            } else {
                (div - problem.cell_sources()[c]).abs() / scale
            }
        })
        .collect()
}

/// The concrete solver `LinearSolver::Auto` stands for on this problem.
pub fn resolve(solver: LinearSolver, problem: &Problem) -> LinearSolver {
    match solver {
        LinearSolver::Auto => {
            let mesh = problem.mesh();
            if mesh.dim() == 2 || mesh.n_faces() <= AUTO_AMG_MIN_3D {
                LinearSolver::HybridCholesky
            } else {
                LinearSolver::HybridAmgCg
            }
        }
        s => s,
    }
}

/// Discretizes `problem` with `method` and solves it: a `Session` solved once.
pub fn solve(problem: &Problem, method: Method, params: &SolverParams) -> Result<Solution> {
    Session::borrowing(problem, method, SessionOptions::from(*params))?.solve()
}
