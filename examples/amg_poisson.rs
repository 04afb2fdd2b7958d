//! AMG-CG on the 7-point Poisson matrix of an m^3 grid (benchmarks/amg_vs_pyamg.sh):
//! cargo run --release --example amg_poisson -- 100
use seepage::sparse::amg::{Amg, AmgParams};
use seepage::sparse::{pcg, Csr};
use std::time::Instant;

fn main() {
    let m: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse().unwrap())
        .unwrap_or(100);
    let a = Csr::laplacian(&[m, m, m]);
    let b: Vec<f64> = (0..a.n_rows)
        .map(|i| 1.0 + ((i * 7919) % 13) as f64 / 13.0)
        .collect();
    let t = Instant::now();
    let amg = Amg::new(a.clone(), &AmgParams::default()).unwrap();
    let setup = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let (_, info) = pcg(&a, &b, &amg, 1e-10, 200).unwrap();
    let solve = t.elapsed().as_secs_f64();
    eprintln!("levels (rows, nnz): {:?}", amg.level_sizes());
    println!(
        "{{\"n\": {}, \"levels\": {}, \"operator_complexity\": {:.3}, \"setup_s\": {setup:.3}, \"solve_s\": {solve:.3}, \"iterations\": {}, \"relative_residual\": {:.2e}}}",
        a.n_rows, amg.n_levels(), amg.operator_complexity(), info.iterations, info.relative_residual
    );
}
