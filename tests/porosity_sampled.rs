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

/// [N8]'s cap path is exact where it applies: on a mesh of cubes (the
/// sampled method, face planes from the mesh) a ball that crosses one, two
/// or three face planes of its cell whose caps do not meet inside it (for
/// perpendicular planes at distances s_i, s_j: s_i^2 + s_j^2 >= r^2) gives
/// every cube the exact sphere-box overlap of the grid.
#[test]
fn the_cap_shares_are_the_exact_overlaps_where_the_caps_do_not_meet() {
    let n = 4;
    let h = 1.0 / n as f64;
    let cubes = structured(
        &[n; 3],
        &[0.0; 3],
        &[1.0; 3],
        Filling::Boxes,
        Distortion::None,
    )
    .unwrap();
    // Each ball in a random cube, along each axis either clear of both
    // faces or at 0.72 r to 0.99 r from one (then s_i^2 + s_j^2 >= 1.04 r^2).
    let mut rng = Rng::new(777);
    let (mut x, mut r) = (Vec::new(), Vec::new());
    let mut several = 0;
    for _ in 0..60 {
        let ri = 0.02 + 0.06 * rng.uniform();
        let mut near = 0;
        let c = SVector::<f64, 3>::from_fn(|_, _| {
            let lo = h * rng.below(n as u64) as f64;
            if rng.uniform() < 0.6 {
                near += 1;
                let d = ri * (0.72 + 0.27 * rng.uniform());
                if rng.uniform() < 0.5 {
                    lo + d
                } else {
                    lo + h - d
                }
            } else {
                lo + ri + (h - 2.0 * ri) * rng.uniform()
            }
        });
        several += usize::from(near >= 2);
        x.push(c);
        r.push(ri);
    }
    assert!(several >= 10, "{several} balls cross two or three planes");
    let grid = FluidCells::Grid {
        lo: [0.0; 3],
        hi: [1.0; 3],
        n: [n; 3],
    };
    let (exact, _) = cell_porosity::<3>(&grid, &x, &r, PorosityMethod::Overlap).unwrap();
    let (sampled, _) =
        cell_porosity::<3>(&FluidCells::Mesh(&cubes), &x, &r, PorosityMethod::Sampled).unwrap();
    for (c, &phi) in sampled.iter().enumerate() {
        let g = cubes.cell_centroid(c);
        let idx: Vec<usize> = (0..3).map(|k| (g[k] / h).floor() as usize).collect();
        let e = exact[idx[0] + n * (idx[1] + n * idx[2])];
        assert!((phi - e).abs() < 1e-12, "cube {c}: {phi} vs {e}");
    }
}
