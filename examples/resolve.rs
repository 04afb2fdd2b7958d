//! First solve vs re-solve with new tensors on the same mesh (HybridSolver reuse):
//! cargo run --release --example resolve -- hex 32 mvem
use seepage::cases::Case;
use seepage::mesh::generate;
use seepage::solve::hybrid::{FaceSolverKind, HybridSolver};
use seepage::tensor::Permeability;
use std::time::Instant;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let (kind, n, method) = (&a[1], a[2].parse().unwrap(), a[3].parse().unwrap());
    let mesh = generate::named(kind, 3, n).unwrap();
    let pb = Case::Fvca6Test1.problem(&mesh).unwrap();
    for (name, fk) in [
        ("cholesky", FaceSolverKind::Cholesky),
        (
            "amg-cg",
            FaceSolverKind::AmgCg {
                rtol: 1e-12,
                max_iter: 1000,
            },
        ),
    ] {
        let t = Instant::now();
        let mut solver = HybridSolver::new(&pb, method, fk).unwrap();
        let first = solver.solve_problem(&pb, 3).unwrap();
        let t_first = t.elapsed().as_secs_f64();
        // New tensors (scaled and perturbed per cell), same boundary faces.
        let mut pb2 = pb.clone();
        for (c, k) in pb2.permeability.iter_mut().enumerate() {
            *k = Permeability::new(3, *k.matrix() * (1.0 + 0.5 * ((c % 7) as f64) / 7.0)).unwrap();
        }
        let t = Instant::now();
        solver.update(&pb2).unwrap();
        let second = solver.solve_problem(&pb2, 3).unwrap();
        let t_update = t.elapsed().as_secs_f64();
        let mut solver = HybridSolver::new(&pb, method, fk).unwrap();
        let t = Instant::now();
        solver.update_reusing_preconditioner(&pb2).unwrap();
        let third = solver.solve_problem(&pb2, 3).unwrap();
        let t_reuse = t.elapsed().as_secs_f64();
        let dp = second
            .pressure
            .iter()
            .zip(&third.pressure)
            .fold(0.0f64, |a, (x, y)| a.max((x - y).abs()));
        println!(
            "{{\"mesh\": \"{kind}\", \"n\": {n}, \"face_solver\": \"{name}\", \"unknowns\": {}, \"first_s\": {t_first:.3}, \"update_s\": {t_update:.3}, \"reuse_s\": {t_reuse:.3}, \"speedup_update\": {:.2}, \"speedup_reuse\": {:.2}, \"cg_first\": {}, \"cg_update\": {}, \"cg_reuse\": {}, \"max_dp\": {dp:.1e}}}",
            first.unknowns, t_first / t_update, t_first / t_reuse, first.cg_iterations, second.cg_iterations, third.cg_iterations
        );
    }
}
