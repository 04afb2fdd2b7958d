//! PFC's Darcy box (Cao et al. 2024, section 3.3 and Table 1; Itasca's "flow
//! in porous media with Darcy's law" example) through the coupled loop, in
//! both permeability modes:
//!   cargo run --release --example pfc_box -- [STEPS] [conventional|pnm|both]
//! 16,000 balls (r = 2.5 mm, simple cubic, 8 per 1 cm cell) in a 0.1 x 0.2 x
//! 0.1 m box of 10 x 20 x 10 cells; inflow 1e-5 m^3/s through y = 0, p = 0 on
//! a 2 x 2 cm outlet in the middle of y = 0.2 (the rest of that face a wall,
//! the hole lets balls out); linear contacts kn = 1e4 N/m, no friction,
//! damping ratio 0.2, no gravity; the fluid re-solved every 100 DEM steps.
//! Prints one JSON line per mode: the Table-1 quantities (max displacement,
//! max fluid velocity, max pressure) and the eroded count.

use seepage::coupling::forces::RelativeVelocity;
use seepage::coupling::{Coupler, CouplingParams, PermeabilityModel};
use seepage::discretization::Method;
use seepage::mesh::generate::{structured, Distortion, Filling};
use seepage::particles::{
    ContactModel, ContactParams, Damping, Engine, EngineConfig, ParticleBackend, ParticleInit,
    Stiffness, Wall,
};
use seepage::pnm::{FluidCells, PnmParams};
use seepage::problem::{FaceCondition, Fluid, Problem};
use seepage::solve::SessionOptions;
use seepage::tensor::{Permeability, Vec3};
use std::time::Instant;

const R: f64 = 2.5e-3;

fn walls() -> Vec<Wall> {
    let plane = |point: [f64; 3], normal: [f64; 3], half: Option<[f64; 2]>| Wall::Plane {
        point,
        normal,
        half_extent: half,
    };
    // The outlet face y = 0.2 without its 2 x 2 cm hole: four rectangles
    // (in-plane axes -x and -z for this normal).
    let out = [0.0, -1.0, 0.0];
    vec![
        plane([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], None),
        plane([0.1, 0.0, 0.0], [-1.0, 0.0, 0.0], None),
        plane([0.0, 0.0, 0.0], [0.0, 1.0, 0.0], None),
        plane([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], None),
        plane([0.0, 0.0, 0.1], [0.0, 0.0, -1.0], None),
        plane([0.02, 0.2, 0.05], out, Some([0.02, 0.05])),
        plane([0.08, 0.2, 0.05], out, Some([0.02, 0.05])),
        plane([0.05, 0.2, 0.02], out, Some([0.01, 0.02])),
        plane([0.05, 0.2, 0.08], out, Some([0.01, 0.02])),
    ]
}

fn balls() -> Engine {
    let mut balls = Vec::new();
    let at = |m: usize| R + 2.0 * R * m as f64;
    for k in 0..20 {
        for j in 0..40 {
            for i in 0..20 {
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
    // PFC's ks = 0 and no friction: the Coulomb limit keeps the tangential
    // force at 0 whatever ks (the engine needs ks > 0).
    let p = ContactParams {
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
    cfg.walls = walls();
    Engine::new(&balls, cfg).expect("the PFC balls")
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let steps: usize = args.get(1).map_or(20_000, |s| s.parse().expect("STEPS"));
    let which = args.get(2).map_or("both", |s| s.as_str());
    let mesh = structured(
        &[10, 20, 10],
        &[0.0; 3],
        &[0.1, 0.2, 0.1],
        Filling::Boxes,
        Distortion::None,
    )
    .expect("mesh");
    let fluid = Fluid {
        viscosity: 1e-3,
        density: 1000.0,
        gravity: [0.0; 3],
    };
    for mode in ["conventional", "pnm"] {
        if which != "both" && which != mode {
            continue;
        }
        let t0 = Instant::now();
        let mut e = balls();
        // Start positions by id (the engine keeps its own order).
        let start: std::collections::HashMap<u64, [f64; 3]> = e
            .ids()
            .iter()
            .copied()
            .zip(e.positions().iter().copied())
            .collect();
        let k = Permeability::isotropic(3, 1e-8).unwrap();
        let mut pb = Problem::new(&mesh, vec![k; mesh.n_cells()], fluid).unwrap();
        pb.set_flux("ymin", -1e-5 / 0.01).unwrap();
        for f in mesh.faces_with_tag("ymax") {
            let c = mesh.face_centroid(f);
            if (0.04..=0.06).contains(&c.x) && (0.04..=0.06).contains(&c.z) {
                pb.face_condition[f] = Some(FaceCondition::Pressure(0.0));
            }
        }
        let permeability = if mode == "pnm" {
            let (lo, hi) = (Vec3::zeros(), Vec3::new(0.1, 0.2, 0.1));
            PermeabilityModel::PoreNetwork {
                params: PnmParams::default(),
                walls: seepage::pnm::Wall::box_faces(&lo, &hi),
            }
        } else {
            PermeabilityModel::Conventional
        };
        let dt = e.dt();
        let mut coupler = Coupler::new(
            pb,
            Method::Tpfa,
            SessionOptions::default(),
            FluidCells::Grid {
                lo: [0.0; 3],
                hi: [0.1, 0.2, 0.1],
                n: [10, 20, 10],
            },
            CouplingParams {
                permeability,
                slip: RelativeVelocity::Pfc,
                interval: 100.0 * dt,
                ..Default::default()
            },
            &e,
        )
        .expect("coupler");
        let p0 = coupler.state().pressure.iter().copied().fold(0.0, f64::max);
        coupler.advance(&mut e, steps / 100).expect("coupled run");
        let s = coupler.state();
        let max_disp = e
            .ids()
            .iter()
            .zip(e.positions())
            .map(|(id, x)| (Vec3::from(*x) - Vec3::from(start[id])).norm())
            .fold(0.0, f64::max);
        let max_u = s.flux.iter().map(|q| q.norm()).fold(0.0, f64::max);
        let max_p = s.pressure.iter().copied().fold(0.0, f64::max);
        println!(
            "{{\"mode\": \"{mode}\", \"steps\": {steps}, \"dt\": {dt:e}, \"t\": {:e}, \"particles\": {}, \"eroded\": {}, \"max_displacement\": {max_disp:e}, \"max_velocity\": {max_u:e}, \"max_pressure\": {max_p:e}, \"max_pressure_t0\": {p0:e}, \"t_wall_s\": {:.2}}}",
            e.time(),
            e.len(),
            coupler.eroded().len(),
            t0.elapsed().as_secs_f64()
        );
    }
}
