//! The cylinder generator `generate::cylinder` on the suffusion specimen
//! (radius 25 mm, height 125 mm): volume of the inscribed prism, shape of
//! the tetrahedra, boundary tags, exact Darcy solves, argument errors.

use seepage::discretization::Method;
use seepage::mesh::{generate, simplex_signed_volume, Mesh};
use seepage::problem::{Fluid, Problem};
use seepage::solve::{solve, SolverParams};
use seepage::tensor::{Permeability, Vec3};
use std::f64::consts::PI;

const RADIUS: f64 = 0.025;
const HEIGHT: f64 = 0.125;

/// Area of the regular n-gon inscribed in the circle of radius r: n
/// triangles of area r^2 sin(2 pi / n) / 2.
fn polygon_area(r: f64, n: usize) -> f64 {
    0.5 * n as f64 * r * r * (2.0 * PI / n as f64).sin()
}

/// The corners of tetrahedron c.
fn corners(m: &Mesh, c: usize) -> [Vec3; 4] {
    let n = m.cell_nodes(c);
    [0, 1, 2, 3].map(|i| m.nodes()[n[i]])
}

#[test]
fn volume_is_the_inscribed_prism_and_tends_to_the_cylinder() {
    let mut last_gap = f64::INFINITY;
    for rings in 1..=8 {
        let layers = 3;
        let m = generate::cylinder([0.0, 0.0], RADIUS, HEIGHT, rings, layers).unwrap();
        assert_eq!(m.n_nodes(), (1 + 3 * rings * (rings + 1)) * (layers + 1));
        assert_eq!(m.n_cells(), 3 * 6 * rings * rings * layers);
        let n = 6 * rings;
        let on_circle = m
            .nodes()
            .iter()
            .filter(|p| p.z == 0.0 && (p.x.hypot(p.y) - RADIUS).abs() <= 1e-15)
            .count();
        assert_eq!(on_circle, n, "rings {rings}: boundary nodes");
        let v: f64 = (0..m.n_cells()).map(|c| m.cell_volume(c)).sum();
        let exact = polygon_area(RADIUS, n) * HEIGHT;
        assert!(
            (v - exact).abs() <= 1e-12 * exact,
            "rings {rings}: volume {v}, inscribed prism {exact}"
        );
        // 1 - sin(x)/x with x = 2 pi / n, in [x^2/6 - x^4/120, x^2/6]
        // (alternating Taylor series): O(1 / rings^2), decreasing.
        let gap = 1.0 - v / (PI * RADIUS * RADIUS * HEIGHT);
        let x = 2.0 * PI / n as f64;
        assert!(
            x * x / 6.0 - x.powi(4) / 120.0 <= gap && gap <= x * x / 6.0,
            "rings {rings}: gap {gap}"
        );
        assert!(gap < last_gap, "rings {rings}: gap {gap} >= {last_gap}");
        last_gap = gap;
    }
    assert!(last_gap < 3e-3, "rings 8: gap {last_gap}");
}

/// Shape measures of a positive tetrahedron: 6 sqrt(2) V / L_max^3 (1 for the
/// regular tetrahedron, 0 for a flat one) and the smallest dihedral angle in
/// degrees (cos = -n_i . n_j for the outward unit normals of two faces).
fn shape(s: &[Vec3; 4]) -> (f64, f64) {
    let v = simplex_signed_volume(3, s);
    let mut lmax: f64 = 0.0;
    for i in 0..4 {
        for j in i + 1..4 {
            lmax = lmax.max((s[i] - s[j]).norm());
        }
    }
    // Outward normal of the face opposite corner k.
    let normal = |k: usize| {
        let f: Vec<Vec3> = (0..4).filter(|&i| i != k).map(|i| s[i]).collect();
        let n = (f[1] - f[0]).cross(&(f[2] - f[0])).normalize();
        if n.dot(&(s[k] - f[0])) > 0.0 {
            -n
        } else {
            n
        }
    };
    let mut dihedral = f64::INFINITY;
    for i in 0..4 {
        for j in i + 1..4 {
            let cos = -normal(i).dot(&normal(j));
            dihedral = dihedral.min(cos.clamp(-1.0, 1.0).acos().to_degrees());
        }
    }
    (6.0 * 2f64.sqrt() * v / lmax.powi(3), dihedral)
}

#[test]
fn tetrahedra_are_positive_and_well_shaped() {
    // Layers as thick as the ring spacing: height / layers = radius / rings.
    let (mut q_min, mut angle_min) = (f64::INFINITY, f64::INFINITY);
    for rings in 1..=8 {
        let m = generate::cylinder([0.0, 0.0], RADIUS, HEIGHT, rings, 5 * rings).unwrap();
        let (mut q, mut angle) = (f64::INFINITY, f64::INFINITY);
        for c in 0..m.n_cells() {
            let s = corners(&m, c);
            let v = simplex_signed_volume(3, &s);
            assert!(v > 0.0, "rings {rings}: cell {c} has volume {v:e}");
            let (qc, ac) = shape(&s);
            q = q.min(qc);
            angle = angle.min(ac);
        }
        println!("rings {rings}: min 6 sqrt(2) V / L_max^3 = {q:.4}, min dihedral {angle:.2} deg");
        q_min = q_min.min(q);
        angle_min = angle_min.min(angle);
    }
    assert!(q_min >= Q_BOUND, "quality {q_min}");
    assert!(angle_min >= ANGLE_BOUND, "dihedral {angle_min}");
}

/// Bounds a little under the minima measured over rings 1..=8: 0.2902 and
/// 34.90 degrees, both at rings 8 (0.4330 and 40.89 at rings 1). The minimum
/// of the quality falls slowly with rings, towards about 0.272 (0.2740 at
/// rings 64, measured on a copy of the construction), the value of the Kuhn
/// tetrahedron of the structured split (dihedral angles 45, 60, 90 degrees).
const Q_BOUND: f64 = 0.28;
const ANGLE_BOUND: f64 = 34.0;

#[test]
fn boundary_tags_cover_the_boundary_once() {
    for rings in 1..=5 {
        let layers = 4;
        let m = generate::cylinder([0.0, 0.0], RADIUS, HEIGHT, rings, layers).unwrap();
        let n = 6 * rings;
        let area =
            |tag: &str| -> f64 { m.faces_with_tag(tag).iter().map(|&f| m.face_area(f)).sum() };
        let disk = polygon_area(RADIUS, n);
        let side = n as f64 * 2.0 * RADIUS * (PI / n as f64).sin() * HEIGHT;
        for (tag, exact) in [("bottom", disk), ("top", disk), ("side", side)] {
            let a = area(tag);
            assert!(
                (a - exact).abs() <= 1e-12 * exact,
                "rings {rings}: area of '{tag}' {a}, exact {exact}"
            );
        }
        // A conforming mesh has exactly the 2 x 6 rings^2 cap triangles and
        // 2 n layers side triangles on its boundary (a face cut differently
        // by its two cells would add boundary faces inside), each tagged.
        let counts: Vec<usize> = ["bottom", "top", "side"]
            .iter()
            .map(|t| m.faces_with_tag(t).len())
            .collect();
        assert_eq!(
            counts,
            [6 * rings * rings, 6 * rings * rings, 2 * n * layers]
        );
        assert_eq!(m.boundary_faces().count(), counts.iter().sum::<usize>());
        for f in 0..m.n_faces() {
            let (nf, x) = (m.face_normal(f), m.face_centroid(f));
            match m.face_tag(f) {
                Some("bottom") => assert!((nf.z + 1.0).abs() < 1e-12 && x.z == 0.0),
                Some("top") => assert!((nf.z - 1.0).abs() < 1e-12 && x.z == HEIGHT),
                Some("side") => assert!(nf.z.abs() < 1e-12 && nf.dot(&x) > 0.0),
                None => assert!(!m.is_boundary_face(f), "face {f} is untagged"),
                Some(t) => panic!("face {f} has tag {t}"),
            }
        }
    }
}

/// Solves with `method` and checks the cell pressures against p (at the
/// centroids, the cell means of a linear p) and the face fluxes against
/// q . n |f| for the uniform Darcy flux q; returns the solution's fluxes.
fn check_exact(pb: &Problem, method: Method, p: impl Fn(&Vec3) -> f64, q: Vec3) -> Vec<f64> {
    let m = pb.mesh();
    let s = solve(pb, method, &SolverParams::default()).unwrap();
    let scale = (0..m.n_faces()).map(|f| m.face_area(f)).fold(0.0, f64::max) * q.norm();
    let err_q = (0..m.n_faces())
        .map(|f| (s.flux[f] - q.dot(&m.face_normal(f)) * m.face_area(f)).abs() / scale)
        .fold(0.0, f64::max);
    let err_p = (0..m.n_cells())
        .map(|c| (s.pressure[c] - p(&m.cell_centroid(c))).abs())
        .fold(0.0, f64::max);
    println!("{method:?}: max flux error {err_q:.2e}, max pressure error {err_p:.2e}");
    assert!(err_q < 1e-12, "{method:?}: flux error {err_q:e}");
    assert!(err_p < 1e-12, "{method:?}: pressure error {err_p:e}");
    s.flux
}

#[test]
fn uniform_axial_flow_is_exact_for_rt0_and_mvem() {
    let m = generate::cylinder([0.0, 0.0], RADIUS, HEIGHT, 3, 10).unwrap();
    let fluid = Fluid {
        viscosity: 1e-3,
        ..Fluid::default()
    };
    let mu = fluid.viscosity;
    // Anisotropic and full in the cross-section, z a principal axis: p = 1 at
    // the bottom, 0 at the top and no flow on the side give p = 1 - z / H
    // and q = -(K / mu) grad p = K e_z / (mu H) = (0, 0, k_zz / (mu H)),
    // tangent to the side.
    let kzz = 4e-10;
    let k = Permeability::from_row_major(3, &[2e-10, 6e-11, 0.0, 6e-11, 1e-10, 0.0, 0.0, 0.0, kzz])
        .unwrap();
    let mut pb = Problem::new(&m, vec![k; m.n_cells()], fluid).unwrap();
    pb.set_pressure("bottom", |_| 1.0).unwrap();
    pb.set_pressure("top", |_| 0.0).unwrap();
    let q = Vec3::new(0.0, 0.0, kzz / (mu * HEIGHT));
    let area: f64 = m
        .faces_with_tag("top")
        .iter()
        .map(|&f| m.face_area(f))
        .sum();
    for method in [Method::Rt0, Method::Mvem] {
        let flux = check_exact(&pb, method, |x| 1.0 - x.z / HEIGHT, q);
        let through = |tag: &str| -> f64 { m.faces_with_tag(tag).iter().map(|&f| flux[f]).sum() };
        let outflow = through("top");
        let exact = kzz * area / (mu * HEIGHT);
        assert!(
            (outflow - exact).abs() <= 1e-10 * exact,
            "{method:?}: outflow {outflow:e}, K A / (mu h) = {exact:e}"
        );
        assert!((through("bottom") + exact).abs() <= 1e-10 * exact);
    }
    // Patch test with a full 3D tensor: a linear pressure on the whole
    // boundary is reproduced.
    let k = Permeability::from_row_major(
        3,
        &[
            2e-10, 3e-11, 1e-11, 3e-11, 1e-10, 2e-11, 1e-11, 2e-11, 5e-11,
        ],
    )
    .unwrap();
    let a = Vec3::new(30.0, -70.0, 50.0);
    let p = |x: &Vec3| 1.0 + a.dot(x);
    let mut pb = Problem::new(&m, vec![k; m.n_cells()], fluid).unwrap();
    pb.set_pressure_everywhere(p).unwrap();
    for method in [Method::Rt0, Method::Mvem] {
        check_exact(&pb, method, p, -k.apply(&a) / mu);
    }
}

#[test]
fn bad_arguments_are_errors_naming_them() {
    let err = |r: f64, h: f64, rings: usize, layers: usize| {
        generate::cylinder([0.0, 0.0], r, h, rings, layers)
            .unwrap_err()
            .to_string()
    };
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let e = err(bad, 1.0, 2, 2);
        assert!(e.contains("radius"), "{e}");
        let e = err(1.0, bad, 2, 2);
        assert!(e.contains("height"), "{e}");
    }
    let e = err(1.0, 1.0, 0, 2);
    assert!(e.contains("rings"), "{e}");
    let e = err(1.0, 1.0, 2, 0);
    assert!(e.contains("layers"), "{e}");
    // Overflowing usize, and past the u32 node numbers (without allocating).
    for (rings, layers) in [
        (usize::MAX, 1),
        (1 << 40, 1),
        (2, usize::MAX),
        (40_000, 1000),
    ] {
        let e = err(1.0, 1.0, rings, layers);
        assert!(e.contains("rings") && e.contains("layers"), "{e}");
    }
}
