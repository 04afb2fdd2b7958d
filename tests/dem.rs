//! Built-in DEM engine against analytical results, guards, the trait
//! contract, checkpoints and thread-count independence.

mod common;

use seepage::particles::contract::check_backend;
use seepage::particles::specimen::{gap_graded, simple_cubic, Container, Mixture};
use seepage::particles::{
    contacts_per_particle, ContactModel, ContactParams, Damping, Engine, EngineConfig,
    ParticleBackend, ParticleInit, Stiffness, Wall,
};
use std::f64::consts::PI;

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

fn model(p: ContactParams) -> ContactModel {
    ContactModel::uniform(p)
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

fn mass(r: f64) -> f64 {
    4.0 / 3.0 * PI * r.powi(3) * 2500.0
}

#[test]
fn binary_collision_restitution_and_duration() {
    let (r, kn, v0) = (0.005, 1e5, 0.5);
    for beta in [0.0, 0.1, 0.3, 0.6] {
        let meff = mass(r) / 2.0;
        let tc = PI / (kn / meff * (1.0 - beta * beta)).sqrt();
        let e_exact = (-PI * beta / (1.0f64 - beta * beta).sqrt()).exp();
        let mut cfg = EngineConfig::new(model(params(kn, beta, 0.0, 0.0)));
        cfg.gravity = [0.0; 3];
        cfg.dt = Some(tc / 1000.0);
        let mut e = Engine::new(
            &[
                ball(0, [0.0, 0.0, 0.0], r, [v0, 0.0, 0.0]),
                ball(1, [2.0 * r + 1e-4, 0.0, 0.0], r, [-v0, 0.0, 0.0]),
            ],
            cfg,
        )
        .unwrap();
        let (mut t_in, mut t_out) = (None, None);
        for _ in 0..20000 {
            e.step().unwrap();
            let touching = !e.contacts().pairs.is_empty();
            if touching && t_in.is_none() {
                t_in = Some(e.time());
            }
            if !touching && t_in.is_some() {
                t_out = Some(e.time());
                break;
            }
        }
        let duration = t_out.unwrap() - t_in.unwrap();
        let v = e.velocities();
        let e_num = (v[1][0] - v[0][0]) / (2.0 * v0);
        assert!(
            (e_num - e_exact).abs() < 0.01 * e_exact.max(0.05),
            "beta {beta}: e {e_num} vs {e_exact}"
        );
        assert!(
            ((duration - tc) / tc).abs() < 0.01,
            "beta {beta}: duration {duration} vs {tc}"
        );
    }
}

#[test]
fn without_damping_energy_is_conserved_over_many_collisions() {
    let r = 0.004;
    let mut cfg = EngineConfig::new(model(params(2e4, 0.0, 0.0, 0.0)));
    cfg.gravity = [0.0; 3];
    cfg.walls = Wall::boxed([0.0; 3], [0.1; 3], false);
    let tc = PI / (2e4 / (mass(r) / 2.0)).sqrt();
    cfg.dt = Some(tc / 100.0);
    let mut rng = seepage::rng::Rng::new(3);
    let mut u = || rng.range(-0.5, 0.5);
    let mut ps = simple_cubic([5, 5, 5], 0.02, r, [0.01; 3], 2500.0);
    for p in &mut ps {
        p.velocity = [u(), u(), u()];
    }
    let mut e = Engine::new(&ps, cfg).unwrap();
    let e0 = e.kinetic_energy();
    let mut collisions_seen = 0;
    for k in 0..20000 {
        e.step().unwrap();
        if k % 50 == 0 {
            collisions_seen += e.contacts().pairs.len() + e.contacts().walls.len();
        }
    }
    // Sample when no contact is active (energy then is all kinetic).
    let mut extra = 0;
    while !(e.contacts().pairs.is_empty() && e.contacts().walls.is_empty()) && extra < 10000 {
        e.step().unwrap();
        extra += 1;
    }
    let drift = ((e.kinetic_energy() - e0) / e0).abs();
    assert!(
        collisions_seen > 100,
        "only {collisions_seen} contacts sampled"
    );
    assert!(drift < 1e-4, "energy drift {drift:e}");
}

#[test]
fn sliding_sphere_decelerates_at_mu_g_until_rolling_at_five_sevenths() {
    let (r, kn, mu, v0, g) = (0.005, 1e5, 0.3, 1.0, 9.81);
    let mut cfg = EngineConfig::new(model(params(kn, 0.7, mu, 0.0)));
    cfg.walls = vec![Wall::Plane {
        point: [0.0; 3],
        normal: [0.0, 0.0, 1.0],
        half_extent: None,
    }];
    cfg.dt = Some(0.02 * (mass(r) / kn).sqrt());
    let z = r - mass(r) * g / kn;
    let mut e = Engine::new(
        &[
            ball(0, [0.0, 0.0, z], r, [v0, 0.0, 0.0]),
            ball(1, [1.0, 1.0, z], r, [0.0; 3]),
        ],
        cfg,
    )
    .unwrap();
    let t_roll = 2.0 * v0 / (7.0 * mu * g);
    // Deceleration while sliding, measured over the first half of the slide.
    e.advance(0.1 * t_roll).unwrap();
    let (t1, v1) = (e.time(), e.velocities()[0][0]);
    e.advance(0.4 * t_roll).unwrap();
    let (t2, v2) = (e.time(), e.velocities()[0][0]);
    let decel = (v1 - v2) / (t2 - t1);
    assert!(
        ((decel - mu * g) / (mu * g)).abs() < 0.01,
        "deceleration {decel} vs {}",
        mu * g
    );
    e.advance(t_roll).unwrap();
    let v = e.velocities()[0][0];
    assert!(
        ((v - 5.0 / 7.0 * v0) / v0).abs() < 0.01,
        "rolling speed {v} vs {}",
        5.0 / 7.0 * v0
    );
    // Rolling without slip: v = omega r.
    let w = e.angular_velocities()[0][1];
    assert!(
        ((w * r - v) / v).abs() < 0.01,
        "omega r = {} vs v = {v}",
        w * r
    );
}

#[test]
fn rolling_resistance_stops_a_rolling_sphere_at_the_moment_law_distance() {
    let (r, kn, mu, mu_r, v0, g) = (0.005, 1e5, 0.5, 0.05, 0.3, 9.81);
    let mut cfg = EngineConfig::new(model(params(kn, 0.7, mu, mu_r)));
    cfg.walls = vec![Wall::Plane {
        point: [0.0; 3],
        normal: [0.0, 0.0, 1.0],
        half_extent: None,
    }];
    cfg.dt = Some(0.02 * (mass(r) / kn).sqrt());
    let z = r - mass(r) * g / kn;
    let mut e = Engine::new(
        &[
            ball(0, [0.0, 0.0, z], r, [v0, 0.0, 0.0]),
            ball(1, [1.0, 1.0, z], r, [0.0; 3]),
        ],
        cfg,
    )
    .unwrap();
    // Start rolling (omega = v / r about +y) to avoid the sliding phase.
    let mut f = vec![[0.0; 3]; 2];
    let mut tq = vec![[0.0; 3]; 2];
    // A short spin-up torque pulse gives omega0 = v0 / r: I w = T dt.
    let inertia = 0.4 * mass(r) * r * r;
    let pulse = 10.0 * e.dt();
    tq[0] = [0.0, inertia * v0 / r / pulse, 0.0];
    f[0] = [0.0; 3];
    e.set_fluid_forces(&f, Some(&tq)).unwrap();
    e.advance(pulse - 0.5 * e.dt()).unwrap();
    e.set_fluid_forces(&[[0.0; 3]; 2], Some(&[[0.0; 3]; 2]))
        .unwrap();
    let x0 = e.positions()[0][0];
    let v_start = e.velocities()[0][0];
    // v' = -5 mu_r g / 7 for M = mu_r r F_n, so s = 7 v^2 / (10 mu_r g).
    let s_exact = 7.0 * v_start * v_start / (10.0 * mu_r * g);
    let t_stop = v_start / (5.0 * mu_r * g / 7.0);
    e.advance(1.5 * t_stop).unwrap();
    let s = e.positions()[0][0] - x0;
    assert!(
        e.velocities()[0][0].abs() < 0.01 * v0,
        "still moving: {}",
        e.velocities()[0][0]
    );
    assert!(
        ((s - s_exact) / s_exact).abs() < 0.02,
        "distance {s} vs {s_exact}"
    );
}

#[test]
fn settled_column_carries_its_weight_on_the_walls() {
    // A loose random cloud of 7-9 mm spheres poured into a 5 x 5 cm box.
    let ps = common::particles::loose_column();
    let mut cfg = EngineConfig::new(model(params(1e4, 0.5, 0.5, 0.1)));
    cfg.walls = Wall::boxed([0.0; 3], [0.05, 0.05, 0.3], true);
    let mut e = Engine::new(&ps, cfg).unwrap();
    let weight: f64 = e.masses().iter().sum::<f64>() * 9.81;
    e.advance(2.0).unwrap();
    // Static balance: the walls carry the weight. Averaged over 0.2 s, so that
    // the residual rattling of a few particles (mean acceleration ~ 0) drops out.
    let steps = (0.2 / e.dt()) as usize;
    let mut fz = 0.0;
    for _ in 0..steps {
        e.step().unwrap();
        fz += e.wall_forces().iter().map(|f| f[2]).sum::<f64>();
    }
    fz /= steps as f64;
    assert!(
        ((-fz - weight) / weight).abs() < 1e-3,
        "walls carry {} of weight {weight}",
        -fz
    );
    assert!(
        e.kinetic_energy() < 1e-5 * weight * 0.008,
        "not settled: KE {:e}",
        e.kinetic_energy()
    );
    let (z, layers) = seepage::particles::coordination(&e, Some(0.01));
    assert!(z > 3.0, "coordination {z}");
    println!(
        "settled column of {} spheres at t = {:.2} s: coordination number {z:.3}, per 1 cm layer {:?}",
        e.len(),
        e.time(),
        layers.iter().map(|l| (l.1 * 100.0).round() / 100.0).collect::<Vec<_>>()
    );
}

#[test]
fn perforated_plate_passes_fines_and_holds_coarse() {
    let mut cfg = EngineConfig::new(model(params(1e4, 0.5, 0.3, 0.0)));
    cfg.walls = vec![Wall::PerforatedPlate {
        z: 0.0,
        hole_radius: 0.003,
        pitch: 0.01,
    }];
    cfg.walls.extend(
        Wall::boxed([-0.025, -0.025, -1.0], [0.025, 0.025, 1.0], true)
            .into_iter()
            .take(4),
    );
    cfg.domain = Some(([-0.03, -0.03, -0.05], [0.03, 0.03, 1.0]));
    let mut ps = Vec::new();
    let mut id = 0;
    for k in 0..3 {
        for j in 0..4 {
            for i in 0..4 {
                let fine = (i + j + k) % 2 == 0;
                let r = if fine { 0.001 } else { 0.0045 };
                ps.push(ball(
                    id,
                    [
                        -0.018 + 0.012 * i as f64,
                        -0.018 + 0.012 * j as f64,
                        0.01 + 0.012 * k as f64,
                    ],
                    r,
                    [0.0; 3],
                ));
                id += 1;
            }
        }
    }
    let coarse: Vec<u64> = ps
        .iter()
        .filter(|p| p.radius > 0.002)
        .map(|p| p.id)
        .collect();
    let mut e = Engine::new(&ps, cfg).unwrap();
    let mut removed = Vec::new();
    for _ in 0..40 {
        let rep = e.advance(0.05).unwrap();
        removed.extend(rep.removed);
        // Shake: a sideways push now and then so fines find the holes.
        let n = e.len();
        let f: Vec<[f64; 3]> = (0..n)
            .map(|i| {
                [
                    1e-3 * ((i as f64 + e.time() * 37.0).sin()),
                    1e-3 * ((i as f64 * 1.7 + e.time() * 29.0).cos()),
                    0.0,
                ]
            })
            .map(|f| {
                [
                    f[0] * e.masses()[0] * 20.0,
                    f[1] * e.masses()[0] * 20.0,
                    0.0,
                ]
            })
            .collect();
        e.set_fluid_forces(&f, None).unwrap();
    }
    assert!(!removed.is_empty(), "no fines passed");
    for r in &removed {
        assert!(
            !coarse.contains(&r.id),
            "coarse particle {} passed the plate",
            r.id
        );
        assert!(r.mass < mass(0.002) && r.position[2] < -0.05);
        assert!(r.radius == 0.001 && r.velocity[2] < 0.0);
    }
    for &c in &coarse {
        let i = e.ids().iter().position(|&x| x == c).unwrap();
        assert!(
            e.positions()[i][2] > 0.0,
            "coarse particle {c} below the plate"
        );
    }
}

#[test]
fn time_step_and_blow_up_guards_give_clear_errors() {
    let p = params(1e5, 0.3, 0.5, 0.0);
    let mut cfg = EngineConfig::new(model(p));
    cfg.dt = Some(1.0);
    let err = Engine::new(
        &[
            ball(0, [0.0; 3], 0.005, [0.0; 3]),
            ball(1, [0.02, 0.0, 0.0], 0.005, [0.0; 3]),
        ],
        cfg,
    )
    .err()
    .unwrap()
    .to_string();
    assert!(err.contains("exceeds the critical estimate"), "{err}");
    // Head-on at 500 m/s: the overlap guard stops the run and names a particle.
    let mut cfg = EngineConfig::new(model(p));
    cfg.gravity = [0.0; 3];
    let mut e = Engine::new(
        &[
            ball(0, [0.0; 3], 0.005, [500.0, 0.0, 0.0]),
            ball(7, [0.0105, 0.0, 0.0], 0.005, [-500.0, 0.0, 0.0]),
        ],
        cfg.clone(),
    )
    .unwrap();
    let err = e.advance(1e-3).err().unwrap().to_string();
    assert!(
        err.contains("blow-up") && (err.contains("particle 0") || err.contains("particle 7")),
        "{err}"
    );
    // Bad input names the particle.
    let err = Engine::new(
        &[
            ball(0, [0.0; 3], -1.0, [0.0; 3]),
            ball(1, [1.0; 3], 0.1, [0.0; 3]),
        ],
        cfg.clone(),
    )
    .err()
    .unwrap()
    .to_string();
    assert!(err.contains("particle 0"), "{err}");
    let err = Engine::new(
        &[
            ball(3, [0.0; 3], 0.1, [0.0; 3]),
            ball(3, [1.0; 3], 0.1, [0.0; 3]),
        ],
        cfg,
    )
    .err()
    .unwrap()
    .to_string();
    assert!(err.contains("id 3 appears twice"), "{err}");
}

fn small_box_engine() -> Engine {
    let mut cfg = EngineConfig::new(model(params(1e4, 0.3, 0.5, 0.1)));
    cfg.walls = Wall::boxed([0.0; 3], [0.04, 0.04, 0.2], true);
    cfg.domain = Some(([-0.01, -0.01, -0.01], [0.05, 0.05, 1.0]));
    let ps = simple_cubic([3, 3, 4], 0.011, 0.005, [0.008, 0.008, 0.008], 2500.0);
    Engine::new(&ps, cfg).unwrap()
}

#[test]
fn the_built_in_engine_passes_the_backend_contract() {
    check_backend(&small_box_engine, 0.02).unwrap();
}

#[test]
fn removing_a_loaded_particle_drops_its_contacts_and_the_run_goes_on() {
    let mut e = small_box_engine();
    e.advance(0.3).unwrap();
    let c = e.contacts();
    let per = contacts_per_particle(&e, &c);
    let k = (0..e.len()).max_by_key(|&i| (per[i], i)).unwrap();
    assert!(
        per[k] >= 2,
        "the settled box has no loaded particle: {per:?}"
    );
    let victim = e.ids()[k];
    let (walls_before, pairs_before) = (e.wall_forces(), c.pairs.len());
    let touched: Vec<usize> = c
        .walls
        .iter()
        .filter(|w| w.particle == victim)
        .map(|w| w.wall)
        .collect();
    let rep = e.remove(&[victim]).unwrap();
    assert_eq!(rep.len(), 1);
    assert_eq!((rep[0].id, rep[0].radius), (victim, 0.005));
    assert!((rep[0].mass - mass(0.005)).abs() < 1e-15);
    let c = e.contacts();
    assert_eq!(c.pairs.len(), pairs_before - per[k]);
    assert!(c.pairs.iter().all(|p| p.a != victim && p.b != victim));
    assert!(c.walls.iter().all(|w| w.particle != victim));
    // Walls it did not touch carry exactly the same force.
    let w = e.wall_forces();
    for k in (0..w.len()).filter(|k| !touched.contains(k)) {
        assert_eq!(w[k].map(f64::to_bits), walls_before[k].map(f64::to_bits));
    }
    // The others settle on without it; removing everyone leaves an empty box.
    e.advance(0.05).unwrap();
    assert!(!e.ids().contains(&victim));
    let all = e.ids().to_vec();
    let rep = e.remove(&all).unwrap();
    assert_eq!(rep.iter().map(|r| r.id).collect::<Vec<_>>(), all);
    assert!(e.is_empty() && e.contacts().pairs.is_empty());
    e.advance(0.01).unwrap();
    let err = e.remove(&[victim]).unwrap_err().to_string();
    assert!(err.contains(&format!("particle {victim}")), "{err}");
}

#[test]
fn checkpoint_restore_continues_bit_identically_and_through_a_file() {
    let mut a = small_box_engine();
    a.advance(0.05).unwrap();
    let bytes = a.checkpoint().unwrap();
    let path = std::env::temp_dir().join(format!("seepage-dem-{}.ckpt", std::process::id()));
    std::fs::write(&path, &bytes).unwrap();
    a.advance(0.1).unwrap();
    let mut b = small_box_engine();
    b.restore(&std::fs::read(&path).unwrap()).unwrap();
    b.advance(0.1).unwrap();
    assert_eq!(a.steps(), b.steps());
    for (p, q) in a.positions().iter().zip(b.positions()) {
        assert_eq!(p.map(f64::to_bits), q.map(f64::to_bits));
    }
    std::fs::remove_file(&path).ok();
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mix = Mixture {
                coarse_diameter: [0.008, 0.010],
                fines_diameter: [0.0015, 0.002],
                fines_content: 0.2,
                density: 2650.0,
                solid_fraction: 0.25,
                seed: 4,
            };
            let ps = gap_graded(
                &mix,
                &Container::Box {
                    size: [0.04, 0.04, 0.04],
                },
                2.0,
            )
            .unwrap();
            let mut cfg = EngineConfig::new(model(params(1e4, 0.3, 0.5, 0.05)));
            cfg.walls = Wall::boxed([0.0; 3], [0.04, 0.04, 0.08], true);
            let mut e = Engine::new(&ps, cfg).unwrap();
            e.advance(0.05).unwrap();
            e.positions()
                .iter()
                .flatten()
                .map(|v| v.to_bits())
                .collect::<Vec<u64>>()
        })
    };
    assert_eq!(run(1), run(2));
}

#[test]
fn gap_graded_mixture_has_the_requested_fines_content_and_no_overlaps() {
    for fc in [0.2, 0.3, 0.4] {
        let mix = Mixture {
            coarse_diameter: [0.008, 0.010],
            fines_diameter: [0.001, 0.002],
            fines_content: fc,
            density: 2650.0,
            solid_fraction: 0.3,
            seed: 1,
        };
        let ps = gap_graded(
            &mix,
            &Container::Cylinder {
                radius: 0.025,
                height: 0.05,
            },
            3.0,
        )
        .unwrap();
        let m = |p: &ParticleInit| p.radius.powi(3);
        let fines: f64 = ps.iter().filter(|p| p.material == 1).map(m).sum();
        let all: f64 = ps.iter().map(m).sum();
        assert!(
            (fines / all - fc).abs() < 0.02,
            "FC {fc}: got {}",
            fines / all
        );
        for (i, p) in ps.iter().enumerate() {
            let (dx, dy) = (p.position[0] - 0.025, p.position[1] - 0.025);
            assert!((dx * dx + dy * dy).sqrt() + p.radius <= 0.025 + 1e-12);
            for q in &ps[i + 1..] {
                let d: f64 = (0..3)
                    .map(|k| (p.position[k] - q.position[k]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                assert!(d >= p.radius + q.radius, "overlap");
            }
        }
    }
}

#[test]
fn the_papers_table_2_model_accepts_its_time_step() {
    // Fines of 1-2 mm and coarse of 8-10 mm with Table 2: the paper's 1e-7 s
    // lies below our critical estimate; ten times more is refused.
    let mix = Mixture {
        coarse_diameter: [0.008, 0.010],
        fines_diameter: [0.001, 0.002],
        fines_content: 0.3,
        density: 2630.0,
        solid_fraction: 0.2,
        seed: 3,
    };
    let ps = gap_graded(
        &mix,
        &Container::Cylinder {
            radius: 0.025,
            height: 0.03,
        },
        2.0,
    )
    .unwrap();
    let mut cfg = EngineConfig::new(ContactModel::cao_table2());
    cfg.dt = Some(1e-7);
    let e = Engine::new(&ps, cfg.clone()).unwrap();
    let dtc = e.critical_dt();
    assert!(dtc > 1e-7 && dtc < 1e-6, "critical estimate {dtc:e}");
    cfg.dt = Some(1e-6);
    assert!(Engine::new(&ps, cfg).is_err());
}

#[test]
fn servo_platen_holds_the_confining_stress() {
    // 4 x 4 x 4 spheres in a 4.4 cm box; a platen starts above and presses.
    let mut cfg = EngineConfig::new(model(params(1e4, 0.5, 0.3, 0.1)));
    cfg.walls = Wall::boxed([0.0; 3], [0.044, 0.044, 0.2], true);
    cfg.walls.push(Wall::Plane {
        point: [0.0, 0.0, 0.0403],
        normal: [0.0, 0.0, -1.0],
        half_extent: None,
    });
    let area = 0.044 * 0.044;
    let stress = 200.0;
    cfg.platen = Some(seepage::particles::engine::Platen {
        wall: cfg.walls.len() - 1,
        stress,
        area,
        // Slow against the column's own dynamics (time constant ~0.025 s).
        gain: 5e-6,
        max_speed: 0.01,
        velocity: 0.0,
    });
    let ps = simple_cubic([4, 4, 4], 0.01, 0.005, [0.007, 0.007, 0.005], 2500.0);
    let mut e = Engine::new(&ps, cfg).unwrap();
    e.advance(1.5).unwrap();
    // Mean stress over 0.1 s.
    let steps = (0.1 / e.dt()) as usize;
    let mut s = 0.0;
    for _ in 0..steps {
        e.step().unwrap();
        s += e.platen_stress().unwrap();
    }
    s /= steps as f64;
    assert!(
        ((s - stress) / stress).abs() < 0.01,
        "platen stress {s} vs {stress}"
    );
    // The floor carries the weight plus the platen load.
    let weight: f64 = e.masses().iter().sum::<f64>() * 9.81;
    let floor = -e.wall_forces()[4][2]; // boxed(): x-, x+, y-, y+, z- (open top)
    assert!(
        ((floor - weight - stress * area) / (weight + stress * area)).abs() < 0.05,
        "floor {floor}"
    );
    // And a checkpoint continues bit-identically with the moving platen.
    let bytes = e.checkpoint().unwrap();
    let mut f = small_box_engine();
    f.restore(&bytes).unwrap();
    e.advance(0.02).unwrap();
    f.advance(0.02).unwrap();
    assert_eq!(
        e.positions()
            .iter()
            .flatten()
            .map(|v| v.to_bits())
            .collect::<Vec<_>>(),
        f.positions()
            .iter()
            .flatten()
            .map(|v| v.to_bits())
            .collect::<Vec<_>>()
    );
}

/// [M9]: the distance to a perforated plate is the distance to the plane
/// less its holes: straight down over solid plate, to the rim over a hole,
/// and continuous where a centre crosses the rim.
/// The lateral servo [M10]: three mutually touching spheres in a plane, no
/// gravity, no friction, in a cylinder that the servo closes. In equilibrium
/// the wall pushes each sphere in with F_w = sigma 2 pi R h / 3, h = 2 r (the
/// spheres' axial extent), balanced by its two neighbours at 30 degrees from
/// the radius: F_w = sqrt(3) F_c. With the overlaps F / k_n,
/// R = (2 r - F_c / k_n) / sqrt(3) + r - F_w / k_n, that is
/// R = (1 + 2 / sqrt(3)) r / (1 + (16 / 9) pi sigma r / k_n).
#[test]
fn lateral_servo_closes_the_cylinder_to_the_radius_of_the_force_balance() {
    let (r, kn, stress) = (0.005, 100.0, 100.0);
    let mut cfg = EngineConfig::new(model(ContactParams {
        friction: 0.0,
        rolling: 0.0,
        ..params(kn, 0.5, 0.0, 0.0)
    }));
    cfg.gravity = [0.0; 3];
    cfg.walls = vec![Wall::Cylinder {
        point: [0.0; 3],
        axis: [0.0, 0.0, 1.0],
        radius: 0.011,
        z_range: [-1.0, 1.0],
    }];
    cfg.lateral = Some(seepage::particles::LateralServo {
        wall: 0,
        stress,
        // Time constant 1 / (gain x 3.4e5 Pa/m), about 0.3 s.
        gain: 1e-5,
        max_speed: 0.01,
        radius_range: [0.008, 0.012],
        velocity: 0.0,
    });
    let rho = 2.0 * r / 3f64.sqrt();
    let ps: Vec<ParticleInit> = (0..3)
        .map(|k| {
            let a = PI / 2.0 + k as f64 * 2.0 * PI / 3.0;
            ball(k, [rho * a.cos(), rho * a.sin(), 0.0], r, [0.0; 3])
        })
        .collect();
    let mut e = Engine::new(&ps, cfg.clone()).unwrap();
    e.advance(8.0).unwrap();
    let Wall::Cylinder { radius, .. } = e.walls()[0] else {
        unreachable!("the cylinder stays a cylinder")
    };
    let expected = (1.0 + 2.0 / 3f64.sqrt()) * r / (1.0 + 16.0 / 9.0 * PI * stress * r / kn);
    let s = e.lateral_stress().unwrap();
    println!("radius {radius:.6e} vs {expected:.6e}; lateral stress {s:.4} Pa");
    assert!(
        ((radius - expected) / expected).abs() < 1e-6,
        "{radius} vs {expected}"
    );
    assert!(((s - stress) / stress).abs() < 1e-6, "{s}");
    // A checkpoint continues bit-identically with the moving wall.
    let bytes = e.checkpoint().unwrap();
    let mut f = Engine::new(&ps, cfg).unwrap();
    f.restore(&bytes).unwrap();
    e.advance(0.05).unwrap();
    f.advance(0.05).unwrap();
    assert_eq!(e.walls(), f.walls());
    assert_eq!(e.positions(), f.positions());
}

#[test]
fn perforated_plate_distance_is_the_distance_to_plate_or_rim() {
    let (a, pitch) = (0.0035, 0.01);
    let plate = Wall::PerforatedPlate {
        z: 0.0,
        hole_radius: a,
        pitch,
    };
    let h = 0.0004;
    for rho in [0.0005, 0.002, 0.0034, 0.0036, 0.004] {
        // The hole at (pitch, 2 pitch), approached along a diagonal.
        let (c, s) = (0.6f64, 0.8f64);
        let x = [pitch + rho * c, 2.0 * pitch + rho * s, h];
        let (d, n) = plate.gap(x, 0.001).unwrap();
        let want = if rho >= a {
            h
        } else {
            ((a - rho).powi(2) + h * h).sqrt()
        };
        assert!((d - want).abs() < 1e-15, "rho {rho}: {d} vs {want}");
        // The normal points from the nearest plate point to the centre.
        let near = if rho >= a {
            [x[0], x[1], 0.0]
        } else {
            [pitch + a * c, 2.0 * pitch + a * s, 0.0]
        };
        for k in 0..3 {
            assert!(
                (n[k] - (x[k] - near[k]) / d).abs() < 1e-12,
                "rho {rho}: n {n:?}"
            );
        }
    }
    let at = |rho: f64| plate.gap([rho, 0.0, h], 0.001).unwrap().0;
    assert!((at(a - 1e-12) - at(a + 1e-12)).abs() < 1e-11);
}

/// A frictionless coarse sphere (r > hole radius a) dropped over a hole
/// comes to rest on the rim with its centre at the height h where
/// sqrt(a^2 + h^2) = r - delta, delta = F / k_n the overlap of the rim
/// contact that carries its weight, F h / (r - delta) = m g.
#[test]
fn a_coarse_sphere_rests_on_the_rim_of_a_hole() {
    let (a, r, kn) = (0.0035, 0.0045, 1e5);
    let mut cfg = EngineConfig::new(model(params(kn, 0.5, 0.0, 0.0)));
    cfg.walls = vec![Wall::PerforatedPlate {
        z: 0.0,
        hole_radius: a,
        pitch: 0.01,
    }];
    cfg.local_damping = 0.7;
    let mut e = Engine::new(&[ball(0, [0.0005, 0.0, 0.004], r, [0.0; 3])], cfg).unwrap();
    e.advance(0.5).unwrap();
    let mg = mass(r) * 9.81;
    let (mut d, mut h) = (r, (r * r - a * a).sqrt());
    for _ in 0..50 {
        d = r - mg * d / (h * kn);
        h = (d * d - a * a).sqrt();
    }
    let x = e.positions()[0];
    assert!(
        x[0].hypot(x[1]) < 1e-6,
        "off the axis by {:e}",
        x[0].hypot(x[1])
    );
    assert!(
        (x[2] - h).abs() < 1e-3 * (r - h),
        "rests at {} vs {h}",
        x[2]
    );
}

/// An engine without particles still advances its clock by the duration
/// asked (its critical time step is infinite, so it takes no sub-step): a
/// settle or coupled loop over `advance` ends after every particle eroded.
#[test]
fn an_empty_engine_advances_its_clock() {
    let cfg = EngineConfig::new(model(params(2e4, 0.0, 0.0, 0.0)));
    let mut e = Engine::new(&[], cfg).unwrap();
    let rep = e.advance(0.25).unwrap();
    assert_eq!((rep.steps, rep.time), (0, 0.25));
    let rep = e.advance(0.5).unwrap();
    assert_eq!(rep.time, 0.75);
    assert_eq!(e.time(), 0.75);
}
