//! The `seepage` binary as a user runs it.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_seepage"))
}

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("seepage-cli-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `seepage run SCENE --out DIR [EXTRA...]`.
fn run_scene_with(scene: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    bin()
        .arg("run")
        .arg(scene)
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .unwrap()
}

/// `seepage run SCENE --out DIR`.
fn run_scene(scene: &Path, out: &Path) -> std::process::Output {
    run_scene_with(scene, out, &[])
}

/// The JSON that a successful command printed.
fn json_of(out: &std::process::Output) -> Value {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// Asserts that the JSON object has every key.
fn has_keys(v: &Value, keys: &[&str]) {
    for key in keys {
        assert!(!v[key].is_null(), "missing {key} in {v}");
    }
}

fn repo(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

#[test]
fn default_scene_runs_and_writes_outputs() {
    let dir = tmpdir("default");
    let out = bin().arg("run").current_dir(&dir).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary: Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("seepage-out/default.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(summary["dim"], 3);
    assert!(summary["solve"]["mass_balance_max"].as_f64().unwrap() < 1e-10);
    assert!(summary["solve"]["relative_residual"].as_f64().unwrap() < 1e-12);
    let q = &summary["boundary_outflow"];
    let (qin, qout) = (q["xmin"].as_f64().unwrap(), q["xmax"].as_f64().unwrap());
    assert!(
        qin < 0.0 && qout > 0.0 && (qin + qout).abs() < 1e-10 * qout,
        "{q}"
    );
    for side in ["ymin", "ymax", "zmin", "zmax"] {
        assert_eq!(q[side].as_f64().unwrap(), 0.0, "no-flow side {side}");
    }
    assert!(dir.join("seepage-out/default.vtu").exists());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn example_scenes_run() {
    for scene in [
        "scenes/layers_gmsh.toml",
        "scenes/lshape_tri.toml",
        "scenes/pnm_stretched.toml",
    ] {
        let dir = tmpdir("examples");
        let out = run_scene(&repo(scene), &dir);
        assert!(
            out.status.success(),
            "{scene}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        std::fs::remove_dir_all(&dir).ok();
    }
}

#[test]
fn bench_darcy_prints_the_fields() {
    let out = bin()
        .args([
            "bench", "darcy", "--case", "fvca5-1", "--mesh", "tri", "--n", "8", "--method", "rt0",
            "--json",
        ])
        .output()
        .unwrap();
    let v = json_of(&out);
    has_keys(
        &v,
        &[
            "case",
            "method",
            "mesh",
            "n",
            "cells",
            "faces",
            "dofs",
            "err_p",
            "err_flux",
            "err_vel",
            "t_assemble_s",
            "t_solve_s",
            "residual",
            "mass_balance_max",
        ],
    );
    assert_eq!(v["cells"], 128);
    assert!(v["err_p"].as_f64().unwrap() < 1e-2);
    let msh = repo("meshes/cube_hex.msh");
    let out = bin()
        .args([
            "bench",
            "darcy",
            "--case",
            "fvca6-1",
            "--method",
            "mvem",
            "--json",
            "--mesh-file",
        ])
        .arg(&msh)
        .output()
        .unwrap();
    let v = json_of(&out);
    assert_eq!(v["cells"], 216);
}

fn run_scene_text(name: &str, text: &str) -> String {
    let dir = tmpdir(name);
    let f = dir.join("scene.toml");
    std::fs::write(&f, text).unwrap();
    let out = run_scene(&f, &dir);
    std::fs::remove_dir_all(&dir).ok();
    assert!(!out.status.success(), "bad scene {name} was accepted");
    String::from_utf8_lossy(&out.stderr).to_string()
}

const GOOD: &str = "[mesh]\ngenerator = \"box\"\ncells = [4, 4]\n\n[permeability.default]\nisotropic = 1.0\n\n[[boundary]]\ntag = \"xmin\"\npressure = 1.0\n";

#[test]
fn scene_errors_name_key_and_line() {
    let e = run_scene_text(
        "unknown",
        &GOOD.replace("cells = [4, 4]", "cells = [4, 4]\ncell_knd = \"tri\""),
    );
    assert!(e.contains("line 4") && e.contains("cell_knd"), "{e}");
    let e = run_scene_text("tag", &GOOD.replace("tag = \"xmin\"", "tag = \"xmni\""));
    assert!(
        e.contains("line 9") && e.contains("boundary[0].tag") && e.contains("xmni"),
        "{e}"
    );
    let e = run_scene_text(
        "tensor",
        &GOOD.replace("isotropic = 1.0", "full = [1.0, 2.0, 2.0, 1.0]"),
    );
    assert!(
        e.contains("permeability.default") && e.contains("eigenvalues"),
        "{e}"
    );
    let e = run_scene_text(
        "kind",
        &GOOD.replace("cells = [4, 4]", "cells = [4, 4]\ncell_kind = \"pentagon\""),
    );
    assert!(e.contains("line 4") && e.contains("mesh.cell_kind"), "{e}");
    // No pressure anywhere and 1 m^3/s out: a pure Neumann problem with
    // nothing flowing in, refused with the imbalance [E3].
    let e = run_scene_text("nobc", &GOOD.replace("pressure = 1.0", "flux = 1.0"));
    assert!(
        e.contains("pure Neumann") && e.contains("imbalance of -1.0000e0 m^3/s"),
        "{e}"
    );
}

#[test]
fn permeability_from_csv_names_bad_lines() {
    let dir = tmpdir("csv");
    let csv = dir.join("k.csv");
    let mut text = String::from("cell,kxx,kyy,kxy\n");
    for c in 0..16 {
        text.push_str(&format!("{c},{},1.0,0.1\n", 1.0 + c as f64));
    }
    std::fs::write(&csv, &text).unwrap();
    let scene = dir.join("scene.toml");
    std::fs::write(
        &scene,
        GOOD.replace(
            "[permeability.default]\nisotropic = 1.0",
            "[permeability]\nfile = \"k.csv\"",
        ),
    )
    .unwrap();
    let out = run_scene(&scene, &dir);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    std::fs::write(&csv, text.replace("5,6,1.0,0.1", "5,-6,1.0,0.1")).unwrap();
    let out = run_scene(&scene, &dir);
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(
        e.contains("cell 5") && e.contains("k.csv:7") && e.contains("eigenvalues"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn hydraulic_heads_give_hydrostatics_and_darcy_flow() {
    let dir = tmpdir("head");
    let scene = |h_left: f64| {
        format!(
            "[mesh]\ngenerator = \"box\"\ncells = [6, 4, 4]\nupper = [3.0, 1.0, 2.0]\n\n[fluid]\nviscosity = 1e-3\ndensity = 1000.0\ngravity = [0.0, 0.0, -9.81]\n\n[permeability.default]\nisotropic = 1e-12\n\n[[boundary]]\ntag = \"xmin\"\nhead = {h_left}\n\n[[boundary]]\ntag = \"xmax\"\nhead = 5.0\n\n[output]\nname = \"head\"\n"
        )
    };
    let run = |h_left: f64| -> Value {
        let f = dir.join("scene.toml");
        std::fs::write(&f, scene(h_left)).unwrap();
        let out = run_scene(&f, &dir);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_str(&std::fs::read_to_string(dir.join("head.json")).unwrap()).unwrap()
    };
    // Equal heads: hydrostatic, no flow anywhere (to round-off of the 1e4 Pa scale).
    let still = run(5.0);
    let q = still["boundary_outflow"]["xmax"].as_f64().unwrap();
    let scale = 1e-12 / 1e-3 * 1000.0 * 9.81 * 2.0; // K/mu rho g times the face area
    assert!(q.abs() < 1e-10 * scale, "hydrostatic outflow {q:e}");
    // A head drop of 1 m over 3 m: Darcy's law Q = K/mu rho g (dh/L) A.
    let flowing = run(6.0);
    let q = flowing["boundary_outflow"]["xmax"].as_f64().unwrap();
    let expect = 1e-12 / 1e-3 * 1000.0 * 9.81 * (1.0 / 3.0) * 2.0;
    assert!((q - expect).abs() < 1e-10 * expect, "{q:e} vs {expect:e}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn pnm_command_writes_tensors_and_network_that_meshio_reads() {
    let dir = tmpdir("pnm");
    // 2D and 3D particle files: square and cubic lattices, comma and space separated.
    let mut f3 = String::from("x y z r\n");
    for k in 0..6 {
        for j in 0..6 {
            for i in 0..6 {
                let c = |n: i32| 0.005 * (n as f64 + 0.5);
                f3.push_str(&format!("{} {} {} 0.0025\n", c(i), c(j), c(k)));
            }
        }
    }
    std::fs::write(dir.join("p3.xyzr"), f3).unwrap();
    let mut f2 = String::new();
    for j in 0..8 {
        for i in 0..8 {
            f2.push_str(&format!(
                "{},{},0.0025\n",
                0.005 * (i as f64 + 0.5),
                0.005 * (j as f64 + 0.5)
            ));
        }
    }
    std::fs::write(dir.join("p2.xyr"), f2).unwrap();
    for (file, bx, cells, dim, cols) in [
        ("p3.xyzr", "0,0,0,0.03,0.03,0.03", "3,3,3", 3, 12),
        ("p2.xyr", "0,0,0.04,0.04", "4,4", 2, 9),
    ] {
        let out_dir = dir.join(format!("out{dim}"));
        let out = bin()
            .args(["pnm", "--particles"])
            .arg(dir.join(file))
            .args(["--box", bx, "--cells", cells, "--json", "--out"])
            .arg(&out_dir)
            .output()
            .unwrap();
        let v = json_of(&out);
        has_keys(
            &v,
            &[
                "particles",
                "tetrahedra",
                "flat_removed",
                "pores",
                "pipes_a",
                "pipes_b",
                "merged_c",
                "cells",
                "cells_fallback",
                "t_delaunay_s",
                "t_total_s",
                "peak_rss_mib",
            ],
        );
        assert_eq!(v["dim"], dim);
        let csv = std::fs::read_to_string(out_dir.join("tensors.csv")).unwrap();
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines.len(), 1 + v["cells"].as_u64().unwrap() as usize);
        assert!(lines[1..].iter().all(|l| l.split(',').count() == cols));
        // The network file as a client reads it: pores as vertices, pipes as lines.
        if std::env::var_os("SEEPAGE_SKIP_MESHIO").is_none() {
            let script = repo("tests/meshio_read.py");
            let r = Command::new("python3")
                .arg(script)
                .arg(out_dir.join("network.vtu"))
                .output()
                .unwrap();
            assert!(
                r.status.success(),
                "meshio: {}",
                String::from_utf8_lossy(&r.stderr)
            );
            let m: Value = serde_json::from_slice(&r.stdout).unwrap();
            let kinds: Vec<&str> = m["cells"]
                .as_array()
                .unwrap()
                .iter()
                .map(|b| b[0].as_str().unwrap())
                .collect();
            assert_eq!(kinds, ["vertex", "line"]);
            let pores = m["cells"][0][1].as_array().unwrap().len();
            let pipes = m["cells"][1][1].as_array().unwrap().len();
            assert_eq!(pores as u64, v["pores"].as_u64().unwrap());
            assert_eq!(
                pipes as u64,
                v["pipes_a"].as_u64().unwrap() + v["pipes_b"].as_u64().unwrap()
            );
            let r = Command::new("python3")
                .arg(repo("tests/meshio_read.py"))
                .arg(out_dir.join("cells.vtu"))
                .output()
                .unwrap();
            assert!(
                r.status.success(),
                "meshio: {}",
                String::from_utf8_lossy(&r.stderr)
            );
        }
    }
    // Errors name the file line.
    std::fs::write(dir.join("bad.xyzr"), "0 0 0 0.1\n1 1 1 oops\n").unwrap();
    let out = bin()
        .args(["pnm", "--particles"])
        .arg(dir.join("bad.xyzr"))
        .args(["--box", "0,0,0,1,1,1", "--cells", "1,1,1"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.xyzr:2") && err.contains("oops"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bench_delaunay_prints_the_fields() {
    for extra in [vec![], vec!["--lattice"]] {
        let out = bin()
            .args(["bench", "delaunay", "--points", "1000", "--json"])
            .args(&extra)
            .output()
            .unwrap();
        let v = json_of(&out);
        has_keys(&v, &["points", "tetrahedra", "flat", "t_cpu_s"]);
        assert_eq!(v["flat"], 0);
        if !extra.is_empty() {
            assert_eq!(v["points"], 1000);
            assert!(v["tetrahedra"].as_u64().unwrap() >= 5 * 729);
        }
    }
}

#[test]
fn settle_writes_particles_and_resumes_from_its_checkpoint() {
    let dir = tmpdir("settle");
    let scene = |duration: f64| {
        format!(
            "[specimen]\nkind = \"lattice\"\nn = [3, 3, 3]\nspacing = 0.011\nradius = 0.005\ndensity = 2500.0\n\
             [contact]\nkn = 1.0e4\nks = 5.0e3\nfriction = 0.5\nrolling = 0.1\n\
             [run]\nduration = {duration}\nchunk = 0.025\nlayer = 0.011\n[output]\nname = \"lat\"\n"
        )
    };
    let run = |text: String, out: &Path, resume: bool| {
        let f = out.join("scene.toml");
        std::fs::create_dir_all(out).unwrap();
        std::fs::write(&f, text).unwrap();
        let mut c = bin();
        c.arg("settle").arg(&f).arg("--out").arg(out);
        if resume {
            c.arg("--resume");
        }
        let o = c.output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let v: Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("lat.json")).unwrap()).unwrap();
        (v, std::fs::read_to_string(out.join("lat.csv")).unwrap())
    };
    // Straight to 0.1 s, and to 0.05 s then resumed to 0.1 s: identical.
    let (straight, csv_a) = run(scene(0.1), &dir.join("a"), false);
    run(scene(0.05), &dir.join("b"), false);
    let (resumed, csv_b) = run(scene(0.1), &dir.join("b"), true);
    assert!(
        (resumed["resumed_from"].as_f64().unwrap() - 0.05).abs() < 1e-3,
        "{resumed}"
    );
    assert_eq!(straight["steps"], resumed["steps"]);
    assert_eq!(
        csv_a, csv_b,
        "resumed run differs from the uninterrupted one"
    );
    assert_eq!(straight["particles"], 27);
    assert!(straight["coordination_number"].as_f64().unwrap() > 0.0);
    // The ParaView series: chunks 0000 (the start) to 0004 at 0.025 s
    // intervals, each file present, the same after the resume, and the
    // last chunk's particles the final ones.
    let pvd_a = std::fs::read_to_string(dir.join("a/lat.pvd")).unwrap();
    assert_eq!(
        pvd_a,
        std::fs::read_to_string(dir.join("b/lat.pvd")).unwrap()
    );
    for k in 0..=4 {
        let file = format!("lat_{k:04}.vtu");
        let t = format!("timestep=\"{:e}\"", 0.025 * k as f64);
        assert!(pvd_a.contains(&file) && pvd_a.contains(&t), "{k}: {pvd_a}");
        assert!(dir.join("a").join(&file).exists() && dir.join("b").join(&file).exists());
    }
    assert!(!pvd_a.contains("lat_0005.vtu"), "{pvd_a}");
    assert_eq!(
        std::fs::read(dir.join("a/lat_0004.vtu")).unwrap(),
        std::fs::read(dir.join("a/lat.vtu")).unwrap()
    );
    if std::env::var_os("SEEPAGE_SKIP_MESHIO").is_none() {
        let r = Command::new("python3")
            .arg("-c")
            .arg("import meshio,sys,json; m=meshio.read(sys.argv[1]); print(json.dumps({k: v.shape[1] if v.ndim > 1 else 1 for k, v in m.point_data.items()}))")
            .arg(dir.join("a/lat.vtu"))
            .output()
            .unwrap();
        assert!(
            r.status.success(),
            "meshio: {}",
            String::from_utf8_lossy(&r.stderr)
        );
        let fields: Value = serde_json::from_slice(&r.stdout).unwrap();
        assert_eq!(fields["velocity"], 3);
        for k in ["radius", "coordination", "id", "material"] {
            assert_eq!(fields[k], 1, "{fields}");
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bench_dem_prints_the_fields() {
    let dir = tmpdir("benchdem");
    // A small bed of 10 mm spheres resting on the floor of the reference box.
    let mut bed = String::new();
    for j in 0..10 {
        for i in 0..10 {
            bed.push_str(&format!(
                "{} {} 0.005 0.005\n",
                0.01 + 0.0105 * i as f64,
                0.01 + 0.0105 * j as f64
            ));
        }
    }
    let f = dir.join("bed.xyzr");
    std::fs::write(&f, bed).unwrap();
    let out = bin()
        .args(["bench", "dem", "--bed"])
        .arg(&f)
        .args(["--steps", "50", "--threads", "1", "--json"])
        .output()
        .unwrap();
    let v = json_of(&out);
    has_keys(
        &v,
        &[
            "particles",
            "steps",
            "contacts_per_particle",
            "us_per_particle_step_cpu",
            "us_per_particle_step_wall",
            "threads",
        ],
    );
    assert_eq!(v["particles"], 100);
    assert_eq!(v["steps"], 50);
    assert!(
        v["contacts_per_particle"].as_f64().unwrap() >= 1.0,
        "floor contacts: {v}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_2d_scene_takes_its_tensors_from_a_2d_packing() {
    let dir = tmpdir("pnm2d");
    let mut f = String::new();
    for j in 0..8 {
        for i in 0..8 {
            f.push_str(&format!(
                "{} {} 0.0025\n",
                0.005 * (i as f64 + 0.5),
                0.005 * (j as f64 + 0.5)
            ));
        }
    }
    std::fs::write(dir.join("disks.xyr"), f).unwrap();
    let scene = "[mesh]\ngenerator = \"box\"\ncells = [4, 4]\nupper = [0.04, 0.04]\ncell_kind = \"quad\"\n\
                 [fluid]\nviscosity = 1.0e-3\n[permeability.pnm]\nparticles = \"disks.xyr\"\n\
                 [[boundary]]\ntag = \"xmin\"\npressure = 1.0\n[[boundary]]\ntag = \"xmax\"\npressure = 0.0\n\
                 [output]\nname = \"two_d\"\n";
    std::fs::write(dir.join("s.toml"), scene).unwrap();
    let out = run_scene(&dir.join("s.toml"), &dir);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("two_d.json")).unwrap()).unwrap();
    assert_eq!(v["dim"], 2);
    assert_eq!(v["pnm"]["dim"], 2);
    assert_eq!(v["pnm"]["pores"], 49, "{v}");
    // Square lattice: isotropic interior tensors, flow along x only.
    let q_in = -v["boundary_outflow"]["xmin"].as_f64().unwrap();
    let q_out = v["boundary_outflow"]["xmax"].as_f64().unwrap();
    assert!(q_in > 0.0 && ((q_in - q_out) / q_in).abs() < 1e-10);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn pnm_takes_negative_numbers_walls_and_reports_the_network_flow() {
    // A simple cubic lattice centred on the origin, in a box of walls given
    // with negative bounds: every option that takes numbers parses them.
    let dir = tmpdir("pnm-neg");
    let mut f = String::new();
    for k in 0..6 {
        for j in 0..6 {
            for i in 0..6 {
                let c = |n: i32| 0.005 * (n as f64 + 0.5) - 0.015;
                f.push_str(&format!("{} {} {} 0.0025\n", c(i), c(j), c(k)));
            }
        }
    }
    std::fs::write(dir.join("p.xyzr"), f).unwrap();
    let out = bin()
        .args(["pnm", "--particles"])
        .arg(dir.join("p.xyzr"))
        .args([
            "--box",
            "-0.015,-0.015,-0.015,0.015,0.015,0.015",
            "--cells",
            "1,1,1",
            "--box-walls",
            "--wall-plane",
            "-0.015,-0.015,-0.015,-0,-0,1",
            "--flow-margin",
            "0.004",
            "--network-flow",
            "--no-network-vtu",
            "--json",
            "--out",
        ])
        .arg(dir.join("out"))
        .output()
        .unwrap();
    let v = json_of(&out);
    has_keys(
        &v,
        &[
            "pores_on_face",
            "pores_shrunk_by_particles",
            "pores_shrunk_by_walls",
            "pores_dropped",
            "wall_contact_points",
            "pipes_too_long",
            "cells_pipe_volume_over_pore_volume",
            "pipe_volume_ratio_max",
            "network_flow",
        ],
    );
    // 6 box faces x 36 touching particles; the floor given twice counts once.
    assert_eq!(v["wall_contact_points"], 6 * 36);
    let flow = &v["network_flow"];
    has_keys(
        flow,
        &["k", "asymmetry", "mass_balance", "pores", "pipes", "t_s"],
    );
    assert!(flow["mass_balance"].as_f64().unwrap() < 1e-9);
    // Inside the lattice (the network goes on beyond every face) the pores
    // form a cubic lattice of equal pipes: K = (g / h) I exactly.
    let inner = bin()
        .args(["pnm", "--particles"])
        .arg(dir.join("p.xyzr"))
        .args([
            "--box",
            "-0.0075,-0.0075,-0.0075,0.0075,0.0075,0.0075",
            "--cells",
            "1,1,1",
            "--network-flow",
            "--no-network-vtu",
            "--json",
            "--out",
        ])
        .arg(dir.join("inner"))
        .output()
        .unwrap();
    let flow = &json_of(&inner)["network_flow"];
    let k: Vec<Vec<f64>> = serde_json::from_value(flow["k"].clone()).unwrap();
    assert_eq!(k.len(), 3);
    for i in 0..3 {
        for j in 0..3 {
            let want = if i == j { k[0][0] } else { 0.0 };
            assert!((k[i][j] - want).abs() <= 1e-12 * k[0][0], "{k:?}");
        }
    }
    assert!(k[0][0] > 0.0);
    assert_eq!(flow["pores"], 27);
    // A negative number that is not one is refused by name.
    let bad = bin()
        .args(["pnm", "--particles"])
        .arg(dir.join("p.xyzr"))
        .args([
            "--box",
            "-0.015,-x,-0.015,0.015,0.015,0.015",
            "--cells",
            "1,1,1",
        ])
        .output()
        .unwrap();
    assert!(!bad.status.success());
    let e = String::from_utf8_lossy(&bad.stderr);
    assert!(
        e.contains("for '--box <BBOX>': '-x' is not a number"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// Writes `text` as DIR/scene.toml and runs it with `--json`: the exit
/// status, the JSON printed and stderr.
fn run_json(name: &str, text: &str) -> (bool, Value, String) {
    let dir = tmpdir(name);
    let f = dir.join("scene.toml");
    std::fs::write(&f, text).unwrap();
    let out = bin()
        .arg("run")
        .arg(&f)
        .arg("--out")
        .arg(&dir)
        .arg("--json")
        .output()
        .unwrap();
    std::fs::remove_dir_all(&dir).ok();
    let v = serde_json::from_slice(&out.stdout).unwrap_or(Value::Null);
    (
        out.status.success(),
        v,
        String::from_utf8_lossy(&out.stderr).to_string(),
    )
}

const FLOW: &str = "[mesh]\ngenerator = \"box\"\ncells = [4, 4]\n\n[permeability.default]\nisotropic = 1.0e-12\n\n[[boundary]]\ntag = \"xmin\"\npressure = 1.0\n\n[[boundary]]\ntag = \"xmax\"\npressure = 0.0\n";

/// Without `[fluid]` a scene is water (1.0e-3 Pa s), and the JSON (printed
/// with `run --json`, the same as NAME.json) and the summary say so.
#[test]
fn a_scene_without_viscosity_is_water_and_says_so() {
    let (ok, v, e) = run_json("water", FLOW);
    assert!(ok, "{e}");
    assert_eq!(v["fluid"]["viscosity"], 1.0e-3);
    let source = v["viscosity_source"].as_str().unwrap();
    assert!(source.starts_with("default: water, 1e-3 Pa s"), "{source}");
    // Darcy's law with mu = 1e-3: Q = K / mu * dp / L * A.
    let q = v["boundary_outflow"]["xmax"].as_f64().unwrap();
    assert!((q - 1e-12 / 1e-3).abs() < 1e-10 * 1e-9, "{q:e}");
    let (ok, v, e) = run_json(
        "oil",
        &FLOW.replace("[permeability", "[fluid]\nviscosity = 0.1\n\n[permeability"),
    );
    assert!(ok, "{e}");
    assert_eq!(v["fluid"]["viscosity"], 0.1);
    assert_eq!(v["viscosity_source"], "fluid.viscosity");
    // The one-line summary names the viscosity and where it came from.
    let dir = tmpdir("water-text");
    let f = dir.join("scene.toml");
    std::fs::write(&f, FLOW).unwrap();
    let out = run_scene(&f, &dir);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("viscosity 1e-3 Pa s (default: water"),
        "{text}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// A tag given twice is refused with both lines; before, the last one won.
#[test]
fn a_boundary_tag_given_twice_is_refused_with_both_lines() {
    let e = run_scene_text("duptag", &FLOW.replace("tag = \"xmax\"", "tag = \"xmin\""));
    assert!(
        e.contains(
            "line 13: boundary[1].tag: tag 'xmin' is given twice: first in boundary[0] at line 9"
        ),
        "{e}"
    );
}

/// TPFA on a box with a 30-degree rotated 100:1 tensor: the run warns with
/// the count and the worst face, and the JSON has them; MVEM does not.
#[test]
fn tpfa_warns_about_faces_that_are_not_k_orthogonal() {
    let scene = |method: &str| {
        format!(
            "[mesh]\ngenerator = \"box\"\ncells = [8, 8, 8]\n\n[permeability.default]\nprincipal = [1.0e-12, 1.0e-14, 1.0e-14]\nangles_deg = [30.0, 0.0, 0.0]\n\n[[boundary]]\ntag = \"xmin\"\npressure = 1.0\n\n[[boundary]]\ntag = \"xmax\"\npressure = 0.0\n\n[solver]\nmethod = \"{method}\"\n"
        )
    };
    let (ok, v, e) = run_json("tpfa", &scene("tpfa"));
    assert!(ok, "{e}");
    let w = &v["solve"]["warnings"];
    // Every face with an x or y normal: 2 x 9 x 8 x 8.
    assert_eq!(w["tpfa_non_k_orthogonal_faces"], 1152, "{w}");
    assert!(w["tpfa_max_k_angle_deg"].as_f64().unwrap() > 50.0, "{w}");
    let words = v["warnings"][0].as_str().unwrap();
    assert!(
        words.starts_with("TPFA: 1152 faces are not K-orthogonal") && words.contains("worst face"),
        "{words}"
    );
    let (ok, v, e) = run_json("mvem", &scene("mvem"));
    assert!(ok, "{e}");
    assert_eq!(v["solve"]["warnings"]["tpfa_non_k_orthogonal_faces"], 0);
    assert_eq!(v["warnings"].as_array().unwrap().len(), 0, "{v}");
}

/// Box extents, cell counts, tensor values, the viscosity and the solver
/// tolerance are refused with their key and line.
#[test]
fn scene_values_are_refused_with_key_and_line() {
    for (name, from, to, want) in [
        (
            "zero-cells",
            "cells = [4, 4]",
            "cells = [0, 4]",
            "line 3: mesh.cells: counts must be positive, got [0, 4]",
        ),
        (
            "one-count",
            "cells = [4, 4]",
            "cells = [4]",
            "line 3: mesh.cells: needs 2 or 3 counts",
        ),
        (
            "empty-box",
            "cells = [4, 4]",
            "cells = [4, 4]\nlower = [0.0, 2.0]",
            "line 4: mesh.lower: upper[1] = 1 is not above lower[1] = 2",
        ),
        (
            "inf-lower",
            "cells = [4, 4]",
            "cells = [4, 4]\nlower = [0.0, -inf]",
            "line 4: mesh.lower: value 1 (-inf) is not finite",
        ),
        (
            "bad-k",
            "isotropic = 1.0e-12",
            "isotropic = -1.0e-12",
            "line 6: permeability.default:",
        ),
        (
            "two-forms",
            "isotropic = 1.0e-12",
            "isotropic = 1.0e-12\ndiagonal = [1.0, 1.0]",
            "line 6: permeability.default: give exactly one of",
        ),
        (
            "viscosity",
            "[permeability",
            "[fluid]\nviscosity = -1.0\n\n[permeability",
            "line 6: fluid.viscosity: must be a positive number [Pa s], got -1",
        ),
        (
            "tolerance",
            "pressure = 0.0\n",
            "pressure = 0.0\n\n[solver]\nmax_relative_residual = -1e-9\n",
            "line 17: solver.max_relative_residual: -0.000000001 is negative",
        ),
        (
            "zero-tol",
            "pressure = 0.0\n",
            "pressure = 0.0\n\n[solver]\nmax_relative_residual = 0.0\n",
            "line 17: solver.max_relative_residual: 0 is zero",
        ),
    ] {
        let e = run_scene_text(name, &FLOW.replace(from, to));
        assert!(e.contains(want), "{name}: {e}");
    }
}

/// One spelling per solver: `amg-cg` in the CLI, scenes and JSON alike;
/// the old `hybrid-amg-cg` is refused everywhere.
#[test]
fn solver_names_have_one_spelling() {
    let darcy = |solver: &str| {
        bin()
            .args([
                "bench", "darcy", "--case", "fvca6-1", "--mesh", "hex", "--n", "4", "--method",
                "mvem", "--json", "--solver", solver,
            ])
            .output()
            .unwrap()
    };
    let v = json_of(&darcy("amg-cg"));
    assert_eq!(v["solver"], "amg-cg");
    assert_eq!(v["info"]["solver"], "amg-cg");
    let v = json_of(&darcy("hybrid-cholesky"));
    assert_eq!(v["solver"], "hybrid-cholesky");
    let bad = darcy("hybrid-amg-cg");
    assert!(!bad.status.success());
    let e = String::from_utf8_lossy(&bad.stderr);
    assert!(
        e.contains("unknown solver 'hybrid-amg-cg' (auto, hybrid-cholesky, amg-cg, sparse-lu)"),
        "{e}"
    );
    let scene = |solver: &str| format!("{FLOW}\n[solver]\nsolver = \"{solver}\"\n");
    let (ok, v, e) = run_json("amg", &scene("amg-cg"));
    assert!(ok, "{e}");
    assert_eq!(v["solve"]["solver"], "amg-cg");
    let e = run_scene_text("old-name", &scene("hybrid-amg-cg"));
    assert!(e.contains("line 17") && e.contains("hybrid-amg-cg"), "{e}");
}

/// Negative numbers parse after every numeric option; out-of-range values
/// are then refused by the library by name, not by the argument parser.
#[test]
fn negative_numbers_parse_after_every_numeric_option() {
    let out = bin()
        .args([
            "bench",
            "darcy",
            "--case",
            "aniso-rot",
            "--mesh",
            "quad",
            "--n",
            "4",
            "--contrast",
            "-10",
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("contrast must lie in [1, 1e12], got -10"), "{e}");
    let out = bin()
        .args([
            "bench",
            "delaunay",
            "--points",
            "27",
            "--lattice",
            "--spacing",
            "-0.5",
            "--json",
        ])
        .output()
        .unwrap();
    let v = json_of(&out);
    assert_eq!(v["points"], 27);
    let out = bin()
        .args(["bench", "dem", "--bed", "nowhere.xyzr", "--steps", "-1"])
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(
        e.contains("invalid value '-1' for '--steps <STEPS>'"),
        "{e}"
    );
}

/// `seepage pnm` refuses a box that no particle reaches (it would report
/// porosity 1 everywhere) and counts the particles outside the box, with a
/// warning.
#[test]
fn pnm_refuses_an_empty_box_and_reports_particles_outside() {
    let dir = tmpdir("pnm-empty");
    let mut f = String::new();
    for k in 0..4 {
        for j in 0..4 {
            for i in 0..4 {
                f.push_str(&format!(
                    "{} {} {} 0.4\n",
                    i as f64 + 0.5,
                    j as f64 + 0.5,
                    k as f64 + 0.5
                ));
            }
        }
    }
    std::fs::write(dir.join("p.xyzr"), f).unwrap();
    let pnm = |bbox: &str| {
        bin()
            .args(["pnm", "--particles"])
            .arg(dir.join("p.xyzr"))
            .args([
                "--box",
                bbox,
                "--cells",
                "1,1,1",
                "--no-network-vtu",
                "--json",
                "--out",
            ])
            .arg(dir.join("out"))
            .output()
            .unwrap()
    };
    // Parameters outside their meaning are refused by name.
    for (flag, value, message) in [
        (
            "--sphericity",
            "2",
            "sphericity_min (--sphericity) = 2: a sphericity lies in [0, 1]",
        ),
        ("--sphericity", "-1", "sphericity_min (--sphericity) = -1"),
        (
            "--bacon-beta-deg",
            "95",
            "bacon.beta (--bacon-beta-deg) = 95",
        ),
        ("--bacon-n", "-1", "bacon.n (--bacon-n) = -1"),
    ] {
        let out = bin()
            .args(["pnm", "--particles"])
            .arg(dir.join("p.xyzr"))
            .args([
                "--box",
                "0,0,0,4,4,4",
                "--cells",
                "1,1,1",
                flag,
                value,
                "--out",
            ])
            .arg(dir.join("out"))
            .output()
            .unwrap();
        assert!(!out.status.success(), "{flag} {value}");
        let e = String::from_utf8_lossy(&out.stderr);
        assert!(e.contains(message), "{e}");
    }
    let out = pnm("10,10,10,11,11,11");
    assert!(!out.status.success());
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(
        e.contains("no particle reaches the box of the cells [10.0, 10.0, 10.0] - [11.0, 11.0, 11.0]: all 64 particles"),
        "{e}"
    );
    // The inner 2 x 2 x 2 box: 64 - 8 particles outside (a sphere of radius
    // 0.4 centred 0.5 outside a face misses it).
    let v = json_of(&pnm("1,1,1,3,3,3"));
    assert_eq!(v["particles_outside"], 56, "{v}");
    let w: Vec<String> = serde_json::from_value(v["warnings"].clone()).unwrap();
    assert!(
        w.iter()
            .any(|w| w.starts_with("56 of 64 particles lie wholly outside the box of the cells")),
        "{w:?}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// Sizes beyond any machine are refused before allocating: exit status 1
/// (not an abort) with the estimate and the memory available; a polygon
/// scene by its area over max_area.
#[test]
fn sizes_beyond_the_machine_are_refused_before_allocating() {
    let dir = tmpdir("too-large");
    std::fs::write(dir.join("p.xyzr"), "0.5 0.5 0.5 0.1\n").unwrap();
    let scene = dir.join("huge.toml");
    std::fs::write(
        &scene,
        "[mesh]\ngenerator = \"box\"\ncells = [3000, 3000, 3000]\n\n[permeability.default]\nisotropic = 1.0\n",
    )
    .unwrap();
    let polygon = dir.join("fine.toml");
    std::fs::write(
        &polygon,
        "[mesh]\ngenerator = \"polygon\"\npolygon = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\nmax_area = 1e-15\n\n[permeability.default]\nisotropic = 1.0\n",
    )
    .unwrap();
    let runs: Vec<(Vec<String>, &str)> = vec![
        (
            vec![
                "run".into(),
                polygon.display().to_string(),
                "--out".into(),
                dir.display().to_string(),
            ],
            "1.000e15 triangles",
        ),
        (
            [
                "bench", "darcy", "--case", "fvca6-1", "--mesh", "hex", "--n", "2000",
            ]
            .map(String::from)
            .to_vec(),
            "8.000e9 hexahedra",
        ),
        (
            ["bench", "delaunay", "--points", "100000000000"]
                .map(String::from)
                .to_vec(),
            "Delaunay tetrahedralization of 1.000e11 points",
        ),
        (
            vec![
                "pnm".into(),
                "--particles".into(),
                dir.join("p.xyzr").display().to_string(),
                "--box".into(),
                "0,0,0,1,1,1".into(),
                "--cells".into(),
                "1600,1600,1600".into(),
                "--out".into(),
                dir.join("out").display().to_string(),
            ],
            "4.096e9 cells",
        ),
        (
            vec![
                "run".into(),
                scene.display().to_string(),
                "--out".into(),
                dir.display().to_string(),
            ],
            "2.700e10 hexahedra",
        ),
    ];
    for (args, what) in runs {
        let out = bin().args(&args).output().unwrap();
        let e = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {e}");
        assert!(
            e.contains("too large for this machine")
                && e.contains(what)
                && e.contains("are available (MemAvailable)"),
            "{args:?}: {e}"
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// `settle` errors speak of the scene's values, not of Rust structures.
#[test]
fn settle_errors_are_written_for_people() {
    let dir = tmpdir("settle-bad");
    let settle = |text: &str| {
        let f = dir.join("scene.toml");
        std::fs::write(&f, text).unwrap();
        let out = bin()
            .arg("settle")
            .arg(&f)
            .arg("--out")
            .arg(&dir)
            .output()
            .unwrap();
        assert!(!out.status.success());
        String::from_utf8_lossy(&out.stderr).to_string()
    };
    let lattice = "[specimen]\nkind = \"lattice\"\nn = [2, 2, 2]\nspacing = 0.011\nradius = 0.005\ndensity = 2500.0\n[contact]\nkn = -1.0e4\nks = 5.0e3\n";
    let e = settle(lattice);
    assert!(
        e.contains("contact: stiffness kn = -10000 must be a positive number") && !e.contains('{'),
        "{e}"
    );
    let e = settle(&lattice.replace("kn = -1.0e4", "kn = 1.0e4\ndamping_shear = -0.5"));
    assert!(
        e.contains("shear damping ratio -0.5 must be a non-negative number"),
        "{e}"
    );
    let graded = "[specimen]\nkind = \"gap_graded\"\ncontainer = { box = { size = [0.05, 0.05, 0.05] } }\ncoarse_diameter = [0.008, 0.01]\nfines_diameter = [0.001, 0.002]\nfines_content = 1.5\ndensity = 2650.0\n[contact]\nkn = 1.0e4\nks = 5.0e3\n";
    let e = settle(graded);
    assert!(
        e.contains("fines_content = 1.5: the fines' mass fraction must lie in [0, 1)")
            && !e.contains("Mixture"),
        "{e}"
    );
    // A specimen of no particles is refused (it used to loop for ever,
    // writing an empty VTU per pass): a zero lattice count, a box of zero
    // or negative size.
    let e = settle(&lattice.replace("n = [2, 2, 2]", "n = [0, 2, 2]"));
    assert!(
        e.contains("[specimen] n = [0, 2, 2]: every count must be at least 1"),
        "{e}"
    );
    let e = settle(&graded.replace("size = [0.05, 0.05, 0.05]", "size = [0.05, -0.05, 0.05]"));
    assert!(
        e.contains("[specimen] container size[1] = -0.05: must be positive and finite"),
        "{e}"
    );
    let e = settle(&lattice.replace("spacing = 0.011", "spacing = -0.011"));
    assert!(
        e.contains("[specimen] spacing = -0.011: must be positive and finite"),
        "{e}"
    );
    assert!(
        !dir.join("specimen_0001.vtu").exists(),
        "nothing is settled"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn face_fluxes_are_written_on_request_and_refused_where_there_are_none() {
    // `seepage run`: NAME_faces.vtu, named in the JSON.
    let dir = tmpdir("face-fluxes");
    let f = dir.join("scene.toml");
    std::fs::write(
        &f,
        format!("{GOOD}\n[output]\nname = \"s\"\nface_fluxes = true\n"),
    )
    .unwrap();
    let v = json_of(&run_scene_with(&f, &dir, &["--json"]));
    let faces = v["faces_vtu"].as_str().expect("faces_vtu in the JSON");
    assert!(faces.ends_with("s_faces.vtu"), "{faces}");
    let xml = std::fs::read_to_string(faces).unwrap();
    assert!(
        xml.contains(r#"Name="flux""#) && xml.contains(r#"Name="xmin""#),
        "{faces}"
    );
    // Without the key: no faces file and no key.
    std::fs::write(&f, GOOD).unwrap();
    let v = json_of(&run_scene_with(&f, &dir, &["--json"]));
    assert!(v.get("faces_vtu").is_none(), "{v}");
    // The settling and the coupled run have no face fluxes: refused by key.
    for (job, scene) in [
        ("settle", "scenes/specimen_cylinder_coarse.toml"),
        ("couple", "scenes/pfc_box.toml"),
    ] {
        let text = std::fs::read_to_string(repo(scene))
            .unwrap()
            .replace("[output]\n", "[output]\nface_fluxes = true\n");
        let f = dir.join(format!("{job}.toml"));
        std::fs::write(&f, text).unwrap();
        let out = bin()
            .arg(job)
            .arg(&f)
            .arg("--out")
            .arg(&dir)
            .output()
            .unwrap();
        let e = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{job} accepted output.face_fluxes");
        assert!(e.contains("output.face_fluxes"), "{job}: {e}");
    }
    std::fs::remove_dir_all(&dir).ok();
}
