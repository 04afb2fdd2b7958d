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
    let g = if mesh.dim() == 2 {
        [0.0, -9.81, 0.0]
    } else {
        [0.0, 0.0, -9.81]
    };
    let fluid = Fluid {
        viscosity: 1e-3,
        density: 1000.0,
        gravity: g,
    };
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
