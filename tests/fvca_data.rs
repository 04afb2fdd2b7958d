//! The FVCA5 / FVCA6 test definitions of `seepage::fvca` checked against
//! themselves and against the project notes (`fvca-benchmarks.md`, tables of
//! sections 2.4 and 3.2): the source is −∇·(K∇u) and the gradient is ∇u by
//! finite differences; the exact reference quantities by Gauss–Legendre
//! quadrature split along the interfaces; continuity of u and of the normal
//! flux across the interfaces; test 3's boundary data; the cell numbering of
//! tests 8 and 9.

use seepage::fvca::{Boundary, FvcaTest, Source, NONCONFORMING_FAMILIES};
use seepage::rng::Rng;
use seepage::tensor::{Permeability, Vec3};
use std::f64::consts::PI;

fn tests_with_exact() -> Vec<FvcaTest> {
    FvcaTest::all()
        .iter()
        .copied()
        .filter(|t| t.exact(&Vec3::new(0.3, 0.4, 0.5)).is_some())
        .collect()
}

fn point(dim: usize, rng: &mut Rng) -> Vec3 {
    let z = if dim == 3 { rng.uniform() } else { 0.0 };
    Vec3::new(rng.uniform(), rng.uniform(), z)
}

fn unit(i: usize) -> Vec3 {
    let mut e = Vec3::zeros();
    e[i] = 1.0;
    e
}

/// Central difference of `g` along e_i at step h, Richardson-extrapolated
/// from h and h/2 (error O(h⁴)).
fn derivative(g: impl Fn(&Vec3) -> f64, x: &Vec3, i: usize, h: f64) -> f64 {
    let d = |h: f64| (g(&(x + unit(i) * h)) - g(&(x - unit(i) * h))) / (2.0 * h);
    (4.0 * d(h / 2.0) - d(h)) / 3.0
}

/// A point whose finite-difference stencil (and a margin around it) stays in
/// its subdomain and inside the domain, and away from FVCA5 test 5's origin.
fn well_inside(t: FvcaTest, x: &Vec3, margin: f64) -> bool {
    let dim = t.dim();
    let s = t.subdomain(x);
    (0..dim).all(|i| x[i] > margin && x[i] < 1.0 - margin)
        && (0..dim).all(|i| {
            t.subdomain(&(x + unit(i) * margin)) == s && t.subdomain(&(x - unit(i) * margin)) == s
        })
}

fn n_subdomains(t: FvcaTest) -> usize {
    match t {
        FvcaTest::Fvca5Test4 => 2,
        FvcaTest::Fvca5Test6 | FvcaTest::Fvca5Test7 => 3,
        FvcaTest::Fvca6Test5 => 4,
        _ => 1,
    }
}

/// The FD checks at one point: `source` = −Σ ∂_i (K∇u)_i and `exact_gradient`
/// = FD of `exact`, each to 1e-6 of the local scale (the sum of the terms'
/// magnitudes plus |q| or |u| per unit length; the domain has unit size).
fn check_fd(t: FvcaTest, x: &Vec3, h: f64) {
    let dim = t.dim();
    let q = |y: &Vec3| t.permeability(y) * t.exact_gradient(y).unwrap();
    let terms: Vec<f64> = (0..dim).map(|i| derivative(|y| q(y)[i], x, i, h)).collect();
    let div: f64 = terms.iter().sum();
    let scale = terms.iter().map(|d| d.abs()).sum::<f64>() + q(x).norm();
    let f = t.source(x);
    assert!(
        (f + div).abs() <= 1e-6 * scale,
        "{}: f = {f:e} but -div(K grad u) = {:e} at {x:?} (scale {scale:e})",
        t.name(),
        -div
    );
    let u = |y: &Vec3| t.exact(y).unwrap();
    let g = t.exact_gradient(x).unwrap();
    let scale = g.norm() + u(x).abs();
    for i in 0..dim {
        let d = derivative(u, x, i, h);
        assert!(
            (g[i] - d).abs() <= 1e-6 * scale,
            "{}: du/dx{i} = {:e} but FD gives {d:e} at {x:?}",
            t.name(),
            g[i]
        );
    }
}

#[test]
fn names_round_trip_and_the_catalogue_is_complete() {
    let all = FvcaTest::all();
    assert_eq!(all.len(), 15);
    for t in all {
        assert_eq!(FvcaTest::from_name(t.name()), Some(*t), "{}", t.name());
        let fvca6 = t.name().starts_with("fvca6");
        assert_eq!(t.dim(), if fvca6 { 3 } else { 2 });
        assert!(!t.families().is_empty());
    }
    let mut names: Vec<&str> = all.iter().map(|t| t.name()).collect();
    names.sort();
    names.dedup();
    assert_eq!(names.len(), 15);
    for bad in ["fvca6-4", "fvca5-2", "fvca5-1", "fvca5-10", ""] {
        assert_eq!(FvcaTest::from_name(bad), None, "{bad}");
    }
    assert_eq!(
        FvcaTest::from_name("fvca5-2-1e6"),
        Some(FvcaTest::Fvca5Test2 { delta: 1e6 })
    );
    assert_eq!(FvcaTest::Fvca5Test2 { delta: 3.0 }.name(), "fvca5-2");
    // The tests without an exact solution are exactly 3, 4, 8 and 9.
    let without: Vec<&str> = all
        .iter()
        .filter(|t| t.reference().is_none())
        .map(|t| t.name())
        .collect();
    assert_eq!(without, ["fvca5-3", "fvca5-4", "fvca5-8", "fvca5-9"]);
    for t in all {
        let x = Vec3::new(0.3, 0.4, if t.dim() == 3 { 0.5 } else { 0.0 });
        assert_eq!(t.exact(&x).is_some(), t.reference().is_some());
        assert_eq!(t.exact_gradient(&x).is_some(), t.reference().is_some());
        if let Some(r) = t.reference() {
            assert_eq!(r.boundary_fluxes.len(), 2 * t.dim());
        }
    }
}

#[test]
fn families_boundaries_sources_and_bounds() {
    let fvca5 = [
        "mesh1",
        "mesh2",
        "mesh3",
        "mesh4_1",
        "mesh4_2",
        "mesh5",
        "mesh5_reg",
        "mesh6",
        "mesh7",
        "mesh8",
        "mesh9",
    ];
    let fvca6 = ["tet", "hexa", "dkershaw", "bls", "dbls"];
    for t in FvcaTest::all() {
        let known: &[&str] = if t.dim() == 2 { &fvca5 } else { &fvca6 };
        for f in t.families() {
            assert!(known.contains(f), "{}: unknown family {f}", t.name());
        }
    }
    for f in NONCONFORMING_FAMILIES {
        assert!(fvca5.contains(&f));
    }
    let f = |n: &str| FvcaTest::from_name(n).unwrap();
    assert_eq!(f("fvca5-4").reference_mesh(), Some("mesh5_ref"));
    assert_eq!(f("fvca5-6").families(), ["mesh6", "mesh7"]);
    assert_eq!(f("fvca6-5").families(), ["hexa", "bls"]);
    for t in FvcaTest::all() {
        match t.boundary() {
            Boundary::Dirichlet => {
                assert!(!t.name().starts_with("fvca5-2") && t.name() != "fvca5-9");
            }
            Boundary::PureNeumann => assert!(t.name().starts_with("fvca5-2-")),
            Boundary::NoFlowWithFixedCells { cells } => {
                assert_eq!(t.name(), "fvca5-9");
                assert_eq!(cells, [(59, 0.0), (63, 1.0)]);
            }
        }
        match t.source_kind() {
            Source::Density => assert_ne!(t.name(), "fvca5-8"),
            Source::CellTotal { cell, total } => {
                assert_eq!((t.name(), cell, total), ("fvca5-8", 61, 1.0));
            }
        }
    }
    assert_eq!(f("fvca5-3").expected_bounds(), Some((0.0, 1.0)));
    assert_eq!(f("fvca5-9").expected_bounds(), Some((0.0, 1.0)));
    assert_eq!(f("fvca5-8").expected_bounds(), Some((0.0, f64::INFINITY)));
    assert_eq!(f("fvca5-1.1").expected_bounds(), None);
    // Boundary data: the exact solution, 1 - x (test 4), 0 (test 8); the
    // Neumann data K grad u . n (test 2) and 0 (test 9).
    let x = Vec3::new(0.0, 0.37, 0.0);
    let n = Vec3::new(-1.0, 0.0, 0.0);
    for t in FvcaTest::all().iter().filter(|t| t.dim() == 2) {
        match t.boundary() {
            Boundary::Dirichlet => {
                assert!(t.neumann(&x, &n).is_none());
                let want = match t.name() {
                    "fvca5-3" => 0.5,
                    "fvca5-4" => 1.0,
                    "fvca5-8" => 0.0,
                    _ => t.exact(&x).unwrap(),
                };
                assert_eq!(t.dirichlet(&x), Some(want), "{}", t.name());
            }
            Boundary::PureNeumann => {
                let g = (t.permeability(&x) * t.exact_gradient(&x).unwrap()).dot(&n);
                assert_eq!(t.neumann(&x, &n), Some(g));
                assert!(g < 0.0); // K grad u . n < 0 where the outward flux is > 0
                assert!(t.dirichlet(&x).is_none());
            }
            Boundary::NoFlowWithFixedCells { .. } => {
                assert_eq!(t.neumann(&x, &n), Some(0.0));
                assert!(t.dirichlet(&x).is_none());
            }
        }
    }
}

#[test]
fn every_permeability_is_spd_and_finite() {
    let mut rng = Rng::new(21);
    let mut special = vec![
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(1.0, 1.0, 1.0),
        Vec3::new(1e-300, 0.0, 0.0),
        Vec3::new(0.0, 1e-300, 0.0),
        Vec3::new(1e-170, 1e-170, 0.0),
        Vec3::new(5e-324, 5e-324, 0.0),
        Vec3::new(1e-8, 3e-9, 0.0),
        Vec3::new(0.5, 0.5, 0.5),
    ];
    for k in 1..40 {
        let r = 10f64.powi(-k * 8);
        special.push(Vec3::new(r, 0.7 * r, 0.0));
    }
    for t in FvcaTest::all() {
        let dim = t.dim();
        let pts: Vec<Vec3> = special
            .iter()
            .map(|p| {
                if dim == 2 {
                    Vec3::new(p.x, p.y, 0.0)
                } else {
                    *p
                }
            })
            .chain((0..2000).map(|_| point(dim, &mut rng)))
            .collect();
        for x in &pts {
            let k = t.permeability(x);
            assert!(k.iter().all(|v| v.is_finite()), "{} at {x:?}", t.name());
            if dim == 2 {
                for i in 0..3 {
                    assert_eq!((k[(2, i)], k[(i, 2)]), (0.0, 0.0));
                }
            }
            let p = Permeability::new(dim, k)
                .unwrap_or_else(|e| panic!("{}: K at {x:?} rejected: {e}", t.name()));
            let ev = p.eigenvalues();
            assert!(
                ev[0] > 0.0 && ev[dim - 1] / ev[0] <= 1.0001e6,
                "{}: {ev:?}",
                t.name()
            );
            assert!(t.source(x).is_finite(), "{}: f at {x:?}", t.name());
            if let Some(u) = t.exact(x) {
                assert!(u.is_finite());
                assert!(t.exact_gradient(x).unwrap().iter().all(|v| v.is_finite()));
            }
        }
    }
    // Test 5: eigenvalues 1 (tangential) and 1e-3 (radial) off the origin,
    // the angular mean (1 + 1e-3)/2 I at it; test 2 with delta = 1e6 is
    // diag(1, 1e6).
    let t5 = FvcaTest::Fvca5Test5;
    let x = Vec3::new(1e-9, 2e-9, 0.0);
    let k = t5.permeability(&x);
    let tangent = Vec3::new(-2.0, 1.0, 0.0).normalize();
    assert!((k * tangent - tangent).norm() < 1e-15);
    assert!((k * x.normalize() - x.normalize() * 1e-3).norm() < 1e-15);
    let k0 = t5.permeability(&Vec3::zeros());
    assert_eq!((k0[(0, 0)], k0[(1, 1)], k0[(0, 1)]), (0.5005, 0.5005, 0.0));
    assert_eq!(t5.source(&Vec3::zeros()), 0.0);
    // Along the ray at angle θ, f tends to 2π²(1 − δ) sin 2θ (docs/theory.md).
    for k in 1..10 {
        let a = 0.15 * k as f64;
        let f = t5.source(&Vec3::new(1e-7 * a.cos(), 1e-7 * a.sin(), 0.0));
        let limit = 2.0 * PI * PI * (1.0 - 1e-3) * (2.0 * a).sin();
        assert!(
            (f - limit).abs() < 1e-9 * 2.0 * PI * PI,
            "θ = {a}: {f} vs {limit}"
        );
    }
    let k2 = FvcaTest::Fvca5Test2 { delta: 1e6 }.permeability(&x);
    assert_eq!((k2[(0, 0)], k2[(1, 1)], k2[(0, 1)]), (1.0, 1e6, 0.0));
}

#[test]
fn source_and_gradient_match_finite_differences() {
    let mut rng = Rng::new(2008);
    for t in tests_with_exact() {
        for s in 1..=n_subdomains(t) {
            let mut found = 0;
            let mut tries = 0;
            while found < 50 {
                tries += 1;
                assert!(tries < 100_000, "{}: subdomain {s} not sampled", t.name());
                let x = point(t.dim(), &mut rng);
                if t.subdomain(&x) != s || !well_inside(t, &x, 0.01) {
                    continue;
                }
                if t == FvcaTest::Fvca5Test5 && x.xy().norm() < 0.05 {
                    continue;
                }
                check_fd(t, &x, 1e-3);
                found += 1;
            }
        }
    }
    // Test 5 close to its singular point, with steps scaled by r.
    let t5 = FvcaTest::Fvca5Test5;
    for k in 0..50 {
        let r = 10f64.powf(-1.5 - 4.0 * k as f64 / 50.0);
        let a = rng.range(0.05, 0.5 * PI - 0.05);
        check_fd(t5, &Vec3::new(r * a.cos(), r * a.sin(), 0.0), r / 200.0);
    }
    // The tests without an exact solution have f = 0 (test 8's source is
    // a cell total).
    for t in FvcaTest::all()
        .iter()
        .filter(|t| t.exact(&Vec3::zeros()).is_none())
    {
        for _ in 0..100 {
            assert_eq!(t.source(&point(2, &mut rng)), 0.0);
        }
    }
}

/// The notes' closed form of test 5's f (the DUNE form, section 2.3) agrees
/// with ours, and its check value at (0.3, 0.7).
#[test]
fn fvca5_test5_source_equals_the_notes_form() {
    let t = FvcaTest::Fvca5Test5;
    let d = 1e-3;
    let notes = |x: &Vec3| {
        let k = t.permeability(x);
        let s = |v: f64| (PI * v).sin();
        let c = |v: f64| (PI * v).cos();
        let (ux, uy) = (PI * c(x.x) * s(x.y), PI * s(x.x) * c(x.y));
        let r2 = x.x * x.x + x.y * x.y;
        (PI * PI * (1.0 + d) * r2 * s(x.x) * s(x.y)
            + PI * (1.0 - 3.0 * d) * x.x * c(x.x) * s(x.y)
            + PI * (1.0 - 3.0 * d) * x.y * s(x.x) * c(x.y)
            + 2.0 * PI * PI * (1.0 - d) * x.x * x.y * c(x.x) * c(x.y)
            + 2.0
                * (x.x * (k[(0, 0)] * ux + k[(0, 1)] * uy)
                    + x.y * (k[(0, 1)] * ux + k[(1, 1)] * uy)))
            / r2
    };
    let x = Vec3::new(0.3, 0.7, 0.0);
    assert!((t.source(&x) - 2.970_200_04).abs() < 5e-9);
    let mut rng = Rng::new(5);
    for _ in 0..1000 {
        let x = point(2, &mut rng);
        let (a, b) = (t.source(&x), notes(&x));
        assert!(
            (a - b).abs() <= 1e-12 * (1.0 + b.abs()),
            "{x:?}: {a} vs {b}"
        );
    }
}

// ---------------------------------------------------------------------------
// Exact reference quantities by quadrature.

/// Gauss–Legendre nodes and weights on [0, 1] (Newton on the Legendre
/// recurrence).
fn gauss_legendre(n: usize) -> Vec<(f64, f64)> {
    (1..=n)
        .map(|i| {
            let mut t = (PI * (i as f64 - 0.25) / (n as f64 + 0.5)).cos();
            let legendre = |t: f64| {
                let (mut p0, mut p1) = (1.0, t);
                for k in 2..=n {
                    let k = k as f64;
                    (p0, p1) = (p1, ((2.0 * k - 1.0) * t * p1 - (k - 1.0) * p0) / k);
                }
                (p1, n as f64 * (t * p1 - p0) / (t * t - 1.0))
            };
            for _ in 0..100 {
                let (p, dp) = legendre(t);
                let dt = p / dp;
                t -= dt;
                if dt.abs() < 1e-16 {
                    break;
                }
            }
            let (_, dp) = legendre(t);
            ((1.0 - t) / 2.0, 1.0 / ((1.0 - t * t) * dp * dp))
        })
        .collect()
}

/// Composite rule on [a, b]: m equal parts, n Gauss points each.
fn rule(a: f64, b: f64, m: usize, gl: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let h = (b - a) / m as f64;
    (0..m)
        .flat_map(|k| gl.iter().map(move |(t, w)| (a + h * (k as f64 + t), h * w)))
        .collect()
}

/// A piece of the square: x in (x0, x1), y between lo(x) and hi(x).
struct Piece {
    x: (f64, f64),
    lo: Box<dyn Fn(f64) -> f64>,
    hi: Box<dyn Fn(f64) -> f64>,
}

fn rect(x0: f64, x1: f64, y0: f64, y1: f64) -> Piece {
    Piece {
        x: (x0, x1),
        lo: Box::new(move |_| y0),
        hi: Box::new(move |_| y1),
    }
}

/// Lower and upper sides of the drain / barrier of tests 6 and 7 (φ₁ = 0,
/// φ₂ = 0).
fn drain_sides(x: f64) -> (f64, f64) {
    let y1 = 0.475 + 0.2 * (x - 0.5);
    (y1, y1 + 0.05)
}

/// The pieces on which u and K are smooth: tests 6 and 7 split along the
/// drain; test 5 graded towards its singular point (squares of side 2^-k,
/// down to 2^-45, whose remainder weighs below 1e-26); FVCA6 split at 1/2.
fn pieces_2d(t: FvcaTest) -> Vec<Piece> {
    match t {
        FvcaTest::Fvca5Test6 | FvcaTest::Fvca5Test7 => vec![
            Piece {
                x: (0.0, 1.0),
                lo: Box::new(|_| 0.0),
                hi: Box::new(|x| drain_sides(x).0),
            },
            Piece {
                x: (0.0, 1.0),
                lo: Box::new(|x| drain_sides(x).0),
                hi: Box::new(|x| drain_sides(x).1),
            },
            Piece {
                x: (0.0, 1.0),
                lo: Box::new(|x| drain_sides(x).1),
                hi: Box::new(|_| 1.0),
            },
        ],
        FvcaTest::Fvca5Test5 => {
            let mut p = Vec::new();
            for k in 0..45 {
                let s = 0.5f64.powi(k);
                let h = s / 2.0;
                p.push(rect(h, s, 0.0, h));
                p.push(rect(h, s, h, s));
                p.push(rect(0.0, h, h, s));
            }
            let s = 0.5f64.powi(45);
            p.push(rect(0.0, s, 0.0, s));
            p
        }
        _ => vec![
            rect(0.0, 0.5, 0.0, 0.5),
            rect(0.5, 1.0, 0.0, 0.5),
            rect(0.0, 0.5, 0.5, 1.0),
            rect(0.5, 1.0, 0.5, 1.0),
        ],
    }
}

/// ∫ over Ω of [f, K∇u·∇u, u², |∇u|², |f|].
fn volume_integrals(t: FvcaTest) -> [f64; 5] {
    let gl = gauss_legendre(12);
    let integrand = |x: &Vec3| {
        let f = t.source(x);
        let g = t.exact_gradient(x).unwrap();
        let u = t.exact(x).unwrap();
        [
            f,
            (t.permeability(x) * g).dot(&g),
            u * u,
            g.norm_squared(),
            f.abs(),
        ]
    };
    let mut acc = [0.0; 5];
    let mut add = |x: &Vec3, w: f64| {
        for (a, v) in acc.iter_mut().zip(integrand(x)) {
            *a += w * v;
        }
    };
    if t.dim() == 2 {
        let m = if t == FvcaTest::Fvca5Test5 { 2 } else { 8 };
        for p in pieces_2d(t) {
            for (x, wx) in rule(p.x.0, p.x.1, m, &gl) {
                for (y, wy) in rule((p.lo)(x), (p.hi)(x), m, &gl) {
                    add(&Vec3::new(x, y, 0.0), wx * wy);
                }
            }
        }
    } else {
        // Split at 1/2 along every axis (FVCA6 test 5's planes y, z = 1/2).
        let r: Vec<(f64, f64)> = [(0.0, 0.5), (0.5, 1.0)]
            .iter()
            .flat_map(|&(a, b)| rule(a, b, 4, &gl))
            .collect();
        for &(x, wx) in &r {
            for &(y, wy) in &r {
                for &(z, wz) in &r {
                    add(&Vec3::new(x, y, z), wx * wy * wz);
                }
            }
        }
    }
    acc
}

/// Per side (x = 0, x = 1, y = 0, y = 1, z = 0, z = 1): [∫(−K∇u)·n,
/// ∫|K∇u·n|, ∫ Neumann data], the outward normal flux, its magnitude (the
/// scale of the comparison) and, for test 2, the integral of the Neumann data
/// g = K∇u·n.
fn boundary_integrals(t: FvcaTest) -> Vec<[f64; 3]> {
    let gl = gauss_legendre(12);
    let dim = t.dim();
    let mut out = Vec::new();
    for side in 0..2 * dim {
        let (axis, at) = (side / 2, (side % 2) as f64);
        let mut n = Vec3::zeros();
        n[axis] = if side % 2 == 0 { -1.0 } else { 1.0 };
        let on_side = |s: f64, r: f64| {
            let mut x = Vec3::zeros();
            let others: Vec<usize> = (0..dim).filter(|&i| i != axis).collect();
            x[axis] = at;
            x[others[0]] = s;
            if dim == 3 {
                x[others[1]] = r;
            }
            x
        };
        // Break points: 1/2, and where tests 6 and 7's drain crosses the side.
        let mut breaks = vec![0.0, 0.5, 1.0];
        if matches!(t, FvcaTest::Fvca5Test6 | FvcaTest::Fvca5Test7) {
            for dy in [0.0, 0.05] {
                let b = if axis == 0 {
                    drain_sides(at).0 + dy
                } else {
                    0.5 + (at - 0.475 - dy) / 0.2
                };
                if b > 0.0 && b < 1.0 {
                    breaks.push(b);
                }
            }
            breaks.sort_by(f64::total_cmp);
        }
        let r: Vec<(f64, f64)> = breaks
            .windows(2)
            .flat_map(|w| rule(w[0], w[1], 8, &gl))
            .collect();
        let second: Vec<(f64, f64)> = if dim == 3 {
            r.clone()
        } else {
            vec![(0.0, 1.0)]
        };
        let mut acc = [0.0; 3];
        for &(s, ws) in &r {
            for &(q, wq) in &second {
                let x = on_side(s, q);
                let kgn = (t.permeability(&x) * t.exact_gradient(&x).unwrap()).dot(&n);
                acc[0] -= ws * wq * kgn;
                acc[1] += ws * wq * kgn.abs();
                acc[2] += ws * wq * t.neumann(&x, &n).unwrap_or(0.0);
            }
        }
        out.push(acc);
    }
    out
}

/// The notes' tables (sections 2.4 and 3.2) as printed: fluxes (x0 x1 y0 y1
/// (z0 z1)), ∫f, energy, ‖u‖, ‖∇u‖, umin, umax.
const NOTES: [(&str, &[&str]); 11] = [
    (
        "fvca5-1.1",
        &[
            "4",
            "4",
            "4",
            "4",
            "16",
            "8.5333333333",
            "0.5333333333",
            "2.3851391760",
            "0",
            "1",
        ],
    ),
    (
        "fvca5-1.2",
        &[
            "-2.9933954284",
            "0.75",
            "-2.2433954284",
            "0.75",
            "-3.7367908568",
            "3.5392879905",
            "0.4685185007",
            "1.3555355756",
            "0",
            "1.841471",
        ],
    ),
    (
        "fvca5-2-1e5",
        &[
            "6.2211758197",
            "-6.2211758197",
            "0",
            "0",
            "0",
            "38.704301850",
            "0.7001397785",
            "4.3991299647",
            "-1",
            "1",
        ],
    ),
    (
        "fvca5-2-1e6",
        &[
            "6.2634873752",
            "-6.2634873752",
            "0",
            "0",
            "0",
            "39.231403165",
            "0.7048911445",
            "4.4289638967",
            "-1",
            "1",
        ],
    ),
    (
        "fvca5-5",
        &[
            "2",
            "0.4169691170",
            "2",
            "0.4169691170",
            "4.83393823",
            "2.6305836549",
            "0.5",
            "2.2214414691",
            "0",
            "1",
        ],
    ),
    (
        "fvca5-6",
        &[
            "-5.95",
            "5.95",
            "-0.2",
            "0.2",
            "0",
            "6.188",
            "0.6683312552",
            "1.0198039027",
            "-1.2",
            "0",
        ],
    ),
    (
        "fvca5-7",
        &[
            "0.2",
            "-0.2",
            "-1",
            "1",
            "0",
            "6.188",
            "3.6757411384",
            "22.825161555",
            "-5.575",
            "0.575",
        ],
    ),
    (
        "fvca6-1",
        &[
            "0",
            "0",
            "-0.5513288954",
            "-0.5513288954",
            "-0.5513288954",
            "-0.5513288954",
            "-2.2053155817",
            "3.7011016504",
            "1.0606601718",
            "1.9238247452",
            "0",
            "2",
        ],
    ),
    (
        "fvca6-2",
        &[
            "0",
            "-0.7489436789",
            "1.3498831497",
            "-0.6932031683",
            "0.1888888889",
            "0.0668800506",
            "0.1635052420",
            "8.8008618498",
            "0.2171890850",
            "2.2828893001",
            "-0.8629",
            "1.0486",
        ],
    ),
    (
        "fvca6-3",
        &[
            "0",
            "0",
            "0",
            "0",
            "0",
            "0",
            "0",
            "4944.6718049",
            "0.3535533906",
            "3.8476494905",
            "-1",
            "1",
        ],
    ),
    (
        "fvca6-5",
        &[
            "57.353075293",
            "-57.353075293",
            "0",
            "0",
            "0",
            "0",
            "0",
            "148303.29144",
            "17.765846887",
            "193.34209074",
            "-100",
            "100",
        ],
    ),
];

/// Entries of the notes found mis-rounded: test 5's x = 1 and y = 1 flux,
/// 0.41696911694698 printed as 0.4169691170 (correctly 0.4169691169).
const MISROUNDED: [(&str, usize); 2] = [("fvca5-5", 1), ("fvca5-5", 3)];

/// Half a unit in the last printed place, or None for a short number
/// (at most 4 significant digits: 4, 0.75, 6.188, -5.575), which the notes
/// give as exact.
fn half_unit(s: &str) -> Option<f64> {
    let digits: String = s.chars().filter(|c| c.is_ascii_digit()).collect();
    let significant = digits.trim_start_matches('0').len();
    if significant <= 4 {
        return None;
    }
    let decimals = s.split('.').nth(1).map_or(0, |d| d.len());
    Some(0.5 * 10f64.powi(-(decimals as i32)))
}

/// `value`, known to `accuracy`, agrees with the printed `s` to its digits:
/// it is within half a unit of the last place, widened by `accuracy` only
/// (exact numbers: to 1e-11 of `scale`). Returns the deviation in units of
/// the last place.
fn agrees_with_notes(value: f64, s: &str, scale: f64, accuracy: f64) -> Result<f64, String> {
    let v: f64 = s.parse().unwrap();
    match half_unit(s) {
        Some(h) => {
            let units = (value - v).abs() / (2.0 * h);
            if (value - v).abs() <= h + accuracy {
                Ok(units)
            } else {
                Err(format!(
                    "{value:.15e} vs {s}: {units:.3} units of the last place"
                ))
            }
        }
        None => {
            if (value - v).abs() <= 1e-11 * scale {
                Ok(0.0)
            } else {
                Err(format!("{value:.15e} vs exact {s}"))
            }
        }
    }
}

#[test]
fn gauss_legendre_is_exact_to_degree_2n_minus_1() {
    for n in [1, 2, 5, 12] {
        let gl = gauss_legendre(n);
        for p in 0..2 * n {
            let s: f64 = gl.iter().map(|(t, w)| w * t.powi(p as i32)).sum();
            assert!(
                (s - 1.0 / (p as f64 + 1.0)).abs() < 1e-15,
                "n {n}, degree {p}: {s}"
            );
        }
    }
}

#[test]
fn reference_quantities_match_quadrature_and_the_notes() {
    let mut report = Vec::new();
    for (name, printed) in NOTES {
        let t = FvcaTest::from_name(name).unwrap();
        let reference = t.reference().unwrap();
        let dim = t.dim();
        let sides = boundary_integrals(t);
        let [f, energy, u2, g2, f_abs] = volume_integrals(t);
        // (computed, stored, scale) per column of the notes' table.
        let mut columns: Vec<(f64, f64, f64)> = sides
            .iter()
            .zip(&reference.boundary_fluxes)
            .map(|(s, r)| (s[0], *r, s[1]))
            .collect();
        columns.push((f, reference.source_integral, f_abs));
        columns.push((energy, reference.energy, energy));
        columns.push((u2.sqrt(), reference.l2_norm, u2.sqrt()));
        columns.push((g2.sqrt(), reference.grad_l2_norm, g2.sqrt()));
        assert_eq!(printed.len(), columns.len() + 2, "{name}");
        let mut worst: f64 = 0.0;
        for (c, &(computed, stored, scale)) in columns.iter().enumerate() {
            // Quadrature against the stored reference: 1e-12 of the scale.
            let dev = (computed - stored).abs() / scale.max(1e-300);
            assert!(
                dev <= 1e-12,
                "{name} column {c}: quadrature {computed:.15e} vs reference() {stored:.15e} ({dev:.1e} of {scale:.3e})"
            );
            worst = worst.max(dev);
            // Both against the notes, to the printed digits: the quadrature
            // known to 2e-13 of the scale (its summation round-off over up to
            // 5e5 points), the stored value to 1e-15.
            for (what, v, accuracy) in [
                ("quadrature", computed, 2e-13 * scale),
                ("reference()", stored, 1e-15 * stored.abs()),
            ] {
                let agreed = agrees_with_notes(v, printed[c], scale, accuracy);
                if MISROUNDED.contains(&(name, c)) {
                    let units = (v - printed[c].parse::<f64>().unwrap()).abs() / 1e-10;
                    assert!(
                        agreed.is_err() && units < 1.0,
                        "{name} column {c}: expected the known 1-unit rounding error, {what} {v:.15e}"
                    );
                } else if let Err(e) = agreed {
                    panic!("{name} column {c} ({what}): {e}");
                }
            }
        }
        // The sum of the outward fluxes is ∫ f (divergence theorem).
        let net: f64 = sides.iter().map(|s| s[0]).sum();
        let scale: f64 = sides.iter().map(|s| s[1]).sum::<f64>() + f_abs;
        assert!(
            (net - f).abs() <= 1e-11 * scale,
            "{name}: fluxes {net} vs ∫f {f}"
        );
        // Pure Neumann (test 2): ∫ g = −(outward flux) on every side.
        if t.boundary() == Boundary::PureNeumann {
            for s in &sides {
                assert!((s[2] + s[0]).abs() <= 1e-12 * s[1], "{name}: {s:?}");
            }
        }
        report.push(format!(
            "{name}: quadrature vs reference() worst {worst:.1e}"
        ));
        assert_eq!(reference.boundary_fluxes.len(), 2 * dim);
    }
    println!("{}", report.join("\n"));
}

/// umin / umax of the references against a grid sample (801² points in 2D,
/// 161³ in 3D, as in the notes): the sample stays inside an exact range and
/// reaches it to 1e-4 of its width; FVCA6 test 2's sampled range is the
/// sample's, to the 4 printed decimals.
#[test]
fn solution_ranges_match_a_grid_sample() {
    for t in tests_with_exact() {
        let r = t.reference().unwrap();
        let n: usize = if t.dim() == 2 { 801 } else { 161 };
        let nz = if t.dim() == 2 { 1 } else { n };
        let c = |i: usize| i as f64 / (n - 1) as f64;
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for i in 0..n {
            for j in 0..n {
                for k in 0..nz {
                    let z = if t.dim() == 2 { 0.0 } else { c(k) };
                    let u = t.exact(&Vec3::new(c(i), c(j), z)).unwrap();
                    lo = lo.min(u);
                    hi = hi.max(u);
                }
            }
        }
        let span = r.u_max - r.u_min;
        if r.range_exact {
            assert!(
                lo >= r.u_min - 1e-12 * span && hi <= r.u_max + 1e-12 * span,
                "{}",
                t.name()
            );
            assert!(
                lo <= r.u_min + 1e-4 * span && hi >= r.u_max - 1e-4 * span,
                "{}: sampled [{lo}, {hi}] vs [{}, {}]",
                t.name(),
                r.u_min,
                r.u_max
            );
        } else {
            assert!(
                (lo - r.u_min).abs() <= 5e-5 && (hi - r.u_max).abs() <= 5e-5,
                "{}: sampled [{lo}, {hi}] vs [{}, {}]",
                t.name(),
                r.u_min,
                r.u_max
            );
        }
    }
}

/// Across the interfaces of tests 6, 7 (the drain sides φ₁ = 0, φ₂ = 0) and
/// FVCA6 5 (y = 1/2, z = 1/2), u and the normal flux K∇u·n agree from both
/// sides, where K differs.
#[test]
fn u_and_normal_flux_are_continuous_across_interfaces() {
    let mut rng = Rng::new(6);
    let eps = 1e-12;
    let check = |t: FvcaTest, x: Vec3, n: Vec3| {
        let (a, b) = (x - n * eps, x + n * eps);
        assert_ne!(
            t.subdomain(&a),
            t.subdomain(&b),
            "{}: not an interface at {x:?}",
            t.name()
        );
        assert_ne!(t.permeability(&a), t.permeability(&b));
        let (ua, ub) = (t.exact(&a).unwrap(), t.exact(&b).unwrap());
        let qa = t.permeability(&a) * t.exact_gradient(&a).unwrap();
        let qb = t.permeability(&b) * t.exact_gradient(&b).unwrap();
        let scale = 1.0 + ua.abs() + qa.norm() + qb.norm();
        assert!(
            (ua - ub).abs() <= 1e-9 * scale,
            "{}: u {ua} | {ub} at {x:?}",
            t.name()
        );
        let (fa, fb) = (qa.dot(&n), qb.dot(&n));
        assert!(
            (fa - fb).abs() <= 1e-9 * scale,
            "{}: flux {fa} | {fb} at {x:?}",
            t.name()
        );
    };
    let n_drain = Vec3::new(-0.2, 1.0, 0.0).normalize();
    for t in [FvcaTest::Fvca5Test6, FvcaTest::Fvca5Test7] {
        for _ in 0..50 {
            let x = rng.uniform();
            let (y1, y2) = (0.475 + 0.2 * (x - 0.5), 0.525 + 0.2 * (x - 0.5));
            check(t, Vec3::new(x, y1, 0.0), n_drain);
            check(t, Vec3::new(x, y2, 0.0), n_drain);
        }
    }
    let t = FvcaTest::Fvca6Test5;
    for _ in 0..50 {
        let (a, b) = (rng.uniform(), rng.uniform());
        check(t, Vec3::new(a, 0.5, b), Vec3::new(0.0, 1.0, 0.0));
        check(t, Vec3::new(a, b, 0.5), Vec3::new(0.0, 0.0, 1.0));
    }
    // The normal flux is not trivially continuous: the tangential flux jumps.
    let x = Vec3::new(0.3, 0.475 + 0.2 * (0.3 - 0.5), 0.0);
    let t6 = FvcaTest::Fvca5Test6;
    let q = |y: Vec3| t6.permeability(&y) * t6.exact_gradient(&y).unwrap();
    assert!((q(x - n_drain * eps) - q(x + n_drain * eps)).norm() > 10.0);
}

/// Test 3's Dirichlet data: 1, 1/2 and 0 on the right pieces, linear in the
/// gaps, continuous around the whole boundary (corners included).
#[test]
fn fvca5_test3_boundary_data() {
    let t = FvcaTest::Fvca5Test3;
    let g = |x: f64, y: f64| t.dirichlet(&Vec3::new(x, y, 0.0)).unwrap();
    let mut rng = Rng::new(3);
    for _ in 0..200 {
        let s = rng.uniform();
        // (side value at s, expected)
        let lower = if s <= 0.2 {
            1.0
        } else if s >= 0.3 {
            0.5
        } else {
            1.0 - 5.0 * (s - 0.2)
        };
        let upper = if s <= 0.7 {
            0.5
        } else if s >= 0.8 {
            0.0
        } else {
            0.5 - 5.0 * (s - 0.7)
        };
        for (v, want) in [
            (g(0.0, s), lower),
            (g(s, 0.0), lower),
            (g(1.0, s), upper),
            (g(s, 1.0), upper),
        ] {
            assert!((v - want).abs() < 1e-15, "s = {s}: {v} vs {want}");
        }
    }
    assert_eq!((g(0.25, 0.0), g(0.0, 0.25)), (0.75, 0.75));
    assert!((g(1.0, 0.75) - 0.25).abs() < 1e-15 && (g(0.75, 1.0) - 0.25).abs() < 1e-15);
    assert_eq!(
        (g(0.0, 0.0), g(1.0, 0.0), g(0.0, 1.0), g(1.0, 1.0)),
        (1.0, 0.5, 0.5, 0.0)
    );
    // Walk the boundary counter-clockwise in steps of 1e-5: the steepest
    // slope is 5 (a drop of 1/2 over 0.1), so no step may change ū by more.
    let m = 100_000;
    let mut prev = g(0.0, 0.0);
    for k in 1..=4 * m {
        let s = (k % m) as f64 / m as f64;
        let (x, y) = match (k - 1) / m {
            0 => (s, 0.0),
            1 => (1.0, s),
            2 => (1.0 - s, 1.0),
            _ => (0.0, 1.0 - s),
        };
        let (x, y) = if k % m == 0 {
            [(1.0, 0.0), (1.0, 1.0), (0.0, 1.0), (0.0, 0.0)][(k - 1) / m]
        } else {
            (x, y)
        };
        let v = g(x, y);
        assert!(
            (v - prev).abs() <= 5.0 / m as f64 * (1.0 + 1e-9),
            "jump at ({x}, {y})"
        );
        prev = v;
    }
}

/// Tests 8 and 9's cells in mesh8 / mesh9's 11 × 11 layout, where cell (i, j)
/// (column i, row j, from 1) is number i + 11 (j − 1): test 9 fixes #59 =
/// (4, 6), centre (0.318, 0.5), and #63 = (8, 6), centre (0.682, 0.5), mirror
/// images about x = 1/2; test 8's source cell #61 = (6, 6) is the middle one.
#[test]
fn fvca5_tests_8_and_9_cell_numbers() {
    let number = |i: usize, j: usize| i + 11 * (j - 1);
    let containing = |x: f64, y: f64| number((11.0 * x) as usize + 1, (11.0 * y) as usize + 1);
    let centre = |n: usize| {
        let (i, j) = ((n - 1) % 11 + 1, (n - 1) / 11 + 1);
        ((i as f64 - 0.5) / 11.0, (j as f64 - 0.5) / 11.0)
    };
    let Boundary::NoFlowWithFixedCells { cells } = FvcaTest::Fvca5Test9.boundary() else {
        panic!("test 9 fixes cells");
    };
    assert_eq!(cells, [(number(4, 6), 0.0), (number(8, 6), 1.0)]);
    // The notes' centres, to their 3 decimals: (0.318, 0.5) and (0.682, 0.5).
    let three = |v: f64| (v * 1000.0).round();
    assert_eq!((containing(0.3181, 0.5), containing(0.6818, 0.5)), (59, 63));
    let ((x0, y0), (x1, y1)) = (centre(59), centre(63));
    assert_eq!((three(x0), three(x1)), (318.0, 682.0));
    assert!(y0 == 0.5 && y1 == 0.5 && (x0 + x1 - 1.0).abs() < 1e-15);
    let Source::CellTotal { cell, total } = FvcaTest::Fvca5Test8.source_kind() else {
        panic!("test 8 has a cell source");
    };
    assert_eq!((cell, total), (number(6, 6), 1.0));
    assert_eq!(centre(cell), (0.5, 0.5)); // the middle of the layout
    for n in 1..=121 {
        let (x, y) = centre(n);
        assert_eq!(containing(x, y), n);
    }
}

/// The rotated tensors of tests 3 and 9 against the entries the notes print
/// to 6 decimals (section 2.3), and test 6's principal axes along and
/// across the drain. Two printed entries are one unit off in the 6th
/// decimal: test 3's K12 = 0.999 cos 40° sin 40° = 0.49191147 (printed
/// 0.491912) and test 9's K11 = cos² 67.5° + 1e-3 sin² 67.5° = 0.14730016
/// (printed 0.147301).
#[test]
fn rotated_tensors_match_the_notes_entries() {
    let x = Vec3::new(0.5, 0.5, 0.0);
    let k3 = FvcaTest::Fvca5Test3.permeability(&x);
    let k9 = FvcaTest::Fvca5Test9.permeability(&x);
    let entries = [
        ("test 3 K11", k3[(0, 0)], 0.587237, true),
        ("test 3 K12", k3[(0, 1)], 0.491912, false),
        ("test 3 K22", k3[(1, 1)], 0.413763, true),
        ("test 9 K11", k9[(0, 0)], 0.147301, false),
        ("test 9 K12", k9[(0, 1)], 0.353200, true),
        ("test 9 K22", k9[(1, 1)], 0.853700, true),
    ];
    for (what, k, printed, correct) in entries {
        let d = (k - printed).abs();
        if correct {
            assert!(d <= 5e-7, "{what}: {k:.8} vs printed {printed}");
        } else {
            assert!(
                d > 5e-7 && d < 1e-6,
                "{what}: {k:.8} vs printed {printed} (known one unit off)"
            );
        }
    }
    let t6 = FvcaTest::Fvca5Test6;
    let along = Vec3::new(1.0, 0.2, 0.0).normalize();
    let across = Vec3::new(-0.2, 1.0, 0.0).normalize();
    for (y, a, b) in [(0.5, 100.0, 10.0), (0.2, 1.0, 0.1), (0.9, 1.0, 0.1)] {
        let k = t6.permeability(&Vec3::new(0.5, y, 0.0));
        assert!((k * along - along * a).norm() < 1e-13 * a);
        assert!((k * across - across * b).norm() < 1e-13 * a);
    }
}
