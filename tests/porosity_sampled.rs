//! `PorosityMethod::Sampled` (src/pnm/cells.rs) on a tetrahedral mesh
//! against the exact sphere-box overlaps of the cubes the tetrahedra fill:
//! the solid of every cube is its tetrahedra's sum, so the two must agree
//! to the quadrature's share error, and the total to round-off.

use nalgebra::SVector;
use seepage::mesh::generate::{structured, Distortion, Filling};
use seepage::pnm::cells::cell_porosity;
use seepage::pnm::{FluidCells, PorosityMethod};
use seepage::rng::Rng;

#[test]
fn sampled_shares_on_tetrahedra_match_the_exact_cube_overlaps() {
    let n = 4;
    let tets = structured(
        &[n; 3],
        &[0.0; 3],
        &[1.0; 3],
        Filling::Simplices,
        Distortion::None,
    )
    .unwrap();
    // Random balls (reproducible), some inside one cube, most
    // crossing faces, edges and corners; all inside the box.
    let mut rng = Rng::new(12345);
    let mut u = || rng.uniform();
    let (mut x, mut r) = (Vec::new(), Vec::new());
    for _ in 0..40 {
        let ri = 0.02 + 0.05 * u();
        x.push(SVector::<f64, 3>::from_fn(|_, _| {
            ri + (1.0 - 2.0 * ri) * u()
        }));
        r.push(ri);
    }
    let grid = FluidCells::Grid {
        lo: [0.0; 3],
        hi: [1.0; 3],
        n: [n; 3],
    };
    let (exact, _) = cell_porosity::<3>(&grid, &x, &r, PorosityMethod::Overlap).unwrap();
    let mesh = FluidCells::Mesh(&tets);
    let (sampled, _) = cell_porosity::<3>(&mesh, &x, &r, PorosityMethod::Sampled).unwrap();
    let h3 = 1.0 / (n * n * n) as f64;
    let mut cube_solid = vec![0.0; n * n * n];
    for (c, phi) in sampled.iter().enumerate() {
        let g = tets.cell_centroid(c);
        let idx: Vec<usize> = (0..3).map(|k| (g[k] * n as f64).floor() as usize).collect();
        cube_solid[idx[0] + n * (idx[1] + n * idx[2])] += (1.0 - phi) * tets.cell_volume(c);
    }
    let v_mean = r
        .iter()
        .map(|r| 4.0 / 3.0 * std::f64::consts::PI * r.powi(3))
        .sum::<f64>()
        / r.len() as f64;
    let mut worst: f64 = 0.0;
    for (c, &phi) in exact.iter().enumerate() {
        worst = worst.max(((1.0 - phi) * h3 - cube_solid[c]).abs());
    }
    println!(
        "worst cube error {:.3e} of a mean ball volume",
        worst / v_mean
    );
    assert!(worst < 0.02 * v_mean, "{:e}", worst / v_mean);
    let total: f64 = cube_solid.iter().sum();
    let want: f64 = r
        .iter()
        .map(|r| 4.0 / 3.0 * std::f64::consts::PI * r.powi(3))
        .sum();
    assert!((total - want).abs() < 1e-12 * want, "{total:e} vs {want:e}");
}

#[test]
fn grid_overlaps_agree_between_a_grid_and_its_refinement() {
    // A ball that crosses one face of a coarse cell (the cap shortcut) often
    // crosses two or three of the fine cells (the general integrals): the
    // fine solids summed per coarse cell must equal the coarse ones.
    let mut rng = Rng::new(777);
    let mut u = || rng.uniform();
    let (mut x, mut r) = (Vec::new(), Vec::new());
    for _ in 0..200 {
        let ri = 0.01 + 0.04 * u();
        x.push(SVector::<f64, 3>::from_fn(|_, _| {
            ri + (1.0 - 2.0 * ri) * u()
        }));
        r.push(ri);
    }
    let n = 4;
    let coarse = FluidCells::Grid {
        lo: [0.0; 3],
        hi: [1.0; 3],
        n: [n; 3],
    };
    let fine = FluidCells::Grid {
        lo: [0.0; 3],
        hi: [1.0; 3],
        n: [2 * n; 3],
    };
    let (pc, _) = cell_porosity::<3>(&coarse, &x, &r, PorosityMethod::Overlap).unwrap();
    let (pf, _) = cell_porosity::<3>(&fine, &x, &r, PorosityMethod::Overlap).unwrap();
    let (hc, hf) = (1.0 / (n * n * n) as f64, 1.0 / (8 * n * n * n) as f64);
    let mut sum = vec![0.0; n * n * n];
    for (c, phi) in pf.iter().enumerate() {
        let (i, j, k) = (c % (2 * n), (c / (2 * n)) % (2 * n), c / (4 * n * n));
        sum[i / 2 + n * (j / 2 + n * (k / 2))] += (1.0 - phi) * hf;
    }
    for (c, phi) in pc.iter().enumerate() {
        let solid = (1.0 - phi) * hc;
        assert!(
            (solid - sum[c]).abs() < 1e-14,
            "cell {c}: {solid:e} vs {:e}",
            sum[c]
        );
    }
}
