//! Patch test: a linear pressure with a constant full tensor and no source is
//! reproduced exactly (fluxes and cell pressures to 1e-12) on every mesh kind
//! each method claims: RT0 on simplices; MVEM on all cells with planar faces.

mod common;
use seepage::discretization::Method;
use seepage::mesh::{generate, Mesh};
use seepage::problem::{Fluid, Problem};
use seepage::solve::{solve, SolverParams};
use seepage::tensor::{Permeability, Vec3};

fn patch(mesh: &Mesh, method: Method, label: &str) {
    let (k, a) = if mesh.dim() == 2 {
        (
            Permeability::from_row_major(2, &[2.0, 0.3, 0.3, 1.0]).unwrap(),
            Vec3::new(0.3, -0.7, 0.0),
        )
    } else {
        (
            Permeability::from_row_major(3, &[2.0, 0.3, 0.1, 0.3, 1.0, 0.2, 0.1, 0.2, 0.5])
                .unwrap(),
            Vec3::new(0.3, -0.7, 0.5),
        )
    };
    let p = |x: &Vec3| 1.0 + a.dot(x);
    let mut pb = Problem::new(mesh, vec![k; mesh.n_cells()], Fluid::default()).unwrap();
    pb.set_pressure_everywhere(p).unwrap();
    let s = solve(&pb, method, &SolverParams::default()).unwrap();
    let u = -k.apply(&a);
    let scale = (0..mesh.n_faces())
        .map(|f| mesh.face_area(f))
        .fold(0.0, f64::max)
        * u.norm();
    let mut err_q: f64 = 0.0;
    for f in 0..mesh.n_faces() {
        let exact = u.dot(&mesh.face_normal(f)) * mesh.face_area(f);
        err_q = err_q.max((s.flux[f] - exact).abs() / scale);
    }
    let mut err_p: f64 = 0.0;
    for c in 0..mesh.n_cells() {
        err_p = err_p.max((s.pressure[c] - p(&mesh.cell_centroid(c))).abs());
    }
    println!("{label} {method:?}: max flux error {err_q:.2e}, max pressure error {err_p:.2e}");
    assert!(err_q < 1e-12, "{label} {method:?}: flux error {err_q:e}");
    assert!(
        err_p < 1e-12,
        "{label} {method:?}: pressure error {err_p:e}"
    );
}

#[test]
fn rt0_patch_on_simplices() {
    for kind in [
        "tri",
        "tri-perturbed",
        "tri-distorted",
        "tri-kershaw",
        "tri-unstructured",
    ] {
        patch(&generate::named(kind, 2, 6).unwrap(), Method::Rt0, kind);
    }
    for kind in ["tet", "tet-perturbed", "tet-distorted", "tet-kershaw"] {
        patch(&generate::named(kind, 3, 4).unwrap(), Method::Rt0, kind);
    }
}

#[test]
fn mvem_patch_on_planar_faced_cells() {
    for kind in [
        "tri",
        "tri-perturbed",
        "tri-unstructured",
        "quad",
        "quad-perturbed",
        "quad-distorted",
        "quad-kershaw",
    ] {
        patch(&generate::named(kind, 2, 6).unwrap(), Method::Mvem, kind);
    }
    patch(&common::polygon_mesh(6), Method::Mvem, "polygons");
    for kind in ["tet", "tet-perturbed", "tet-kershaw", "hex"] {
        patch(&generate::named(kind, 3, 4).unwrap(), Method::Mvem, kind);
    }
    let sheared = generate::named("hex", 3, 4)
        .unwrap()
        .map_nodes(|p| {
            Vec3::new(
                p.x + 0.4 * p.y - 0.2 * p.z,
                0.8 * p.y + 0.3 * p.z,
                p.z + 0.25 * p.x,
            )
        })
        .unwrap();
    patch(&sheared, Method::Mvem, "sheared hex");
    patch(&common::polyhedron_mesh(3), Method::Mvem, "polyhedra");
}

#[test]
fn rt0_refuses_non_simplices() {
    let m = generate::named("quad", 2, 2).unwrap();
    let k = Permeability::isotropic(2, 1.0).unwrap();
    let mut pb = Problem::new(&m, vec![k; m.n_cells()], Fluid::default()).unwrap();
    pb.set_pressure_everywhere(|_| 0.0).unwrap();
    let e = solve(&pb, Method::Rt0, &SolverParams::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("cell 0") && e.contains("mvem"), "{e}");
}
