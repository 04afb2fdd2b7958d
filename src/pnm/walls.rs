//! Walls of a specimen as the pore network sees them \[N10]: they bound the
//! pores next to them (a pore ball may not cross a wall, a pore centre on the
//! solid side is dropped), and they give the network its particle-wall
//! contact points (Cao et al. 2024, section 4.1: the network of the
//! suffusion specimen is built on the coarse-particle centres plus the
//! coarse-wall contact points).
//!
//! The pore network does not know the DEM's wall objects (`pnm` and
//! `particles` are independent layers); a scene or the CLI states the walls
//! here in the geometry the pores need: half-spaces and cylinder interiors.

use crate::error::{Error, Result};
use nalgebra::SVector;

/// A wall, with the fluid on one side.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Wall<const D: usize> {
    /// The plane through `point` with unit `normal` pointing into the fluid.
    Plane {
        point: SVector<f64, D>,
        normal: SVector<f64, D>,
    },
    /// The fluid inside a cylinder of `radius` around the line through
    /// `point` along the unit `axis` (3D); in 2D the disk of `radius` around
    /// `point` (the axis is ignored).
    Cylinder {
        point: SVector<f64, D>,
        axis: SVector<f64, D>,
        radius: f64,
    },
}

impl<const D: usize> Wall<D> {
    /// The six (2D: four) faces of the box [lo, hi], normals inward.
    pub fn box_faces(lo: &SVector<f64, D>, hi: &SVector<f64, D>) -> Vec<Wall<D>> {
        let mut out = Vec::with_capacity(2 * D);
        for k in 0..D {
            let e = SVector::<f64, D>::from_fn(|i, _| if i == k { 1.0 } else { 0.0 });
            out.push(Wall::Plane {
                point: *lo,
                normal: e,
            });
            out.push(Wall::Plane {
                point: *hi,
                normal: -e,
            });
        }
        out
    }

    /// Checks finiteness, unit vectors (normalised here) and a positive radius.
    pub fn validated(self, index: usize) -> Result<Wall<D>> {
        let unit = |v: SVector<f64, D>, what: &str| -> Result<SVector<f64, D>> {
            let n = v.norm();
            if !(n > 0.0) || !n.is_finite() {
                return Err(Error::Pnm(format!(
                    "wall {index}: {what} {:?} has no direction",
                    v.as_slice()
                )));
            }
            Ok(v / n)
        };
        let finite = |v: &SVector<f64, D>| v.iter().all(|x| x.is_finite());
        match self {
            Wall::Plane { point, normal } => {
                if !finite(&point) {
                    return Err(Error::Pnm(format!("wall {index}: point is not finite")));
                }
                Ok(Wall::Plane {
                    point,
                    normal: unit(normal, "normal")?,
                })
            }
            Wall::Cylinder {
                point,
                axis,
                radius,
            } => {
                if !finite(&point) || !(radius > 0.0) || !radius.is_finite() {
                    return Err(Error::Pnm(format!(
                        "wall {index}: cylinder point {:?} / radius {radius} invalid",
                        point.as_slice()
                    )));
                }
                let axis = if D == 3 { unit(axis, "axis")? } else { axis };
                Ok(Wall::Cylinder {
                    point,
                    axis,
                    radius,
                })
            }
        }
    }

    /// Signed distance of `x` from the wall, positive on the fluid side.
    pub fn clearance(&self, x: &SVector<f64, D>) -> f64 {
        match self {
            Wall::Plane { point, normal } => normal.dot(&(x - point)),
            Wall::Cylinder { radius, .. } => radius - self.radial(x).norm(),
        }
    }

    /// The point of the wall nearest to `x` (its foot on the wall).
    pub fn foot(&self, x: &SVector<f64, D>) -> SVector<f64, D> {
        match self {
            Wall::Plane { normal, .. } => x - normal * self.clearance(x),
            Wall::Cylinder { radius, .. } => {
                // A centre on the axis touches the wall everywhere; it cannot
                // touch it with a radius below the wall's, so any foot will do.
                let radial = self.radial(x);
                x - radial + radial * (radius / radial.norm().max(f64::MIN_POSITIVE))
            }
        }
    }

    /// The part of x - point across a cylinder's axis (all of it in 2D).
    fn radial(&self, x: &SVector<f64, D>) -> SVector<f64, D> {
        match self {
            Wall::Cylinder { point, axis, .. } => {
                let d = x - point;
                if D == 3 {
                    d - axis * axis.dot(&d)
                } else {
                    d
                }
            }
            Wall::Plane { .. } => SVector::zeros(),
        }
    }
}

/// Walls from numbers (the CLI's options and a scene's keys): the faces of
/// the box [lo, hi] if `box_faces`, planes `[point, normal]` (2D numbers a
/// plane), cylinders `[point, axis, radius]` (3D: 7 numbers; 2D: a circle,
/// centre and radius, 3 numbers). Errors name the wall and the count.
pub fn from_numbers<const D: usize>(
    box_faces: bool,
    lo: &[f64; 3],
    hi: &[f64; 3],
    planes: &[Vec<f64>],
    cylinders: &[Vec<f64>],
) -> Result<Vec<Wall<D>>> {
    let v = |s: &[f64]| SVector::<f64, D>::from_fn(|k, _| s[k]);
    let mut walls = if box_faces {
        Wall::box_faces(&v(lo), &v(hi))
    } else {
        Vec::new()
    };
    for (i, p) in planes.iter().enumerate() {
        if p.len() != 2 * D {
            return Err(Error::Pnm(format!(
                "wall plane {i} needs {} numbers (point and normal), got {}",
                2 * D,
                p.len()
            )));
        }
        walls.push(Wall::Plane {
            point: v(&p[..D]),
            normal: v(&p[D..]),
        });
    }
    for (i, c) in cylinders.iter().enumerate() {
        let want = if D == 3 { 7 } else { 3 };
        if c.len() != want {
            return Err(Error::Pnm(format!(
                "wall cylinder {i} needs {want} numbers ({}), got {}",
                if D == 3 {
                    "point, axis, radius"
                } else {
                    "centre, radius"
                },
                c.len()
            )));
        }
        walls.push(Wall::Cylinder {
            point: v(&c[..D]),
            axis: if D == 3 {
                v(&c[3..6])
            } else {
                SVector::zeros()
            },
            radius: c[want - 1],
        });
    }
    walls
        .into_iter()
        .enumerate()
        .map(|(i, w)| w.validated(i))
        .collect()
}

/// Particle-wall contact points \[N10]: the foot on the wall of every particle
/// whose surface is within `gap * r` of it (or overlaps it), one point per
/// particle and wall. `gap` is relative to the particle's radius so that a
/// settled specimen (contacts with overlaps ~1e-3 r) and a generated one
/// (gaps of round-off) both give their touching particles. Coincident points
/// (a wall given twice) are kept once: the triangulation refuses duplicates.
pub fn contact_points<const D: usize>(
    walls: &[Wall<D>],
    centers: &[SVector<f64, D>],
    radii: &[f64],
    gap: f64,
) -> Vec<SVector<f64, D>> {
    let mut out = Vec::new();
    for w in walls {
        for (c, &r) in centers.iter().zip(radii) {
            let s = w.clearance(c);
            if s > 0.0 && s <= r * (1.0 + gap) {
                out.push(w.foot(c));
            }
        }
    }
    let key = |p: &SVector<f64, D>| -> Vec<u64> { p.iter().map(|v| (v + 0.0).to_bits()).collect() };
    let mut seen = std::collections::HashSet::new();
    out.retain(|p| seen.insert(key(p)));
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn clearance_and_foot_of_a_plane_and_a_cylinder() {
        let p = Wall::Plane {
            point: Vector3::new(0.0, 0.0, 1.0),
            normal: Vector3::new(0.0, 0.0, -2.0),
        }
        .validated(0)
        .unwrap();
        let x = Vector3::new(0.3, 0.4, 0.25);
        assert!((p.clearance(&x) - 0.75).abs() < 1e-15);
        assert!((p.foot(&x) - Vector3::new(0.3, 0.4, 1.0)).norm() < 1e-15);
        let c = Wall::Cylinder {
            point: Vector3::new(1.0, 1.0, 0.0),
            axis: Vector3::new(0.0, 0.0, 3.0),
            radius: 1.0,
        }
        .validated(1)
        .unwrap();
        let y = Vector3::new(1.6, 1.8, 7.0);
        assert!((c.clearance(&y) - 0.0).abs() < 1e-15);
        let z = Vector3::new(1.3, 1.4, 2.0);
        assert!((c.clearance(&z) - 0.5).abs() < 1e-15);
        assert!((c.foot(&z) - Vector3::new(1.6, 1.8, 2.0)).norm() < 1e-15);
        let pts = contact_points(
            &[p, c],
            &[z, Vector3::new(1.0, 1.0, 0.9)],
            &[0.5, 0.1],
            1e-9,
        );
        assert_eq!(pts.len(), 2);
        assert!((pts[0] - Vector3::new(1.0, 1.0, 1.0)).norm() < 1e-15);
        assert!((pts[1] - Vector3::new(1.6, 1.8, 2.0)).norm() < 1e-15);
    }
}
