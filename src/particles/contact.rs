//! Contact law: PFC's "rolling resistance linear" model (Itasca, PFC 6 manual,
//! "Rolling Resistance Linear Model"; the linear model with dashpots, Cundall &
//! Strack 1979) \[M1]-\[M4]:
//! - normal: linear spring k_n on the overlap, no tension in the spring;
//!   a viscous dashpot c_n on the normal relative velocity (full dashpot);
//! - shear: incremental linear spring k_s, rotated with the contact plane,
//!   Coulomb limit mu F_n(spring); a dashpot c_s while not sliding;
//! - rolling: incremental moment with k_r = k_s Rbar^2 (1/Rbar = 1/R1 + 1/R2,
//!   Rbar = R for a wall), capped at mu_r Rbar F_n(spring).
//!
//! Stiffness is given directly or by PFC's deformability method:
//! k_n = A E* / L, A = pi min(R1, R2)^2, L = R1 + R2 (ball-wall L = R),
//! k_s = k_n / kappa*. Dashpots from critical-damping ratios,
//! c = 2 beta sqrt(m_eff k), or as a rate, c = m_eff gamma (LAMMPS
//! gran/hooke/history).

use super::vec3::*;

/// Contact stiffness.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Stiffness {
    /// k_n and k_s [N/m] given directly.
    Direct { kn: f64, ks: f64 },
    /// Deformability method: effective modulus E* \[Pa] and kappa* = k_n/k_s.
    Deformability { emod: f64, kratio: f64 },
}

/// Dashpots.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Damping {
    /// Critical damping ratios: c = 2 beta sqrt(m_eff k).
    Ratio { normal: f64, shear: f64 },
    /// Damping rates [1/s]: c = m_eff gamma.
    Rate { normal: f64, shear: f64 },
}

/// Parameters of one material pair (particle-particle or particle-wall).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ContactParams {
    pub stiffness: Stiffness,
    pub damping: Damping,
    /// Friction coefficient.
    pub friction: f64,
    /// Rolling resistance coefficient mu_r (0: none).
    pub rolling: f64,
}

impl ContactParams {
    /// Checks that every parameter is finite and physical.
    pub fn validate(&self) -> Result<(), String> {
        let ((na, a), (nb, b)) = match self.stiffness {
            Stiffness::Direct { kn, ks } => (("kn", kn), ("ks", ks)),
            Stiffness::Deformability { emod, kratio } => (("emod", emod), ("kratio", kratio)),
        };
        for (name, v) in [(na, a), (nb, b)] {
            if !(v > 0.0 && v.is_finite()) {
                return Err(format!("stiffness {name} = {v} must be a positive number"));
            }
        }
        let (kind, dn, ds) = match self.damping {
            Damping::Ratio { normal, shear } => ("ratio", normal, shear),
            Damping::Rate { normal, shear } => ("rate", normal, shear),
        };
        for (side, v) in [("normal", dn), ("shear", ds)] {
            if !(v >= 0.0 && v.is_finite()) {
                return Err(format!(
                    "{side} damping {kind} {v} must be a non-negative number"
                ));
            }
        }
        if let Damping::Ratio { normal, .. } = self.damping {
            if normal >= 1.0 {
                return Err(format!("normal damping ratio {normal} must be < 1"));
            }
        }
        if !(self.friction >= 0.0
            && self.rolling >= 0.0
            && self.friction.is_finite()
            && self.rolling.is_finite())
        {
            return Err(format!(
                "friction {} and rolling {} must be >= 0",
                self.friction, self.rolling
            ));
        }
        Ok(())
    }

    /// Coefficients of one contact \[M1]-\[M4]: radii r1, r2 (r2 = None for a
    /// wall) and masses m1, m2 (None for a wall).
    pub fn coefficients(&self, r1: f64, r2: Option<f64>, m1: f64, m2: Option<f64>) -> Coefficients {
        let (kn, ks) = match self.stiffness {
            Stiffness::Direct { kn, ks } => (kn, ks),
            Stiffness::Deformability { emod, kratio } => {
                let rmin = r2.map_or(r1, |r| r.min(r1));
                let l = r1 + r2.unwrap_or(0.0);
                let kn = std::f64::consts::PI * rmin * rmin * emod / l;
                (kn, kn / kratio)
            }
        };
        let meff = m2.map_or(m1, |m| m1 * m / (m1 + m));
        let (cn, cs) = match self.damping {
            Damping::Ratio { normal, shear } => (
                2.0 * normal * (meff * kn).sqrt(),
                2.0 * shear * (meff * ks).sqrt(),
            ),
            Damping::Rate { normal, shear } => (meff * normal, meff * shear),
        };
        let rbar = r2.map_or(r1, |r| r1 * r / (r1 + r));
        Coefficients {
            kn,
            ks,
            cn,
            cs,
            friction: self.friction,
            kr: ks * rbar * rbar,
            roll_limit: self.rolling * rbar,
        }
    }
}

/// Per-contact coefficients, computed when the contact list is built.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Coefficients {
    pub kn: f64,
    pub ks: f64,
    pub cn: f64,
    pub cs: f64,
    pub friction: f64,
    pub kr: f64,
    /// mu_r Rbar: the rolling moment is capped at this times F_n.
    pub roll_limit: f64,
}

/// History of one contact: shear force and rolling moment (on body b).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct History {
    pub shear: V3,
    pub roll: V3,
}

/// Force and torques of one contact between body a and body b.
#[derive(Debug, Clone, Copy, Default)]
pub struct ContactForce {
    /// Force on b (a receives the opposite).
    pub force: V3,
    pub torque_a: V3,
    pub torque_b: V3,
    /// Spring part of the normal force (>= 0), for diagnostics.
    pub normal: f64,
}

/// Kinematics of one contact.
pub struct Kinematics {
    /// Overlap (> 0 in contact).
    pub overlap: f64,
    /// Unit normal from a to b.
    pub n: V3,
    /// Lever arms from the centres to the contact point (r - overlap/2; a wall has 0).
    pub arm_a: f64,
    pub arm_b: f64,
    pub va: V3,
    pub vb: V3,
    pub wa: V3,
    pub wb: V3,
}

/// Evaluates the contact \[M1]-\[M4], updating its history; a separated contact
/// resets its history and exerts nothing.
#[inline]
pub fn evaluate(k: &Kinematics, c: &Coefficients, h: &mut History, dt: f64) -> ContactForce {
    if !(k.overlap > 0.0) {
        *h = History::default();
        return ContactForce::default();
    }
    let n = k.n;
    // Velocity of b relative to a at the contact point.
    let pa = add(k.va, cross(k.wa, scale(n, k.arm_a)));
    let pb = add(k.vb, cross(k.wb, scale(n, -k.arm_b)));
    let vrel = sub(pb, pa);
    let vn = dot(vrel, n);
    let vt = sub(vrel, scale(n, vn));
    // [M1] normal: spring (no tension) + full dashpot.
    let fn_spring = c.kn * k.overlap;
    let fn_total = fn_spring - c.cn * vn;
    // [M2] shear: rotate the stored force into the current tangent plane
    // (keeping its magnitude), increment, Coulomb limit.
    let old = h.shear;
    let mut fs = sub(old, scale(n, dot(old, n)));
    let m_old = norm(old);
    let m_new = norm(fs);
    if m_new > 0.0 {
        fs = scale(fs, m_old / m_new);
    }
    fs = sub(fs, scale(vt, c.ks * dt));
    let limit = c.friction * fn_spring;
    let mag = norm(fs);
    let sliding = mag > limit;
    if sliding {
        fs = if mag > 0.0 {
            scale(fs, limit / mag)
        } else {
            fs
        };
    }
    h.shear = fs;
    let ft = if sliding {
        fs
    } else {
        sub(fs, scale(vt, c.cs))
    };
    let force = add(scale(n, fn_total), ft);
    // Torques of the contact force about each centre.
    let nxf = cross(n, force);
    let mut ta = scale(nxf, -k.arm_a);
    let mut tb = scale(nxf, -k.arm_b);
    // [M3] rolling resistance on the relative rotation in the tangent plane.
    if c.roll_limit > 0.0 {
        let wrel = sub(k.wb, k.wa);
        let wt = sub(wrel, scale(n, dot(wrel, n)));
        let old = h.roll;
        let mut mr = sub(old, scale(n, dot(old, n)));
        mr = sub(mr, scale(wt, c.kr * dt));
        let lim = c.roll_limit * fn_spring;
        let mm = norm(mr);
        if mm > lim && mm > 0.0 {
            mr = scale(mr, lim / mm);
        }
        h.roll = mr;
        tb = add(tb, mr);
        ta = sub(ta, mr);
    }
    ContactForce {
        force,
        torque_a: ta,
        torque_b: tb,
        normal: fn_spring,
    }
}
