//! Fluid forces on particles: drag, and the pressure force that includes
//! buoyancy (Cao et al. 2024, Eqs. 26-31, with the corrections of
//! docs/theory.md \[F1]-\[F4]). Every force acts at the particle's centroid;
//! no moment.

use crate::problem::Fluid;
use crate::tensor::{InversePermeability, Vec3};
use std::f64::consts::PI;

/// The velocity difference the drag sees \[F2], from the Darcy flux q (the
/// cell's superficial velocity), the cell porosity n and the particle
/// velocity v.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RelativeVelocity {
    /// w = n (u - v) = q - n v, u = q / n the interstitial velocity (the
    /// default: the superficial slip, which Di Felice's correlation is
    /// written in).
    Superficial,
    /// w = q - v (PFC's fluid-flow examples).
    Pfc,
}

impl RelativeVelocity {
    /// w for flux `q`, porosity `n` and particle velocity `v` \[F2].
    pub fn of(self, q: &Vec3, n: f64, v: &Vec3) -> Vec3 {
        match self {
            RelativeVelocity::Superficial => q - v * n,
            RelativeVelocity::Pfc => q - v,
        }
    }
}

/// Particle Reynolds number Re = 2 rho r |w| / mu \[F1].
pub fn reynolds(radius: f64, w: &Vec3, fluid: &Fluid) -> f64 {
    2.0 * fluid.density * radius * w.norm() / fluid.viscosity
}

/// Di Felice's porosity exponent \[F1], chi = 3.7 - 0.65 exp(-(1.5 -
/// log10 Re)^2 / 2), and its limit 3.7 at Re = 0 (log10 0 = -inf is not
/// evaluated).
pub fn di_felice_exponent(re: f64) -> f64 {
    if re > 0.0 {
        3.7 - 0.65 * (-(1.5 - re.log10()).powi(2) / 2.0).exp()
    } else {
        3.7
    }
}

/// The drag on a single sphere in an unbounded fluid \[F1], in the form that
/// is smooth at w = 0:
/// f0 = 1/2 rho pi r^2 w (0.63 sqrt|w| + 4.8 sqrt(mu / (2 rho r)))^2,
/// algebraically 1/2 C_d rho pi r^2 |w| w with C_d = (0.63 + 4.8 / sqrt Re)^2
/// (Dallavalle's drag coefficient). As w -> 0, f0 -> 0.96 x 6 pi mu r w.
pub fn single_sphere_drag(radius: f64, w: &Vec3, fluid: &Fluid) -> Vec3 {
    let a =
        0.63 * w.norm().sqrt() + 4.8 * (fluid.viscosity / (2.0 * fluid.density * radius)).sqrt();
    w * (0.5 * fluid.density * PI * radius * radius * a * a)
}

/// Di Felice's drag on a sphere in a bed of porosity `n` \[F1]:
/// f = f0 n^-chi(Re), for the slip `w` of `RelativeVelocity`.
pub fn di_felice_drag(radius: f64, w: &Vec3, n: f64, fluid: &Fluid) -> Vec3 {
    let chi = di_felice_exponent(reynolds(radius, w, fluid));
    single_sphere_drag(radius, w, fluid) * n.powf(-chi)
}

/// The Darcy-consistent drag \[F3]: f = V_p n^2 mu K^-1 (u - v) / (1 - n),
/// u the interstitial velocity and K the cell's tensor, so that on a fixed
/// bed the drag and the pressure force of all particles in a volume sum to
/// the pressure drop across it (the drag follows the tensor's channels).
pub fn darcy_drag(
    radius: f64,
    u_minus_v: &Vec3,
    n: f64,
    k_inv: &InversePermeability,
    fluid: &Fluid,
) -> Vec3 {
    let volume = sphere_volume(radius);
    k_inv.apply(u_minus_v) * (volume * n * n * fluid.viscosity / (1.0 - n))
}

/// The pressure gradient in a cell from Darcy's law \[E1]: grad p = rho g -
/// mu K^-1 q (hydrostatic part included).
pub fn pressure_gradient(q: &Vec3, k_inv: &InversePermeability, fluid: &Fluid) -> Vec3 {
    Vec3::from(fluid.gravity) * fluid.density - k_inv.apply(q) * fluid.viscosity
}

/// The whole fluid force on a particle \[F4]: f = f_drag - V_p grad p, which
/// is f_drag - V_p grad p' - V_p rho g with p' the pressure without its
/// hydrostatic part: the gradient force points downstream and buoyancy up.
/// (The paper's "+ V_p grad p" would push every particle upstream.)
pub fn fluid_force(drag: &Vec3, radius: f64, grad_p: &Vec3) -> Vec3 {
    drag - grad_p * sphere_volume(radius)
}

/// 4/3 pi r^3.
pub fn sphere_volume(radius: f64) -> f64 {
    4.0 / 3.0 * PI * radius.powi(3)
}
