//! Phase timings of one large solve (development aid):
//! cargo run --release --example profile_phases -- hex 64 mvem amg-cg [refinement steps] [case]
use seepage::cases::Case;
use seepage::mesh::generate;
use seepage::postprocess::errors;
use seepage::solve::{solve, SolverParams};
use std::time::Instant;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let (kind, n, method, solver) = (
        &a[1],
        a[2].parse().unwrap(),
        a[3].parse().unwrap(),
        a[4].parse().unwrap(),
    );
    let case = Case::from_name(a.get(6).map_or("fvca6-1", |s| s.as_str())).unwrap();
    let t = Instant::now();
    let mesh = generate::named(kind, case.dim(), n).unwrap();
    println!(
        "mesh {:.2} s ({} cells, {} faces)",
        t.elapsed().as_secs_f64(),
        mesh.n_cells(),
        mesh.n_faces()
    );
    let t = Instant::now();
    let pb = case.problem(&mesh).unwrap();
    println!(
        "problem (K, BC, source quadrature) {:.2} s",
        t.elapsed().as_secs_f64()
    );
    let t = Instant::now();
    let refinement_steps = a.get(5).map(|s| s.parse().unwrap()).unwrap_or(3);
    let params = SolverParams {
        solver,
        refinement_steps,
        ..Default::default()
    };
    let s = solve(&pb, method, &params).unwrap();
    println!(
        "solve {:.2} s: local+setup {:.2} s, solve {:.2} s, cg iterations {}, refinement {}, balance {:.1e}, residual {:.1e}",
        t.elapsed().as_secs_f64(),
        s.info.t_assemble_s,
        s.info.t_solve_s,
        s.info.cg_iterations,
        s.info.refinement_steps, s.info.mass_balance_max, s.info.relative_residual
    );
    let t = Instant::now();
    let e = errors(
        &mesh,
        &s.flux,
        &s.pressure,
        |x| case.pressure(x),
        |x| case.velocity(x),
    );
    println!("errors {:.2} s: {e:?}", t.elapsed().as_secs_f64());
}
