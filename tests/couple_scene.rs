//! `seepage couple` scenes (src/app/couple.rs): the PFC box scene at t = 0
//! against numbers computed here, a resumed run against an uninterrupted
//! one (bit for bit), and errors that name the key.

use seepage::app::couple::{CoupleOptions, CoupledScene, Mode};
use std::f64::consts::PI;
use std::path::{Path, PathBuf};

const PFC_BOX: &str = include_str!("../scenes/pfc_box.toml");

fn scene(text: &str) -> CoupledScene {
    CoupledScene::from_str(text, "test.toml", PathBuf::from("scenes")).unwrap()
}

fn out_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("seepage-couple-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Each of `files` is the same, byte for byte, in directories a and b.
fn assert_same_files(a: &Path, b: &Path, files: &[&str]) {
    for file in files {
        let (x, y) = (
            std::fs::read(a.join(file)).unwrap(),
            std::fs::read(b.join(file)).unwrap(),
        );
        assert!(x == y, "{file} differs");
    }
}

fn opts(steps: u64, out: &Path, resume: bool) -> CoupleOptions {
    CoupleOptions {
        steps: Some(steps),
        mode: None,
        out: Some(out.to_path_buf()),
        resume,
        progress: false,
        backend: None,
    }
}

#[test]
fn the_pfc_box_scene_at_t0_gives_the_example_numbers() {
    let out = out_dir("t0");
    let s = scene(PFC_BOX).run(&opts(0, &out, false)).unwrap();
    let r = &s.row;
    assert_eq!((r.steps, r.particles, s.cells), (0, 16_000, 2000));
    // Kozeny-Carman with 1/180, d = 5 mm, phi = 1 - pi/6 in every cell.
    let phi = 1.0 - PI / 6.0;
    let k = 0.005f64.powi(2) * phi.powi(3) / (180.0 * (1.0 - phi).powi(2));
    assert!((k - 5.478e-8).abs() < 0.001e-8);
    assert!((r.k_mean - k).abs() < 1e-12 * k, "{:e} vs {k:e}", r.k_mean);
    assert!((r.porosity_min - phi).abs() < 1e-12 && (r.porosity_max - phi).abs() < 1e-12);
    // 1e-5 m^3/s in through y = 0 and out through the hole.
    assert!((r.inflow - 1e-5).abs() < 1e-10 * 1e-5, "{:e}", r.inflow);
    assert!((r.outflow - 1e-5).abs() < 1e-10 * 1e-5, "{:e}", r.outflow);
    assert!((s.boundary_outflow["ymax"] - 1e-5).abs() < 1e-10 * 1e-5);
    // PFC's example: 8.0 Pa in the inlet row of cells (TPFA, as FiPy).
    assert!(
        (r.inlet_pressure_mean - 8.0).abs() < 0.01,
        "{}",
        r.inlet_pressure_mean
    );
    // Balls at rest: the inlet-row balls feel Di Felice's 8.29e-7 N; the
    // flow converges on the hole, so the mean over all balls is larger.
    assert!(
        r.drag_mean > 8.2e-7 && r.drag_mean < 2.0 * 8.29e-7,
        "{:e}",
        r.drag_mean
    );
    // The outputs exist and say the same.
    let series = std::fs::read_to_string(out.join("pfc_box_series.csv")).unwrap();
    assert!(series.starts_with("steps,t,particles,eroded_count"));
    assert_eq!(series.lines().count(), 2);
    let pvd = std::fs::read_to_string(out.join("pfc_box.pvd")).unwrap();
    assert!(pvd.contains("pfc_box_particles_0000.vtu") && pvd.contains("pfc_box_fluid_0000.vtu"));
    // `--steps 0` leaves a checkpoint at t = 0 that a resume starts from.
    let resumed = scene(PFC_BOX).run(&opts(100, &out, true)).unwrap();
    assert_eq!((resumed.resumed_from, resumed.row.steps), (Some(0.0), 100));
    let series = std::fs::read_to_string(out.join("pfc_box_series.csv")).unwrap();
    assert_eq!(series.lines().count(), 3, "t = 0 once, then step 100");
    let _ = std::fs::remove_dir_all(&out);
}

/// The PFC box with warm starts and a reused preconditioner (so that the
/// solves depend on the history a checkpoint must carry), a checkpoint every
/// 2 intervals and balls pushed out fast by a 50-fold inflow.
fn resumable() -> String {
    PFC_BOX
        .replace("flux = -1.0e-3", "flux = -5.0e-2")
        .replace(
            "steps_per_interval = 100",
            "steps_per_interval = 100\nwarm_start = true\nreuse_preconditioner = true",
        )
        .replace("checkpoint_every = 50", "checkpoint_every = 2")
        .replace("output_every = 10", "output_every = 1")
        .replace("vtu_every = 50", "vtu_every = 2")
}

#[test]
fn a_resumed_run_continues_bit_identically() {
    let text = resumable();
    let (a, b) = (out_dir("whole"), out_dir("split"));
    let whole = scene(&text).run(&opts(800, &a, false)).unwrap();
    let first = scene(&text).run(&opts(400, &b, false)).unwrap();
    assert_eq!(first.row.steps, 400);
    let resumed = scene(&text).run(&opts(800, &b, true)).unwrap();
    assert_eq!(resumed.resumed_from, Some(first.row.t));
    assert_eq!(resumed.row, whole.row);
    assert!(whole.row.max_displacement > 1e-4, "the balls moved");
    assert_same_files(
        &a,
        &b,
        &[
            "pfc_box_series.csv",
            "pfc_box_eroded.csv",
            "pfc_box.pvd",
            "pfc_box_particles_0004.vtu",
            "pfc_box_fluid_0004.vtu",
        ],
    );
    // Resuming under the other mode is refused, naming the option.
    let mut o = opts(1200, &b, true);
    o.mode = Some(Mode::Pnm);
    let e = scene(&text).run(&o).unwrap_err().to_string();
    assert!(e.contains("--mode") && e.contains("Conventional"), "{e}");
    let _ = std::fs::remove_dir_all(&a);
    let _ = std::fs::remove_dir_all(&b);
}

/// The pore-network mode resumed between two rebuilds (network every 3rd
/// re-solve, the checkpoint at re-solve 4): the kept shapes travel in the
/// checkpoint.
#[test]
fn a_resumed_pore_network_run_continues_bit_identically_between_rebuilds() {
    let text = resumable()
        .replace("mode = \"conventional\"", "mode = \"pnm\"")
        .replace(
            "pnm_rebuild = \"drift\"",
            "pnm_rebuild = \"interval\"\npnm_every = 3",
        )
        .replace("vtu_every = 2", "vtu_every = 2\nnetwork_vtu = true");
    let (a, b) = (out_dir("pnm-whole"), out_dir("pnm-split"));
    let whole = scene(&text).run(&opts(800, &a, false)).unwrap();
    scene(&text).run(&opts(400, &b, false)).unwrap();
    let resumed = scene(&text).run(&opts(800, &b, true)).unwrap();
    assert_eq!(resumed.row, whole.row);
    assert_eq!(resumed.drift, whole.drift);
    assert_eq!(whole.drift.rebuilds, 3);
    // The networks of the rebuilds at re-solves 0, 3 and 6 as VTUs (part 2
    // of the collection).
    let pvd = std::fs::read_to_string(a.join("pfc_box.pvd")).unwrap();
    assert_eq!(pvd.matches("part=\"2\"").count(), 3, "{pvd}");
    let net = std::fs::read_to_string(a.join("pfc_box_network_0002.vtu")).unwrap();
    assert!(net.contains("NumberOfPoints="), "not a VTU");
    assert_same_files(
        &a,
        &b,
        &[
            "pfc_box_series.csv",
            "pfc_box_fluid_0004.vtu",
            "pfc_box.pvd",
            "pfc_box_network_0001.vtu",
            "pfc_box_network_0002.vtu",
        ],
    );
    let _ = std::fs::remove_dir_all(&a);
    let _ = std::fs::remove_dir_all(&b);
}

#[test]
fn bad_coupled_scenes_are_refused_naming_the_key() {
    let out = out_dir("bad");
    let e = |text: &str, steps: u64| match CoupledScene::from_str(text, "t.toml", ".".into()) {
        Err(e) => e.to_string(),
        Ok(s) => s.run(&opts(steps, &out, false)).unwrap_err().to_string(),
    };
    let m = e(PFC_BOX, 150);
    assert!(m.contains("--steps") && m.contains("150"), "{m}");
    let mut o = opts(0, &out, false);
    o.steps = None;
    let m = scene(&PFC_BOX.replace("steps = 20000", "steps = 20050"))
        .run(&o)
        .unwrap_err()
        .to_string();
    assert!(m.contains("run.steps") && m.contains("20050"), "{m}");
    let m = e(
        &PFC_BOX.replace("slip = \"pfc\"", "slip = \"pfc\"\nsolve_evry = 2"),
        0,
    );
    assert!(m.contains("solve_evry") && m.contains("line"), "{m}");
    let m = e(
        &PFC_BOX.replace(
            "[[0.04, 0.19, 0.04], [0.06, 0.21, 0.06]]",
            "[[0.5, 0.19, 0.5], [0.6, 0.21, 0.6]]",
        ),
        0,
    );
    assert!(
        m.contains("boundary[1].within") && m.contains("line 31"),
        "{m}"
    );
    let m = e(
        &PFC_BOX.replace("gravity = [0.0, 0.0, 0.0]\n\n# The box", "\n# The box"),
        0,
    );
    assert!(m.contains("gravity"), "{m}");
    let m = e(
        &PFC_BOX.replace("steps_per_interval = 100", "steps_per_interval = 0"),
        0,
    );
    assert!(m.contains("coupling.steps_per_interval"), "{m}");
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn every_shipped_coupled_scene_parses_and_builds_its_fluid_problem() {
    // The paper-scale suffusion scenes are far too long to run here; they
    // must still be valid scenes (keys, mesh, boundaries, coupling keys).
    for name in [
        "pfc_box.toml",
        "suffusion/fc20.toml",
        "suffusion/fc30.toml",
        "suffusion/fc40.toml",
        "suffusion/fc20_scaled.toml",
        "suffusion/fc30_scaled.toml",
        "suffusion/fc40_scaled.toml",
    ] {
        let path = Path::new("scenes").join(name);
        let s = CoupledScene::from_file(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
        s.check().unwrap_or_else(|e| panic!("{name}: {e}"));
    }
}

#[test]
fn the_pore_network_is_rebuilt_every_pnm_every_resolves_or_on_drift_and_its_drift_is_measured() {
    // The PFC box in the pnm mode with balls pushed by a 50-fold inflow, the
    // network rebuilt every second re-solve, a row every interval.
    let text = PFC_BOX
        .replace("mode = \"conventional\"", "mode = \"pnm\"")
        .replace(
            "pnm_rebuild = \"drift\"",
            "pnm_rebuild = \"interval\"\npnm_every = 2",
        )
        .replace("flux = -1.0e-3", "flux = -5.0e-2")
        .replace("output_every = 10", "output_every = 1");
    let out = out_dir("pnm-every");
    let s = scene(&text).run(&opts(300, &out, false)).unwrap();
    let rows: Vec<Vec<f64>> = std::fs::read_to_string(out.join("pfc_box_series.csv"))
        .unwrap()
        .lines()
        .skip(1)
        // "null": no servo wall in this scene.
        .map(|l| {
            l.split(',')
                .map(|v| {
                    if v == "null" {
                        f64::NAN
                    } else {
                        v.parse().unwrap()
                    }
                })
                .collect()
        })
        .collect();
    let header = std::fs::read_to_string(out.join("pfc_box_series.csv")).unwrap();
    let col = |name: &str| {
        header
            .lines()
            .next()
            .unwrap()
            .split(',')
            .position(|h| h == name)
            .unwrap()
    };
    let disp = col("max_displacement");
    assert_eq!(rows.len(), 4);
    // Re-solves 0 and 2 build the network; 1 and 3 keep its shapes.
    assert_eq!(s.drift.rebuilds, 2, "{:?}", s.drift);
    // The drift at re-solve 1 is the balls' displacement since t = 0 (the
    // network is built on every ball, none eroded yet).
    assert!(rows[1][disp] > 0.0);
    assert!(
        s.drift.worst >= rows[1][disp],
        "{:?} vs {}",
        s.drift,
        rows[1][disp]
    );
    assert!(s.drift.worst_time > 0.0);
    // On drift, with a threshold below any motion: every re-solve rebuilds.
    let drift = text.replace(
        "pnm_rebuild = \"interval\"\npnm_every = 2",
        "pnm_rebuild = \"drift\"\ndrift_fraction = 1e-12",
    );
    let s = scene(&drift).run(&opts(300, &out, false)).unwrap();
    assert_eq!(s.drift.rebuilds, 4, "{:?}", s.drift);
    assert_eq!(s.drift.resolves_exceeded, 0);
    // pnm_every has no meaning there.
    let both = text.replace("pnm_rebuild = \"interval\"", "pnm_rebuild = \"drift\"");
    let e = CoupledScene::from_str(&both, "test.toml", PathBuf::from("scenes"))
        .and_then(|s| s.run(&opts(0, &out, false)))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("coupling.pnm_every") && e.contains("drift"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&out);
}

#[cfg(not(feature = "lammps"))]
#[test]
fn the_lammps_back_end_in_a_default_build_says_how_to_build_it() {
    let out = out_dir("lammps");
    let text = PFC_BOX.replace(
        "[dem]\ngravity = [0.0, 0.0, 0.0]",
        "[dem]\ngravity = [0.0, 0.0, 0.0]\nbackend = \"lammps\"",
    );
    assert_ne!(text, PFC_BOX);
    let m = scene(&text)
        .run(&opts(0, &out, false))
        .unwrap_err()
        .to_string();
    assert!(m.contains("--features lammps"), "{m}");
    let m = CoupledScene::from_str(
        &PFC_BOX.replace("[dem]\n", "[dem]\nbackend = \"yade\"\n"),
        "t.toml",
        ".".into(),
    )
    .err()
    .expect("an unknown back end is refused")
    .to_string();
    assert!(m.contains("yade") && m.contains("line"), "{m}");
}

/// A back end that cannot take the scene refuses it before the `[settle]`
/// stage runs, not after: here the stage would settle for 10^6 s. Without
/// the feature LAMMPS is refused as not built; with it, for the scene's
/// servo walls.
#[test]
fn a_refused_back_end_is_refused_before_the_settle_stage() {
    let out = out_dir("refused-before-settle");
    let text = include_str!("../scenes/suffusion/fc20_scaled.toml")
        .replace("[settle]\nduration = 0.35", "[settle]\nduration = 1.0e6");
    assert!(text.contains("duration = 1.0e6"));
    let mut o = opts(0, &out, false);
    o.backend = Some(seepage::app::particles::BackendKind::Lammps);
    let m = scene(&text).run(&o).unwrap_err().to_string();
    let expect = if cfg!(feature = "lammps") {
        "servo walls"
    } else {
        "--features lammps"
    };
    assert!(m.contains(expect), "{m}");
    let _ = std::fs::remove_dir_all(&out);
}
