//! Our contact law \[M1]-\[M4] in LAMMPS's `pair_style granular` terms
//! (LAMMPS manual, "pair_style granular", version 29 Sep 2021). Compiled in
//! every build, so the mapping is tested without LAMMPS.
//!
//! | ours | LAMMPS | exact? |
//! |---|---|---|
//! | k_n | `hooke` k_n | yes, for `Stiffness::Direct` |
//! | c_n = 2 beta_n sqrt(m_eff k_n) | `damping tsuji`: eta = alpha(e) sqrt(m_eff k_n) | yes: e is chosen so that alpha(e) = 2 beta_n |
//! | c_n = m_eff gamma_n | `damping mass_velocity` eta_0 = gamma_n | yes |
//! | k_s, c_s | `tangential linear_history` k_t = k_s, x_gammat = c_s / c_n | yes (c_s / c_n is one number per pair) |
//! | Coulomb mu F_n(spring) | mu_s \|F_n(spring + dashpot)\| | differs while the dashpot acts |
//! | k_r = k_s Rbar^2, cap mu_r Rbar F_n | `rolling sds` k_roll = k_s, gamma_roll = 0, mu_roll = mu_r | same law (LAMMPS's R* = Rbar) |
//!
//! The deformability method gives k_n per radius pair; LAMMPS's hooke has one
//! per type pair, so only direct stiffness maps.

use crate::particles::{ContactParams, Damping, Stiffness};

/// LAMMPS's restitution-to-damping fit for `damping tsuji` (Tsuji et al.
/// 1992, as coded in pair_granular.cpp): alpha(e), the coefficient of
/// sqrt(m_eff k_n).
pub fn tsuji_alpha(e: f64) -> f64 {
    const C: [f64; 7] = [1.2728, -4.2783, 11.087, -22.348, 27.467, -18.022, 4.8218];
    C.iter().rev().fold(0.0, |acc, c| acc * e + c)
}

/// The `e` to give `damping tsuji` so that its dashpot is
/// 2 beta sqrt(m_eff k_n): alpha(e) = 2 beta, by bisection (alpha falls
/// monotonically from 1.2728 at e = 0 to 3e-4 at e = 1).
pub fn tsuji_coefficient(beta: f64) -> Result<f64, String> {
    let target = 2.0 * beta;
    let (hi_alpha, lo_alpha) = (tsuji_alpha(0.0), tsuji_alpha(1.0));
    if !(target <= hi_alpha && target >= lo_alpha) {
        return Err(format!(
            "normal damping ratio {beta} is outside what LAMMPS's tsuji damping can express ({:.5} to {:.4})",
            lo_alpha / 2.0,
            hi_alpha / 2.0
        ));
    }
    let (mut a, mut b) = (0.0f64, 1.0f64);
    for _ in 0..200 {
        let m = 0.5 * (a + b);
        if tsuji_alpha(m) > target {
            a = m;
        } else {
            b = m;
        }
        if b - a <= f64::EPSILON {
            break;
        }
    }
    Ok(0.5 * (a + b))
}

/// How LAMMPS damps the normal direction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NormalDamping {
    /// `damping velocity 0`: no dashpot.
    None,
    /// `damping tsuji` with this coefficient (see [`tsuji_coefficient`]).
    Tsuji(f64),
    /// `damping mass_velocity` with this rate [1/s].
    MassVelocity(f64),
    /// `damping velocity` with this dashpot [N s/m].
    Velocity(f64),
}

/// One `pair_coeff` / `fix wall/gran granular` model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GranularModel {
    pub kn: f64,
    pub damping: NormalDamping,
    pub kt: f64,
    pub x_gammat: f64,
    pub friction: f64,
    /// (k_roll, mu_roll) when there is rolling resistance.
    pub rolling: Option<(f64, f64)>,
}

impl GranularModel {
    /// The mapping of the table above; errors say what does not map.
    pub fn from_params(p: &ContactParams) -> Result<GranularModel, String> {
        let Stiffness::Direct { kn, ks } = p.stiffness else {
            return Err("the lammps back end needs direct stiffness (kn, ks): LAMMPS's hooke model has one k_n per type pair, the deformability method one per radius pair".into());
        };
        let (damping, x_gammat) = match p.damping {
            Damping::Ratio { normal, shear } => {
                let d = if normal == 0.0 {
                    NormalDamping::None
                } else {
                    NormalDamping::Tsuji(tsuji_coefficient(normal)?)
                };
                // c_s / c_n = (beta_s sqrt(k_s)) / (beta_n sqrt(k_n)).
                (d, ratio(shear * ks.sqrt(), normal * kn.sqrt())?)
            }
            Damping::Rate { normal, shear } => {
                let d = if normal == 0.0 {
                    NormalDamping::None
                } else {
                    NormalDamping::MassVelocity(normal)
                };
                (d, ratio(shear, normal)?)
            }
        };
        Ok(GranularModel {
            kn,
            damping,
            kt: ks,
            x_gammat,
            friction: p.friction,
            rolling: (p.rolling > 0.0).then_some((ks, p.rolling)),
        })
    }

    /// The model of a wall contact of a particle of mass `mass`. LAMMPS's
    /// `fix wall/gran` converts a tsuji coefficient again at every `run`
    /// (fix_wall_gran.cpp, FixWallGran::init, 29 Sep 2021), so a damping
    /// ratio becomes the dashpot itself, c_n = 2 beta_n sqrt(m k_n) (m_eff = m
    /// for a wall): exact for particles of this mass, for any beta_n < 1.
    pub fn for_wall(p: &ContactParams, mass: f64) -> Result<GranularModel, String> {
        let Damping::Ratio { normal, shear } = p.damping else {
            return GranularModel::from_params(p);
        };
        // The undamped model (tsuji's range of beta does not apply), then
        // the dashpots of this mass.
        let undamped = ContactParams {
            damping: Damping::Ratio {
                normal: 0.0,
                shear: 0.0,
            },
            ..*p
        };
        let mut g = GranularModel::from_params(&undamped)?;
        if normal > 0.0 {
            g.damping = NormalDamping::Velocity(2.0 * normal * (mass * g.kn).sqrt());
        }
        g.x_gammat = ratio(shear * g.kt.sqrt(), normal * g.kn.sqrt())?;
        Ok(g)
    }

    /// Whether a wall contact's dashpot depends on the particle's mass
    /// beyond what LAMMPS's wall damping models express (see `for_wall`).
    pub fn wall_needs_mass(p: &ContactParams) -> bool {
        matches!(p.damping, Damping::Ratio { normal, .. } if normal > 0.0)
    }

    /// The model keywords of `pair_coeff i j ...` and `fix wall/gran granular ...`.
    pub fn keywords(&self) -> String {
        let (eta, style) = match self.damping {
            NormalDamping::None => (0.0, "velocity"),
            NormalDamping::Tsuji(e) => (e, "tsuji"),
            NormalDamping::MassVelocity(g) => (g, "mass_velocity"),
            NormalDamping::Velocity(c) => (c, "velocity"),
        };
        let mut s = format!(
            "hooke {:e} {:e} damping {style} tangential linear_history {:e} {:e} {:e}",
            self.kn, eta, self.kt, self.x_gammat, self.friction
        );
        if let Some((k, mu)) = self.rolling {
            s += &format!(" rolling sds {k:e} 0.0 {mu:e}");
        }
        s
    }
}

/// c_s / c_n: a shear dashpot needs a normal one in LAMMPS (x_gammat scales it).
fn ratio(shear: f64, normal: f64) -> Result<f64, String> {
    if shear == 0.0 {
        Ok(0.0)
    } else if normal == 0.0 {
        Err("a shear dashpot without a normal one cannot be given to LAMMPS (its tangential damping is x_gammat times the normal)".into())
    } else {
        Ok(shear / normal)
    }
}
