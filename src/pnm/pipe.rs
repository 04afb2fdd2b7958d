//! Pore pipes between neighbouring pores (Cao et al. 2024, section 2.2, after
//! Gao 2012 and Acharya et al. 2004), with the corrections listed in
//! docs/theory.md under \[N2]-\[N6].
//!
//! With d the distance between the pore centres and r_i, r_j their radii:
//! type A (separate pores, d >= r_i + r_j): a BACON bond;
//! type B (intersecting, |r_i - r_j| <= d < r_i + r_j): a short cylinder;
//! type C (one pore inside the other, d < |r_i - r_j|): no pipe, the pores
//! are merged (see `network`).

/// Pipe classification \[N2].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PipeKind {
    A,
    B,
    C,
}

/// Parameters of the BACON bond \[N3].
#[derive(Debug, Clone, Copy, serde::Serialize, serde::Deserialize)]
pub struct BaconParams {
    /// Angle at which the bond meets a pore sphere (radians). The paper writes
    /// zeta/2 with "coordination number" zeta = 4, which is only an angle when
    /// read as pi/zeta: default pi/4.
    pub beta: f64,
    /// Curvature exponent for unequal pores; the paper requires n > 0 there
    /// and n = 0 for equal pores but never gives a value. Default 1.
    pub n: f64,
}

impl Default for BaconParams {
    fn default() -> Self {
        BaconParams {
            beta: std::f64::consts::FRAC_PI_4,
            n: 1.0,
        }
    }
}

/// Relative tolerance under which two pore radii count as equal (n = 0).
pub const EQUAL_RADII_TOL: f64 = 1e-9;

/// Classifies the pair of pores \[N2].
pub fn classify(d: f64, ri: f64, rj: f64) -> PipeKind {
    if d >= ri + rj {
        PipeKind::A
    } else if d >= (ri - rj).abs() {
        PipeKind::B
    } else {
        PipeKind::C
    }
}

/// Geometry of one pipe, in units of length along the line from pore i to j.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PipeGeometry {
    /// Volume (3D) or area (2D) of the pipe.
    pub volume: f64,
    /// Distance from the centre of pore i to the throat (A) or centroid (B).
    pub offset: f64,
    /// Radius (3D) or half-width (2D) at the throat (A) or of the cylinder (B).
    pub throat_radius: f64,
    /// True when the BACON throat fell outside [xi_F, xi_G] and was moved to
    /// the nearer end (reported, never silent).
    pub throat_clamped: bool,
}

/// The BACON end factor T (paper Eq. 4): r(xi_F) = Rbar sin(beta) at
/// xi_F = Rbar cos(beta), for r(xi) = T (1 - xi)^n \[N3].
pub fn bacon_t(rbar: f64, beta: f64, n: f64) -> f64 {
    rbar * beta.sin() / (1.0 - rbar * beta.cos()).powf(n)
}

/// Throat position xi_E \[N4]: where T_i (1 - xi)^n = T_j xi^n, i.e.
/// xi_E = T_i^(1/n) / (T_i^(1/n) + T_j^(1/n)); for n = 0 (paper Eq. 7b)
/// xi_E = Rbar_i / (Rbar_i + Rbar_j). xi is measured from pore i towards j.
pub fn bacon_throat(ti: f64, tj: f64, rbar_i: f64, rbar_j: f64, n: f64) -> f64 {
    if n == 0.0 {
        rbar_i / (rbar_i + rbar_j)
    } else {
        let (a, b) = (ti.powf(1.0 / n), tj.powf(1.0 / n));
        a / (a + b)
    }
}

/// The BACON profile of a type A pipe in units of d: r(xi) = T_i (1-xi)^n on
/// [xi_F, xi_E], T_j xi^n on [xi_E, xi_G] [N3], [N4].
struct BaconShape {
    n: f64,
    ti: f64,
    tj: f64,
    xf: f64,
    xg: f64,
    xe: f64,
    clamped: bool,
}

fn bacon_shape(d: f64, ri: f64, rj: f64, p: &BaconParams) -> BaconShape {
    let n = if (ri - rj).abs() <= EQUAL_RADII_TOL * ri.max(rj) {
        0.0
    } else {
        p.n
    };
    let (bi, bj) = (ri / d, rj / d);
    let (ti, tj) = (bacon_t(bi, p.beta, n), bacon_t(bj, p.beta, n));
    let xf = bi * p.beta.cos();
    let xg = 1.0 - bj * p.beta.cos();
    let xe0 = bacon_throat(ti, tj, bi, bj, n);
    let xe = xe0.clamp(xf, xg);
    BaconShape {
        n,
        ti,
        tj,
        xf,
        xg,
        xe,
        clamped: xe != xe0,
    }
}

/// Type A pipe: a BACON bond between separate pores, in dimension `dim` \[N3]-\[N5].
///
/// Volume (paper Eq. 6, alpha_x = pi, integrated in closed form):
/// V_BL = pi d^3 T_i^2 [(1-xi_F)^(2n+1) - (1-xi_E)^(2n+1)] / (2n+1),
/// V_BR = pi d^3 T_j^2 [xi_G^(2n+1) - xi_E^(2n+1)] / (2n+1), xi_G = 1 - Rbar_j cos(beta).
/// In 2D the bond is a planar channel of half-width r(xi): area
/// 2 d^2 T [(...)^(n+1) - (...)^(n+1)] / (n+1).
pub fn bacon(dim: usize, d: f64, ri: f64, rj: f64, p: &BaconParams) -> PipeGeometry {
    let BaconShape {
        n,
        ti,
        tj,
        xf,
        xg,
        xe,
        clamped,
    } = bacon_shape(d, ri, rj, p);
    let m = if dim == 3 { 2.0 * n + 1.0 } else { n + 1.0 };
    let (ci, cj) = if dim == 3 {
        (
            std::f64::consts::PI * d.powi(3) * ti * ti,
            std::f64::consts::PI * d.powi(3) * tj * tj,
        )
    } else {
        (2.0 * d * d * ti, 2.0 * d * d * tj)
    };
    let vl = ci * ((1.0 - xf).powf(m) - (1.0 - xe).powf(m)) / m;
    let vr = cj * (xg.powf(m) - xe.powf(m)) / m;
    PipeGeometry {
        volume: vl + vr,
        offset: xe * d,
        throat_radius: d * ti * (1.0 - xe).powf(n),
        throat_clamped: clamped,
    }
}

/// The hydraulic factor of a Delaunay facet (the throat between the two
/// simplices that share it) for the pores centred at `pi` and `pj` on either
/// side, at viscosity 1: the conductance of the pipe through it is
/// factor / |pj - pi| \[N11].
///
/// 3D: alpha A R_h^2 (Chareyre et al. 2012, the conductance of YADE's PFV)
/// with A the facet's void area (the triangle of the three centres less the
/// circular sectors the balls cut from it), R_h the hydraulic radius of the
/// region between the two pores, the fluid volume over the solid surface in
/// the two pyramids with the facet as base and a pore centre as apex (each
/// ball takes the sector of its vertex's solid angle), and alpha = 1/2, so
/// that a circular tube (R_h = r/2) gives Hagen-Poiseuille's pi r^4 / 8.
/// 2D: the same with the gap w between the two disks as A, R_h over the two
/// triangles (the edge and a pore centre) and alpha = 1/3, so that a slit of
/// width w (R_h = w/2) gives plane Poiseuille flow, w^3 / 12 per unit depth.
pub fn facet_hydraulic_factor<const D: usize>(
    x: &[nalgebra::SVector<f64, D>],
    r: &[f64],
    pi: &nalgebra::SVector<f64, D>,
    pj: &nalgebra::SVector<f64, D>,
) -> f64 {
    if D == 2 {
        // The gap w between the two disks, and R_h over the two triangles
        // (edge, pore centre): fluid area over the arcs of the disks.
        let w = ((x[1] - x[0]).norm() - r[0] - r[1]).max(0.0);
        if w == 0.0 {
            return 0.0;
        }
        let (mut fluid, mut arcs) = (0.0, 0.0);
        for apex in [pi, pj] {
            let (e, a) = (x[1] - x[0], apex - x[0]);
            fluid += 0.5 * (e[0] * a[1] - e[1] * a[0]).abs();
            for (k, o) in [(0, 1), (1, 0)] {
                let (u, v) = (x[o] - x[k], apex - x[k]);
                let angle = (u.dot(&v) / (u.norm() * v.norm())).clamp(-1.0, 1.0).acos();
                fluid -= 0.5 * angle * r[k] * r[k];
                arcs += angle * r[k];
            }
        }
        let rh = if arcs > 0.0 && fluid > 0.0 {
            fluid / arcs
        } else {
            0.5 * w
        };
        return w * rh * rh / 3.0;
    }
    let v3 = |v: &nalgebra::SVector<f64, D>| nalgebra::Vector3::new(v[0], v[1], v[2]);
    let xs = [v3(&x[0]), v3(&x[1]), v3(&x[2])];
    let mut sectors = 0.0;
    for k in 0..3 {
        let (u, v) = (xs[(k + 1) % 3] - xs[k], xs[(k + 2) % 3] - xs[k]);
        let angle = (u.dot(&v) / (u.norm() * v.norm())).clamp(-1.0, 1.0).acos();
        sectors += 0.5 * angle * r[k] * r[k];
    }
    let normal = (xs[1] - xs[0]).cross(&(xs[2] - xs[0]));
    let void = (0.5 * normal.norm() - sectors).max(0.0);
    if void == 0.0 {
        return 0.0;
    }
    // Fluid volume and solid surface in the two pyramids.
    let (mut fluid, mut surface) = (0.0, 0.0);
    for apex in [v3(pi), v3(pj)] {
        fluid += (apex - xs[0]).dot(&normal).abs() / 6.0;
        for k in 0..3 {
            let (u, v, w) = (
                xs[(k + 1) % 3] - xs[k],
                xs[(k + 2) % 3] - xs[k],
                apex - xs[k],
            );
            let omega = solid_angle(&u, &v, &w);
            fluid -= omega * r[k].powi(3) / 3.0;
            surface += omega * r[k] * r[k];
        }
    }
    let rh = if surface > 0.0 && fluid > 0.0 {
        fluid / surface
    } else {
        // No solid in the region (three wall contact points) or no volume
        // (both pores on the facet): the facet's own tube radius.
        0.5 * (void / std::f64::consts::PI).sqrt()
    };
    0.5 * void * rh * rh
}

/// Solid angle of the trihedral corner spanned by u, v, w (Van Oosterom and
/// Strackee 1983).
fn solid_angle(
    u: &nalgebra::Vector3<f64>,
    v: &nalgebra::Vector3<f64>,
    w: &nalgebra::Vector3<f64>,
) -> f64 {
    let (a, b, c) = (u.norm(), v.norm(), w.norm());
    let num = u.dot(&v.cross(w)).abs();
    let den = a * b * c + u.dot(v) * c + u.dot(w) * b + v.dot(w) * a;
    2.0 * num.atan2(den)
}

/// Type B pipe: a cylinder through the intersection of two pores \[N6].
/// Radius from Heron's formula on the triangle (r_i, r_j, d) (paper Eq. 8),
/// length r_min / 10, volume pi r_ij^2 r_min / 10 (3D; the paper's Eq. 9 has
/// r_j) or 2 r_ij r_min / 10 (2D). Centroid on the intersection plane, at the
/// signed distance (d^2 + r_i^2 - r_j^2) / (2d) from pore i, which equals the
/// paper's sqrt(r_i^2 - r_ij^2) (Eq. 10) when the plane lies towards j.
pub fn cylinder(dim: usize, d: f64, ri: f64, rj: f64) -> PipeGeometry {
    let s = 0.5 * (ri + rj + d);
    let heron = (s * (s - ri) * (s - rj) * (s - d)).max(0.0);
    let rij = 2.0 * heron.sqrt() / d;
    let len = ri.min(rj) / 10.0;
    let volume = if dim == 3 {
        std::f64::consts::PI * rij * rij * len
    } else {
        2.0 * rij * len
    };
    PipeGeometry {
        volume,
        offset: (d * d + ri * ri - rj * rj) / (2.0 * d),
        throat_radius: rij,
        throat_clamped: false,
    }
}
