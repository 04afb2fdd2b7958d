//! The FVCA5 / FVCA6 benchmark on the small official levels in meshes/fvca
//! (`seepage bench fvca`, docs/fvca.md): rates at theory's value, exactness
//! where the method is exact, conservation, the discrete maximum principle
//! reported where the benchmark checks it, test 9's fixed cells.

use seepage::app::fvca::{family_files, solve_test, table, Table};
use seepage::discretization::Method;
use seepage::fvca::FvcaTest;
use seepage::mesh::fvca as reader;
use seepage::postprocess::errors;
use seepage::solve::{mass_balance, SolverParams};
use seepage::tensor::Vec3;
use std::path::{Path, PathBuf};
use std::process::Command;

fn mesh_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("meshes/fvca")
}

fn run(test: &str, family: &str, method: Method) -> Table {
    let t = FvcaTest::from_name(test).unwrap();
    table(
        t,
        family,
        method,
        &mesh_dir(),
        None,
        false,
        &SolverParams::default(),
    )
    .unwrap()
}

/// The last level's rates, and every level's sumflux at round-off.
fn last_rates(t: &Table) -> (f64, f64) {
    for l in &t.levels {
        let scale: f64 = l.fluxes.iter().map(|f| f.abs()).sum::<f64>().max(1.0);
        assert!(
            l.sumflux.abs() < 1e-12 * scale,
            "{} {}: sumflux {}",
            t.test,
            l.mesh,
            l.sumflux
        );
    }
    let l = t.levels.last().unwrap();
    (l.ratiol2.unwrap(), l.ratiograd.unwrap())
}

/// Second order for the cell pressures at the barycentres (superconvergence
/// of the lowest-order mixed methods), first order for the gradient, on the
/// FVCA5 families of tests 1.1, 1.2 and 5 (measured rates in the messages).
#[test]
fn fvca5_rates_are_those_of_theory() {
    for (test, family, method, l2, grad) in [
        ("fvca5-1.1", "mesh1", Method::Rt0, (1.9, 2.1), (0.95, 1.05)),
        ("fvca5-1.1", "mesh1", Method::Mvem, (1.9, 2.1), (0.95, 1.05)),
        ("fvca5-1.2", "mesh1", Method::Rt0, (1.9, 2.1), (0.95, 1.05)),
        (
            "fvca5-1.2",
            "mesh3",
            Method::Mvem,
            (1.85, 2.1),
            (0.95, 1.05),
        ),
        // Test 5 (anisotropy 1e3, rotating): still approaching 2 at 1024 cells.
        ("fvca5-5", "mesh2", Method::Mvem, (1.85, 2.1), (1.6, 2.0)),
    ] {
        let t = run(test, family, method);
        let (r, g) = last_rates(&t);
        assert!(
            l2.0 < r && r < l2.1 && grad.0 < g && g < grad.1,
            "{test} {family} {method:?}: ratiol2 {r:.3}, ratiograd {g:.3}"
        );
    }
}

/// FVCA6 tests 1, 3 and 5 on the cubes (and test 1 on the tetrahedra):
/// the pressure rate approaches 2 and the gradient rate 1 from below on
/// levels of 8, 64, 512 cells (rates in the messages).
#[test]
fn fvca6_rates_approach_those_of_theory() {
    for (test, family, method, l2_min, grad_min) in [
        ("fvca6-1", "hexa", Method::Mvem, 1.7, 0.85),
        ("fvca6-1", "tet", Method::Rt0, 1.7, 0.85),
        ("fvca6-3", "hexa", Method::Mvem, 1.5, 0.75),
        ("fvca6-5", "hexa", Method::Mvem, 1.5, 0.75),
    ] {
        let t = run(test, family, method);
        let (r, g) = last_rates(&t);
        assert!(
            r > l2_min && r < 2.3 && g > grad_min && g < 1.2,
            "{test} {family} {method:?}: ratiol2 {r:.3}, ratiograd {g:.3}"
        );
    }
}

/// Test 2 (K = diag(1, delta), pure Neumann): MVEM's flux error does not
/// depend on delta (the mixed method does not lock), while the pressure
/// error on the coarse levels is polluted (the benchmark's locking check).
#[test]
fn fvca5_test2_flux_error_is_independent_of_delta() {
    let files = family_files(&mesh_dir(), FvcaTest::Fvca5Test2 { delta: 1e5 }, "mesh1").unwrap();
    let params = SolverParams::default();
    for file in &files[1..3] {
        let mesh = reader::read(file).unwrap();
        let flux_error = |delta: f64| {
            let t = FvcaTest::Fvca5Test2 { delta };
            let (_, sol) = solve_test(t, &mesh, Method::Mvem, &params).unwrap();
            errors(
                &mesh,
                &sol.flux,
                &sol.pressure,
                |x| t.exact(x).unwrap(),
                |x: &Vec3| -(t.permeability(x) * t.exact_gradient(x).unwrap()),
            )
        };
        let (a, b) = (flux_error(1e5), flux_error(1e6));
        // Guards the Neumann data's sign too: flipped, the error is O(1).
        assert!(a.flux < 0.5, "{}: flux error {}", file.display(), a.flux);
        assert!(
            (a.flux / b.flux - 1.0).abs() < 0.05,
            "{}: flux error {:.4e} at 1e5, {:.4e} at 1e6",
            file.display(),
            a.flux,
            b.flux
        );
    }
}

/// Test 6 (u linear, K piecewise constant along the drain): MVEM is exact
/// for linear pressures on any polygon, so on mesh6 and on mesh7's
/// polygons with hanging nodes the tables show round-off.
#[test]
fn fvca5_test6_is_exact_with_mvem() {
    for family in ["mesh6", "mesh7"] {
        let t = run("fvca5-6", family, Method::Mvem);
        let l = &t.levels[0];
        assert!(
            l.erl2.unwrap() < 1e-12 && l.ergrad.unwrap() < 1e-11 && l.erflm.unwrap() < 1e-11,
            "{family}: erl2 {:?} ergrad {:?} erflm {:?}",
            l.erl2,
            l.ergrad,
            l.erflm
        );
        for e in l.flux_errors.iter().flatten() {
            assert!(*e < 1e-12, "{family}: boundary flux error {e}");
        }
        assert!(l.eren.unwrap() < 1e-12, "{family}: eren {:?}", l.eren);
    }
}

/// Tests 3, 8 and 9 report their maximum principle; test 9's fixed cells
/// hold their values exactly and every other cell is conservative.
#[test]
fn maximum_principle_is_reported_and_test9_fixes_its_cells() {
    let t3 = run("fvca5-3", "mesh2", Method::Mvem);
    assert_eq!(t3.bounds, Some((0.0, 1.0)));
    // MVEM respects [0, 1] on 16 and 64 cells, not on 256 and 1,024
    // (umin -3.6e-3 and -1.15e-2).
    let verdicts: Vec<Option<bool>> = t3.levels.iter().map(|l| l.dmp_violated).collect();
    assert_eq!(verdicts, [Some(false), Some(false), Some(true), Some(true)]);
    // Mixed methods violate u >= 0 on the perturbed parallelograms of test 8
    // (measured umin -0.148 with MVEM): the table must say so.
    let t8 = run("fvca5-8", "mesh8", Method::Mvem);
    let l8 = &t8.levels[0];
    assert!(l8.umin < 0.0 && l8.dmp_violated == Some(true), "{l8:?}");
    assert!(t8.markdown().contains("**violated**"));

    let t = FvcaTest::Fvca5Test9;
    let file = &family_files(&mesh_dir(), t, "mesh9").unwrap()[0];
    let mesh = reader::read(file).unwrap();
    let (pb, sol) = solve_test(t, &mesh, Method::Mvem, &SolverParams::default()).unwrap();
    // The file's cells 59 and 63 are cells (4, 6) and (8, 6) of the 11 x 11 grid.
    for (c, x) in [(58, 3.5 / 11.0), (62, 7.5 / 11.0)] {
        let centre = mesh.cell_centroid(c);
        assert!(
            (centre - Vec3::new(x, 0.5, 0.0)).norm() < 1e-3,
            "cell {c} at {centre:?}"
        );
    }
    assert_eq!(sol.pressure[58], 0.0);
    assert!(
        (sol.pressure[62] - 1.0).abs() < 1e-14,
        "{}",
        sol.pressure[62]
    );
    // Mass balance: every cell but the two fixed ones is source-free, and
    // the two exchange equal and opposite flows; no flow leaves the box.
    let div = |c: usize| -> f64 {
        mesh.cell_faces(c)
            .iter()
            .map(|&(f, s)| s * sol.flux[f])
            .sum()
    };
    let scale = div(62).abs();
    assert!(scale > 0.0);
    for c in (0..mesh.n_cells()).filter(|&c| c != 58 && c != 62) {
        assert!(div(c).abs() < 1e-12 * scale, "cell {c}: {}", div(c));
    }
    assert!((div(58) + div(62)).abs() < 1e-12 * scale);
    assert!(mesh
        .boundary_faces()
        .all(|f| sol.flux[f].abs() < 1e-12 * scale));
    assert_eq!(mass_balance(&pb, &sol.flux).len(), mesh.n_cells());
    let (lo, hi) = sol
        .pressure
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &p| (a.min(p), b.max(p)));
    assert!(lo >= -1e-14 && hi <= 1.0 + 1e-14, "[{lo}, {hi}]");
}

/// The command writes the table (markdown, CSV, JSON); a test that is not
/// assigned the family, an unknown test and a missing folder are refused
/// by name.
#[test]
fn the_command_writes_tables_and_refuses_by_name() {
    let bin = env!("CARGO_BIN_EXE_seepage");
    let dir = std::env::temp_dir().join(format!("seepage-fvca-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("t.csv");
    let out = Command::new(bin)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["bench", "fvca", "--test", "fvca5-1.1", "--family", "mesh1"])
        .args(["--method", "rt0", "--levels", "1-2", "--json", "--csv"])
        .arg(&csv)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let levels = v["levels"].as_array().unwrap();
    assert_eq!(levels.len(), 2);
    for key in [
        "nunkw", "nnmat", "sumflux", "umin", "umax", "erl2", "ergrad", "erflm", "cells", "h", "t_s",
    ] {
        assert!(levels[1].get(key).is_some(), "{key}");
    }
    assert_eq!(levels[1]["cells"], 224);
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(
        text.starts_with("level,mesh,cells,h,nunkw,nnmat,sumflux"),
        "{text}"
    );
    assert_eq!(text.lines().count(), 3);
    let refused = |args: &[&str]| {
        let out = Command::new(bin)
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .args(["bench", "fvca"])
            .args(args)
            .output()
            .unwrap();
        assert!(!out.status.success(), "{args:?}");
        String::from_utf8_lossy(&out.stderr).to_string()
    };
    let e = refused(&["--test", "fvca5-3", "--family", "mesh1"]);
    assert!(
        e.contains("the benchmark runs fvca5-3 on [\"mesh2\"], not on 'mesh1'"),
        "{e}"
    );
    let e = refused(&["--test", "fvca5-10"]);
    assert!(
        e.contains("unknown test 'fvca5-10'") && e.contains("fvca6-5"),
        "{e}"
    );
    let e = refused(&["--test", "fvca5-1.1", "--mesh-dir", "/nonexistent"]);
    assert!(e.contains("--mesh-dir"), "{e}");
    let e = refused(&["--test", "fvca5-1.1", "--family", "mesh3"]);
    assert!(e.contains("not on 'mesh3'"), "{e}");
    let e = refused(&[
        "--test",
        "fvca5-1.1",
        "--method",
        "rt0",
        "--family",
        "mesh4_1",
    ]);
    assert!(
        e.contains("RT0") || e.contains("rt0") || e.contains("Quad"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// The official Kershaw hexahedra have planar faces, so MVEM reproduces a
/// linear pressure under FVCA6 test 1's full tensor exactly there: the slow
/// convergence on dkershaw (docs/fvca.md) is not a consistency defect.
#[test]
fn mvem_is_exact_for_linear_pressures_on_the_kershaw_mesh() {
    use seepage::problem::{Fluid, Problem};
    use seepage::tensor::Permeability;
    let mesh = reader::read(mesh_dir().join("FVCA6/dkershaw08.msh.bz2")).unwrap();
    let t = FvcaTest::Fvca6Test1;
    let k = Permeability::new(3, t.permeability(&Vec3::zeros())).unwrap();
    let mut pb = Problem::new(&mesh, vec![k; mesh.n_cells()], Fluid::default()).unwrap();
    let p = |x: &Vec3| 1.0 + 2.0 * x.x - 3.0 * x.y + 0.5 * x.z;
    pb.set_pressure_everywhere(p).unwrap();
    let sol = seepage::solve::solve(&pb, Method::Mvem, &SolverParams::default()).unwrap();
    let worst = (0..mesh.n_cells())
        .map(|c| (sol.pressure[c] - p(&mesh.cell_centroid(c))).abs())
        .fold(0.0, f64::max);
    assert!(worst < 1e-10, "max pressure error {worst:e}");
}
