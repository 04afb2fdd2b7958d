//! Local conservation: on heterogeneous anisotropic problems with sources,
//! mixed boundary conditions and gravity, every cell balances to round-off.

mod common;
use seepage::discretization::Method;
use seepage::mesh::{generate, Mesh};
use seepage::problem::{FaceCondition, Fluid, Problem};
use seepage::solve::{solve, SolverParams};
use seepage::tensor::{Permeability, Vec3};

/// Per-cell tensors with contrasts of 1e6 and random frames (deterministic).
fn wild_field(mesh: &Mesh) -> Vec<Permeability> {
    let mut s = 0x2545_F491_4F6C_DD1Du64;
    let mut rnd = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..mesh.n_cells())
        .map(|_| {
            let e = [
                10f64.powf(-6.0 * rnd()),
                10f64.powf(-6.0 * rnd()),
                10f64.powf(-6.0 * rnd()),
            ];
            if mesh.dim() == 2 {
                Permeability::principal_2d(e[0], e[1], 6.3 * rnd()).unwrap()
            } else {
                let r =
                    nalgebra::Rotation3::from_euler_angles(6.3 * rnd(), 6.3 * rnd(), 6.3 * rnd());
                Permeability::principal_3d(e, *r.matrix()).unwrap()
            }
        })
        .collect()
}

fn check(mesh: &Mesh, method: Method) {
    let fluid = common::water(mesh.dim());
    let mut pb = Problem::new(mesh, wild_field(mesh), fluid).unwrap();
    pb.set_pressure("xmin", |x| 1e4 * (1.0 + x.y)).unwrap();
    pb.set_pressure("xmax", |_| 0.0).unwrap();
    pb.set_flux("ymin", -1e-6).unwrap();
    pb.set_source(|x: &Vec3| {
        if (x - Vec3::repeat(0.5)).norm() < 0.3 {
            1e-5
        } else {
            0.0
        }
    })
    .unwrap();
    let s = solve(&pb, method, &SolverParams::default()).unwrap();
    // Independent check of the balance from the returned fluxes.
    let mut worst: f64 = 0.0;
    for c in 0..mesh.n_cells() {
        let mut div = 0.0;
        let mut scale: f64 = pb.cell_sources()[c].abs();
        for &(f, sign) in mesh.cell_faces(c) {
            div += sign * s.flux[f];
            scale = scale.max(s.flux[f].abs());
        }
        worst = worst.max((div - pb.cell_sources()[c]).abs() / scale);
    }
    let outflow: f64 = mesh.boundary_faces().map(|f| s.flux[f]).sum();
    let source: f64 = pb.cell_sources().iter().sum();
    let qscale = mesh.boundary_faces().map(|f| s.flux[f].abs()).sum::<f64>();
    println!(
        "{method:?} {} cells: worst cell imbalance {worst:.2e}, global {:.2e}",
        mesh.n_cells(),
        (outflow - source).abs() / qscale
    );
    assert!(worst <= 1e-10, "{method:?}: cell imbalance {worst:e}");
    assert!(s.info.mass_balance_max <= 1e-10);
    assert!((outflow - source).abs() <= 1e-10 * qscale);
    // The prescribed flux is honoured exactly.
    for f in mesh.faces_with_tag("ymin") {
        assert!((s.flux[f] + 1e-6 * mesh.face_area(f)).abs() <= 1e-15);
    }
}

#[test]
fn conservative_on_every_method_and_mesh() {
    for kind in ["tri-perturbed", "quad-distorted"] {
        let m = generate::named(kind, 2, 12).unwrap();
        for method in [Method::Mvem, Method::Tpfa] {
            check(&m, method);
        }
        if kind.starts_with("tri") {
            check(&m, Method::Rt0);
        }
    }
    check(&common::polygon_mesh(8), Method::Mvem);
    for kind in ["tet-perturbed", "hex-kershaw"] {
        let m = generate::named(kind, 3, 5).unwrap();
        for method in [Method::Mvem, Method::Tpfa] {
            check(&m, method);
        }
        if kind.starts_with("tet") {
            check(&m, Method::Rt0);
        }
    }
}

#[test]
fn refuses_ill_posed_problems() {
    let m = generate::named("quad", 2, 3).unwrap();
    let k = vec![Permeability::isotropic(2, 1.0).unwrap(); m.n_cells()];
    // No condition anywhere but a source: a pure Neumann problem whose
    // source has nowhere to go [E3].
    let mut pb = Problem::new(&m, k.clone(), Fluid::default()).unwrap();
    pb.set_source(|_| 1.0).unwrap();
    let e = solve(&pb, Method::Mvem, &SolverParams::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("pure Neumann")
            && e.contains("the sources sum to 1.0000e0 m^3/s")
            && e.contains("outflow to 0.0000e0 m^3/s")
            && e.contains("imbalance of 1.0000e0 m^3/s"),
        "{e}"
    );
    let mut pb = Problem::new(&m, k.clone(), Fluid::default()).unwrap();
    assert!(pb
        .set_pressure("nowhere", |_| 0.0)
        .unwrap_err()
        .to_string()
        .contains("'nowhere'"));
    let bad_fluid = Fluid {
        viscosity: 0.0,
        ..Fluid::default()
    };
    assert!(Problem::new(&m, k.clone(), bad_fluid).is_err());
    let k3 = vec![Permeability::isotropic(3, 1.0).unwrap(); m.n_cells()];
    let e = Problem::new(&m, k3, Fluid::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("cell 0"), "{e}");
}

#[test]
fn hydrostatic_state_has_no_flow() {
    // p = p0 - rho g z with gravity along -z: zero flux on every method and mesh.
    for (kind, method) in [
        ("tet-perturbed", Method::Rt0),
        ("hex-kershaw", Method::Mvem),
        ("hex-distorted", Method::Tpfa),
    ] {
        let m = generate::named(kind, 3, 4).unwrap();
        let k = wild_field(&m);
        let kmax = k.iter().map(|t| t.eigenvalues()[2]).fold(0.0, f64::max);
        let fluid = Fluid {
            viscosity: 1e-3,
            density: 1000.0,
            gravity: [0.0, 0.0, -9.81],
        };
        let mut pb = Problem::new(&m, k, fluid).unwrap();
        pb.set_pressure_everywhere(|x| 1e5 - 1000.0 * 9.81 * x.z)
            .unwrap();
        let s = solve(&pb, method, &SolverParams::default()).unwrap();
        let qmax = s.flux.iter().fold(0.0f64, |a, q| a.max(q.abs()));
        // Scale: the flux that the gravity head alone would drive through the
        // stiffest cell's largest face if it were not balanced.
        let amax = (0..m.n_faces()).map(|f| m.face_area(f)).fold(0.0, f64::max);
        let scale = kmax / 1e-3 * 1000.0 * 9.81 * amax;
        assert!(
            qmax < 1e-12 * scale,
            "{kind} {method:?}: spurious flux {qmax:e} (scale {scale:e})"
        );
        for c in 0..m.n_cells() {
            let pe = 1e5 - 1000.0 * 9.81 * m.cell_centroid(c).z;
            assert!(
                (s.pressure[c] - pe).abs() < 1e-7,
                "{kind}: {} vs {pe}",
                s.pressure[c]
            );
        }
    }
}

/// Every setter checks everything before it changes anything: a pressure
/// that is NaN on some faces of a tag (or of the boundary), a flux that
/// overflows, a NaN source leave the problem as it was; the fields are
/// private, so no NaN reaches a solver another way.
#[test]
fn setters_validate_before_they_mutate() {
    let m = generate::named("quad", 2, 4).unwrap();
    let k = vec![Permeability::isotropic(2, 1.0).unwrap(); m.n_cells()];
    let mut pb = Problem::new(&m, k, Fluid::default()).unwrap();
    pb.set_pressure("xmax", |_| 0.0).unwrap();
    let before = pb.clone();
    // NaN above y = 0.5 only: the lower faces of xmin would be set first.
    let half_nan = |x: &Vec3| if x.y > 0.5 { f64::NAN } else { 1.0 };
    let e = pb.set_pressure("xmin", half_nan).unwrap_err().to_string();
    assert!(e.contains("tag 'xmin'") && e.contains("not finite"), "{e}");
    assert_eq!(pb.face_conditions(), before.face_conditions());
    let e = pb
        .set_pressure_everywhere(half_nan)
        .unwrap_err()
        .to_string();
    assert!(e.contains("not finite"), "{e}");
    assert_eq!(pb.face_conditions(), before.face_conditions());
    let e = pb.set_flux("xmin", 1e308 * 10.0).unwrap_err().to_string();
    assert!(e.contains("flux inf on tag 'xmin'"), "{e}");
    assert_eq!(pb.face_conditions(), before.face_conditions());
    // A finite flux density that overflows on faces of area 2.5.
    let big = generate::structured(
        &[4, 4],
        &[0.0, 0.0],
        &[10.0, 10.0],
        generate::Filling::Boxes,
        generate::Distortion::None,
    )
    .unwrap();
    let kb = vec![Permeability::isotropic(2, 1.0).unwrap(); big.n_cells()];
    let mut pbig = Problem::new(&big, kb, Fluid::default()).unwrap();
    let e = pbig.set_flux("xmin", f64::MAX).unwrap_err().to_string();
    assert!(e.contains("overflows on face"), "{e}");
    assert!(pbig.face_conditions().iter().all(|c| c.is_none()));
    let e = pb
        .set_source(|x| if x.x > 0.6 { f64::NAN } else { 1.0 })
        .unwrap_err()
        .to_string();
    assert!(e.contains("in cell") && e.contains("not finite"), "{e}");
    assert_eq!(pb.cell_sources(), before.cell_sources());
    // The problem as it was still solves.
    solve(&pb, Method::Mvem, &SolverParams::default()).unwrap();
    // The fields are private: a NaN source can only come through a setter,
    // which refuses it naming the cell and changes nothing, so no solver
    // ever sees it.
    let e = pb.set_cell_source(5, f64::NAN).unwrap_err().to_string();
    assert!(e.contains("source in cell 5 is not finite (NaN)"), "{e}");
    let e = pb
        .set_cell_sources(vec![1.0; pb.mesh().n_cells() + 1])
        .unwrap_err()
        .to_string();
    assert!(e.contains("sources for"), "{e}");
    assert_eq!(pb.cell_sources(), before.cell_sources());
    let e = pb.set_face_condition(0, Some(FaceCondition::Pressure(f64::NAN)));
    assert!(e
        .unwrap_err()
        .to_string()
        .contains("on face 0 is not finite"));
    let interior = (0..pb.mesh().n_faces())
        .find(|&f| !pb.mesh().is_boundary_face(f))
        .unwrap();
    let e = pb.set_face_condition(interior, Some(FaceCondition::Pressure(0.0)));
    assert!(e.unwrap_err().to_string().contains("is interior"));
    let e = pb
        .set_face_condition(usize::MAX, None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("does not exist"), "{e}");
    assert_eq!(pb.face_conditions(), before.face_conditions());
    solve(&pb, Method::Mvem, &SolverParams::default()).unwrap();
}
