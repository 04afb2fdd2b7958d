//! Pore-network tensor builder: limits (isotropic lattice, stretched lattice),
//! properties on random packings (proptest), the geometric pieces against
//! independent computations, and degenerate input.

use nalgebra::{Matrix3, Rotation3, SVector, Vector2, Vector3};
use proptest::prelude::*;
use seepage::pnm::pipe::{bacon, bacon_t, bacon_throat, cylinder, BaconParams};
use seepage::pnm::pore::pore_ball;
use seepage::pnm::{build, FluidCells, Packing, PipeKind, PnmParams, PnmResult};
use std::f64::consts::PI;

/// Uniform deviates in [0, 1) from the crate's generator.
fn rng(seed: u64) -> impl FnMut() -> f64 {
    let mut r = seepage::rng::Rng::new(seed);
    move || r.uniform()
}

fn lattice3(n: [usize; 3], h: [f64; 3], r: f64) -> Packing<3> {
    let mut centers = Vec::new();
    for k in 0..n[2] {
        for j in 0..n[1] {
            for i in 0..n[0] {
                centers.push(Vector3::new(
                    h[0] * (i as f64 + 0.5),
                    h[1] * (j as f64 + 0.5),
                    h[2] * (k as f64 + 0.5),
                ));
            }
        }
    }
    let radii = vec![r; centers.len()];
    Packing { centers, radii }
}

fn grid3(hi: [f64; 3], n: [usize; 3]) -> FluidCells<'static> {
    FluidCells::Grid {
        lo: [0.0; 3],
        hi,
        n,
    }
}

fn interior(n: [usize; 3], c: usize) -> bool {
    let idx = [c % n[0], (c / n[0]) % n[1], c / (n[0] * n[1])];
    (0..3).all(|k| idx[k] > 0 && idx[k] + 1 < n[k])
}

#[test]
fn simple_cubic_lattice_is_isotropic_with_porosity_one_minus_pi_over_six() {
    // The paper's validation packing: r = 2.5 mm, spacing 5 mm, 1 cm cells.
    // Pore centres lie exactly on cell faces: the shared-face rule matters.
    let (np, nc) = (12, [6, 6, 6]);
    let p = lattice3([np; 3], [0.005; 3], 0.0025);
    let res = build(&p, &[], &[], &grid3([0.06; 3], nc), &PnmParams::default()).unwrap();
    let m = np - 1;
    assert_eq!(res.report.flat_removed, 0);
    assert_eq!(res.report.pores, m * m * m, "one pore per lattice cube");
    assert_eq!(res.report.pipes_a, 3 * m * m * (m - 1));
    assert_eq!(res.report.pipes_b, 0);
    for pipe in &res.network.pipes {
        let axis = pipe
            .direction
            .iter()
            .filter(|v| v.abs() > 1.0 - 1e-12)
            .count();
        assert_eq!(axis, 1, "pipes only along the axes: {:?}", pipe.direction);
    }
    let phi = 1.0 - PI / 6.0;
    let mut checked = 0;
    for (c, t) in res.cells.iter().enumerate() {
        if !interior(nc, c) {
            continue;
        }
        checked += 1;
        assert!((t.phi - phi).abs() < 1e-12, "cell {c}: phi {}", t.phi);
        let dev = (t.k - Matrix3::identity() * t.kbar).abs().max();
        assert!(dev <= 1e-12 * t.kbar, "cell {c}: K - kbar I = {dev:e}");
        let kc = phi.powi(3) * 0.005f64.powi(2) / (180.0 * (1.0 - phi).powi(2));
        assert!((t.kbar - kc).abs() < 1e-12 * kc);
    }
    assert_eq!(checked, 64);
}

#[test]
fn stretched_lattice_flows_along_its_open_layers() {
    // Simple cubic lattice stretched 1.3x along z: the spheres touch within
    // each layer and gaps open between layers, so the fluid runs along the
    // layers and x, y are the major axes (network flow). Eq. 22 weights
    // pipes by volume, so the longer z pipes make z its major axis: the
    // paper's model disagrees with the physics here (docs/theory.md [N12]).
    let h = [0.005, 0.005, 0.0065];
    let p = lattice3([10, 10, 10], h, 0.0025);
    let hi = [0.05, 0.05, 0.065];
    let nc = [5, 5, 5];
    let res = build(&p, &[], &[], &grid3(hi, nc), &PnmParams::default()).unwrap();
    let t = &res.cells[62]; // the central cell
    assert!((t.k.trace() - 3.0 * t.kbar).abs() < 1e-12 * t.kbar);
    let eq22_z = t.k[(2, 2)] / (t.k.trace() / 3.0);
    // The network of the interior: one pore per lattice box, pipes along the
    // axes only, all of one conductance g_a per axis, so the network tensor is
    // k_aa = g_a h_a / (h_b h_c) exactly.
    // An inner box with faces midway between pore layers.
    let (lo, up) = (
        Vector3::new(0.0125, 0.0125, 2.5 * h[2]),
        Vector3::new(0.0375, 0.0375, 7.5 * h[2]),
    );
    let flow = seepage::pnm::flow::permeability(&res.network, &lo, &up, 0.0).unwrap();
    let mut g = [Vec::new(), Vec::new(), Vec::new()];
    for pipe in &res.network.pipes {
        let a = pipe.direction.iamax();
        assert!(
            pipe.direction[a].abs() > 1.0 - 1e-12,
            "{:?}",
            pipe.direction
        );
        let c = res.network.pores[pipe.pores[0] as usize].center;
        if (0..3).all(|k| c[k] > lo[k] && c[k] < up[k]) {
            g[a].push(pipe.conductance);
        }
    }
    for a in 0..3 {
        let g0 = g[a][0];
        assert!(g[a].iter().all(|v| (v - g0).abs() <= 1e-12 * g0));
        let (b, c) = ((a + 1) % 3, (a + 2) % 3);
        let want = g0 * h[a] / (h[b] * h[c]);
        let got = flow.k[(a, a)];
        assert!(
            (got - want).abs() <= 1e-9 * want,
            "axis {a}: {got:e} vs {want:e}"
        );
    }
    assert!(flow.k.abs().max() - flow.k.diagonal().abs().max() <= 0.0);
    assert!((flow.k[(0, 0)] - flow.k[(1, 1)]).abs() <= 1e-12 * flow.k[(0, 0)]);
    let net_z = flow.k[(2, 2)] / (flow.k.trace() / 3.0);
    assert!(net_z < 0.5, "network kzz / mean {net_z}");
    eprintln!(
        "stretched lattice: kzz / mean = {eq22_z:.3} (Eq. 22), {net_z:.3} (network flow); \
         network kxx / kzz = {:.2}",
        flow.k[(0, 0)] / flow.k[(2, 2)]
    );
}

fn random_packing(seed: u64, n: usize) -> Packing<3> {
    let mut u = rng(seed);
    let centers: Vec<Vector3<f64>> = (0..n).map(|_| Vector3::new(u(), u(), u())).collect();
    let radii = (0..n).map(|_| 0.02 + 0.03 * u()).collect();
    Packing { centers, radii }
}

fn one_big_cell() -> FluidCells<'static> {
    // Holds the unit cube turned about its centre (pore centres lie in their
    // tetrahedra, so in the hull of the particles).
    FluidCells::Grid {
        lo: [-0.5; 3],
        hi: [1.5; 3],
        n: [1, 1, 1],
    }
}

fn check_tensors<const D: usize>(res: &PnmResult<D>) {
    for (c, t) in res.cells.iter().enumerate() {
        let k = t.k;
        assert!(
            (k - k.transpose()).abs().max() <= 1e-15 * t.kbar,
            "cell {c} not symmetric"
        );
        let ev = k.symmetric_eigen().eigenvalues;
        assert!(ev.min() >= -1e-12 * t.kbar, "cell {c}: eigenvalues {ev}");
        assert!(
            (k.trace() - D as f64 * t.kbar).abs() <= 1e-12 * t.kbar,
            "cell {c}: trace {} vs {} kbar",
            k.trace(),
            D
        );
        if D == 2 {
            assert!((0..3).all(|i| k[(2, i)] == 0.0 && k[(i, 2)] == 0.0));
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    #[test]
    fn random_packings_give_symmetric_psd_tensors_with_trace_d_kbar(seed in any::<u64>(), n in 20usize..120) {
        let p = random_packing(seed, n);
        let fluid = grid3([1.0; 3], [2, 2, 2]);
        let res = build(&p, &[], &[], &fluid, &PnmParams::default()).unwrap();
        check_tensors(&res);
    }

    #[test]
    fn tensors_are_invariant_under_permutation_and_translation(seed in any::<u64>(), n in 20usize..80) {
        let p = random_packing(seed, n);
        let fluid = grid3([1.0; 3], [2, 2, 2]);
        let base = build(&p, &[], &[], &fluid, &PnmParams::default()).unwrap();
        // Reverse the particle order.
        let q = Packing { centers: p.centers.iter().rev().copied().collect(), radii: p.radii.iter().rev().copied().collect() };
        let perm = build(&q, &[], &[], &fluid, &PnmParams::default()).unwrap();
        // Translate particles and cells by an offset exact in binary.
        let t = Vector3::new(0.25, -0.5, 1.0);
        let moved = Packing { centers: p.centers.iter().map(|c| c + t).collect(), radii: p.radii.clone() };
        let fluid_t = FluidCells::Grid { lo: [0.25, -0.5, 1.0], hi: [1.25, 0.5, 2.0], n: [2, 2, 2] };
        let trans = build(&moved, &[], &[], &fluid_t, &PnmParams::default()).unwrap();
        for other in [&perm, &trans] {
            prop_assert_eq!(base.report.pores, other.report.pores);
            for (a, b) in base.cells.iter().zip(&other.cells) {
                prop_assert!((a.k - b.k).abs().max() <= 1e-9 * a.kbar, "{} vs {}", a.k, b.k);
                prop_assert!((a.phi - b.phi).abs() <= 1e-12);
            }
        }
    }

    #[test]
    fn rotating_the_packing_rotates_the_tensor(seed in any::<u64>(), n in 20usize..80, ax in 0.0f64..PI, ay in 0.0f64..PI, az in 0.0f64..PI) {
        let p = random_packing(seed, n);
        let base = build(&p, &[], &[], &one_big_cell(), &PnmParams::default()).unwrap();
        let rot = Rotation3::from_euler_angles(ax, ay, az);
        let centre = Vector3::new(0.5, 0.5, 0.5);
        let q = Packing { centers: p.centers.iter().map(|c| rot * (c - centre) + centre).collect(), radii: p.radii.clone() };
        let turned = build(&q, &[], &[], &one_big_cell(), &PnmParams::default()).unwrap();
        prop_assert_eq!(base.report.pipes_outside, 0);
        prop_assert_eq!(turned.report.pipes_outside, 0);
        let r = rot.matrix();
        let expect = r * base.cells[0].k * r.transpose();
        let got = turned.cells[0].k;
        prop_assert!((expect - got).abs().max() <= 1e-9 * base.cells[0].kbar, "{} vs {}", expect, got);
    }

    #[test]
    fn random_2d_packings_give_2x2_tensors_with_trace_2_kbar(seed in any::<u64>(), n in 10usize..100) {
        let mut u = rng(seed);
        let centers: Vec<Vector2<f64>> = (0..n).map(|_| Vector2::new(u(), u())).collect();
        let radii = (0..n).map(|_| 0.01 + 0.02 * u()).collect();
        let p = Packing { centers, radii };
        let fluid = FluidCells::Grid { lo: [0.0; 3], hi: [1.0, 1.0, 0.0], n: [3, 3, 1] };
        let res = build(&p, &[], &[], &fluid, &PnmParams::default()).unwrap();
        prop_assert_eq!(res.report.dim, 2);
        check_tensors(&res);
    }
}

#[test]
fn square_lattice_of_disks_is_isotropic_in_2d() {
    let n = 12;
    let mut centers = Vec::new();
    for j in 0..n {
        for i in 0..n {
            centers.push(Vector2::new(
                0.005 * (i as f64 + 0.5),
                0.005 * (j as f64 + 0.5),
            ));
        }
    }
    let radii = vec![0.0025; centers.len()];
    let p = Packing { centers, radii };
    let nc = [6, 6, 1];
    let fluid = FluidCells::Grid {
        lo: [0.0; 3],
        hi: [0.06, 0.06, 0.0],
        n: nc,
    };
    let res = build(&p, &[], &[], &fluid, &PnmParams::default()).unwrap();
    assert_eq!(res.report.pores, (n - 1) * (n - 1));
    let phi = 1.0 - PI / 4.0;
    for (c, t) in res.cells.iter().enumerate() {
        let (i, j) = (c % 6, c / 6);
        if i == 0 || j == 0 || i == 5 || j == 5 {
            continue;
        }
        assert!((t.phi - phi).abs() < 1e-13, "cell {c}: phi {}", t.phi);
        let mut id2 = Matrix3::zeros();
        id2[(0, 0)] = 1.0;
        id2[(1, 1)] = 1.0;
        assert!(
            (t.k - id2 * t.kbar).abs().max() <= 1e-12 * t.kbar,
            "{}",
            t.k
        );
    }
}

#[test]
fn pore_ball_matches_brute_force_maximization() {
    // The tangent ball maximizes min_k (|c - x_k| - r_k) over c when its centre
    // lies inside the tetrahedron; find that maximum by compass search.
    let mut u = rng(42);
    let mut inside = 0;
    for trial in 0..40 {
        let base = [
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(0.5, 0.87, 0.0),
            Vector3::new(0.5, 0.29, 0.82),
        ];
        let x: Vec<Vector3<f64>> = base
            .iter()
            .map(|b| b + Vector3::new(u() - 0.5, u() - 0.5, u() - 0.5) * 0.2)
            .collect();
        let r: Vec<f64> = (0..4).map(|_| 0.1 + 0.25 * u()).collect();
        let ball = pore_ball(&x, &r).unwrap();
        let g = |c: &Vector3<f64>| {
            (0..4)
                .map(|k| (c - x[k]).norm() - r[k])
                .fold(f64::INFINITY, f64::min)
        };
        // Independent solve: minimize the spread of |c - x_k| - r_k (smooth,
        // zero exactly at the tangent ball) by compass search from the centroid.
        let spread = |c: &Vector3<f64>| {
            let v: Vec<f64> = (0..4).map(|k| (c - x[k]).norm() - r[k]).collect();
            let m = v.iter().sum::<f64>() / 4.0;
            v.iter().map(|a| (a - m).powi(2)).sum::<f64>()
        };
        let mut c = (x[0] + x[1] + x[2] + x[3]) / 4.0;
        let mut step = 0.1;
        while step > 1e-13 {
            let mut moved = false;
            for d in 0..3 {
                for s in [-1.0, 1.0] {
                    let mut t = c;
                    t[d] += s * step;
                    if spread(&t) < spread(&c) {
                        c = t;
                        moved = true;
                    }
                }
            }
            if !moved {
                step *= 0.5;
            }
        }
        assert!(
            (ball.radius - g(&c)).abs() < 1e-9,
            "trial {trial}: {} vs {}",
            ball.radius,
            g(&c)
        );
        // With the centre inside the tetrahedron (0 in the hull of the
        // gradients of g) it is a local maximum of the clearance g.
        let m = nalgebra::Matrix3::from_columns(&[x[1] - x[0], x[2] - x[0], x[3] - x[0]]);
        let l = m.try_inverse().unwrap() * (ball.center - x[0]);
        if l.min() > 0.0 && l.sum() < 1.0 {
            inside += 1;
            for _ in 0..200 {
                let dir = Vector3::new(u() - 0.5, u() - 0.5, u() - 0.5) * 1e-4;
                assert!(
                    g(&(ball.center + dir)) <= ball.radius + 1e-15,
                    "trial {trial}"
                );
            }
        }
        assert!((ball.center - c).norm() < 1e-6, "trial {trial}");
        for k in 0..4 {
            let res = (ball.center - x[k]).norm() - (r[k] + ball.radius);
            assert!(res.abs() < 1e-13, "tangency residual {res:e}");
        }
    }
    assert!(inside >= 20, "only {inside} centres inside");
}

fn simpson(f: impl Fn(f64) -> f64, a: f64, b: f64, m: usize) -> f64 {
    let h = (b - a) / m as f64;
    let mut s = f(a) + f(b);
    for i in 1..m {
        s += f(a + i as f64 * h) * if i % 2 == 1 { 4.0 } else { 2.0 };
    }
    s * h / 3.0
}

#[test]
fn bacon_bond_is_continuous_and_its_volume_matches_quadrature() {
    let p = BaconParams::default();
    // With n = 0.5 and very unequal pores the throat formula lands inside the
    // small pore's sphere: that is reported, not hidden.
    let clamped = bacon(3, 1.5, 0.2, 0.6, &BaconParams { n: 0.5, ..p });
    assert!(clamped.throat_clamped);
    for &(d, ri, rj, n) in &[
        (1.0, 0.3, 0.2, 1.0),
        (2.0, 0.5, 0.9, 2.0),
        (1.0, 0.25, 0.25, 0.0),
        (1.5, 0.2, 0.6, 1.0),
    ] {
        let pp = BaconParams { n, ..p };
        let g = bacon(3, d, ri, rj, &pp);
        let n_eff = if ri == rj { 0.0 } else { n };
        let (bi, bj) = (ri / d, rj / d);
        let (ti, tj) = (bacon_t(bi, p.beta, n_eff), bacon_t(bj, p.beta, n_eff));
        let (xf, xg) = (bi * p.beta.cos(), 1.0 - bj * p.beta.cos());
        // The bond meets each sphere: r(xi_F) = Rbar_i sin(beta), r(xi_G) = Rbar_j sin(beta).
        assert!((ti * (1.0 - xf).powf(n_eff) - bi * p.beta.sin()).abs() < 1e-15);
        assert!((tj * xg.powf(n_eff) - bj * p.beta.sin()).abs() < 1e-15);
        let xe = bacon_throat(ti, tj, bi, bj, n_eff);
        assert!(
            !g.throat_clamped && xf < xe && xe < xg,
            "throat {xe} outside [{xf}, {xg}]"
        );
        if n_eff > 0.0 {
            assert!(
                (ti * (1.0 - xe).powf(n_eff) - tj * xe.powf(n_eff)).abs() < 1e-14,
                "profiles meet at the throat"
            );
        }
        assert!((g.offset - xe * d).abs() < 1e-15 * d);
        let left = simpson(|x| (ti * (1.0 - x).powf(n_eff)).powi(2), xf, xe, 20000);
        let right = simpson(|x| (tj * x.powf(n_eff)).powi(2), xe, xg, 20000);
        let v = PI * d.powi(3) * (left + right);
        assert!(((g.volume - v) / v).abs() < 1e-12, "{} vs {v}", g.volume);
        // 2D: channel area 2 d^2 int r.
        let g2 = bacon(2, d, ri, rj, &pp);
        let a = 2.0
            * d
            * d
            * (simpson(|x| ti * (1.0 - x).powf(n_eff), xf, xe, 20000)
                + simpson(|x| tj * x.powf(n_eff), xe, xg, 20000));
        assert!(((g2.volume - a) / a).abs() < 1e-12);
    }
}

#[test]
fn cylinder_radius_and_centroid_are_the_sphere_intersection_circle() {
    for &(d, ri, rj) in &[(1.0, 0.7, 0.6), (1.0, 0.3, 1.1), (2.0, 1.5, 0.9)] {
        let g = cylinder(3, d, ri, rj);
        // Intersection plane at distance a from centre i: a^2 + rho^2 = ri^2,
        // (d - a)^2 + rho^2 = rj^2.
        let a = (d * d + ri * ri - rj * rj) / (2.0 * d);
        let rho = (ri * ri - a * a).sqrt();
        assert!(
            (g.throat_radius - rho).abs() < 1e-14,
            "{} vs {rho}",
            g.throat_radius
        );
        assert!(((d - g.offset).powi(2) + rho * rho - rj * rj).abs() < 1e-13);
        assert!((g.volume - PI * rho * rho * ri.min(rj) / 10.0).abs() < 1e-15);
    }
    // The plane may lie behind centre i (large pore j): negative offset.
    assert!(cylinder(3, 1.0, 0.3, 1.1).offset < 0.0);
}

#[test]
fn degenerate_input_gives_errors_never_panics() {
    let fluid = grid3([1.0; 3], [2, 2, 2]);
    let p = PnmParams::default();
    let few = Packing {
        centers: vec![Vector3::zeros(), Vector3::x(), Vector3::y()],
        radii: vec![0.1; 3],
    };
    assert!(build(&few, &[], &[], &fluid, &p)
        .unwrap_err()
        .to_string()
        .contains("at least 4"));
    let mut dup = random_packing(3, 30);
    dup.centers[17] = dup.centers[5];
    let e = build(&dup, &[], &[], &fluid, &p).unwrap_err().to_string();
    assert!(e.contains("points 5 and 17 coincide"), "{e}");
    let mut flat = random_packing(4, 30);
    for c in &mut flat.centers {
        c.z = 0.5;
    }
    assert!(build(&flat, &[], &[], &fluid, &p)
        .unwrap_err()
        .to_string()
        .contains("coplanar"));
    let mut bad = random_packing(5, 30);
    bad.radii[7] = -1.0;
    assert!(build(&bad, &[], &[], &fluid, &p)
        .unwrap_err()
        .to_string()
        .contains("particle 7"));
    bad.radii[7] = f64::NAN;
    assert!(build(&bad, &[], &[], &fluid, &p)
        .unwrap_err()
        .to_string()
        .contains("particle 7"));
    // Heavily overlapping particles: no panic; either a clear porosity error
    // or a network with counted failures.
    let mut fat = random_packing(6, 60);
    for r in &mut fat.radii {
        *r = 0.4;
    }
    match build(&fat, &[], &[], &fluid, &p) {
        Ok(res) => check_tensors(&res),
        Err(e) => assert!(e.to_string().contains("porosity"), "{e}"),
    }
    // 2D: collinear disks.
    let line = Packing {
        centers: (0..10).map(|i| Vector2::new(i as f64 * 0.1, 0.2)).collect(),
        radii: vec![0.01; 10],
    };
    let f2 = FluidCells::Grid {
        lo: [0.0; 3],
        hi: [1.0, 1.0, 0.0],
        n: [2, 2, 1],
    };
    assert!(build(&line, &[], &[], &f2, &p)
        .unwrap_err()
        .to_string()
        .contains("collinear"));
}

#[test]
fn coarse_subset_and_wall_contact_points_enter_the_network() {
    let mut pk = random_packing(8, 200);
    let mut u = rng(9);
    for r in pk.radii.iter_mut().take(150) {
        *r = 0.005 + 0.002 * u(); // fines
    }
    let fluid = grid3([1.0; 3], [2, 2, 2]);
    let params = PnmParams {
        network_radius_min: Some(0.02),
        ..Default::default()
    };
    let walls: Vec<SVector<f64, 3>> = (0..20).map(|_| Vector3::new(u(), u(), 0.0)).collect();
    let all = build(&pk, &[], &[], &fluid, &PnmParams::default()).unwrap();
    let coarse = build(&pk, &walls, &[], &fluid, &params).unwrap();
    assert_eq!(coarse.report.network_points, 50 + 20);
    assert_eq!(all.report.network_points, 200);
    // Porosity counts every particle either way.
    for (a, b) in all.cells.iter().zip(&coarse.cells) {
        assert_eq!(a.phi, b.phi);
    }
    check_tensors(&coarse);
    assert!(coarse.network.pipes.iter().all(|p| p.kind != PipeKind::C));
}

#[test]
fn a_general_mesh_gives_the_grid_result_by_point_location() {
    use seepage::mesh::generate::{structured, Distortion, Filling};
    use seepage::pnm::PorosityMethod;
    let p = random_packing(21, 150);
    let params = PnmParams {
        porosity: PorosityMethod::Centroid,
        ..Default::default()
    };
    let grid = build(&p, &[], &[], &grid3([1.0; 3], [3, 2, 2]), &params).unwrap();
    let mesh = structured(
        &[3, 2, 2],
        &[0.0; 3],
        &[1.0; 3],
        Filling::Boxes,
        Distortion::None,
    )
    .unwrap();
    let on_mesh = build(&p, &[], &[], &FluidCells::Mesh(&mesh), &params).unwrap();
    assert_eq!(grid.report.pipes_outside, on_mesh.report.pipes_outside);
    for (a, b) in grid.cells.iter().zip(&on_mesh.cells) {
        assert!((a.k - b.k).abs().max() <= 1e-12 * a.kbar);
        assert!((a.phi - b.phi).abs() <= 1e-14);
    }
    // Overlap porosity needs the Cartesian grid.
    let e = build(
        &p,
        &[],
        &[],
        &FluidCells::Mesh(&mesh),
        &PnmParams::default(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("not implemented"), "{e}");
}

/// Checks that `ball` is the maximum of the clearance over the simplex:
/// centre inside (barycentric >= -1e-12), clearance equal to its radius,
/// and no sampled point of the simplex clearer.
fn assert_largest_empty_ball_in_simplex(
    x: &[Vector3<f64>],
    r: &[f64],
    ball: &seepage::pnm::Ball<3>,
) {
    let g = |c: &Vector3<f64>| {
        (0..4)
            .map(|k| (c - x[k]).norm() - r[k])
            .fold(f64::INFINITY, f64::min)
    };
    let m = Matrix3::from_columns(&[x[1] - x[0], x[2] - x[0], x[3] - x[0]]);
    let l = m.try_inverse().unwrap() * (ball.center - x[0]);
    assert!(
        l.min() >= -1e-12 && l.sum() <= 1.0 + 1e-12,
        "centre outside: {l:?}"
    );
    assert!((g(&ball.center) - ball.radius).abs() <= 1e-12 * ball.radius.max(1e-3));
    let mut u = rng(77);
    let mut best: f64 = f64::NEG_INFINITY;
    for _ in 0..20000 {
        let w: Vec<f64> = (0..4).map(|_| -u().max(1e-300).ln()).collect();
        let s: f64 = w.iter().sum();
        let c = (0..4).map(|k| x[k] * (w[k] / s)).sum::<Vector3<f64>>();
        best = best.max(g(&c));
    }
    assert!(
        best <= ball.radius * (1.0 + 1e-9),
        "sampled {best} > {}",
        ball.radius
    );
    assert!(
        best >= 0.9 * ball.radius,
        "sampling found only {best} of {}",
        ball.radius
    );
}

#[test]
fn pores_of_spheres_resting_on_a_plane_stay_in_their_tetrahedron() {
    use seepage::pnm::pore::{simplex_pore, PoreSite};
    // Four spheres resting on the plane z = 0: their centres lie at z = r,
    // so with nearly equal radii the tetrahedron is nearly flat and the
    // tangent ball of the paper is huge and far away.
    let base = [[0.0, 0.0], [1.0, 0.05], [0.1, 1.0], [0.95, 0.9]];
    for radii in [
        [0.3, 0.3, 0.3, 0.3 + 1e-6],
        [0.3, 0.3 + 1e-3, 0.3, 0.3 - 2e-3],
        [0.25, 0.4, 0.3, 0.35],
        [0.2, 0.45, 0.3, 0.25],
    ] {
        let x: Vec<Vector3<f64>> = (0..4)
            .map(|k| Vector3::new(base[k][0], base[k][1], radii[k]))
            .collect();
        // For c in the simplex, min_k |c - x_k| is at most the radius of the
        // smallest ball holding the simplex, at most sqrt(3/8) x its
        // diameter (Jung's theorem).
        let diameter = (0..4)
            .flat_map(|i| (0..4).map(move |j| (i, j)))
            .map(|(i, j)| (x[i] - x[j]).norm())
            .fold(0.0, f64::max);
        let centroid = (x[0] + x[1] + x[2] + x[3]) / 4.0;
        let (tangent, pore) = simplex_pore(&x, &radii);
        let (ball, site) = pore.unwrap();
        assert!(ball.radius <= (3.0f64 / 8.0).sqrt() * diameter, "{ball:?}");
        assert_largest_empty_ball_in_simplex(&x, &radii, &ball);
        if radii[1] - radii[0] < 1e-2 {
            // Nearly flat: the paper's ball is huge and far outside (or the
            // tangency equation has no positive root at all); ours is not.
            eprintln!("radii {radii:?}: tangent ball {tangent:?}, pore {ball:?}");
            assert!(
                tangent.is_none_or(|t| (t.center - centroid).norm() > diameter),
                "{tangent:?}"
            );
            assert_eq!(site, PoreSite::Face);
            assert!(ball.radius < 0.5, "{}", ball.radius);
        }
    }
}

/// A cell crossed by pipes of one direction only has a rank-one Eq. 22
/// tensor: the builder reports it as computed, and `permeabilities` (the
/// one path to a Darcy problem) refuses it, naming that cell.
#[test]
fn rank_one_cell_tensors_are_refused_by_name() {
    // Twelve random disks in the unit square over 3 x 3 cells: some cells
    // hold a single pipe (the first seed of this stream that gives one).
    let mut u = rng(7);
    for _ in 0..200 {
        let n = 12;
        let centers: Vec<Vector2<f64>> = (0..n).map(|_| Vector2::new(u(), u())).collect();
        let radii = (0..n).map(|_| 0.01 + 0.02 * u()).collect();
        let p = Packing { centers, radii };
        let fluid = FluidCells::Grid {
            lo: [0.0; 3],
            hi: [1.0, 1.0, 0.0],
            n: [3, 3, 1],
        };
        let res = build(&p, &[], &[], &fluid, &PnmParams::default()).unwrap();
        let singular: Vec<usize> = (0..res.cells.len())
            .filter(|&c| seepage::tensor::Permeability::new(2, res.cells[c].k).is_err())
            .collect();
        let Some(&first) = singular.first() else {
            assert!(res.permeabilities().is_ok());
            continue;
        };
        match res.permeabilities() {
            Err(seepage::Error::Permeability { cell, reason }) => {
                assert_eq!(cell, first);
                assert!(reason.contains("not usable"), "{reason}");
            }
            other => panic!("cell {first} is singular, got {other:?}"),
        }
        return;
    }
    panic!("no sparse packing gave a singular cell");
}

type Vec3 = seepage::tensor::Vec3;

/// The least barycentric coordinate of p in tetrahedron c.
fn least_barycentric(m: &seepage::mesh::Mesh, c: usize, p: &Vec3) -> f64 {
    let n = m.cell_nodes(c);
    let x = [0, 1, 2, 3].map(|i| m.nodes()[n[i]]);
    let vol = |a: &Vec3, b: &Vec3, c: &Vec3, d: &Vec3| (b - a).cross(&(c - a)).dot(&(d - a));
    let total = vol(&x[0], &x[1], &x[2], &x[3]);
    [
        vol(p, &x[1], &x[2], &x[3]),
        vol(&x[0], p, &x[2], &x[3]),
        vol(&x[0], &x[1], p, &x[3]),
        vol(&x[0], &x[1], &x[2], p),
    ]
    .iter()
    .map(|v| v / total)
    .fold(f64::INFINITY, f64::min)
}

#[test]
fn the_mesh_locator_finds_the_tetrahedron_that_holds_a_point() {
    // The locator keeps in each bucket only the cells that no face plane
    // separates from it; checked against barycentric coordinates on the
    // coarse suffusion cylinder (36 tetrahedra all meeting at the axis) and
    // on a randomly distorted box of Kuhn tetrahedra, with points inside,
    // outside and up to two buckets beyond the bounding box.
    use seepage::mesh::generate::{cylinder, structured, Distortion, Filling};
    use seepage::pnm::cells::{locate, MeshLocator};
    let meshes = [
        cylinder([0.0, 0.0], 0.028868, 0.04, 1, 2).unwrap(),
        structured(
            &[5, 4, 3],
            &[0.0; 3],
            &[1.0, 0.8, 0.6],
            Filling::Simplices,
            Distortion::Random {
                alpha: 0.3,
                seed: 7,
            },
        )
        .unwrap(),
    ];
    for m in &meshes {
        let loc = MeshLocator::new(m);
        let (lo, hi) = m.bounding_box();
        let mut rng = seepage::rng::Rng::new(99);
        let (mut inside, mut outside) = (0, 0);
        for _ in 0..20_000 {
            let p = Vec3::from_fn(|k, _| {
                let w = hi[k] - lo[k];
                lo[k] - 0.25 * w + 1.5 * w * rng.uniform()
            });
            let least: Vec<f64> = (0..m.n_cells())
                .map(|c| least_barycentric(m, c, &p))
                .collect();
            let best = least.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            if best.abs() < 1e-9 {
                continue; // on a face: either neighbour is right
            }
            let at = locate(&FluidCells::Mesh(m), Some(&loc), 3, p.as_slice());
            if best > 0.0 {
                inside += 1;
                assert_eq!(at.n, 1, "{p:?} inside the mesh not found");
                let (c, _) = at.iter().next().unwrap();
                assert!(
                    least[c] > 0.0,
                    "{p:?} placed in cell {c}, not one that holds it"
                );
            } else {
                outside += 1;
                assert_eq!(at.n, 0, "{p:?} outside the mesh placed in a cell");
            }
        }
        assert!(
            inside > 3000 && outside > 3000,
            "{inside} inside, {outside} outside"
        );
    }
}
