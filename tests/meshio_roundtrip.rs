#![allow(clippy::needless_range_loop)]
//! VTU round trip through Python meshio: what we write is what a client reads.
//! Needs python3 with meshio (.ci/run installs it); set SEEPAGE_SKIP_MESHIO=1
//! to skip deliberately on a machine without it.

use seepage::discretization::Method;
use seepage::mesh::{generate, Mesh};
use seepage::postprocess::cell_velocities;
use seepage::problem::{Fluid, Problem};
use seepage::solve::{solve, SolverParams};
use seepage::tensor::Permeability;
use seepage::vtu::{write_vtu, CellField};
use serde_json::Value;
use std::process::Command;

fn roundtrip(mesh: &Mesh, method: Method, vtk_type: &str, dir: &std::path::Path) {
    let k: Vec<Permeability> = (0..mesh.n_cells())
        .map(|c| {
            let s = 1.0 + c as f64 * 1e-3;
            if mesh.dim() == 2 {
                Permeability::from_row_major(2, &[2.0 * s, 0.3, 0.3, s]).unwrap()
            } else {
                Permeability::from_row_major(3, &[2.0 * s, 0.3, 0.1, 0.3, s, 0.2, 0.1, 0.2, 0.5])
                    .unwrap()
            }
        })
        .collect();
    let mut pb = Problem::new(mesh, k.clone(), Fluid::default()).unwrap();
    pb.set_pressure_everywhere(|x| x.x + 2.0 * x.y).unwrap();
    let s = solve(&pb, method, &SolverParams::default()).unwrap();
    let v = cell_velocities(mesh, &s.flux);
    let file = dir.join(format!("{vtk_type}.vtu"));
    write_vtu(
        &file,
        mesh,
        &[
            CellField::scalar("pressure", s.pressure.clone()),
            CellField::vector("velocity", &v),
            CellField::tensor("permeability", &k),
        ],
    )
    .unwrap();
    let read = meshio_read(&file);
    let pts = read["points"].as_array().unwrap();
    assert_eq!(pts.len(), mesh.n_nodes());
    for (p, q) in pts.iter().zip(mesh.nodes()) {
        for k in 0..3 {
            assert_eq!(p[k].as_f64().unwrap(), q[k]);
        }
    }
    let cells = read["cells"].as_array().unwrap();
    assert_eq!(cells.len(), 1);
    assert_eq!(cells[0][0], vtk_type);
    let conn = cells[0][1].as_array().unwrap();
    assert_eq!(conn.len(), mesh.n_cells());
    for (c, row) in conn.iter().enumerate() {
        let ids: Vec<usize> = row
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_u64().unwrap() as usize)
            .collect();
        assert_eq!(ids, mesh.cell_nodes(c));
    }
    let data = &read["cell_data"];
    let col = |name: &str| -> Vec<Vec<f64>> {
        data[name][0]
            .as_array()
            .unwrap_or_else(|| panic!("no cell data {name}"))
            .iter()
            .map(|r| {
                r.as_array()
                    .unwrap()
                    .iter()
                    .map(|x| x.as_f64().unwrap())
                    .collect()
            })
            .collect()
    };
    let p = col("pressure");
    let vel = col("velocity");
    let kk = col("permeability");
    let ids = col("cell_id");
    for c in 0..mesh.n_cells() {
        assert_eq!(p[c][0], s.pressure[c]);
        assert_eq!(ids[c][0], c as f64);
        for a in 0..3 {
            assert_eq!(vel[c][a], v[c][a]);
        }
        assert_eq!(kk[c].len(), 9, "meshio reads a tensor as 9 components");
        for i in 0..9 {
            assert_eq!(kk[c][i], k[c].matrix()[(i / 3, i % 3)]);
        }
    }
}

#[test]
fn vtu_roundtrip_through_meshio() {
    if std::env::var("SEEPAGE_SKIP_MESHIO").is_ok() {
        eprintln!("SEEPAGE_SKIP_MESHIO set: skipping the meshio round trip");
        return;
    }
    let dir = std::env::temp_dir().join(format!("seepage-meshio-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    roundtrip(
        &generate::named("tri-perturbed", 2, 4).unwrap(),
        Method::Rt0,
        "triangle",
        &dir,
    );
    roundtrip(
        &generate::named("quad-distorted", 2, 4).unwrap(),
        Method::Mvem,
        "quad",
        &dir,
    );
    roundtrip(
        &generate::named("tet", 3, 2).unwrap(),
        Method::Rt0,
        "tetra",
        &dir,
    );
    roundtrip(
        &generate::named("hex-kershaw", 3, 4).unwrap(),
        Method::Mvem,
        "hexahedron",
        &dir,
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// What meshio reads from `file`, as JSON (tests/meshio_read.py).
fn meshio_read(file: &std::path::Path) -> Value {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/meshio_read.py");
    let out = Command::new("python3")
        .arg(script)
        .arg(file)
        .output()
        .expect("python3 must be installed");
    assert!(
        out.status.success(),
        "meshio failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn region_names_and_face_fluxes_reach_meshio() {
    if std::env::var("SEEPAGE_SKIP_MESHIO").is_ok() {
        eprintln!("SEEPAGE_SKIP_MESHIO set: skipping the meshio round trip");
        return;
    }
    use seepage::tensor::Vec3;
    use seepage::vtu::write_face_vtu;
    let dir = std::env::temp_dir().join(format!("seepage-meshio-faces-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // Region names: the Gmsh cube's cells are the physical group 7, "rock".
    let mesh =
        seepage::mesh::gmsh::read(concat!(env!("CARGO_MANIFEST_DIR"), "/meshes/cube_tet.msh"))
            .unwrap();
    let cells = dir.join("cells.vtu");
    write_vtu(&cells, &mesh, &[]).unwrap();
    let read = meshio_read(&cells);
    assert_eq!(read["field_data"]["rock"], serde_json::json!([7, 3]));
    // Face fluxes: a linear pressure with a full tensor, which RT0 reproduces
    // exactly, so every face carries -(K grad p / mu) . n |f|.
    let k =
        Permeability::from_row_major(3, &[2.0, 0.3, 0.1, 0.3, 1.0, 0.2, 0.1, 0.2, 0.5]).unwrap();
    let mu = 1e-3;
    let fluid = Fluid {
        viscosity: mu,
        density: 0.0,
        gravity: [0.0; 3],
    };
    let mut pb = Problem::new(&mesh, vec![k; mesh.n_cells()], fluid).unwrap();
    let grad = Vec3::new(1.0, -2.0, 0.5);
    pb.set_pressure_everywhere(|x| grad.dot(x)).unwrap();
    let s = solve(&pb, Method::Rt0, &SolverParams::default()).unwrap();
    let faces = dir.join("faces.vtu");
    write_face_vtu(&faces, &mesh, &s.flux).unwrap();
    let read = meshio_read(&faces);
    let data = &read["cell_data"];
    let col = |name: &str| -> Vec<f64> {
        data[name][0]
            .as_array()
            .unwrap_or_else(|| panic!("no cell data {name}"))
            .iter()
            .map(|r| r[0].as_f64().unwrap())
            .collect()
    };
    let (flux, density, area, tag) = (col("flux"), col("flux_density"), col("area"), col("tag"));
    assert_eq!(flux.len(), mesh.n_faces());
    let q = -(k.matrix() * grad) / mu;
    let scale = q.norm()
        * (0..mesh.n_faces())
            .map(|f| mesh.face_area(f))
            .fold(0.0, f64::max);
    for f in 0..mesh.n_faces() {
        let exact = q.dot(&mesh.face_normal(f)) * mesh.face_area(f);
        assert!(
            (flux[f] - exact).abs() <= 1e-10 * scale,
            "face {f}: {} vs {exact}",
            flux[f]
        );
        assert_eq!(area[f], mesh.face_area(f));
        assert_eq!(density[f], s.flux[f] / mesh.face_area(f));
        let name = mesh.face_tag(f);
        let expected = name.map_or(-1.0, |n| read["field_data"][n][0].as_f64().unwrap());
        assert_eq!(tag[f], expected, "face {f} ({name:?})");
    }
    assert_eq!(read["field_data"]["xmax"][1], 2);
    std::fs::remove_dir_all(&dir).ok();
}
