//! First solve vs re-solve with new tensors on the same mesh (a solve `Session`):
//! cargo run --release --example resolve -- hex 32 mvem [local|scattered] [repetitions]
//!
//! Each time is the median of `repetitions` (default 5) runs in this process,
//! each from a fresh solver, so that one slow run on a shared machine does
//! not make the ratio.
//!
//! `local` (default) imitates one erosion step: K grows by 20 % in a ball of
//! radius 0.15 (about 1.4 % of the cells); `scattered` multiplies K in every
//! cell by 1 + 0.5 (c mod 7) / 7 (up to 43 %, no spatial correlation).
//! Three ways to re-solve: `set_permeability` (new factorization / hierarchy),
//! `reuse` (`reuse_preconditioner`: the old factorization or
//! hierarchy preconditions CG on the new matrix), and `reuse + warm start`
//! (also starting CG from the previous face pressures).
use seepage::cases::Case;
use seepage::mesh::generate;
use seepage::solve::{LinearSolver, Session, SessionOptions, SolverParams};
use seepage::tensor::{Permeability, Vec3};
use std::time::Instant;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let (kind, n, method) = (&a[1], a[2].parse().unwrap(), a[3].parse().unwrap());
    let change = a.get(4).map_or("local", |s| s.as_str());
    let reps: usize = a.get(5).map_or(5, |s| s.parse().expect("repetitions"));
    let median = |mut v: Vec<f64>| {
        v.sort_by(|x, y| x.total_cmp(y));
        v[v.len() / 2]
    };
    let mesh = generate::named(kind, 3, n).unwrap();
    let pb = Case::Fvca6Test1.problem(&mesh).unwrap();
    let mut pb2 = pb.clone();
    let centre = Vec3::new(0.5, 0.5, 0.5);
    let k2: Vec<Permeability> = (pb.permeability().iter().enumerate())
        .map(|(c, k)| {
            let factor = match change {
                "scattered" => 1.0 + 0.5 * ((c % 7) as f64) / 7.0,
                _ if (mesh.cell_centroid(c) - centre).norm() < 0.15 => 1.2,
                _ => 1.0,
            };
            Permeability::new(3, *k.matrix() * factor).unwrap()
        })
        .collect();
    pb2.set_permeability(k2.clone()).unwrap();
    for (name, solver) in [
        ("cholesky", LinearSolver::HybridCholesky),
        ("amg-cg", LinearSolver::HybridAmgCg),
    ] {
        let options = |reuse_preconditioner: bool, warm_start: bool| SessionOptions {
            params: SolverParams {
                solver,
                cg_rtol: 1e-12,
                cg_max_iter: 1000,
                ..Default::default()
            },
            reuse_preconditioner,
            warm_start,
            inexact: None,
        };
        let (mut t_first, mut t_update, mut t_reuse, mut t_warm) = (vec![], vec![], vec![], vec![]);
        let (mut first, mut second, mut third, mut fourth) = (None, None, None, None);
        for _ in 0..reps {
            let t = Instant::now();
            let mut session = Session::new(pb.clone(), method, options(false, false)).unwrap();
            let out = session.solve().unwrap();
            t_first.push(t.elapsed().as_secs_f64());
            let t = Instant::now();
            session.set_permeability(k2.clone()).unwrap();
            second = Some(session.solve().unwrap());
            t_update.push(t.elapsed().as_secs_f64());
            for (warm, times, slot) in [
                (false, &mut t_reuse, &mut third),
                (true, &mut t_warm, &mut fourth),
            ] {
                let mut session = Session::new(pb.clone(), method, options(true, warm)).unwrap();
                session.solve().unwrap();
                let t = Instant::now();
                session.set_permeability(k2.clone()).unwrap();
                *slot = Some(session.solve().unwrap());
                times.push(t.elapsed().as_secs_f64());
            }
            first = Some(out);
        }
        let (first, second, third, fourth) = (
            first.unwrap(),
            second.unwrap(),
            third.unwrap(),
            fourth.unwrap(),
        );
        let (t_first, t_update, t_reuse, t_warm) = (
            median(t_first),
            median(t_update),
            median(t_reuse),
            median(t_warm),
        );
        let dp = |x: &[f64]| {
            second
                .pressure
                .iter()
                .zip(x)
                .fold(0.0f64, |a, (x, y)| a.max((x - y).abs()))
        };
        println!(
            "{{\"mesh\": \"{kind}\", \"n\": {n}, \"change\": \"{change}\", \"face_solver\": \"{name}\", \"unknowns\": {}, \"first_s\": {t_first:.3}, \"update_s\": {t_update:.3}, \"reuse_s\": {t_reuse:.3}, \"reuse_warm_s\": {t_warm:.3}, \"speedup_update\": {:.2}, \"speedup_reuse\": {:.2}, \"speedup_reuse_warm\": {:.2}, \"cg_first\": {}, \"cg_update\": {}, \"cg_reuse\": {}, \"cg_reuse_warm\": {}, \"max_dp_reuse\": {:.1e}, \"max_dp_warm\": {:.1e}}}",
            first.info.unknowns,
            t_first / t_update,
            t_first / t_reuse,
            t_first / t_warm,
            first.info.cg_iterations,
            second.info.cg_iterations,
            third.info.cg_iterations,
            fourth.info.cg_iterations,
            dp(&third.pressure),
            dp(&fourth.pressure)
        );
    }
}
