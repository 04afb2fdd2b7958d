//! AMG-CG on the 7-point Poisson matrix of an m^3 grid (benchmarks/amg_vs_pyamg.sh):
//! cargo run --release --example amg_poisson -- 100
use seepage::solve::amg::{pcg, Amg, AmgParams, Csr};
use std::time::Instant;

fn poisson3d(m: usize) -> Csr {
    let n = m * m * m;
    let mut ptr = Vec::with_capacity(n + 1);
    ptr.push(0);
    let mut idx = Vec::with_capacity(7 * n);
    let mut val = Vec::with_capacity(7 * n);
    let id = |i: usize, j: usize, k: usize| i + m * (j + m * k);
    for k in 0..m {
        for j in 0..m {
            for i in 0..m {
                let mut row: Vec<(usize, f64)> = vec![(id(i, j, k), 6.0)];
                if k > 0 {
                    row.push((id(i, j, k - 1), -1.0));
                }
                if j > 0 {
                    row.push((id(i, j - 1, k), -1.0));
                }
                if i > 0 {
                    row.push((id(i - 1, j, k), -1.0));
                }
                if i + 1 < m {
                    row.push((id(i + 1, j, k), -1.0));
                }
                if j + 1 < m {
                    row.push((id(i, j + 1, k), -1.0));
                }
                if k + 1 < m {
                    row.push((id(i, j, k + 1), -1.0));
                }
                row.sort_by_key(|e| e.0);
                for (c, v) in row {
                    idx.push(c);
                    val.push(v);
                }
                ptr.push(idx.len());
            }
        }
    }
    Csr {
        n_rows: n,
        n_cols: n,
        ptr,
        idx,
        val,
    }
}

fn main() {
    let m: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse().unwrap())
        .unwrap_or(100);
    let a = poisson3d(m);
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
