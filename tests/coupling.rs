//! The coupled loop (src/coupling/stepper.rs) on PFC's Darcy box (Cao et
//! al. 2024, section 3.3; Itasca's "flow in porous media with Darcy's law"
//! example): the state at t = 0 against the numbers the example gives, and
//! a short coupled run.

use seepage::coupling::forces::{sphere_volume, RelativeVelocity};
use seepage::coupling::{Coupler, CouplingParams, DragLaw};
use seepage::discretization::Method;
use seepage::mesh::generate::{structured, Distortion, Filling};
use seepage::mesh::Mesh;
use seepage::particles::{
    ContactModel, ContactParams, Damping, Engine, EngineConfig, ParticleBackend, ParticleInit,
    Stiffness,
};
use seepage::pnm::FluidCells;
use seepage::problem::{FaceCondition, Fluid, Problem};
use seepage::solve::SessionOptions;
use seepage::tensor::{Permeability, Vec3};
use std::f64::consts::PI;

const R: f64 = 2.5e-3;
const INFLOW: f64 = 1e-5;

/// 16,000 balls of r = 2.5 mm on a simple cubic lattice of 5 mm: 8 whole
/// balls in each 1 cm cell of the 0.1 x 0.2 x 0.1 m box; linear contacts
/// kn = 1e4 N/m, no tangential force (no friction), damping ratio 0.2; no gravity.
fn pfc_balls() -> Engine {
    let mut balls = Vec::new();
    for k in 0..20 {
        for j in 0..40 {
            for i in 0..20 {
                let at = |m: usize| R + 2.0 * R * m as f64;
                balls.push(ParticleInit {
                    id: balls.len() as u64,
                    position: [at(i), at(j), at(k)],
                    radius: R,
                    density: 2600.0,
                    material: 0,
                    velocity: [0.0; 3],
                });
            }
        }
    }
    Engine::new(&balls, pfc_config()).unwrap()
}

/// PFC's contacts (kn = 1e4 N/m, no friction, damping ratio 0.2), no gravity.
fn pfc_config() -> EngineConfig {
    let p = ContactParams {
        // PFC's ks = 0: with no friction the Coulomb limit holds the
        // tangential force at 0 whatever ks (the engine needs ks > 0).
        stiffness: Stiffness::Direct { kn: 1e4, ks: 1e4 },
        damping: Damping::Ratio {
            normal: 0.2,
            shear: 0.0,
        },
        friction: 0.0,
        rolling: 0.0,
    };
    let mut cfg = EngineConfig::new(ContactModel::uniform(p));
    cfg.gravity = [0.0; 3];
    cfg
}

fn pfc_mesh() -> Mesh {
    structured(
        &[10, 20, 10],
        &[0.0; 3],
        &[0.1, 0.2, 0.1],
        Filling::Boxes,
        Distortion::None,
    )
    .unwrap()
}

/// Inflow 1e-5 m^3/s through y = 0, p = 0 on the 2 x 2 cm outlet in the
/// middle of y = 0.2, no flow elsewhere; water, no gravity.
fn pfc_problem(mesh: &Mesh) -> Problem<'_> {
    let fluid = Fluid {
        viscosity: 1e-3,
        density: 1000.0,
        gravity: [0.0; 3],
    };
    let k = Permeability::isotropic(3, 1e-8).unwrap(); // replaced by the coupler
    let mut pb = Problem::new(mesh, vec![k; mesh.n_cells()], fluid).unwrap();
    pb.set_flux("ymin", -INFLOW / (0.1 * 0.1)).unwrap();
    for f in outlet_faces(mesh) {
        pb.set_face_condition(f, Some(FaceCondition::Pressure(0.0)))
            .unwrap();
    }
    pb
}

fn outlet_faces(mesh: &Mesh) -> Vec<usize> {
    mesh.faces_with_tag("ymax")
        .into_iter()
        .filter(|&f| {
            let c = mesh.face_centroid(f);
            (0.04..=0.06).contains(&c.x) && (0.04..=0.06).contains(&c.z)
        })
        .collect()
}

fn grid() -> FluidCells<'static> {
    FluidCells::Grid {
        lo: [0.0; 3],
        hi: [0.1, 0.2, 0.1],
        n: [10, 20, 10],
    }
}

fn params() -> CouplingParams {
    CouplingParams {
        slip: RelativeVelocity::Pfc,
        drag: DragLaw::DiFelice,
        ..Default::default()
    }
}

#[test]
fn the_pfc_box_at_t0() {
    let mesh = pfc_mesh();
    let outlet = outlet_faces(&mesh);
    assert_eq!(outlet.len(), 4);
    let balls = pfc_balls();
    let inlet_row: Vec<usize> = (0..mesh.n_cells())
        .filter(|&c| mesh.cell_centroid(c).y < 0.01)
        .collect();
    let mut inlet_pressure = Vec::new();
    for method in [Method::Tpfa, Method::Mvem] {
        let pb = pfc_problem(&mesh);
        let coupler = Coupler::new(
            pb,
            method,
            SessionOptions::default(),
            grid(),
            params(),
            &balls,
        )
        .unwrap();
        let s = coupler.state();
        // Porosity 1 - pi/6 in every cell (8 whole balls, exact overlap) and
        // Kozeny-Carman K = 5.478e-8 m^2 (1/180, d = 5 mm).
        for (c, &phi) in s.porosity.iter().enumerate() {
            assert!(
                (phi - (1.0 - PI / 6.0)).abs() < 1e-12,
                "cell {c}: phi {phi}"
            );
            let k = coupler.session().problem().permeability()[c].matrix()[(0, 0)];
            assert!((k - 5.478e-8).abs() < 0.001e-8, "cell {c}: K {k:e}");
        }
        // Inflow = outflow.
        let out: f64 = outlet.iter().map(|&f| s.face_flux[f]).sum();
        assert!(
            (out - INFLOW).abs() <= 1e-10 * INFLOW,
            "{method:?}: outflow {out:e}"
        );
        // Balls at rest in the inlet row: w = q = 1e-3 m/s gives Di Felice's
        // 8.29e-7 N and a pressure-gradient force of mu q / K V_p = 1.195e-6 N
        // downstream; the flow there is uniform to the outlet's far influence.
        let f = coupler.forces(&balls);
        let mut fy = Vec::new();
        for (i, x) in balls.positions().iter().enumerate() {
            if x[1] < 0.01 {
                fy.push(f[i][1]);
                assert!(f[i][0].abs() < 1e-3 * f[i][1] && f[i][2].abs() < 1e-3 * f[i][1]);
            }
        }
        let mean = fy.iter().sum::<f64>() / fy.len() as f64;
        let want = 8.29e-7 + 1e-3 * 1e-3 / 5.478e-8 * sphere_volume(R);
        println!(
            "{method:?}: inlet-row force {mean:.4e} N (drag + pressure {want:.4e}), spread {:.2e}",
            fy.iter().fold(0.0f64, |m, v| m.max((v - mean).abs())) / mean
        );
        assert!((mean - want).abs() < 0.005 * want, "{mean:e} vs {want:e}");
        let p_in = inlet_row.iter().map(|&c| s.pressure[c]).sum::<f64>() / inlet_row.len() as f64;
        inlet_pressure.push(p_in);
    }
    println!(
        "inlet-row mean pressure: TPFA {:.3} Pa, MVEM {:.3} Pa",
        inlet_pressure[0], inlet_pressure[1]
    );
    // PFC's example (TPFA on this grid): 8.0 Pa.
    assert!((inlet_pressure[0] - 8.0).abs() < 0.05, "{inlet_pressure:?}");
}

#[test]
fn a_short_coupled_run_of_the_pfc_box() {
    let mesh = pfc_mesh();
    let outlet = outlet_faces(&mesh);
    let mut balls = pfc_balls();
    let dt = 2.6e-5;
    let p = CouplingParams {
        interval: 100.0 * dt,
        ..params()
    };
    let mut coupler = Coupler::new(
        pfc_problem(&mesh),
        Method::Mvem,
        SessionOptions::default(),
        grid(),
        p,
        &balls,
    )
    .unwrap();
    coupler.advance(&mut balls, 2).unwrap();
    assert_eq!(coupler.intervals(), 2);
    let s = coupler.state();
    let out: f64 = outlet.iter().map(|&f| s.face_flux[f]).sum();
    assert!((out - INFLOW).abs() <= 1e-10 * INFLOW);
    // Every ball is pushed downstream; the fastest are those nearest the outlet.
    let v = balls.velocities();
    let vy_mean = v.iter().map(|v| v[1]).sum::<f64>() / v.len() as f64;
    assert!(vy_mean > 0.0, "{vy_mean}");
    let (fast, _) =
        v.iter().enumerate().fold(
            (0, f64::MIN),
            |m, (i, v)| if v[1] > m.1 { (i, v[1]) } else { m },
        );
    let x = balls.positions()[fast];
    println!("mean vy {vy_mean:.3e} m/s; fastest ball at {x:?}");
    assert!(x[1] > 0.15, "fastest ball at {x:?}");
    assert!(v.iter().all(|v| v.iter().all(|c| c.is_finite())));
}

/// Erosion through a perforated plate: a fine ball over a hole is carried
/// down through it by gravity and a downward flow, leaves the fluid cells,
/// and is removed through the back-end trait and recorded; a coarse ball
/// that cannot pass the hole stays.
#[test]
fn a_fine_ball_is_eroded_through_a_perforated_plate() {
    use seepage::particles::Wall;
    let mesh = structured(
        &[4, 4, 8],
        &[-0.02, -0.02, 0.0],
        &[0.02, 0.02, 0.08],
        Filling::Boxes,
        Distortion::None,
    )
    .unwrap();
    let fluid = Fluid {
        viscosity: 1e-3,
        density: 1000.0,
        gravity: [0.0, 0.0, -9.81],
    };
    let k = Permeability::isotropic(3, 1e-8).unwrap();
    let mut pb = Problem::new(&mesh, vec![k; mesh.n_cells()], fluid).unwrap();
    pb.set_flux("zmax", -1e-3).unwrap(); // 1 mm/s into the top
    pb.set_pressure("zmin", |x| -1000.0 * 9.81 * x.z).unwrap();
    let p = ContactParams {
        stiffness: Stiffness::Direct { kn: 1e4, ks: 1e4 },
        damping: Damping::Ratio {
            normal: 0.5,
            shear: 0.5,
        },
        friction: 0.3,
        rolling: 0.0,
    };
    let mut cfg = EngineConfig::new(ContactModel::uniform(p));
    cfg.gravity = fluid.gravity;
    let side = |normal: [f64; 3], point: [f64; 3]| Wall::Plane {
        point,
        normal,
        half_extent: None,
    };
    cfg.walls = vec![
        Wall::PerforatedPlate {
            z: 0.0,
            hole_radius: 3e-3,
            pitch: 0.02,
        },
        side([1.0, 0.0, 0.0], [-0.02, 0.0, 0.0]),
        side([-1.0, 0.0, 0.0], [0.02, 0.0, 0.0]),
        side([0.0, 1.0, 0.0], [0.0, -0.02, 0.0]),
        side([0.0, -1.0, 0.0], [0.0, 0.02, 0.0]),
    ];
    let ball = |id: u64, x: [f64; 3], r: f64| ParticleInit {
        id,
        position: x,
        radius: r,
        density: 2650.0,
        material: 0,
        velocity: [0.0; 3],
    };
    let mut e = Engine::new(
        &[
            ball(1, [0.0, 0.0, 0.006], 1e-3),
            ball(2, [0.01, 0.01, 0.0041], 4e-3),
        ],
        cfg,
    )
    .unwrap();
    let mass_fine = e.masses()[0];
    let mut coupler = Coupler::new(
        pb,
        Method::Mvem,
        SessionOptions::default(),
        FluidCells::Grid {
            lo: [-0.02, -0.02, 0.0],
            hi: [0.02, 0.02, 0.08],
            n: [4, 4, 8],
        },
        CouplingParams {
            interval: 1e-3,
            ..Default::default()
        },
        &e,
    )
    .unwrap();
    coupler.advance(&mut e, 300).unwrap();
    let eroded = coupler.eroded();
    assert_eq!(eroded.len(), 1, "{eroded:?}");
    assert_eq!(eroded[0].id, 1);
    assert_eq!(eroded[0].mass, mass_fine);
    assert!(eroded[0].position[2] < 0.0 && eroded[0].velocity[2] < 0.0);
    println!("fine ball eroded at t = {:.3} s", eroded[0].time);
    assert_eq!(e.ids(), &[2]);
    assert!(
        e.positions()[0][2] > 0.0,
        "the coarse ball stays on the plate"
    );
}

/// The PFC box in both modes at t = 0 (the paper's Table 1 compares them):
/// on this lattice the pore-network tensor of a cell (Eq. 22 shape,
/// Kozeny-Carman magnitude) is the isotropic Kozeny-Carman one wherever the
/// cell's pores are whole, so the two modes agree to the boundary cells.
#[test]
fn the_pfc_box_in_pore_network_mode_at_t0() {
    use seepage::coupling::PermeabilityModel;
    use seepage::pnm::{PnmParams, Wall};
    let mesh = pfc_mesh();
    let balls = pfc_balls();
    let lo = nalgebra::Vector3::new(0.0, 0.0, 0.0);
    let hi = nalgebra::Vector3::new(0.1, 0.2, 0.1);
    let mut fields = Vec::new();
    for pnm in [false, true] {
        let permeability = if pnm {
            PermeabilityModel::PoreNetwork {
                params: PnmParams::default(),
                walls: Wall::box_faces(&lo, &hi),
            }
        } else {
            PermeabilityModel::Conventional
        };
        let coupler = Coupler::new(
            pfc_problem(&mesh),
            Method::Mvem,
            SessionOptions::default(),
            grid(),
            CouplingParams {
                permeability,
                ..params()
            },
            &balls,
        )
        .unwrap();
        let s = coupler.state().clone();
        let k = coupler.session().problem().permeability().to_vec();
        fields.push((s, k));
    }
    let (conv, net) = (&fields[0], &fields[1]);
    let max = |v: &[f64]| v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let p_rel = (max(&net.0.pressure) - max(&conv.0.pressure)).abs() / max(&conv.0.pressure);
    let speed =
        |s: &seepage::coupling::FluidState| s.flux.iter().map(|q| q.norm()).fold(0.0, f64::max);
    let u_rel = (speed(&net.0) - speed(&conv.0)).abs() / speed(&conv.0);
    // Interior cells (not touching the box): the same tensor.
    let mut interior_dev = 0.0f64;
    for c in 0..mesh.n_cells() {
        let x = mesh.cell_centroid(c);
        if x.x > 0.01 && x.x < 0.09 && x.y > 0.01 && x.y < 0.19 && x.z > 0.01 && x.z < 0.09 {
            let (a, b) = (conv.1[c].matrix(), net.1[c].matrix());
            interior_dev = interior_dev.max((a - b).abs().max() / a[(0, 0)]);
        }
    }
    println!(
        "pnm vs conventional: max pressure {:.3}%, max flux {:.3}%, interior tensors {interior_dev:.1e}",
        100.0 * p_rel,
        100.0 * u_rel
    );
    assert!(interior_dev < 1e-9, "{interior_dev:e}");
    // Measured: 1.6 % and 2.3 % (the boundary cells).
    assert!(p_rel < 0.05 && u_rel < 0.05);
}

/// The Darcy-consistent drag through the coupler: the PFC lattice as a
/// fixed bed between two pressure faces; the fluid forces on all 16,000
/// balls sum to the pressure drop times the area [F3], [F4].
#[test]
fn darcy_consistent_forces_through_the_coupler_sum_to_the_pressure_drop() {
    let mesh = pfc_mesh();
    let balls = pfc_balls();
    let fluid = Fluid {
        viscosity: 1e-3,
        density: 1000.0,
        gravity: [0.0; 3],
    };
    let k = Permeability::isotropic(3, 1e-8).unwrap();
    let mut pb = Problem::new(&mesh, vec![k; mesh.n_cells()], fluid).unwrap();
    let dp = 12.5;
    pb.set_pressure("ymin", |_| dp).unwrap();
    pb.set_pressure("ymax", |_| 0.0).unwrap();
    let coupler = Coupler::new(
        pb,
        Method::Mvem,
        SessionOptions::default(),
        grid(),
        CouplingParams {
            drag: DragLaw::DarcyConsistent,
            ..params()
        },
        &balls,
    )
    .unwrap();
    let f = coupler.forces(&balls);
    let total: [f64; 3] = std::array::from_fn(|k| f.iter().map(|v| v[k]).sum());
    let want = dp * 0.1 * 0.1;
    println!("sum of forces {total:?}, dp A = {want:e}");
    assert!((total[1] - want).abs() <= 1e-10 * want, "{total:?}");
    assert!(total[0].abs() <= 1e-10 * want && total[2].abs() <= 1e-10 * want);
}

/// A coupled run gives the same bits on 1 and 2 threads (cell porosities are
/// summed in particle order, the engine and the solvers are deterministic).
#[test]
fn coupled_runs_do_not_depend_on_the_thread_count() {
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                let mesh = pfc_mesh();
                let mut balls = pfc_balls();
                let mut coupler = Coupler::new(
                    pfc_problem(&mesh),
                    Method::Mvem,
                    SessionOptions::default(),
                    grid(),
                    CouplingParams {
                        interval: 100.0 * 2.6e-5,
                        ..params()
                    },
                    &balls,
                )
                .unwrap();
                coupler.advance(&mut balls, 2).unwrap();
                (balls.positions().to_vec(), coupler.state().pressure.clone())
            })
    };
    let (a, b) = (run(1), run(2));
    assert!(a.0 == b.0, "positions differ between 1 and 2 threads");
    assert!(a.1 == b.1, "pressures differ between 1 and 2 threads");
}

/// The pore-network mode between rebuilds [F5]: each cell keeps the last
/// network's tensor shape while its Kozeny-Carman magnitude follows the
/// current porosity (K (1 - phi)^2 / phi^3 unchanged, [N7]); the rebuild
/// changes the shapes; under `RebuildPolicy::Drift` the network is rebuilt
/// exactly when a network ball has moved more than the threshold.
#[test]
fn between_rebuilds_the_shapes_stay_and_the_magnitude_follows_the_porosity() {
    use seepage::coupling::{PermeabilityModel, RebuildPolicy};
    use seepage::pnm::{PnmParams, Wall};
    let mesh = pfc_mesh();
    let lo = nalgebra::Vector3::new(0.0, 0.0, 0.0);
    let hi = nalgebra::Vector3::new(0.1, 0.2, 0.1);
    let dt = 2.6e-5;
    let run = |policy: RebuildPolicy, pnm_every: usize, drift_fraction: f64, intervals: usize| {
        let mut balls = pfc_balls();
        let mut pb = pfc_problem(&mesh);
        // 50 x the example's inflow: the balls move within an interval.
        pb.set_flux("ymin", -50.0 * INFLOW / (0.1 * 0.1)).unwrap();
        let mut coupler = Coupler::new(
            pb,
            Method::Mvem,
            SessionOptions::default(),
            grid(),
            CouplingParams {
                permeability: PermeabilityModel::PoreNetwork {
                    params: PnmParams::default(),
                    walls: Wall::box_faces(&lo, &hi),
                },
                interval: 100.0 * dt,
                pnm_every,
                pnm_rebuild: policy,
                drift_fraction,
                ..params()
            },
            &balls,
        )
        .unwrap();
        // Per re-solve: porosity and tensors.
        let mut states = vec![(
            coupler.state().porosity.clone(),
            coupler.session().problem().permeability().to_vec(),
        )];
        for _ in 0..intervals {
            coupler.advance(&mut balls, 1).unwrap();
            states.push((
                coupler.state().porosity.clone(),
                coupler.session().problem().permeability().to_vec(),
            ));
        }
        (states, *coupler.drift())
    };
    // The tensor less its Kozeny-Carman magnitude (d^2 / 180 is common).
    let shape = |phi: f64, k: &Permeability| k.matrix() * ((1.0 - phi).powi(2) / phi.powi(3));
    let (states, drift) = run(RebuildPolicy::Interval, 2, 0.25, 2);
    assert_eq!(drift.rebuilds, 2);
    let (mut kept, mut porosity_changed, mut reshaped) = (0.0f64, 0, 0);
    for c in 0..mesh.n_cells() {
        let (p0, p1, p2) = (states[0].0[c], states[1].0[c], states[2].0[c]);
        if p0.max(p1).max(p2) >= 0.7 {
            continue;
        }
        let (s0, s1, s2) = (
            shape(p0, &states[0].1[c]),
            shape(p1, &states[1].1[c]),
            shape(p2, &states[2].1[c]),
        );
        kept = kept.max((s1 - s0).abs().max() / s0.abs().max());
        porosity_changed += usize::from(p1 != p0);
        reshaped += usize::from((s2 - s1).abs().max() > 1e-9 * s1.abs().max());
    }
    println!("shape kept to {kept:.1e}; porosity changed in {porosity_changed} cells; reshaped at the rebuild: {reshaped}");
    assert!(kept < 1e-13, "{kept:e}");
    assert!(porosity_changed > 100, "{porosity_changed}");
    assert!(reshaped > 100, "{reshaped}");
    // Drift-triggered: a threshold below any motion rebuilds at every
    // re-solve, one above all motion only at the start.
    let (_, every) = run(RebuildPolicy::Drift, 1, 1e-12, 2);
    assert_eq!(every.rebuilds, 3);
    let (states, once) = run(RebuildPolicy::Drift, 1, 1e6, 2);
    assert_eq!(once.rebuilds, 1);
    assert!(once.worst > 0.0 && once.resolves_exceeded == 0);
    let s0 = shape(states[0].0[555], &states[0].1[555]);
    let s2 = shape(states[2].0[555], &states[2].1[555]);
    assert!((s2 - s0).abs().max() < 1e-13 * s0.abs().max());
}

/// The fluid velocity at a particle from the RT0 field [F7]: on tetrahedra,
/// a particle at its cell's centroid feels the cell-mean force, one off it
/// the force of the RT0 flux at its centre (`rt0_velocity_at`), which is the
/// cell mean again where the flow has no source (a divergence-free RT0 field
/// is constant in each simplex); hexahedra are refused by name.
#[test]
fn the_rt0_velocity_option_evaluates_the_field_at_the_particle() {
    use seepage::coupling::forces::{di_felice_drag, fluid_force, pressure_gradient};
    use seepage::coupling::VelocityAt;
    use seepage::postprocess::rt0_velocity_at;
    let mesh = structured(
        &[5, 10, 5],
        &[0.0; 3],
        &[0.1, 0.2, 0.1],
        Filling::Simplices,
        Distortion::None,
    )
    .unwrap();
    // Converging flow: the field varies inside the cells near the outlet.
    let near = (0..mesh.n_cells())
        .find(|&c| {
            let x = mesh.cell_centroid(c);
            x.y > 0.18 && (x.x - 0.05).abs() < 0.02 && (x.z - 0.05).abs() < 0.02
        })
        .unwrap();
    let centroid = mesh.cell_centroid(near);
    let nodes = mesh.cell_nodes(near);
    let off = (mesh.nodes()[nodes[0]] * 0.6 + centroid * 0.4).into();
    let balls = |at: [[f64; 3]; 2]| {
        let init: Vec<ParticleInit> = at
            .iter()
            .enumerate()
            .map(|(i, &position)| ParticleInit {
                id: i as u64,
                position,
                radius: 1e-3,
                density: 2600.0,
                material: 0,
                velocity: [0.0; 3],
            })
            .collect();
        Engine::new(&init, pfc_config()).unwrap()
    };
    let engine = balls([centroid.into(), off]);
    // The engine keeps its own order: the index of each id.
    let at_centroid = engine.ids().iter().position(|&i| i == 0).unwrap();
    let (a, b) = (at_centroid, 1 - at_centroid);
    let coupler = |velocity, source: f64| {
        let mut pb = pfc_problem(&mesh);
        pb.set_source(|_| source).unwrap();
        Coupler::new(
            pb,
            Method::Rt0,
            SessionOptions::default(),
            FluidCells::Mesh(&mesh),
            CouplingParams {
                velocity,
                porosity: seepage::pnm::PorosityMethod::Sampled,
                ..params()
            },
            &engine,
        )
    };
    let rel =
        |a: [f64; 3], b: [f64; 3]| (Vec3::from(a) - Vec3::from(b)).norm() / Vec3::from(a).norm();
    let forces = |source| {
        let (mean, rt0) = (
            coupler(VelocityAt::CellMean, source).unwrap(),
            coupler(VelocityAt::Rt0, source).unwrap(),
        );
        (mean.forces(&engine), rt0.forces(&engine), rt0)
    };
    // Source-free: the same forces everywhere.
    let (fm, fr, _) = forces(0.0);
    assert!(rel(fm[b], fr[b]) < 1e-12, "{:?} vs {:?}", fm[b], fr[b]);
    // A source of 1e-2 m^3/s per m^3: twice the inflow over the box.
    let (fm, fr, rt0) = forces(1e-2);
    // At the centroid the RT0 field is the cell mean.
    assert!(rel(fm[a], fr[a]) < 1e-12, "{:?} vs {:?}", fm[a], fr[a]);
    // Off it, the force of the RT0 flux there, computed here.
    let s = rt0.state();
    let x = Vec3::from(off);
    let q = rt0_velocity_at(&mesh, &s.face_flux, near, &x).unwrap();
    let fluid = rt0.session().problem().fluid();
    let k_inv = rt0.session().problem().permeability()[near].inverse();
    let n = s.porosity[near];
    let w = params().slip.of(&q, n, &Vec3::zeros());
    let expected = fluid_force(
        &di_felice_drag(1e-3, &w, n, fluid),
        1e-3,
        &pressure_gradient(&q, &k_inv, fluid),
    );
    assert!(
        rel(expected.into(), fr[b]) < 1e-12,
        "{expected:?} vs {:?}",
        fr[b]
    );
    // ... and differs from the cell mean's.
    println!(
        "RT0 vs cell mean off the centroid: {:.3e}",
        rel(fm[b], fr[b])
    );
    assert!(rel(fm[b], fr[b]) > 1e-3);
    // Hexahedra have no RT0 point field here.
    let hexes = pfc_mesh();
    let e = Coupler::new(
        pfc_problem(&hexes),
        Method::Mvem,
        SessionOptions::default(),
        grid(),
        CouplingParams {
            velocity: VelocityAt::Rt0,
            ..params()
        },
        &pfc_balls(),
    )
    .err()
    .unwrap()
    .to_string();
    assert!(e.contains("cell 0") && e.contains("Hex"), "{e}");
}
