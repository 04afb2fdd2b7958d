//! The LAMMPS back end (cargo feature `lammps`): the `ParticleBackend`
//! contract at 1 and 2 MPI ranks, the same view on every rank, and agreement
//! with the built-in engine and with closed forms (binary restitution and
//! contact duration, a settled column's floor force, a terminal velocity).
//!
//! Without libtest: MPI is initialised once per process and must be
//! finalised before exit, and the 2-rank part runs this binary again under
//! `mpirun -np 2` (with SEEPAGE_LAMMPS_CHILD set).

mod common;

use common::particles::terminal_velocity;
use seepage::coupling::forces::{di_felice_drag, fluid_force, RelativeVelocity};
use seepage::particles::contract::check_backend;
use seepage::particles::lammps::{finalize_mpi, LammpsBackend};
use seepage::particles::specimen::simple_cubic;
use seepage::particles::{
    ContactModel, ContactParams, Damping, Engine, EngineConfig, ParticleBackend, ParticleInit,
    Stiffness, Wall,
};
use std::f64::consts::PI;
use std::time::Instant;

type Check = fn() -> Result<(), String>;

fn params(kn: f64, beta: f64, mu: f64, mu_r: f64) -> ContactParams {
    ContactParams {
        stiffness: Stiffness::Direct { kn, ks: kn / 1.5 },
        damping: Damping::Ratio {
            normal: beta,
            shear: beta,
        },
        friction: mu,
        rolling: mu_r,
    }
}

fn ball(id: u64, x: [f64; 3], r: f64, v: [f64; 3]) -> ParticleInit {
    ParticleInit {
        id,
        position: x,
        radius: r,
        density: 2500.0,
        material: 0,
        velocity: v,
    }
}

/// The built-in engine's contract box (tests/dem.rs): 36 spheres falling
/// into an open box with friction, rolling resistance and damped walls.
fn small_box_config() -> (Vec<ParticleInit>, EngineConfig) {
    let mut cfg = EngineConfig::new(ContactModel::uniform(params(1e4, 0.3, 0.5, 0.1)));
    cfg.walls = Wall::boxed([0.0; 3], [0.04, 0.04, 0.2], true);
    cfg.domain = Some(([-0.01, -0.01, -0.01], [0.05, 0.05, 1.0]));
    let ps = simple_cubic([3, 3, 4], 0.011, 0.005, [0.008, 0.008, 0.008], 2500.0);
    (ps, cfg)
}

fn small_box() -> LammpsBackend {
    let (ps, cfg) = small_box_config();
    LammpsBackend::new(&ps, cfg).expect("the contract box")
}

fn contract() -> Result<(), String> {
    check_backend(&small_box, 0.02)
}

fn rank() -> (usize, usize) {
    small_box().rank()
}

/// Whether every rank holds the same `text`: each writes it to a file, a
/// collective LAMMPS run orders the writes before rank 0 reads them all,
/// and a second one keeps the files until rank 0 is done. Ok(None) on the
/// other ranks, Ok(Some(ranks)) on rank 0 when all agree.
fn same_on_every_rank(what: &str, text: &str) -> Result<Option<usize>, String> {
    let mut barrier = small_box();
    let (me, ranks) = barrier.rank();
    let job = std::os::unix::process::parent_id();
    let file = |k: usize| std::env::temp_dir().join(format!("seepage-lammps-{what}-{job}-{k}"));
    std::fs::write(file(me), text).map_err(|e| e.to_string())?;
    barrier.advance(0.001).map_err(|e| e.to_string())?;
    let mut verdict = Ok(None);
    if me == 0 {
        verdict = Ok(Some(ranks));
        for k in 1..ranks {
            if std::fs::read_to_string(file(k)).map_err(|e| e.to_string())? != text {
                verdict = Err(format!("rank {k}'s {what} differs from rank 0's"));
            }
        }
    }
    barrier.advance(0.001).map_err(|e| e.to_string())?;
    let _ = std::fs::remove_file(file(me));
    verdict
}

/// Every rank holds the same full view, bit for bit.
fn same_view_on_every_rank() -> Result<(), String> {
    let mut b = small_box();
    b.advance(0.05).map_err(|e| e.to_string())?;
    let digest: Vec<u64> = b
        .ids()
        .iter()
        .copied()
        .chain(b.positions().iter().flatten().map(|v| v.to_bits()))
        .chain(b.velocities().iter().flatten().map(|v| v.to_bits()))
        .collect();
    if let Some(ranks) = same_on_every_rank("view", &format!("{digest:?}"))? {
        println!(
            "  {ranks} ranks hold the same {} particles bit for bit",
            b.len()
        );
    }
    Ok(())
}

/// Positions after 0.05 s of the contract box, for comparing rank counts.
/// The file is named after the 1-rank process, which passes its id to the
/// 2-rank run.
fn box_positions_file() -> std::path::PathBuf {
    let job =
        std::env::var("SEEPAGE_LAMMPS_JOB").unwrap_or_else(|_| std::process::id().to_string());
    std::env::temp_dir().join(format!("seepage-lammps-positions-{job}"))
}

fn write_box_positions() -> Result<(), String> {
    let mut b = small_box();
    b.advance(0.05).map_err(|e| e.to_string())?;
    if b.rank().0 == 0 {
        let text: Vec<String> = b
            .positions()
            .iter()
            .flatten()
            .map(|v| format!("{v:e}"))
            .collect();
        std::fs::write(box_positions_file(), text.join(" ")).map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// The 2-rank run (this binary under mpirun), before any LAMMPS instance
/// exists in this process.
fn two_ranks() -> Result<(), String> {
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    let out = std::process::Command::new("mpirun")
        .args(["--oversubscribe", "-np", "2"])
        .arg(exe)
        .env("SEEPAGE_LAMMPS_CHILD", "1")
        .env("SEEPAGE_LAMMPS_JOB", std::process::id().to_string())
        .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
        .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
        .output()
        .map_err(|e| format!("mpirun: {e}"))?;
    let text = String::from_utf8_lossy(&out.stdout);
    for line in text.lines() {
        println!("  [2 ranks] {line}");
    }
    if !out.status.success() {
        return Err(format!(
            "mpirun -np 2 failed ({}): {}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    Ok(())
}

/// 1 and 2 ranks sum the contact forces in different orders: the same run
/// agrees to round-off amplified by the collisions, not bit for bit.
fn one_and_two_ranks_agree() -> Result<(), String> {
    let two = std::fs::read_to_string(box_positions_file()).map_err(|e| e.to_string())?;
    let two: Vec<f64> = two.split(' ').map(|s| s.parse().unwrap()).collect();
    let mut b = small_box();
    b.advance(0.05).map_err(|e| e.to_string())?;
    let one: Vec<f64> = b.positions().iter().flatten().copied().collect();
    let worst = one
        .iter()
        .zip(&two)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    let identical = one
        .iter()
        .zip(&two)
        .all(|(a, b)| a.to_bits() == b.to_bits());
    println!("  1 vs 2 ranks after 0.05 s: largest position difference {worst:e} m (bit-identical: {identical})");
    let _ = std::fs::remove_file(box_positions_file());
    if worst > 1e-6 * 0.005 {
        return Err(format!("1 and 2 ranks differ by {worst:e} m"));
    }
    Ok(())
}

/// Binary head-on collision: restitution and contact duration against the
/// closed forms of the linear spring-dashpot and against the built-in engine.
fn binary_collision() -> Result<(), String> {
    let (r, kn, v0): (f64, f64, f64) = (0.005, 1e5, 0.5);
    for beta in [0.0, 0.1, 0.3, 0.6] {
        let m = 4.0 / 3.0 * PI * r.powi(3) * 2500.0;
        let meff = m / 2.0;
        let tc = PI / (kn / meff * (1.0 - beta * beta)).sqrt();
        let e_exact = (-PI * beta / (1.0f64 - beta * beta).sqrt()).exp();
        let mut cfg = EngineConfig::new(ContactModel::uniform(params(kn, beta, 0.0, 0.0)));
        cfg.gravity = [0.0; 3];
        cfg.dt = Some(tc / 1000.0);
        let balls = [
            ball(0, [0.0, 0.0, 0.0], r, [v0, 0.0, 0.0]),
            ball(1, [2.0 * r + 1e-4, 0.0, 0.0], r, [-v0, 0.0, 0.0]),
        ];
        let measure = |b: &mut dyn ParticleBackend, dt: f64| -> Result<(f64, f64), String> {
            let (mut t_in, mut t_out) = (None, None);
            for _ in 0..20000 {
                b.advance(dt).map_err(|e| e.to_string())?;
                let touching = !b.contacts().pairs.is_empty();
                if touching && t_in.is_none() {
                    t_in = Some(b.time());
                }
                if !touching && t_in.is_some() {
                    t_out = Some(b.time());
                    break;
                }
            }
            let (Some(a), Some(z)) = (t_in, t_out) else {
                return Err(format!("beta {beta}: the spheres did not collide"));
            };
            let v = b.velocities();
            Ok(((v[1][0] - v[0][0]) / (2.0 * v0), z - a))
        };
        let mut l = LammpsBackend::new(&balls, cfg.clone()).map_err(|e| e.to_string())?;
        let (e_l, t_l) = measure(&mut l, cfg.dt.unwrap())?;
        let mut o = Engine::new(&balls, cfg.clone()).map_err(|e| e.to_string())?;
        let (e_o, t_o) = measure(&mut o, cfg.dt.unwrap())?;
        println!(
            "  beta {beta}: restitution LAMMPS {e_l:.6} engine {e_o:.6} exact {e_exact:.6}; duration LAMMPS {t_l:.6e} engine {t_o:.6e} exact {tc:.6e} s"
        );
        if (e_l - e_o).abs() > 0.01 * e_o.max(0.05)
            || (e_l - e_exact).abs() > 0.01 * e_exact.max(0.05)
        {
            return Err(format!(
                "beta {beta}: restitution {e_l} vs engine {e_o}, exact {e_exact}"
            ));
        }
        if ((t_l - t_o) / t_o).abs() > 0.01 || ((t_l - tc) / tc).abs() > 0.01 {
            return Err(format!(
                "beta {beta}: duration {t_l} vs engine {t_o}, exact {tc}"
            ));
        }
    }
    Ok(())
}

/// Two spheres of different mass hit a ratio-damped floor while the run is
/// cut into intervals of 10 steps (each a LAMMPS `run`, the case where
/// wall/gran's tsuji conversion repeats): each rebounds with the
/// restitution of its damping ratio, as in the built-in engine. beta = 0.8
/// lies beyond tsuji's range (beta <= 0.6364), where only the dashpot per
/// mass can give it; its dashpot is stiffer, and both integrators' error
/// (first order in dt: 1.8 % and 3.6 % at t_c / 500, both back ends alike)
/// asks for t_c / 2000.
fn wall_restitution_across_intervals() -> Result<(), String> {
    let (kn, v0): (f64, f64) = (1e5, 0.5);
    for (beta, steps_per_tc) in [(0.3, 500.0), (0.8, 2000.0)] {
        let e_exact = (-PI * beta / (1.0 - beta * beta).sqrt()).exp();
        // The spheres never touch each other: their pair model stays in
        // tsuji's range.
        let model = ContactModel::new(params(kn, 0.3, 0.0, 0.0), params(kn, beta, 0.0, 0.0));
        let mut cfg = EngineConfig::new(model);
        cfg.gravity = [0.0; 3];
        cfg.walls = vec![Wall::Plane {
            point: [0.0; 3],
            normal: [0.0, 0.0, 1.0],
            half_extent: None,
        }];
        let balls = [
            ball(0, [0.0, 0.0, 0.0051], 0.005, [0.0, 0.0, -v0]),
            ball(1, [0.05, 0.0, 0.0031], 0.003, [0.0, 0.0, -v0]),
        ];
        let m_small = 4.0 / 3.0 * PI * 0.003f64.powi(3) * 2500.0;
        let tc = PI / (kn / m_small * (1.0 - beta * beta)).sqrt();
        cfg.dt = Some(tc / steps_per_tc);
        let measure = |b: &mut dyn ParticleBackend| -> Result<Vec<f64>, String> {
            // 10 contact durations of the small sphere in runs of 10 steps:
            // both bounces end within 3.4 (a 0.1 mm gap at v0, then the
            // large sphere's contact, 2.15 of them), and no force acts after.
            for _ in 0..steps_per_tc as usize {
                b.advance(10.0 * tc / steps_per_tc)
                    .map_err(|e| e.to_string())?;
            }
            Ok(b.velocities().iter().map(|v| v[2] / v0).collect())
        };
        let mut l = LammpsBackend::new(&balls, cfg.clone()).map_err(|e| e.to_string())?;
        let el = measure(&mut l)?;
        let mut o = Engine::new(&balls, cfg).map_err(|e| e.to_string())?;
        let eo = measure(&mut o)?;
        println!(
            "  beta {beta}: restitution on the floor: LAMMPS {el:?}, engine {eo:?}, exact {e_exact:.6}"
        );
        let tol = 0.005 * e_exact.max(0.05);
        for k in 0..2 {
            if (el[k] - e_exact).abs() > tol || (el[k] - eo[k]).abs() > tol {
                return Err(format!(
                    "beta {beta}, sphere {k}: restitution {} vs engine {}, exact {e_exact}",
                    el[k], eo[k]
                ));
            }
        }
    }
    Ok(())
}

/// At 2 ranks every rank solves the fluid of pfc_box from its view and
/// must reach the same state: each writes its summary row, a collective
/// LAMMPS run orders the writes, rank 0 compares.
fn same_fluid_on_every_rank() -> Result<(), String> {
    use seepage::app::couple::{CoupleOptions, CoupledScene};
    use seepage::app::particles::BackendKind;
    let scene = CoupledScene::from_file(std::path::Path::new("scenes/pfc_box.toml"))
        .map_err(|e| e.to_string())?;
    let job = std::os::unix::process::parent_id();
    let out = std::env::temp_dir().join(format!("seepage-lammps-fluid-{job}"));
    let s = scene
        .run(&CoupleOptions {
            steps: Some(300),
            mode: None,
            out: Some(out.clone()),
            resume: false,
            progress: false,
            backend: Some(BackendKind::Lammps),
        })
        .map_err(|e| e.to_string())?;
    let agreed = same_on_every_rank("state", &format!("{:?}", s.row));
    if s.rank == 0 {
        let _ = std::fs::remove_dir_all(&out);
    }
    if agreed?.is_some() {
        println!(
            "  {} ranks reach the same fluid state (max pressure {} Pa, inflow {:e} m^3/s)",
            s.ranks, s.row.max_pressure, s.row.inflow
        );
    }
    Ok(())
}

/// A settled polydisperse column on a frictionless floor: the floor's spring
/// forces carry the weight (the side walls, frictionless, carry none of it).
fn column_floor_force() -> Result<(), String> {
    let ps = common::particles::loose_column();
    let pw = ContactParams {
        stiffness: Stiffness::Direct {
            kn: 1e4,
            ks: 1e4 / 1.5,
        },
        // A rate: one atom type and one wall fix for the one material, whatever
        // the masses (a ratio would need one per mass, GranularModel::for_wall).
        damping: Damping::Rate {
            normal: 50.0,
            shear: 0.0,
        },
        friction: 0.0,
        rolling: 0.0,
    };
    let mut cfg = EngineConfig::new(ContactModel::new(params(1e4, 0.5, 0.5, 0.1), pw));
    cfg.walls = Wall::boxed([0.0; 3], [0.05, 0.05, 0.3], true);
    // Wall::boxed lists x-, x+, y-, y+, then the floor.
    const FLOOR: usize = 4;
    let mut b = LammpsBackend::new(&ps, cfg).map_err(|e| e.to_string())?;
    let weight: f64 = b.masses().iter().sum::<f64>() * 9.81;
    b.advance(2.0).map_err(|e| e.to_string())?;
    let (mut floor, samples) = (0.0, 200);
    for _ in 0..samples {
        b.advance(1e-3).map_err(|e| e.to_string())?;
        floor += b
            .contacts()
            .walls
            .iter()
            .filter(|w| w.wall == FLOOR)
            .map(|w| w.normal_force)
            .sum::<f64>();
    }
    floor /= samples as f64;
    println!(
        "  {} particles: floor {floor:.6e} N, weight {weight:.6e} N ({:+.2e})",
        b.len(),
        (floor - weight) / weight
    );
    if ((floor - weight) / weight).abs() > 1e-3 {
        return Err(format!("floor carries {floor} of weight {weight}"));
    }
    Ok(())
}

/// One sphere settling in still water, the drag set through fix external
/// every tau / 200: it reaches the terminal velocity within 1 %.
fn terminal_velocity_through_fix_external() -> Result<(), String> {
    let f = common::water(3);
    let rho_s = 2650.0;
    for r in [2.5e-5, 1.3e-4, 9e-4] {
        let vt = terminal_velocity(r, rho_s, &f);
        let tau = vt / (9.81 * (1.0 - f.density / rho_s));
        let mut cfg = EngineConfig::new(ContactModel::uniform(params(1e4, 0.2, 0.0, 0.0)));
        cfg.gravity = f.gravity;
        let p = ParticleInit {
            id: 7,
            position: [0.0; 3],
            radius: r,
            density: rho_s,
            material: 0,
            velocity: [0.0; 3],
        };
        let mut b = LammpsBackend::new(&[p], cfg).map_err(|e| e.to_string())?;
        let grad_p = nalgebra::Vector3::from(f.gravity) * f.density;
        for _ in 0..(200 * 20) {
            let v = nalgebra::Vector3::from(b.velocities()[0]);
            let w = RelativeVelocity::Superficial.of(&nalgebra::Vector3::zeros(), 1.0, &v);
            let force = fluid_force(&di_felice_drag(r, &w, 1.0, &f), r, &grad_p);
            b.set_fluid_forces(&[force.into()], None)
                .map_err(|e| e.to_string())?;
            b.advance(tau / 200.0).map_err(|e| e.to_string())?;
        }
        let v = -b.velocities()[0][2];
        println!("  r = {r:e}: terminal {vt:.6e} m/s, reached {v:.6e} m/s");
        if (v - vt).abs() > 0.01 * vt {
            return Err(format!("r = {r}: {v} vs {vt}"));
        }
    }
    Ok(())
}

/// A perforated plate (holes of 2 mm radius every 10 mm at z = 0): a fine
/// over a hole falls through, a coarse one over a hole rests on the rim at
/// sqrt(r^2 - R_h^2), a fine over solid plate rests on it at r; as in the
/// built-in engine.
fn perforated_plate() -> Result<(), String> {
    let (hole, pitch) = (0.002, 0.01);
    let mut cfg = EngineConfig::new(ContactModel::uniform(params(1e4, 0.5, 0.3, 0.0)));
    cfg.walls = vec![Wall::PerforatedPlate {
        z: 0.0,
        hole_radius: hole,
        pitch,
    }];
    let balls = [
        ball(0, [0.0, 0.0, 0.004], 0.001, [0.0; 3]),
        ball(1, [pitch, 0.0, 0.006], 0.003, [0.0; 3]),
        ball(2, [0.5 * pitch, 0.5 * pitch, 0.004], 0.001, [0.0; 3]),
    ];
    let mut l = LammpsBackend::new(&balls, cfg.clone()).map_err(|e| e.to_string())?;
    let mut o = Engine::new(&balls, cfg).map_err(|e| e.to_string())?;
    l.advance(0.5).map_err(|e| e.to_string())?;
    o.advance(0.5).map_err(|e| e.to_string())?;
    let z = |b: &dyn ParticleBackend, id: u64| {
        let i = b.ids().iter().position(|&j| j == id).unwrap();
        b.positions()[i][2]
    };
    let rim = (0.003f64.powi(2) - hole * hole).sqrt();
    println!(
        "  fine over a hole z = {:.4e} (engine {:.4e}); coarse on the rim {:.6e} (engine {:.6e}, geometry {rim:.6e}); fine on the plate {:.6e} (engine {:.6e}) m",
        z(&l, 0), z(&o, 0), z(&l, 1), z(&o, 1), z(&l, 2), z(&o, 2)
    );
    if z(&l, 0) > -0.01 {
        return Err(format!("the fine over a hole stopped at z = {}", z(&l, 0)));
    }
    for (id, expect) in [(1, rim), (2, 0.001)] {
        let (zl, zo) = (z(&l, id), z(&o, id));
        // The rest overlap m g / k_n is below 1e-5 m here.
        if (zl - expect).abs() > 2e-5 || (zl - zo).abs() > 1e-5 {
            return Err(format!(
                "particle {id} rests at {zl}, engine {zo}, expected {expect}"
            ));
        }
    }
    Ok(())
}

/// scenes/pfc_box.toml through `seepage couple`'s code path on both back
/// ends, 1,000 steps (10 re-solves): the same state to round-off.
fn pfc_box_scene_on_both_back_ends() -> Result<(), String> {
    use seepage::app::couple::{CoupleOptions, CoupledScene};
    use seepage::app::particles::BackendKind;
    let scene = CoupledScene::from_file(std::path::Path::new("scenes/pfc_box.toml"))
        .map_err(|e| e.to_string())?;
    let run = |backend: BackendKind| {
        let out = std::env::temp_dir().join(format!(
            "seepage-lammps-pfc-{}-{backend:?}",
            std::process::id()
        ));
        let s = scene.run(&CoupleOptions {
            steps: Some(1000),
            mode: None,
            out: Some(out.clone()),
            resume: false,
            progress: false,
            backend: Some(backend),
        });
        let _ = std::fs::remove_dir_all(&out);
        s.map_err(|e| e.to_string())
    };
    let (l, b) = (run(BackendKind::Lammps)?, run(BackendKind::Builtin)?);
    let d = (l.row.max_displacement - b.row.max_displacement).abs() / b.row.max_displacement;
    println!(
        "  max displacement LAMMPS {:e}, engine {:e} m ({d:.1e} relative); max pressure {} / {} Pa",
        l.row.max_displacement, b.row.max_displacement, l.row.max_pressure, b.row.max_pressure
    );
    if d > 1e-8 || l.row.particles != b.row.particles || l.row.steps != b.row.steps {
        return Err(format!("LAMMPS {:?} vs engine {:?}", l.row, b.row));
    }
    Ok(())
}

/// What LAMMPS cannot take is refused by name, before LAMMPS sees it.
fn refusals() -> Result<(), String> {
    let (ps, cfg) = small_box_config();
    let mut c = cfg.clone();
    c.model = ContactModel::uniform(ContactParams {
        stiffness: Stiffness::Deformability {
            emod: 1e8,
            kratio: 1.0,
        },
        ..params(1e4, 0.3, 0.5, 0.1)
    });
    let mut cases = vec![(c, "direct stiffness")];
    let mut c = cfg.clone();
    c.local_damping = 0.7;
    cases.push((c, "local damping"));
    let mut c = cfg.clone();
    c.walls.push(Wall::Cylinder {
        point: [0.0; 3],
        axis: [0.6, 0.8, 0.0],
        radius: 0.1,
        z_range: [0.0, 1.0],
    });
    cases.push((c, "wall 5: a cylinder's axis must be along x, y or z"));
    for (c, expect) in cases {
        match LammpsBackend::new(&ps, c) {
            Ok(_) => return Err(format!("accepted a configuration needing {expect}")),
            Err(e) if !e.to_string().contains(expect) => {
                return Err(format!("refusal without '{expect}': {e}"))
            }
            Err(_) => {}
        }
    }
    // A coupled scene is refused before its [settle] stage, which would
    // settle for 10^6 s here (fc20_scaled holds its specimen with servo walls).
    {
        use seepage::app::couple::{CoupleOptions, CoupledScene};
        use seepage::app::particles::BackendKind;
        let text = std::fs::read_to_string("scenes/suffusion/fc20_scaled.toml")
            .map_err(|e| e.to_string())?
            .replace("[settle]\nduration = 0.35", "[settle]\nduration = 1.0e6");
        let scene = CoupledScene::from_str(&text, "fc20_scaled.toml", "scenes".into())
            .map_err(|e| e.to_string())?;
        let out =
            std::env::temp_dir().join(format!("seepage-lammps-refused-{}", std::process::id()));
        let r = scene.run(&CoupleOptions {
            steps: Some(0),
            mode: None,
            out: Some(out.clone()),
            resume: false,
            progress: false,
            backend: Some(BackendKind::Lammps),
        });
        let _ = std::fs::remove_dir_all(&out);
        match r {
            Err(e) if e.to_string().contains("servo walls") => {}
            other => {
                return Err(format!(
                    "fc20_scaled on LAMMPS was not refused for its servo walls: {:?}",
                    other.err()
                ))
            }
        }
    }
    let mut b = small_box();
    let n = b.len();
    match b.set_fluid_forces(&vec![[0.0; 3]; n], Some(&vec![[0.0, 0.0, 1e-6]; n])) {
        Err(e) if e.to_string().contains("torque") => Ok(()),
        other => Err(format!("a fluid torque was not refused: {other:?}")),
    }
}

fn main() {
    let child = std::env::var_os("SEEPAGE_LAMMPS_CHILD").is_some();
    let mut failed = Vec::new();
    let mut run = |name: &str, check: Check| {
        let t0 = Instant::now();
        let r = std::panic::catch_unwind(check).unwrap_or_else(|_| Err("panicked".into()));
        match r {
            Ok(()) => println!("test {name} ... ok ({:.1} s)", t0.elapsed().as_secs_f64()),
            Err(e) => {
                println!("test {name} ... FAILED: {e}");
                failed.push(name.to_string());
            }
        }
    };
    if child {
        run("the contract at 2 ranks", contract);
        run("the same view on every rank", same_view_on_every_rank);
        run("positions for the 1-rank comparison", write_box_positions);
        run(
            "the same fluid on every rank (pfc_box)",
            same_fluid_on_every_rank,
        );
    } else {
        run(
            "the contract, views and comparison at 2 ranks (mpirun)",
            two_ranks,
        );
        run("the contract at 1 rank", contract);
        run("1 and 2 ranks agree to round-off", one_and_two_ranks_agree);
        run(
            "binary collision: restitution and duration",
            binary_collision,
        );
        run(
            "a ratio-damped floor: restitution across short runs",
            wall_restitution_across_intervals,
        );
        run(
            "a settled column's floor carries its weight",
            column_floor_force,
        );
        run(
            "terminal velocity through fix external",
            terminal_velocity_through_fix_external,
        );
        run(
            "a perforated plate passes fines over its holes",
            perforated_plate,
        );
        run(
            "pfc_box couples on LAMMPS as on the engine",
            pfc_box_scene_on_both_back_ends,
        );
        run("refusals name what LAMMPS cannot take", refusals);
        let (me, ranks) = rank();
        assert_eq!((me, ranks), (0, 1));
        println!(
            "LAMMPS {} (errors {})",
            small_box().lammps_version(),
            if LammpsBackend::reports_errors() {
                "reported"
            } else {
                "abort"
            }
        );
    }
    finalize_mpi();
    if !failed.is_empty() {
        println!("{} failed: {failed:?}", failed.len());
        std::process::exit(1);
    }
}
