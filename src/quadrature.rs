//! Quadrature on cells and faces through their simplex decompositions
//! (`Mesh::cell_simplices`, `Mesh::face_simplices`), so that every cell kind,
//! including non-planar faces, is integrated over exactly the geometry the
//! discretization uses.
//!
//! Rules (Stroud; see docs/theory.md, [Q1]-[Q3]):
//! - segment: 2-point Gauss, degree 3;
//! - triangle: 6-point Strang-Fix/Dunavant, degree 4;
//! - tetrahedron: 11-point Keast, degree 4;
//! - degree-2 variants (3-point triangle, 4-point tetrahedron) for smooth
//!   integrands where the degree-4 cost is not needed ([Q4]).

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

/// Keast 11-point rule for tetrahedra (barycentric coordinates; weight
/// relative to the volume).
const TET_RULE: [([f64; 4], f64); 11] = {
    let mut r = [([0.25; 4], -0.013_155_555_555_555_6 * 6.0); 11];
    let (a, b) = (0.071_428_571_428_571_4, 0.785_714_285_714_286);
    let mut i = 0;
    while i < 4 {
        let mut l = [a; 4];
        l[i] = b;
        r[1 + i] = (l, 0.007_622_222_222_222_2 * 6.0);
        i += 1;
    }
    let (a, b) = (0.399_403_576_166_799, 0.100_596_423_833_201);
    let pairs = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)];
    let mut k = 0;
    while k < 6 {
        let mut l = [a; 4];
        l[pairs[k].0] = b;
        l[pairs[k].1] = b;
        r[5 + k] = (l, 0.024_888_888_888_888_9 * 6.0);
        k += 1;
    }
    r
};

/// Triangle point: barycentric (a, b) of vertices 1 and 2, weight.
type TriPoint = (f64, f64, f64);
/// Tetrahedron point: barycentric coordinates, weight.
type TetPoint = ([f64; 4], f64);

/// 3-point degree-2 rule for triangles (Strang & Fix), (a, b, weight).
const TRI_RULE_2: [(f64, f64, f64); 3] = [
    (1.0 / 6.0, 1.0 / 6.0, 1.0 / 3.0),
    (2.0 / 3.0, 1.0 / 6.0, 1.0 / 3.0),
    (1.0 / 6.0, 2.0 / 3.0, 1.0 / 3.0),
];

/// 4-point degree-2 rule for tetrahedra (Stroud T3:2-1): barycentric
/// coordinates (b, a, a, a) and permutations, a = (5 - sqrt 5)/20, equal weights.
const TET_RULE_2: [([f64; 4], f64); 4] = {
    let a = 0.138_196_601_125_010_5;
    let b = 0.585_410_196_624_968_5;
    [
        ([b, a, a, a], 0.25),
        ([a, b, a, a], 0.25),
        ([a, a, b, a], 0.25),
        ([a, a, a, b], 0.25),
    ]
};

/// Degree of a cell rule on each simplex of the cell's decomposition.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Degree {
    /// Exact for quadratics (3 / 4 points per triangle / tetrahedron).
    Two,
    /// Exact for quartics (6 / 11 points).
    Four,
}

/// Integral of `f` over cell `c` (degree 4 on each simplex).
pub fn integrate_cell(mesh: &Mesh, c: usize, f: impl Fn(&Vec3) -> f64) -> f64 {
    integrate_cell_with(mesh, c, Degree::Four, f)
}

/// Integral of `f` over cell `c` with rules of `degree` on each simplex.
pub fn integrate_cell_with(mesh: &Mesh, c: usize, degree: Degree, f: impl Fn(&Vec3) -> f64) -> f64 {
    let dim = mesh.dim();
    let (tri, tet): (&[TriPoint], &[TetPoint]) = match degree {
        Degree::Two => (&TRI_RULE_2, &TET_RULE_2),
        Degree::Four => (&TRI_RULE, &TET_RULE),
    };
    let mut sum = 0.0;
    mesh.for_each_cell_simplex(c, |s| {
        let v = simplex_signed_volume(dim, s);
        if dim == 2 {
            for &(a, b, w) in tri {
                let x = s[0] * (1.0 - a - b) + s[1] * a + s[2] * b;
                sum += v * w * f(&x);
            }
        } else {
            for (l, w) in tet {
                let x = s[0] * l[0] + s[1] * l[1] + s[2] * l[2] + s[3] * l[3];
                sum += v * w * f(&x);
            }
        }
    });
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
    mesh.for_each_face_simplex(fid, |&[a, b, c]| {
        let av = (b - a).cross(&(c - a)) * 0.5;
        for &(p, q, w) in &TRI_RULE {
            let x = a * (1.0 - p - q) + b * p + c * q;
            sum += w * u(&x).dot(&av);
        }
    });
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
    mesh.for_each_face_simplex(fid, |&[a, b, c]| {
        let ar = (b - a).cross(&(c - a)).norm() * 0.5;
        area += ar;
        for &(p, q, w) in &TRI_RULE {
            sum += ar * w * f(&(a * (1.0 - p - q) + b * p + c * q));
        }
    });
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

    #[test]
    fn degree_two_rules_integrate_quadratics_exactly_and_not_cubics() {
        let m = structured(
            &[2, 2, 2],
            &[0.0; 3],
            &[1.0; 3],
            Filling::Boxes,
            Distortion::None,
        )
        .unwrap();
        let int = |f: &dyn Fn(&Vec3) -> f64| -> f64 {
            (0..m.n_cells())
                .map(|c| integrate_cell_with(&m, c, Degree::Two, f))
                .sum()
        };
        let q = int(&|x| x.x * x.x + x.y * x.z);
        assert!((q - (1.0 / 3.0 + 0.25)).abs() < 1e-14, "{q}");
        // Lower degree than the Keast rule: x^4 is not integrated exactly.
        let quartic = int(&|x| x.x.powi(4));
        assert!((quartic - 0.2).abs() > 1e-6, "{quartic}");
        let m2 = structured(
            &[3, 2],
            &[0.0; 2],
            &[1.0; 2],
            Filling::Simplices,
            Distortion::None,
        )
        .unwrap();
        let q2: f64 = (0..m2.n_cells())
            .map(|c| integrate_cell_with(&m2, c, Degree::Two, |x| x.x * x.y + x.y * x.y))
            .sum();
        assert!((q2 - (0.25 + 1.0 / 3.0)).abs() < 1e-14, "{q2}");
    }
}
