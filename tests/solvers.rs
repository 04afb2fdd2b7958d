//! The hybridized Cholesky solve gives the saddle-point LU solution.

mod common;
use seepage::discretization::Method;
use seepage::mesh::{generate, Mesh};
use seepage::problem::{Fluid, Problem};
use seepage::solve::{solve, LinearSolver, SolverParams};
use seepage::tensor::{Permeability, Vec3};

fn compare(mesh: &Mesh, method: Method) {
    let k: Vec<Permeability> = (0..mesh.n_cells())
        .map(|c| {
            let s = 10f64.powi((c % 7) as i32 - 3);
            if mesh.dim() == 2 {
                Permeability::principal_2d(s, 0.1 * s, c as f64).unwrap()
            } else {
                Permeability::from_row_major(
                    3,
                    &[s, 0.3 * s, 0.0, 0.3 * s, s, 0.2 * s, 0.0, 0.2 * s, 0.5 * s],
                )
                .unwrap()
            }
        })
        .collect();
    let fluid = common::water(mesh.dim());
    let mut pb = Problem::new(mesh, k, fluid).unwrap();
    pb.set_pressure("xmin", |x| 2e4 + 1e3 * x.y).unwrap();
    pb.set_pressure("xmax", |_| 0.0).unwrap();
    pb.set_flux("ymin", -1e-3).unwrap();
    pb.set_source(|x: &Vec3| x.x * x.y).unwrap();
    let lu = solve(
        &pb,
        method,
        &SolverParams {
            solver: LinearSolver::SparseLu,
            ..Default::default()
        },
    )
    .unwrap();
    let hy = solve(
        &pb,
        method,
        &SolverParams {
            solver: LinearSolver::HybridCholesky,
            ..Default::default()
        },
    )
    .unwrap();
    let qmax = lu.flux.iter().fold(0.0f64, |a, q| a.max(q.abs()));
    let pmax = lu.pressure.iter().fold(0.0f64, |a, p| a.max(p.abs()));
    let dq = lu
        .flux
        .iter()
        .zip(&hy.flux)
        .fold(0.0f64, |a, (x, y)| a.max((x - y).abs()))
        / qmax;
    let dp = lu
        .pressure
        .iter()
        .zip(&hy.pressure)
        .fold(0.0f64, |a, (x, y)| a.max((x - y).abs()))
        / pmax;
    println!("{method:?} {} cells: flux {dq:.1e}, pressure {dp:.1e}, residual {:.1e}, balance {:.1e} (LU {:.1e}), steps {}, warnings {:?}", mesh.n_cells(), hy.info.relative_residual, hy.info.mass_balance_max, lu.info.mass_balance_max, hy.info.refinement_steps, hy.info.warnings);
    assert!(
        dq < 1e-10 && dp < 1e-10,
        "{method:?}: hybrid differs from LU by {dq:e} (flux), {dp:e} (pressure)"
    );
    assert!(hy.info.mass_balance_max < 1e-10);
    assert!(hy.info.unknowns < lu.info.unknowns);
}

#[test]
fn hybrid_cholesky_matches_saddle_point_lu() {
    let tri = generate::named("tri-perturbed", 2, 10).unwrap();
    for m in [Method::Rt0, Method::Mvem, Method::Tpfa] {
        compare(&tri, m);
    }
    compare(
        &generate::named("quad-distorted", 2, 10).unwrap(),
        Method::Mvem,
    );
    let tet = generate::named("tet-perturbed", 3, 4).unwrap();
    compare(&tet, Method::Rt0);
    compare(&tet, Method::Mvem);
    compare(&generate::named("hex-kershaw", 3, 4).unwrap(), Method::Mvem);
    compare(&generate::named("hex", 3, 4).unwrap(), Method::Tpfa);
}

fn params(solver: LinearSolver) -> SolverParams {
    SolverParams {
        solver,
        cg_rtol: 1e-12,
        cg_max_iter: 500,
        ..Default::default()
    }
}

fn pmax(p: &[f64]) -> f64 {
    p.iter().fold(0.0f64, |a, x| a.max(x.abs()))
}

#[test]
fn session_resolves_match_one_shot_solves() {
    use seepage::solve::{Session, SessionOptions};
    let mesh = generate::named("hex-kershaw", 3, 4).unwrap();
    let field = |a: f64| -> Vec<Permeability> {
        (0..mesh.n_cells())
            .map(|c| {
                Permeability::from_row_major(
                    3,
                    &[a + c as f64 * 1e-3, 0.2, 0.0, 0.2, 1.0, 0.1, 0.0, 0.1, 0.5],
                )
                .unwrap()
            })
            .collect()
    };
    let mut pb = Problem::new(&mesh, field(1.0), Fluid::default()).unwrap();
    pb.set_pressure("xmin", |_| 1.0).unwrap();
    pb.set_pressure("xmax", |_| 0.0).unwrap();
    // New tensors and new boundary values on the same faces.
    let mut pb2 = Problem::new(&mesh, field(3.0), Fluid::default()).unwrap();
    pb2.set_pressure("xmin", |x| 2.0 + x.y).unwrap();
    pb2.set_pressure("xmax", |_| -1.0).unwrap();
    pb2.set_flux("zmin", 0.1).unwrap();
    let chol = params(LinearSolver::HybridCholesky);
    let fresh = solve(&pb2, Method::Mvem, &chol).unwrap();
    fn replace<'a>(s: &mut Session<'a>, next: Problem<'a>) {
        s.update(|p| {
            *p = next;
            Ok(())
        })
        .unwrap()
    }
    // Refactorized after the update: the one-shot solve's bits.
    let mut session = Session::new(pb.clone(), Method::Mvem, chol.into()).unwrap();
    let first = session.solve().unwrap();
    assert_eq!(
        first.pressure,
        solve(&pb, Method::Mvem, &chol).unwrap().pressure
    );
    replace(&mut session, pb2.clone());
    let again = session.solve().unwrap();
    assert_eq!(again.flux, fresh.flux);
    assert_eq!(again.pressure, fresh.pressure);
    assert!(!again.info.reused_preconditioner && !again.info.warm_start);
    assert_eq!(again.info.cg_rtol, None);
    // The old factorization preconditioning CG: the same answer to the CG
    // tolerance, stated in the info; from the previous face pressures in
    // fewer iterations.
    let mut iterations = Vec::new();
    for warm_start in [false, true] {
        let options = SessionOptions {
            params: chol,
            reuse_preconditioner: true,
            warm_start,
            ..Default::default()
        };
        let mut lazy = Session::new(pb.clone(), Method::Mvem, options).unwrap();
        lazy.solve().unwrap();
        replace(&mut lazy, pb2.clone());
        let pre = lazy.solve().unwrap();
        assert!(pre.info.reused_preconditioner);
        assert_eq!(pre.info.warm_start, warm_start);
        assert!(pre.info.cg_rtol.is_some() && pre.info.cg_iterations > 0);
        for (a, b) in pre.pressure.iter().zip(&fresh.pressure) {
            assert!((a - b).abs() <= 1e-10 * pmax(&fresh.pressure), "{a} vs {b}");
        }
        iterations.push(pre.info.cg_iterations);
    }
    assert!(iterations[1] < iterations[0], "{iterations:?}");
    // Rejected updates change nothing: the next solve gives the same bits.
    let before = session.solve().unwrap();
    let e = session
        .update(|p| p.set_pressure("ymax", |_| 0.0))
        .unwrap_err()
        .to_string();
    assert!(e.contains("changed between pressure and flux"), "{e}");
    let e = session
        .update(|p| {
            p.set_flux("zmax", 0.5)?;
            p.set_pressure("xmin", |_| f64::NAN)
        })
        .unwrap_err()
        .to_string();
    assert!(e.contains("not finite"), "{e}");
    let e = session
        .update(|p| {
            p.set_cell_source(2, 1.0)?;
            p.set_cell_source(3, f64::INFINITY)
        })
        .unwrap_err()
        .to_string();
    assert!(e.contains("source in cell 3"), "{e}");
    let e = session
        .set_permeability(field(2.0)[1..].to_vec())
        .unwrap_err()
        .to_string();
    assert!(e.contains("for 64 cells"), "{e}");
    let after = session.solve().unwrap();
    assert_eq!(after.flux, before.flux);
    assert_eq!(after.pressure, before.pressure);
    // A problem without pressure faces is pure Neumann [E3]: with no data
    // at all its zero-mean solution is zero; with a source and nowhere for
    // it to go it is refused.
    let mut free = Problem::new(&mesh, field(1.0), Fluid::default()).unwrap();
    let zero = Session::new(free.clone(), Method::Mvem, chol.into())
        .unwrap()
        .solve()
        .unwrap();
    assert!(zero.pressure.iter().chain(&zero.flux).all(|&v| v == 0.0));
    free.set_cell_source(0, 1.0).unwrap();
    let e = Session::new(free, Method::Mvem, chol.into())
        .err()
        .expect("refused")
        .to_string();
    assert!(e.contains("pure Neumann") && e.contains("imbalance"), "{e}");
}

#[test]
fn partial_session_update_matches_a_fresh_solve() {
    use seepage::solve::{Session, SessionOptions};
    let mesh = generate::named("tet", 3, 5).unwrap();
    let k = |a: f64| Permeability::from_row_major(3, &[a, 0.3, 0.0, 0.3, 1.0, 0.2, 0.0, 0.2, 0.7]);
    let mut pb = Problem::new(
        &mesh,
        vec![k(1.0).unwrap(); mesh.n_cells()],
        Fluid::default(),
    )
    .unwrap();
    pb.set_pressure("xmin", |_| 1.0).unwrap();
    pb.set_pressure("xmax", |_| 0.0).unwrap();
    // An erosion-like step: K grows in a few cells only (a partial update).
    let mut k2 = pb.permeability().to_vec();
    let changed: Vec<usize> = (0..mesh.n_cells()).step_by(17).collect();
    for &c in &changed {
        k2[c] = k(4.0).unwrap();
    }
    assert!(changed.len() * 10 < mesh.n_cells());
    let mut pb2 = pb.clone();
    pb2.set_permeability(k2.clone()).unwrap();
    for solver in [LinearSolver::HybridCholesky, LinearSolver::HybridAmgCg] {
        let p = params(solver);
        let fresh = solve(&pb2, Method::Rt0, &p).unwrap();
        let mut session = Session::new(pb.clone(), Method::Rt0, p.into()).unwrap();
        session.solve().unwrap();
        session.set_permeability(k2.clone()).unwrap();
        let updated = session.solve().unwrap();
        // Same local matrices and face matrix as a fresh build: the same bits.
        assert_eq!(updated.flux, fresh.flux, "{solver:?}");
        assert_eq!(updated.pressure, fresh.pressure, "{solver:?}");
        assert_eq!(
            updated.info.warnings.max_local_condition,
            fresh.info.warnings.max_local_condition
        );
        assert_eq!(
            updated.info.warnings.worst_condition_cell,
            fresh.info.warnings.worst_condition_cell
        );
        // Old preconditioner, warm start: the same answer to the CG tolerance.
        let options = SessionOptions {
            params: p,
            reuse_preconditioner: true,
            warm_start: true,
            ..Default::default()
        };
        let mut lazy = Session::new(pb.clone(), Method::Rt0, options).unwrap();
        lazy.solve().unwrap();
        lazy.set_permeability(k2.clone()).unwrap();
        let warm = lazy.solve().unwrap();
        assert!(warm.info.warm_start && warm.info.reused_preconditioner);
        for (a, b) in warm.pressure.iter().zip(&fresh.pressure) {
            assert!(
                (a - b).abs() <= 1e-10 * pmax(&fresh.pressure),
                "{solver:?}: {a} vs {b}"
            );
        }
        // Back to the first tensors (refactorized): the first solve's bits.
        session
            .set_permeability(pb.permeability().to_vec())
            .unwrap();
        let back = session.solve().unwrap();
        let again = solve(&pb, Method::Rt0, &p).unwrap();
        assert_eq!(back.pressure, again.pressure, "{solver:?}");
    }
}

#[test]
fn inexact_session_solves_stay_conservative_and_say_so() {
    use seepage::cases::Case;
    use seepage::solve::{Session, SessionOptions};
    let mesh = generate::named("hex-perturbed", 3, 12).unwrap();
    let pb = Case::Fvca6Test1.problem(&mesh).unwrap();
    let exact = solve(&pb, Method::Mvem, &params(LinearSolver::HybridCholesky)).unwrap();
    let options = SessionOptions {
        params: params(LinearSolver::HybridAmgCg),
        inexact: Some(1e-6),
        ..Default::default()
    };
    let mut session = Session::new(pb.clone(), Method::Mvem, options).unwrap();
    let s = session.solve().unwrap();
    let info = &s.info;
    println!(
        "inexact 1e-6: residual {:.2e}, {} CG iterations (exact: {:.2e})",
        info.relative_residual, info.cg_iterations, exact.info.relative_residual
    );
    assert_eq!(info.cg_rtol, Some(1e-6));
    assert_eq!(info.refinement_steps, 0);
    assert!((info.max_relative_residual - 1e-4).abs() < 1e-18);
    // Really inexact, within its acceptance, and balanced to round-off.
    assert!(info.relative_residual > 1e-9, "{info:?}");
    assert!(info.relative_residual <= 1e-4, "{info:?}");
    assert!(info.mass_balance_max < 1e-13, "{info:?}");
    let dp = s
        .pressure
        .iter()
        .zip(&exact.pressure)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    assert!(dp <= 1e-4 * pmax(&exact.pressure), "pressure off by {dp:e}");
    // Out-of-range tolerances are refused.
    for bad in [0.0, -1e-6, 1.0, f64::NAN] {
        let options = SessionOptions {
            inexact: Some(bad),
            ..options
        };
        assert!(Session::new(pb.clone(), Method::Mvem, options).is_err());
    }
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let mesh = generate::named("tet-perturbed", 3, 6).unwrap();
    let k = vec![
        Permeability::from_row_major(3, &[1.0, 0.5, 0.0, 0.5, 1.0, 0.5, 0.0, 0.5, 1.0])
            .unwrap();
        mesh.n_cells()
    ];
    let mut pb = Problem::new(&mesh, k, Fluid::default()).unwrap();
    pb.set_pressure_everywhere(|x| x.x * x.y + x.z).unwrap();
    pb.set_source(|x| x.x).unwrap();
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| solve(&pb, Method::Rt0, &SolverParams::default()).unwrap())
    };
    let one = run(1);
    let two = run(2);
    let qmax = one.flux.iter().fold(0.0f64, |a, q| a.max(q.abs()));
    for (a, b) in one.flux.iter().zip(&two.flux) {
        assert!((a - b).abs() <= 1e-14 * qmax, "{a} vs {b}");
    }
    for (a, b) in one.pressure.iter().zip(&two.pressure) {
        assert!((a - b).abs() <= 1e-14, "{a} vs {b}");
    }
}

#[test]
fn amg_cg_is_bitwise_independent_of_the_thread_count() {
    use seepage::cases::Case;
    use seepage::solve::LinearSolver;
    // 16^3 hexes: 13k face unknowns, enough for several smoother blocks,
    // parallel CG chunks and parallel cell loops.
    let mesh = generate::named("hex-perturbed", 3, 16).unwrap();
    let pb = Case::Fvca6Test1.problem(&mesh).unwrap();
    let params = SolverParams {
        solver: LinearSolver::HybridAmgCg,
        ..Default::default()
    };
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| solve(&pb, Method::Mvem, &params).unwrap())
    };
    let (one, two) = (run(1), run(2));
    assert!(one.info.cg_iterations > 0);
    assert_eq!(one.info.cg_iterations, two.info.cg_iterations);
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&one.flux), bits(&two.flux));
    assert_eq!(bits(&one.pressure), bits(&two.pressure));
}

#[test]
fn amg_cg_works_in_any_units() {
    // The single-precision V-cycle scales each level by a power of two, so the
    // units do not matter: from K ~ 1e-45 m^2 to 1e+45 (the face matrix scales
    // like K / mu; unscaled, f32 underflows at the ends and CG breaks down
    // with NaN, checked by disabling the scaling) the iterations are the same
    // as for K ~ 1, and a clay (1e-20) is well inside.
    use seepage::solve::hybrid::{solve_hybrid, FaceSolverKind};
    let mesh = generate::named("hex-perturbed", 3, 8).unwrap();
    let mut iterations = Vec::new();
    for scale in [1e-45, 1e-20, 1.0, 1e20, 1e45] {
        let k = Permeability::from_row_major(3, &[1.0, 0.2, 0.0, 0.2, 1.0, 0.1, 0.0, 0.1, 0.5])
            .unwrap();
        let k = Permeability::new(3, *k.matrix() * scale).unwrap();
        let fluid = Fluid {
            viscosity: 1e-3,
            ..Fluid::default()
        };
        let mut pb = Problem::new(&mesh, vec![k; mesh.n_cells()], fluid).unwrap();
        pb.set_pressure("xmin", |x| 1e5 * (1.0 + x.y)).unwrap();
        pb.set_pressure("xmax", |_| 0.0).unwrap();
        let kind = FaceSolverKind::AmgCg {
            rtol: 1e-10,
            max_iter: 200,
        };
        let amg = solve_hybrid(&pb, Method::Mvem, kind, 3).unwrap();
        let chol = solve_hybrid(&pb, Method::Mvem, FaceSolverKind::Cholesky, 3).unwrap();
        for (a, b) in amg.pressure.iter().zip(&chol.pressure) {
            assert!((a - b).abs() <= 1e-8 * 2e5, "K x {scale:e}: {a} vs {b}");
        }
        let qmax = chol.flux.iter().fold(0.0f64, |m, q| m.max(q.abs()));
        assert!(qmax > 0.0 && qmax.is_finite());
        for (a, b) in amg.flux.iter().zip(&chol.flux) {
            assert!(
                (a - b).abs() <= 1e-8 * qmax,
                "K x {scale:e}: flux {a} vs {b}"
            );
        }
        iterations.push(amg.cg_iterations);
    }
    // Same iteration count whatever the units (the scaling is exact).
    assert!(
        iterations.iter().all(|&i| i == iterations[2]),
        "{iterations:?}"
    );
}

#[test]
fn amg_cg_matches_cholesky_and_converges_fast_under_anisotropy() {
    use seepage::cases::Case;
    use seepage::solve::hybrid::{solve_hybrid, FaceSolverKind};
    for (kind, n, method) in [
        ("hex", 12, Method::Mvem),
        ("tet-perturbed", 8, Method::Rt0),
        ("hex-kershaw", 8, Method::Mvem),
    ] {
        let mesh = generate::named(kind, 3, n).unwrap();
        for ratio in [1.0f64, 1e2, 1e3] {
            let r = nalgebra::Rotation3::from_euler_angles(0.3, 0.5, 0.7);
            let k = Permeability::principal_3d([1.0, 1.0 / ratio.sqrt(), 1.0 / ratio], *r.matrix())
                .unwrap();
            let mut pb = Problem::new(&mesh, vec![k; mesh.n_cells()], Fluid::default()).unwrap();
            let case = Case::Fvca6Test1;
            pb.set_pressure_everywhere(|x| case.pressure(x)).unwrap();
            pb.set_source(|x| x.x + x.y * x.z).unwrap();
            let amg = solve_hybrid(
                &pb,
                method,
                FaceSolverKind::AmgCg {
                    rtol: 1e-10,
                    max_iter: 1000,
                },
                0,
            )
            .unwrap();
            let chol = solve_hybrid(&pb, method, FaceSolverKind::Cholesky, 0).unwrap();
            let pmax = chol.pressure.iter().fold(0.0f64, |a, p| a.max(p.abs()));
            let dp = chol
                .pressure
                .iter()
                .zip(&amg.pressure)
                .fold(0.0f64, |a, (x, y)| a.max((x - y).abs()))
                / pmax;
            println!("{kind} n={n} ratio {ratio:e}: {} CG iterations to 1e-10, pressure difference {dp:.1e}", amg.cg_iterations);
            // Isotropic on uniform meshes: textbook AMG behaviour. Rotated
            // anisotropy (1e2-1e3) and Kershaw cells need many more iterations
            // with plain smoothed aggregation (measured: 46-475, docs/solvers.md),
            // a known gap tracked in issue 5; there only convergence is asserted.
            if ratio == 1.0 && kind != "hex-kershaw" {
                assert!(
                    amg.cg_iterations <= 30,
                    "{kind}: {} iterations",
                    amg.cg_iterations
                );
            }
            assert!(
                dp < 1e-8,
                "{kind} ratio {ratio}: AMG-CG differs from Cholesky by {dp:e}"
            );
        }
    }
    // Through the public interface the balance is at round-off (the balance
    // forest's correction) and Darcy's law holds to the AMG path's target.
    let mesh = generate::named("hex-distorted", 3, 10).unwrap();
    let pb = seepage::cases::Case::Fvca6Test1.problem(&mesh).unwrap();
    let s = solve(
        &pb,
        Method::Mvem,
        &SolverParams {
            solver: LinearSolver::HybridAmgCg,
            ..Default::default()
        },
    )
    .unwrap();
    assert!(
        s.info.mass_balance_max < 1e-14 && s.info.relative_residual < 1e-11,
        "{:?}",
        s.info
    );
    assert!(s.info.cg_iterations > 0);
}

#[test]
fn amg_setup_stays_finite_under_strong_anisotropy() {
    // Regression: lumping weak couplings of either sign onto the diagonal once
    // made a coarse diagonal NaN (tet RT0, rotated K with ratio 1e3).
    let mesh = generate::named("tet", 3, 12).unwrap();
    let case = seepage::cases::Case::AnisoRot3d { ratio: 1e3 };
    let pb = case.problem(&mesh).unwrap();
    let s = solve(
        &pb,
        Method::Rt0,
        &SolverParams {
            solver: LinearSolver::HybridAmgCg,
            ..Default::default()
        },
    )
    .unwrap();
    assert!(
        s.info.relative_residual < 1e-10 && s.info.mass_balance_max < 1e-12,
        "{:?}",
        s.info
    );
}

#[test]
fn matrix_free_residual_equals_the_assembled_one() {
    use seepage::assembly::{assemble, matvec, residual_norms};
    let mesh = generate::named("tet-perturbed", 3, 4).unwrap();
    for method in [Method::Rt0, Method::Mvem, Method::Tpfa] {
        let k = vec![
            Permeability::from_row_major(3, &[2.0, 0.3, 0.1, 0.3, 1.0, 0.2, 0.1, 0.2, 0.5])
                .unwrap();
            mesh.n_cells()
        ];
        let fluid = Fluid {
            viscosity: 1e-3,
            density: 1000.0,
            gravity: [0.0, 0.0, -9.81],
        };
        let mut pb = Problem::new(&mesh, k, fluid).unwrap();
        pb.set_pressure("xmin", |x| 1e4 + x.y).unwrap();
        pb.set_pressure("xmax", |_| 0.0).unwrap();
        pb.set_flux("ymin", -1e-3).unwrap();
        pb.set_source(|x| x.x).unwrap();
        let sys = assemble(&pb, method).unwrap();
        // An arbitrary state that honours the known fluxes.
        let nf = mesh.n_faces();
        let mut x: Vec<f64> = (0..nf + mesh.n_cells())
            .map(|i| ((i * 37) % 11) as f64 - 5.0)
            .collect();
        for (f, xf) in x.iter_mut().enumerate().take(nf) {
            if mesh.is_boundary_face(f) {
                let tagged_flux = mesh.face_tag(f) == Some("ymin");
                let pressure = matches!(mesh.face_tag(f), Some("xmin") | Some("xmax"));
                if tagged_flux {
                    *xf = -1e-3 * mesh.face_area(f);
                } else if !pressure {
                    *xf = 0.0;
                }
            }
        }
        let ax = matvec(&sys.matrix, &x);
        let r: f64 = sys
            .rhs
            .iter()
            .zip(&ax)
            .map(|(b, a)| (b - a).powi(2))
            .sum::<f64>()
            .sqrt();
        let b: f64 = sys.rhs.iter().map(|v| v * v).sum::<f64>().sqrt();
        let (r2, b2) = residual_norms(&pb, method, &x[..nf], &x[nf..]).unwrap();
        assert!(
            (r - r2).abs() <= 1e-12 * r && (b - b2).abs() <= 1e-12 * b,
            "{method:?}: {r} vs {r2}, {b} vs {b2}"
        );
    }
}

#[test]
fn auto_uses_amg_on_larger_3d_systems_and_falls_back_to_cholesky() {
    use seepage::cases::Case;
    use seepage::solve::LinearSolver;
    // 24^3 hexes: 43,200 faces, above AUTO_AMG_MIN_3D.
    let mesh = generate::named("hex", 3, 24).unwrap();
    assert!(mesh.n_faces() > seepage::solve::AUTO_AMG_MIN_3D);
    let iso = Case::Fvca6Test1.problem(&mesh).unwrap();
    let s = solve(&iso, Method::Mvem, &SolverParams::default()).unwrap();
    assert_eq!(s.info.solver, LinearSolver::HybridAmgCg);
    assert!(s.info.auto_fallback.is_none());
    // Rotated anisotropy 1e5: AMG-CG does not converge in the attempt's
    // iterations; Cholesky takes over and the answer is still accepted.
    let hard = Case::from_name("aniso-rot-3d")
        .unwrap()
        .with_contrast(1e5)
        .unwrap()
        .problem(&mesh)
        .unwrap();
    let s = solve(&hard, Method::Mvem, &SolverParams::default()).unwrap();
    assert_eq!(s.info.solver, LinearSolver::HybridCholesky);
    let why = s.info.auto_fallback.expect("fallback recorded");
    assert!(why.contains("did not reach"), "{why}");
    assert!(s.info.relative_residual <= 1e-9);
}

/// A single layer of hexahedra between two pressure boundaries has more
/// vertices than free faces (882 against 840 at 20 x 20 x 1): the AMG
/// hierarchy then aggregates the face system itself, without a vertex level.
/// Six layers (3087 vertices, 7040 free faces) get the vertex level. Either
/// way AMG-CG gives the Cholesky solution, conservative to round-off.
#[test]
fn amg_cg_on_thin_layers_with_and_without_vertex_level() {
    use seepage::mesh::generate::{structured, Distortion, Filling};
    use seepage::solve::hybrid::{FaceSolverKind, HybridSolver};
    for (layers, vertex_level) in [(1, false), (6, true)] {
        let mesh = structured(
            &[20, 20, layers],
            &[0.0, 0.0, 0.0],
            &[1.0, 1.0, 0.1],
            Filling::Boxes,
            Distortion::None,
        )
        .unwrap();
        let k = Permeability::from_row_major(3, &[1.0, 0.2, 0.0, 0.2, 1.0, 0.1, 0.0, 0.1, 0.5])
            .unwrap();
        let mut pb = Problem::new(&mesh, vec![k; mesh.n_cells()], Fluid::default()).unwrap();
        pb.set_pressure("zmin", |x| 1.0 + x.x).unwrap();
        pb.set_pressure("zmax", |x| x.y).unwrap();
        let kind = FaceSolverKind::AmgCg {
            rtol: 1e-12,
            max_iter: 500,
        };
        let h = HybridSolver::new(&pb, Method::Mvem, kind).unwrap();
        let levels = h.amg_level_sizes().unwrap().expect("an AMG solver");
        let vertices = 21 * 21 * (layers + 1);
        assert_eq!(
            levels[1].0 == vertices,
            vertex_level,
            "{layers} layer(s): {levels:?}"
        );
        let amg = h.solve_problem(&pb, 3).unwrap();
        let chol = HybridSolver::new(&pb, Method::Mvem, FaceSolverKind::Cholesky)
            .unwrap()
            .solve_problem(&pb, 3)
            .unwrap();
        assert!(amg.cg_iterations > 0);
        let dp = amg
            .pressure
            .iter()
            .zip(&chol.pressure)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        assert!(dp < 1e-10, "{layers} layer(s): pressures differ by {dp:e}");
        let imbalance = seepage::solve::mass_balance(&pb, &amg.flux)
            .into_iter()
            .fold(0.0f64, f64::max);
        assert!(
            imbalance < 1e-13,
            "{layers} layer(s): imbalance {imbalance:e}"
        );
    }
}

/// The residual the solves are judged by is relative to each block's own
/// terms [E2], so it does not depend on the units: the same flow in SI units
/// (K ~ 5e-8 m^2, mu = 1e-3 Pa s, a 1e-5 m^3/s inflow, pressures of a few
/// Pa) and in unit-free numbers is exact to round-off either way (||r|| /
/// ||b|| had reported 3.5e-8 for the SI TPFA solve, past the refusal
/// threshold, while the solution was exact).
#[test]
fn the_refusal_residual_does_not_depend_on_the_units() {
    let mesh = generate::structured(
        &[10, 20, 10],
        &[0.0; 3],
        &[0.1, 0.2, 0.1],
        generate::Filling::Boxes,
        generate::Distortion::None,
    )
    .unwrap();
    for (k, mu, inflow) in [(5.478e-8, 1e-3, 1e-5), (1.0, 1.0, 1.0)] {
        let fluid = Fluid {
            viscosity: mu,
            ..Fluid::default()
        };
        let k = Permeability::isotropic(3, k).unwrap();
        let mut pb = Problem::new(&mesh, vec![k; mesh.n_cells()], fluid).unwrap();
        pb.set_flux("ymin", -inflow / 0.01).unwrap();
        pb.set_pressure("ymax", |_| 0.0).unwrap();
        for solver in [LinearSolver::HybridCholesky, LinearSolver::SparseLu] {
            for method in [Method::Tpfa, Method::Mvem] {
                let s = solve(&pb, method, &params(solver)).unwrap();
                assert!(
                    s.info.relative_residual < 1e-14,
                    "K {:e}, {solver:?}, {method:?}: {:e}",
                    k.matrix()[(0, 0)],
                    s.info.relative_residual
                );
                let out: f64 = mesh.faces_with_tag("ymax").iter().map(|&f| s.flux[f]).sum();
                assert!((out - inflow).abs() <= 1e-12 * inflow);
            }
        }
    }
}
