//! Stability where methods are known to struggle: near-degenerate cells are
//! reported (condition estimate) and refused once the result would be garbage.

use seepage::discretization::Method;
use seepage::mesh::{CellKind, CellSpec, Mesh};
use seepage::problem::{Fluid, Problem};
use seepage::solve::{solve, SolverParams};
use seepage::tensor::{Permeability, Vec3};

/// Two tetrahedra on a common face; the second is a sliver of height `eps`.
fn sliver_pair(eps: f64) -> seepage::Result<Mesh> {
    let nodes = vec![
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(1.0, 0.0, 0.0),
        Vec3::new(0.0, 1.0, 0.0),
        Vec3::new(0.3, 0.3, 1.0),
        Vec3::new(0.3, 0.3, -eps),
    ];
    let cells = vec![
        CellSpec::new(CellKind::Tet, vec![0, 1, 2, 3]),
        CellSpec::new(CellKind::Tet, vec![0, 2, 1, 4]),
    ];
    Mesh::new(3, nodes, cells)
}

fn patch_on(mesh: &Mesh, method: Method) -> seepage::Result<(f64, seepage::solve::SolveInfo)> {
    let k =
        Permeability::from_row_major(3, &[2.0, 0.3, 0.1, 0.3, 1.0, 0.2, 0.1, 0.2, 0.5]).unwrap();
    let a = Vec3::new(0.3, -0.7, 0.5);
    let mut pb = Problem::new(mesh, vec![k; mesh.n_cells()], Fluid::default())?;
    pb.set_pressure_everywhere(|x| 1.0 + a.dot(x))?;
    let s = solve(&pb, method, &SolverParams::default())?;
    let u = -k.apply(&a);
    let mut err: f64 = 0.0;
    for f in 0..mesh.n_faces() {
        let exact = u.dot(&mesh.face_normal(f)) * mesh.face_area(f);
        err = err.max((s.flux[f] - exact).abs() / (u.norm() * mesh.face_area(f)));
    }
    Ok((err, s.info))
}

#[test]
fn slivers_are_reported_then_refused() {
    let mut last_cond = 0.0;
    for eps in [1e-1, 1e-3, 1e-5] {
        let m = sliver_pair(eps).unwrap();
        let (c, aspect) = m.max_aspect_ratio();
        let (err, info) = patch_on(&m, Method::Rt0).unwrap();
        let w = &info.warnings;
        println!("eps {eps:e}: aspect {aspect:.1e} (cell {c}), local condition {:.1e} (cell {}), flux error {err:.1e}", w.max_local_condition, w.worst_condition_cell);
        assert_eq!(c, 1);
        assert_eq!(w.worst_condition_cell, 1, "the sliver is the worst cell");
        assert!(
            w.max_local_condition > last_cond,
            "condition grows as the sliver flattens"
        );
        last_cond = w.max_local_condition;
        // Still exact for linear pressures while accepted.
        assert!(err < 1e-8, "eps {eps}: flux error {err:e}");
    }
    assert!(sliver_pair(1e-5).map(|m| m.max_aspect_ratio().1).unwrap() > 50.0);
    // Flatter still: refused with the cell named, never a garbage answer.
    let m = sliver_pair(1e-10).unwrap();
    let e = patch_on(&m, Method::Rt0).unwrap_err().to_string();
    println!("eps 1e-10: {e}");
    assert!(e.contains("cell 1") && e.contains("degenerate"), "{e}");
    // Flat to round-off: rejected by the mesh itself.
    let e = sliver_pair(1e-14).unwrap_err().to_string();
    assert!(e.contains("cell 1") && e.contains("zero volume"), "{e}");
}

/// TPFA measures the K-orthogonality of every face [D3]: a uniform box with
/// a diagonal tensor has none to report; rotating a 100:1 tensor by 30
/// degrees about z makes every face with an x or y normal non-K-orthogonal,
/// the worst angle that of K e_y with e_y. Other methods do not need it.
#[test]
fn tpfa_reports_faces_that_are_not_k_orthogonal() {
    let mesh = seepage::mesh::generate::named("hex", 3, 8).unwrap();
    let run = |k: Permeability, method: Method| {
        let mut pb = Problem::new(&mesh, vec![k; mesh.n_cells()], Fluid::default()).unwrap();
        pb.set_pressure("xmin", |_| 1.0).unwrap();
        pb.set_pressure("xmax", |_| 0.0).unwrap();
        solve(&pb, method, &SolverParams::default())
            .unwrap()
            .info
            .warnings
    };
    let w = run(
        Permeability::diagonal(&[1.0, 2.0, 3.0]).unwrap(),
        Method::Tpfa,
    );
    assert_eq!(w.tpfa_non_k_orthogonal_faces, 0, "{w:?}");
    assert!(w.tpfa_max_k_angle_deg < 1e-6, "{w:?}");
    assert!(w.messages().is_empty(), "{:?}", w.messages());
    let k = Permeability::principal_3d_angles([1.0, 0.01, 0.01], [30.0, 0.0, 0.0]).unwrap();
    let w = run(k, Method::Tpfa);
    let lateral = (0..mesh.n_faces())
        .filter(|&f| mesh.face_normal(f).z.abs() < 0.5)
        .count();
    assert_eq!(w.tpfa_non_k_orthogonal_faces, lateral, "{w:?}");
    let ky = k.apply(&Vec3::new(0.0, 1.0, 0.0));
    let expect = ky.x.abs().atan2(ky.y).to_degrees();
    assert!(expect > 50.0, "{expect}");
    assert!(
        (w.tpfa_max_k_angle_deg - expect).abs() < 1e-9,
        "{w:?} vs {expect}"
    );
    let f = w.tpfa_worst_k_angle_face;
    assert!(
        mesh.face_normal(f).y.abs() > 0.99,
        "worst face {f} is a y face"
    );
    let m = w.messages();
    assert!(
        m[0].contains(&format!("{lateral} faces are not K-orthogonal"))
            && m[0].contains(&format!("worst face {f}")),
        "{m:?}"
    );
    assert_eq!(run(k, Method::Mvem).tpfa_non_k_orthogonal_faces, 0);
}
