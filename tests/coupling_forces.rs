//! Fluid-particle force laws [F1]-[F4] against numbers computed outside the
//! code under test: the Stokes limit, terminal settling velocities, a
//! hydrostatic column, a fixed bed in Darcy flow, and the PFC box at t = 0.

mod common;

use common::particles::terminal_velocity;
use nalgebra::Matrix3;
use seepage::coupling::forces::{
    darcy_drag, di_felice_drag, di_felice_exponent, fluid_force, pressure_gradient,
    single_sphere_drag, sphere_volume, RelativeVelocity,
};
use seepage::discretization::Method;
use seepage::mesh::generate::{structured, Distortion, Filling};
use seepage::particles::{
    ContactModel, ContactParams, Damping, Engine, EngineConfig, ParticleBackend, ParticleInit,
    Stiffness,
};
use seepage::postprocess::cell_velocities;
use seepage::problem::{Fluid, Problem};
use seepage::solve::{solve, SolverParams};
use seepage::tensor::{Permeability, Vec3};
use std::f64::consts::PI;

fn water() -> Fluid {
    common::water(3)
}

#[test]
fn drag_is_smooth_at_zero_slip_with_the_stokes_limit() {
    let f = water();
    let r = 1e-3;
    let zero = single_sphere_drag(r, &Vec3::zeros(), &f);
    assert_eq!(zero, Vec3::zeros());
    assert_eq!(di_felice_exponent(0.0), 3.7);
    let at_zero = di_felice_drag(r, &Vec3::zeros(), 0.4, &f);
    assert!(at_zero.iter().all(|v| v.is_finite()) && at_zero == Vec3::zeros());
    // f0 / (6 pi mu r w) -> 23.04 / 24 = 0.96 as w -> 0 (and is not 0.96 at w = 1).
    // The approach is like sqrt(w): 1.2e-7 above 0.96 at w = 1e-16, 1.2e-5 at 1e-12.
    for (w, tol) in [(1e-16, 2e-7), (1e-12, 2e-5)] {
        let d = single_sphere_drag(r, &Vec3::new(0.0, w, 0.0), &f);
        let ratio = d.y / (6.0 * PI * f.viscosity * r * w);
        assert!((ratio - 0.96).abs() < tol, "w = {w}: ratio {ratio}");
        assert_eq!((d.x, d.z), (0.0, 0.0));
    }
    let big = single_sphere_drag(r, &Vec3::new(0.0, 1.0, 0.0), &f).y / (6.0 * PI * 1e-3 * r);
    assert!(big > 10.0, "inertial drag {big}");
    // Continuous through w = 0: tiny slips give tiny forces, opposite slips opposite ones.
    let a = di_felice_drag(r, &Vec3::new(1e-14, 0.0, 0.0), 0.4, &f);
    let b = di_felice_drag(r, &Vec3::new(-1e-14, 0.0, 0.0), 0.4, &f);
    assert!(a.x > 0.0 && a.x < 1e-15 && (a.x + b.x).abs() <= 1e-30);
    // chi -> 3.7 as Re -> 0 and dips to 3.05 at Re = 10^1.5.
    assert!((di_felice_exponent(1e-8) - 3.7).abs() < 1e-12);
    assert!((di_felice_exponent(10f64.powf(1.5)) - 3.05).abs() < 1e-12);
}

#[test]
fn a_settling_sphere_reaches_its_terminal_velocity() {
    let f = water();
    let rho_s = 2650.0;
    let p = ContactParams {
        stiffness: Stiffness::Direct { kn: 1e4, ks: 1e4 },
        damping: Damping::Ratio {
            normal: 0.2,
            shear: 0.2,
        },
        friction: 0.0,
        rolling: 0.0,
    };
    for (r, re_lo, re_hi) in [
        (2.5e-5, 0.05, 0.2),
        (1.3e-4, 5.0, 20.0),
        (9e-4, 250.0, 1000.0),
    ] {
        let vt = terminal_velocity(r, rho_s, &f);
        let re = 2.0 * f.density * r * vt / f.viscosity;
        assert!(re > re_lo && re < re_hi, "r = {r}: Re {re}");
        // Relaxation time of the approach; the fluid force is refreshed
        // every tau / 200 from the particle's velocity (explicit coupling).
        let tau = vt / (9.81 * (1.0 - f.density / rho_s));
        let mut cfg = EngineConfig::new(ContactModel::uniform(p));
        cfg.gravity = f.gravity;
        let mut e = Engine::new(
            &[ParticleInit {
                id: 7,
                position: [0.0; 3],
                radius: r,
                density: rho_s,
                material: 0,
                velocity: [0.0; 3],
            }],
            cfg,
        )
        .unwrap();
        let grad_p = Vec3::from(f.gravity) * f.density; // still fluid: hydrostatic
        for _ in 0..(200 * 20) {
            let v = Vec3::from(e.velocities()[0]);
            let w = RelativeVelocity::Superficial.of(&Vec3::zeros(), 1.0, &v);
            let drag = di_felice_drag(r, &w, 1.0, &f);
            let force = fluid_force(&drag, r, &grad_p);
            e.set_fluid_forces(&[force.into()], None).unwrap();
            e.advance(tau / 200.0).unwrap();
        }
        let v = -e.velocities()[0][2];
        println!("r = {r}: Re {re:.3}, terminal {vt:.6e} m/s, reached {v:.6e}");
        assert!((v - vt).abs() <= 0.01 * vt, "r = {r}: {v} vs {vt}");
        assert!(e.velocities()[0][0].abs() < 1e-12 * vt);
    }
}

/// The problem with the tensor `k` in every cell of `mesh`.
fn box_problem<'m>(mesh: &'m seepage::mesh::Mesh, k: Permeability, fluid: Fluid) -> Problem<'m> {
    Problem::new(mesh, vec![k; mesh.n_cells()], fluid).unwrap()
}

#[test]
fn a_hydrostatic_column_gives_buoyancy_to_round_off() {
    let f = water();
    let mesh = structured(
        &[4, 4, 8],
        &[0.0; 3],
        &[0.04, 0.04, 0.08],
        Filling::Boxes,
        Distortion::None,
    )
    .unwrap();
    let k = Permeability::principal_3d_angles([3e-9, 1e-9, 2e-10], [30.0, 20.0, 10.0]).unwrap();
    let mut pb = box_problem(&mesh, k, f);
    let rho_g = f.density * 9.81;
    pb.set_pressure("zmin", |x| 1e4 - rho_g * x.z).unwrap();
    pb.set_pressure("zmax", |x| 1e4 - rho_g * x.z).unwrap();
    let sol = solve(&pb, Method::Mvem, &SolverParams::default()).unwrap();
    let q = cell_velocities(&mesh, &sol.flux);
    let k_inv = k.inverse();
    let r = 2.5e-3;
    let buoyancy = sphere_volume(r) * rho_g;
    for (c, qc) in q.iter().enumerate() {
        let w = RelativeVelocity::Superficial.of(qc, 0.4, &Vec3::zeros());
        let drag = di_felice_drag(r, &w, 0.4, &f);
        let force = fluid_force(&drag, r, &pressure_gradient(qc, &k_inv, &f));
        let dev = (force - Vec3::new(0.0, 0.0, buoyancy)).abs().max();
        assert!(
            dev <= 1e-9 * buoyancy,
            "cell {c}: {force:?} vs buoyancy {buoyancy:e}"
        );
    }
}

/// PFC's Darcy box (paper section 3.3): a simple cubic lattice of balls of
/// r = 2.5 mm, 8 per 1 cm cell (n = 1 - pi/6), Kozeny-Carman K with 1/180.
#[test]
fn the_pfc_box_forces_at_rest() {
    let f = Fluid {
        gravity: [0.0; 3],
        ..water()
    };
    let (r, n) = (2.5e-3, 1.0 - PI / 6.0);
    let k = seepage::pnm::cells::kozeny_carman(n, r, 0.7);
    assert!((k - 5.478e-8).abs() < 0.001e-8, "K = {k:e}");
    let q = Vec3::new(0.0, 1e-3, 0.0);
    let w = RelativeVelocity::Pfc.of(&q, n, &Vec3::zeros());
    let drag = di_felice_drag(r, &w, n, &f);
    assert!((drag.y - 8.29e-7).abs() < 0.005e-7, "drag {:e}", drag.y);
    let k_inv = Permeability::isotropic(3, k).unwrap().inverse();
    let gp = fluid_force(&Vec3::zeros(), r, &pressure_gradient(&q, &k_inv, &f));
    assert!(
        (gp.y - 1.195e-6).abs() < 0.005e-6,
        "pressure force {:e}",
        gp.y
    );
    assert!(gp.y > 0.0, "the pressure force points downstream");
}

/// A fixed bed in steady Darcy flow with the Darcy-consistent drag [F3]:
/// along the flow, the fluid forces on all particles of the slab (buoyancy
/// aside) sum to the pressure drop times the area, whatever the tensor. With
/// an isotropic tensor the flow is uniform and nothing else remains; with an
/// anisotropic, rotated one the no-flow side walls carry the lateral part.
#[test]
fn darcy_consistent_forces_on_a_fixed_bed_sum_to_the_pressure_drop() {
    let f = water();
    let r = 2.5e-3;
    let n = 1.0 - PI / 6.0; // 8 balls of r = 2.5 mm in each 1 cm cell
    let mesh = structured(
        &[6, 10, 6],
        &[0.0; 3],
        &[0.06, 0.1, 0.06],
        Filling::Boxes,
        Distortion::None,
    )
    .unwrap();
    let rotated = Permeability::new(
        3,
        Matrix3::new(6e-8, 1e-8, 0.0, 1e-8, 5e-8, 2e-8, 0.0, 2e-8, 4e-8),
    )
    .unwrap();
    for (k, isotropic) in [
        (Permeability::isotropic(3, 5.478e-8).unwrap(), true),
        (rotated, false),
    ] {
        let mut pb = box_problem(&mesh, k, f);
        let (p_in, dp) = (500.0, 120.0);
        let rho_g = f.density * 9.81;
        // Inlet and outlet pressures with their hydrostatic part; sides no-flow.
        pb.set_pressure("ymin", |x| p_in - rho_g * x.z).unwrap();
        pb.set_pressure("ymax", |x| p_in - dp - rho_g * x.z)
            .unwrap();
        let sol = solve(&pb, Method::Mvem, &SolverParams::default()).unwrap();
        let q = cell_velocities(&mesh, &sol.flux);
        let k_inv = k.inverse();
        let mut total = Vec3::zeros();
        for qc in &q {
            let u = qc / n; // interstitial, particles at rest
            let drag = darcy_drag(r, &u, n, &k_inv, &f);
            total += fluid_force(&drag, r, &pressure_gradient(qc, &k_inv, &f)) * 8.0;
        }
        let buoyancy = 8.0 * q.len() as f64 * f.density * 9.81 * sphere_volume(r);
        let want = dp * 0.06 * 0.06;
        let rel = (total.y - want).abs() / want;
        println!("isotropic {isotropic}: forces {total:?}, dp A = {want:e}, relative {rel:.1e}");
        assert!(rel <= 1e-10, "{} vs {want}", total.y);
        if isotropic {
            assert!(total.x.abs() <= 1e-10 * want, "{total:?}");
            assert!((total.z - buoyancy).abs() <= 1e-10 * buoyancy, "{total:?}");
        } else {
            assert!(total.x.abs() > 1e-3 * want, "lateral force {total:?}");
        }
    }
}
