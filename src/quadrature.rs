//! Quadrature on cells and faces through their simplex decompositions
//! (`Mesh::cell_simplices`, `Mesh::face_simplices`), so that every cell kind,
//! including non-planar faces, is integrated over exactly the geometry the
//! discretization uses.
//!
//! Rules (Stroud; see docs/theory.md, [Q1]-[Q3]):
//! - segment: 2-point Gauss, degree 3;
//! - triangle: 6-point Strang-Fix/Dunavant, degree 4;
//! - tetrahedron: 11-point Keast, degree 4.

use crate::mesh::{simplex_signed_volume, Mesh};
use crate::tensor::Vec3;

const TRI_RULE: [(f64, f64, f64); 6] = [
    (
        0.445_948_490_915_965,
        0.445_948_490_915_965,
        0.223_381_589_678_011,
    ),
    (
        0.445_948_490_915_965,
        0.108_103_018_168_070,
        0.223_381_589_678_011,
    ),
    (
        0.108_103_018_168_070,
        0.445_948_490_915_965,
        0.223_381_589_678_011,
    ),
    (
        0.091_576_213_509_771,
        0.091_576_213_509_771,
        0.109_951_743_655_322,
    ),
    (
        0.091_576_213_509_771,
        0.816_847_572_980_459,
        0.109_951_743_655_322,
    ),
    (
        0.816_847_572_980_459,
        0.091_576_213_509_771,
        0.109_951_743_655_322,
    ),
];

/// Keast 11-point rule for tetrahedra (barycentric a, b, c; weight relative to the volume).
fn tet_rule() -> Vec<([f64; 4], f64)> {
    let mut r = vec![([0.25; 4], -0.013_155_555_555_555_6 * 6.0)];
    let (a, b) = (0.071_428_571_428_571_4, 0.785_714_285_714_286);
    for i in 0..4 {
        let mut l = [a; 4];
        l[i] = b;
        r.push((l, 0.007_622_222_222_222_2 * 6.0));
    }
    let (a, b) = (0.399_403_576_166_799, 0.100_596_423_833_201);
    for (i, j) in [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)] {
        let mut l = [a; 4];
        l[i] = b;
        l[j] = b;
        r.push((l, 0.024_888_888_888_888_9 * 6.0));
    }
    r
}

/// Integral of `f` over cell `c`.
pub fn integrate_cell(mesh: &Mesh, c: usize, f: impl Fn(&Vec3) -> f64) -> f64 {
    let dim = mesh.dim();
    let tet = if dim == 3 { tet_rule() } else { Vec::new() };
    let mut sum = 0.0;
    for s in mesh.cell_simplices(c) {
        let v = simplex_signed_volume(dim, &s);
        if dim == 2 {
            for &(a, b, w) in &TRI_RULE {
                let x = s[0] * (1.0 - a - b) + s[1] * a + s[2] * b;
                sum += v * w * f(&x);
            }
        } else {
            for (l, w) in &tet {
                let x = s[0] * l[0] + s[1] * l[1] + s[2] * l[2] + s[3] * l[3];
                sum += v * w * f(&x);
            }
        }
    }
    sum
}

/// Integral over face `fid` of `u . n` (n the face's oriented normal on each
/// fan triangle): the exact flux of a vector field through the discrete face.
pub fn face_flux(mesh: &Mesh, fid: usize, u: impl Fn(&Vec3) -> Vec3) -> f64 {
    let mut sum = 0.0;
    if mesh.dim() == 2 {
        let [a, b, _] = mesh.face_simplices(fid)[0];
        let n = mesh.face_normal(fid) * mesh.face_area(fid);
        let g = 0.5 / 3f64.sqrt();
        for t in [0.5 - g, 0.5 + g] {
            sum += 0.5 * u(&(a + (b - a) * t)).dot(&n);
        }
        return sum;
    }
    for [a, b, c] in mesh.face_simplices(fid) {
        let av = (b - a).cross(&(c - a)) * 0.5;
        for &(p, q, w) in &TRI_RULE {
            let x = a * (1.0 - p - q) + b * p + c * q;
            sum += w * u(&x).dot(&av);
        }
    }
    sum
}

/// Mean of `f` over face `fid`.
pub fn face_mean(mesh: &Mesh, fid: usize, f: impl Fn(&Vec3) -> f64) -> f64 {
    let mut sum = 0.0;
    let mut area = 0.0;
    if mesh.dim() == 2 {
        let [a, b, _] = mesh.face_simplices(fid)[0];
        let g = 0.5 / 3f64.sqrt();
        return 0.5 * (f(&(a + (b - a) * (0.5 - g))) + f(&(a + (b - a) * (0.5 + g))));
    }
    for [a, b, c] in mesh.face_simplices(fid) {
        let ar = (b - a).cross(&(c - a)).norm() * 0.5;
        area += ar;
        for &(p, q, w) in &TRI_RULE {
            sum += ar * w * f(&(a * (1.0 - p - q) + b * p + c * q));
        }
    }
    sum / area
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::generate::{structured, Distortion, Filling};

    #[test]
    fn rules_integrate_quartics_exactly() {
        let m = structured(
            &[2, 2, 2],
            &[0.0; 3],
            &[1.0; 3],
            Filling::Simplices,
            Distortion::None,
        )
        .unwrap();
        let total: f64 = (0..m.n_cells())
            .map(|c| integrate_cell(&m, c, |x| x.x.powi(4) + x.y * x.y * x.z))
            .sum();
        assert!((total - (0.2 + 1.0 / 6.0)).abs() < 1e-13, "{total}");
        let m2 = structured(
            &[3, 2],
            &[0.0; 2],
            &[1.0; 2],
            Filling::Boxes,
            Distortion::None,
        )
        .unwrap();
        let total: f64 = (0..m2.n_cells())
            .map(|c| integrate_cell(&m2, c, |x| x.x.powi(4) * x.y))
            .sum();
        assert!((total - 0.1).abs() < 1e-13, "{total}");
    }
}
