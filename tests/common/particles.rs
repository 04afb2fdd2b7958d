//! Particle set-ups and closed forms shared by the DEM, coupling and LAMMPS
//! tests.

use seepage::particles::specimen::{gap_graded, Container, Mixture};
use seepage::particles::ParticleInit;
use seepage::problem::Fluid;
use std::f64::consts::PI;

/// A loose random cloud of 7-9 mm spheres (seed 2, 30 % solid) filling a
/// 5 x 5 x 6 cm box from z = 0: poured into a box of that footprint, it
/// settles into a random column.
pub fn loose_column() -> Vec<ParticleInit> {
    let mix = Mixture {
        coarse_diameter: [0.007, 0.009],
        fines_diameter: [0.001, 0.001],
        fines_content: 0.0,
        density: 2500.0,
        solid_fraction: 0.3,
        seed: 2,
    };
    gap_graded(
        &mix,
        &Container::Box {
            size: [0.05, 0.05, 0.06],
        },
        2.5,
    )
    .expect("the loose column")
}

/// The terminal velocity of a sphere of density rho_s: the root of
/// (rho_s - rho_f) V g = 1/2 C_d rho_f pi r^2 w^2 with C_d = (0.63 + 4.8 /
/// sqrt Re)^2 (Di Felice's single-sphere C_d), by bisection. Written from
/// the correlation's C_d form, not from the code's smooth form.
pub fn terminal_velocity(r: f64, rho_s: f64, f: &Fluid) -> f64 {
    let g = 9.81;
    let weight = (rho_s - f.density) * 4.0 / 3.0 * PI * r.powi(3) * g;
    let (mut lo, mut hi) = (0.0f64, 100.0f64);
    for _ in 0..200 {
        let w = 0.5 * (lo + hi);
        let re = 2.0 * f.density * r * w / f.viscosity;
        let cd = (0.63 + 4.8 / re.sqrt()).powi(2);
        if 0.5 * cd * f.density * PI * r * r * w * w > weight {
            hi = w;
        } else {
            lo = w;
        }
    }
    0.5 * (lo + hi)
}
