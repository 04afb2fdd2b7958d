//! A solve session: one mesh, method and set of pressure faces, solved many
//! times as tensors, boundary values and sources change (the coupled erosion
//! loop re-solves after every change of the particles). The factorization or
//! AMG hierarchy is built at the first solve and reused or updated after;
//! every solve is judged by the same refusal checks as a one-shot `solve`,
//! which is a session solved once.

use super::hybrid::{FaceSolverKind, HybridSolver};
use super::lu::solve_lu;
use super::{
    mass_balance, resolve, LinearSolver, Solution, SolveInfo, SolverParams, AUTO_CG_MAX_ITER,
    AUTO_DIRECT_MAX_3D,
};
use crate::assembly::relative_residual;
use crate::discretization::Method;
use crate::error::{Error, Result};
use crate::problem::{FaceCondition, PressureLevel, Problem};
use crate::tensor::Permeability;
use std::borrow::Cow;
use std::time::Instant;

/// How a session solves. The defaults solve every time as a one-shot
/// `solve` would.
#[derive(Debug, Clone, Copy, Default)]
pub struct SessionOptions {
    pub params: SolverParams,
    /// Start CG from the face pressures of the previous solve (AMG-CG, and
    /// a reused Cholesky factor; a fresh factorization ignores it).
    pub warm_start: bool,
    /// After a tensor update, precondition CG on the new matrix with the
    /// previous factorization or hierarchy instead of building a new one
    /// (cheaper when tensors change moderately between solves).
    pub reuse_preconditioner: bool,
    /// Inexact solves for coupled steps: AMG-CG stops at this relative
    /// residual of the face system, without refinement to round-off, and the
    /// solve is accepted up to `INEXACT_RESIDUAL_FACTOR` x this residual of
    /// \[E2]. Cell mass balance stays at round-off (the balance forest of
    /// `hybrid`). `None`: `params`' tolerances.
    pub inexact: Option<f64>,
}

impl From<SolverParams> for SessionOptions {
    fn from(params: SolverParams) -> Self {
        SessionOptions {
            params,
            ..Default::default()
        }
    }
}

/// An inexact solve at face tolerance t is accepted up to this multiple of t
/// as the relative residual of \[E2] (the two norms differ: FVCA6 test 1 on
/// 12^3 perturbed hexahedra, t = 1e-6, gives 1.8e-6 after 6 CG iterations;
/// the margin covers the anisotropy that magnifies the balance correction).
pub const INEXACT_RESIDUAL_FACTOR: f64 = 100.0;

/// A solve whose worst cell balances to worse than this relative level is
/// refused (every method here is locally conservative: round-off is 1e-14).
pub const MAX_MASS_IMBALANCE: f64 = 1e-6;

/// A problem held for repeated solves.
pub struct Session<'a> {
    problem: Cow<'a, Problem<'a>>,
    method: Method,
    options: SessionOptions,
    /// The concrete solver: `Auto` resolved, Cholesky after its fallback.
    solver: LinearSolver,
    /// Why `Auto` fell back from AMG-CG to Cholesky, if it did.
    auto_fallback: Option<String>,
    hybrid: Option<HybridSolver>,
    /// The tensors or the viscosity changed since `hybrid` was built or updated.
    tensors_changed: bool,
    /// `hybrid` preconditions with a factorization or hierarchy of older tensors.
    stale_preconditioner: bool,
    /// Face pressures of the last hybridized solve (the warm start).
    face_pressure: Option<Vec<f64>>,
    /// Pressure faces, or pure Neumann with zero mean pressure [E3].
    level: PressureLevel,
}

impl<'a> Session<'a> {
    /// A session owning `problem`; nothing is factorized before `solve`.
    pub fn new(problem: Problem<'a>, method: Method, options: SessionOptions) -> Result<Self> {
        Self::with(Cow::Owned(problem), method, options)
    }

    /// A session reading `problem` (copied on the first update).
    pub fn borrowing(
        problem: &'a Problem<'a>,
        method: Method,
        options: SessionOptions,
    ) -> Result<Self> {
        Self::with(Cow::Borrowed(problem), method, options)
    }

    fn with(
        problem: Cow<'a, Problem<'a>>,
        method: Method,
        options: SessionOptions,
    ) -> Result<Self> {
        if let Some(t) = options.inexact {
            if !(t > 0.0 && t < 1.0) {
                return Err(Error::problem(format!(
                    "inexact tolerance must lie in (0, 1), got {t}"
                )));
            }
        }
        let level = problem.pressure_level()?;
        let solver = resolve(options.params.solver, &problem);
        Ok(Session {
            problem,
            method,
            options,
            solver,
            auto_fallback: None,
            hybrid: None,
            tensors_changed: false,
            stale_preconditioner: false,
            face_pressure: None,
            level,
        })
    }

    pub fn problem(&self) -> &Problem<'a> {
        &self.problem
    }

    pub fn method(&self) -> Method {
        self.method
    }

    /// Changes the problem through `change`, all or nothing: `change` works
    /// on a copy, which replaces the session's problem only if `change`
    /// succeeds and the result is valid for this session (same mesh, same
    /// pressure faces, finite values, tensors of the mesh's dimension, and
    /// for a pure Neumann problem sources that still balance the outflow).
    pub fn update(&mut self, change: impl FnOnce(&mut Problem<'a>) -> Result<()>) -> Result<()> {
        let mut next = self.problem.as_ref().clone();
        change(&mut next)?;
        self.check_compatible(&next)?;
        let tensors_changed = next.permeability() != self.problem.permeability()
            || next.fluid().viscosity != self.problem.fluid().viscosity;
        self.tensors_changed |= tensors_changed;
        self.problem = Cow::Owned(next);
        Ok(())
    }

    /// New cell tensors (one per cell), all or nothing.
    pub fn set_permeability(&mut self, k: Vec<Permeability>) -> Result<()> {
        self.update(|p| p.set_permeability(k))
    }

    /// Forgets what earlier solves left for later ones (the factorization or
    /// hierarchy and the warm start): the next solve is the one a fresh
    /// session on the current problem would do, bit for bit. Checkpoints
    /// call this so that a resumed run and an uninterrupted one agree.
    pub fn forget_history(&mut self) {
        self.hybrid = None;
        self.face_pressure = None;
        self.tensors_changed = false;
        self.stale_preconditioner = false;
        // `Auto` tries AMG-CG again, as a fresh session would.
        self.solver = resolve(self.options.params.solver, &self.problem);
        self.auto_fallback = None;
    }

    /// Solves the current problem.
    pub fn solve(&mut self) -> Result<Solution> {
        let t0 = Instant::now();
        let params = self.options.params;
        let nf = self.problem.mesh().n_faces();
        let Raw {
            x,
            relative_residual: rel,
            mut stats,
        } = match self.solver {
            LinearSolver::SparseLu => {
                let out = solve_lu(&self.problem, self.method, &params)?;
                // Judged like the other solvers (its refinement used ||r|| / ||b||).
                let nf = self.problem.mesh().n_faces();
                let rel =
                    relative_residual(&self.problem, self.method, &out.x[..nf], &out.x[nf..])?;
                let stats = Stats {
                    unknowns: out.unknowns,
                    nonzeros: out.nonzeros,
                    refinement_steps: out.refinement_steps,
                    cg_iterations: 0,
                    warnings: out.warnings,
                    t_assemble_s: out.t_assemble_s,
                    warm_start: false,
                    reused_preconditioner: false,
                    cg_rtol: None,
                };
                Raw {
                    x: out.x,
                    relative_residual: rel,
                    stats,
                }
            }
            _ => self.solve_hybridized()?,
        };
        let t_solve_s = t0.elapsed().as_secs_f64() - stats.t_assemble_s;
        if self.method == Method::Tpfa {
            crate::discretization::tpfa::record_k_orthogonality(
                self.problem.mesh(),
                self.problem.permeability(),
                &mut stats.warnings,
            );
        }
        let max_relative_residual = match self.options.inexact {
            Some(t) => params
                .max_relative_residual
                .max(INEXACT_RESIDUAL_FACTOR * t),
            None => params.max_relative_residual,
        };
        if !rel.is_finite() || x.iter().any(|v| !v.is_finite()) {
            return Err(Error::Solver(
                "the solution is not finite (singular system?)".into(),
            ));
        }
        if rel > max_relative_residual {
            return Err(Error::Solver(format!(
                "relative residual {rel:e} exceeds the tolerance {max_relative_residual:e}: refusing to return an inaccurate solution"
            )));
        }
        let balance = mass_balance(&self.problem, &x[..nf]);
        let (worst, mass_balance_max) = balance
            .iter()
            .copied()
            .enumerate()
            .fold((0, 0.0f64), |m, (c, b)| if b > m.1 { (c, b) } else { m });
        if mass_balance_max > MAX_MASS_IMBALANCE {
            return Err(Error::Solver(format!(
                "cell {worst} balances only to {mass_balance_max:e} (limit {MAX_MASS_IMBALANCE:e}): refusing a non-conservative solution"
            )));
        }
        let mut x = x;
        let pressure = x.split_off(nf);
        Ok(Solution {
            flux: x,
            pressure,
            info: SolveInfo {
                method: self.method,
                solver: self.solver,
                unknowns: stats.unknowns,
                nonzeros: stats.nonzeros,
                relative_residual: rel,
                max_relative_residual,
                refinement_steps: stats.refinement_steps,
                cg_iterations: stats.cg_iterations,
                cg_rtol: stats.cg_rtol,
                warm_start: stats.warm_start,
                reused_preconditioner: stats.reused_preconditioner,
                mass_balance_max,
                t_assemble_s: stats.t_assemble_s,
                t_solve_s,
                warnings: stats.warnings,
                auto_fallback: self.auto_fallback.clone(),
            },
        })
    }

    /// The hybridized solve, with `Auto`'s fallback from AMG-CG to Cholesky
    /// when CG does not converge within `AUTO_CG_MAX_ITER` (strong
    /// anisotropy) on systems Cholesky can take.
    fn solve_hybridized(&mut self) -> Result<Raw> {
        let params = self.options.params;
        let fallback = params.solver == LinearSolver::Auto
            && self.solver == LinearSolver::HybridAmgCg
            && self.problem.mesh().n_faces() <= AUTO_DIRECT_MAX_3D;
        match self.solve_hybridized_once(fallback) {
            Err(Error::NotConverged(msg)) if fallback => {
                self.solver = LinearSolver::HybridCholesky;
                self.auto_fallback = Some(msg);
                self.hybrid = None;
                self.solve_hybridized_once(false)
            }
            other => other,
        }
    }

    fn solve_hybridized_once(&mut self, capped: bool) -> Result<Raw> {
        let params = self.options.params;
        let cg_rtol = self.options.inexact.unwrap_or(params.cg_rtol);
        let kind = match self.solver {
            LinearSolver::HybridCholesky => FaceSolverKind::Cholesky,
            _ => FaceSolverKind::AmgCg {
                rtol: cg_rtol,
                max_iter: if capped {
                    params.cg_max_iter.min(AUTO_CG_MAX_ITER)
                } else {
                    params.cg_max_iter
                },
            },
        };
        let t0 = Instant::now();
        let problem: &Problem = &self.problem;
        match self.hybrid.as_mut() {
            None => {
                self.hybrid = Some(HybridSolver::new(problem, self.method, kind)?);
                self.stale_preconditioner = false;
            }
            Some(h) if self.tensors_changed => {
                let updated = if self.options.reuse_preconditioner {
                    h.update_reusing_preconditioner(problem)
                } else {
                    h.update(problem)
                };
                if let Err(e) = updated {
                    // Rebuilt from scratch at the next solve.
                    self.hybrid = None;
                    return Err(e);
                }
                self.stale_preconditioner = self.options.reuse_preconditioner;
            }
            Some(_) => {}
        }
        self.tensors_changed = false;
        let t_assemble_s = t0.elapsed().as_secs_f64();
        let h = self.hybrid.as_ref().expect("built above");
        let guess = if self.options.warm_start {
            self.face_pressure.as_deref()
        } else {
            None
        };
        let warm_start = guess.is_some()
            && (matches!(kind, FaceSolverKind::AmgCg { .. }) || self.stale_preconditioner);
        let refinement_steps = if self.options.inexact.is_some() {
            0
        } else {
            params.refinement_steps
        };
        let out = h.solve_problem_from(problem, refinement_steps, guess)?;
        let rel = match out.relative_residual {
            Some(rel) => rel,
            None => relative_residual(problem, self.method, &out.flux, &out.pressure)?,
        };
        let iterative = matches!(kind, FaceSolverKind::AmgCg { .. }) || self.stale_preconditioner;
        let stats = Stats {
            unknowns: out.unknowns,
            nonzeros: out.nonzeros,
            refinement_steps: out.refinement_steps,
            cg_iterations: out.cg_iterations,
            warnings: out.warnings,
            t_assemble_s,
            warm_start,
            reused_preconditioner: self.stale_preconditioner,
            cg_rtol: iterative.then_some(match kind {
                FaceSolverKind::AmgCg { rtol, .. } => rtol,
                FaceSolverKind::Cholesky => super::hybrid::STALE_CHOLESKY_RTOL,
            }),
        };
        self.face_pressure = Some(out.face_pressure);
        let mut x = out.flux;
        x.extend_from_slice(&out.pressure);
        Ok(Raw {
            x,
            relative_residual: rel,
            stats,
        })
    }

    /// `next` keeps what the session was built for.
    fn check_compatible(&self, next: &Problem) -> Result<()> {
        let mesh = self.problem.mesh();
        if !std::ptr::eq(next.mesh(), mesh) {
            return Err(Error::problem(
                "the update replaced the mesh: build a new session",
            ));
        }
        if self.level == PressureLevel::ZeroMean {
            next.neumann_compatibility()?;
        }
        let pressure = |c: &Option<FaceCondition>| matches!(c, Some(FaceCondition::Pressure(_)));
        if let Some(f) = (0..mesh.n_faces()).find(|&f| {
            pressure(&next.face_conditions()[f]) != pressure(&self.problem.face_conditions()[f])
        }) {
            return Err(Error::problem(format!(
                "face {f} changed between pressure and flux condition: build a new session"
            )));
        }
        Ok(())
    }
}

/// A solver's answer before the session's checks: fluxes then cell
/// pressures, the [E2] residual, and what the solver reports.
struct Raw {
    x: Vec<f64>,
    relative_residual: f64,
    stats: Stats,
}

/// What the solver reports besides the solution.
struct Stats {
    unknowns: usize,
    nonzeros: usize,
    refinement_steps: usize,
    cg_iterations: usize,
    warnings: crate::discretization::LocalWarnings,
    t_assemble_s: f64,
    warm_start: bool,
    reused_preconditioner: bool,
    cg_rtol: Option<f64>,
}
