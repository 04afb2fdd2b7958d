//! Static walls: planes (optionally bounded), the inside of a cylinder and a
//! perforated plate. Each reports, for a sphere, the signed gap to the wall
//! and the unit normal pointing from the wall towards the sphere centre.

use super::vec3::*;

/// A wall. Normals point into the region where particles live.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Wall {
    /// The plane through `point` with unit `normal`; with `half_extent`, only
    /// the rectangle `|(x - point) . e_k| <= half_extent[k]` in the two in-plane
    /// axes of [`plane_axes`].
    Plane {
        point: V3,
        normal: V3,
        half_extent: Option<[f64; 2]>,
    },
    /// The inside of the cylinder with axis through `point` along unit `axis`,
    /// radius `radius`, between axial coordinates `z_range` (relative to point).
    Cylinder {
        point: V3,
        axis: V3,
        radius: f64,
        z_range: [f64; 2],
    },
    /// A plane at height `z` facing +z with circular holes of radius
    /// `hole_radius` on a square grid of spacing `pitch` centred at the origin
    /// of x and y (a plate of zero thickness). A particle meets the plate
    /// surface where its centre is over solid plate and the hole's rim where
    /// it is over a hole: one smaller than the hole passes, a larger one
    /// rests on the rim \[M9].
    PerforatedPlate {
        z: f64,
        hole_radius: f64,
        pitch: f64,
    },
}

impl Wall {
    /// Axis-aligned box [lo, hi] as six planes facing inwards; `open_top`
    /// leaves out the plane at z = hi.
    pub fn boxed(lo: V3, hi: V3, open_top: bool) -> Vec<Wall> {
        let mut w = Vec::new();
        for k in 0..3 {
            let mut n = [0.0; 3];
            n[k] = 1.0;
            w.push(Wall::Plane {
                point: lo,
                normal: n,
                half_extent: None,
            });
            if k == 2 && open_top {
                continue;
            }
            n[k] = -1.0;
            w.push(Wall::Plane {
                point: hi,
                normal: n,
                half_extent: None,
            });
        }
        w
    }

    /// Checks the geometry; the message names what is wrong.
    pub fn validate(&self) -> Result<(), String> {
        let unit = |v: V3| (norm(v) - 1.0).abs() < 1e-9;
        match self {
            Wall::Plane { normal, .. } if !unit(*normal) => {
                Err(format!("plane normal {normal:?} is not a unit vector"))
            }
            Wall::Cylinder { axis, radius, .. } if !unit(*axis) || !(*radius > 0.0) => Err(
                format!("cylinder axis {axis:?} must be a unit vector and radius {radius} > 0"),
            ),
            Wall::PerforatedPlate {
                hole_radius, pitch, ..
            } if !(*hole_radius > 0.0 && 2.0 * hole_radius < *pitch) => Err(format!(
                "perforated plate: holes of radius {hole_radius} must fit the pitch {pitch}"
            )),
            _ => Ok(()),
        }
    }

    /// (distance from the wall to the centre, unit normal towards the centre)
    /// for a sphere of radius `r` at `x`; None when the wall cannot touch it
    /// (outside a bounded plane, over a hole it fits through).
    #[inline]
    pub fn gap(&self, x: V3, _r: f64) -> Option<(f64, V3)> {
        match self {
            Wall::Plane {
                point,
                normal,
                half_extent,
            } => {
                let d = sub(x, *point);
                if let Some(h) = half_extent {
                    let (e1, e2) = plane_axes(*normal);
                    if dot(d, e1).abs() > h[0] || dot(d, e2).abs() > h[1] {
                        return None;
                    }
                }
                Some((dot(d, *normal), *normal))
            }
            Wall::Cylinder {
                point,
                axis,
                radius,
                z_range,
            } => {
                let d = sub(x, *point);
                let z = dot(d, *axis);
                if z < z_range[0] || z > z_range[1] {
                    return None;
                }
                let radial = sub(d, scale(*axis, z));
                let rho = norm(radial);
                if rho == 0.0 {
                    return Some((*radius, [1.0, 0.0, 0.0]));
                }
                // Normal from the wall inwards: towards the axis.
                Some((radius - rho, scale(radial, -1.0 / rho)))
            }
            Wall::PerforatedPlate {
                z,
                hole_radius,
                pitch,
            } => {
                let fx = x[0] - pitch * (x[0] / pitch).round();
                let fy = x[1] - pitch * (x[1] / pitch).round();
                let above = x[2] - z;
                // A particle whose centre is below the plate has gone through.
                if above <= 0.0 {
                    return None;
                }
                let rho = fx.hypot(fy);
                if rho >= *hole_radius {
                    // Over solid plate: straight down to it.
                    return Some((above, [0.0, 0.0, 1.0]));
                }
                // Over a hole the nearest point of the plate is on the hole's
                // rim, so the distance is continuous where the centre crosses
                // the rim (a particle in a hole that drifts sideways meets
                // the edge, not a sudden plane): a fine passes, a coarse
                // particle sinks in until it rests on the rim.
                let (ex, ey) = if rho > 0.0 {
                    (fx / rho, fy / rho)
                } else {
                    (1.0, 0.0)
                };
                let inward = hole_radius - rho;
                let d = inward.hypot(above);
                Some((d, [-ex * inward / d, -ey * inward / d, above / d]))
            }
        }
    }
}

/// The in-plane axes (e_1, e_2) of a bounded plane with unit normal n, along
/// which its `half_extent` is measured: e_1 = normalize(n x a) with a = x
/// when n is near z and a = z otherwise, e_2 = n x e_1.
pub fn plane_axes(normal: V3) -> (V3, V3) {
    let reference = if normal[2].abs() > 0.9 {
        [1.0, 0.0, 0.0]
    } else {
        [0.0, 0.0, 1.0]
    };
    let e1 = cross(normal, reference);
    let e1 = scale(e1, 1.0 / norm(e1));
    (e1, cross(normal, e1))
}
