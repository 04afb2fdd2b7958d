//! Quadrature on cells and faces through their simplex decompositions
//! (`Mesh::cell_simplices`, `Mesh::face_simplices`), so that every cell kind,
//! including non-planar faces, is integrated over exactly the geometry the
//! discretization uses.
//!
//! Rules (Stroud; see docs/theory.md, \[Q1]-\[Q3]):
//! - segment: 2-point Gauss, degree 3;
//! - triangle: 6-point Strang-Fix/Dunavant, degree 4;
//! - tetrahedron: 11-point Keast, degree 4;
//! - degree-2 variants (3-point triangle, 4-point tetrahedron) for smooth
//!   integrands where the degree-4 cost is not needed (\[Q4]).

use crate::mesh::{simplex_signed_volume, CellKind, Mesh};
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

/// Degree of a cell rule (on each simplex of the cell's decomposition, or of
/// the tensor Gauss rule on planar hexahedra in each reference variable).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Degree {
    /// Exact for quadratics (3 / 4 points per triangle / tetrahedron; 2^3
    /// Gauss points, degree 3 per variable, on a planar hexahedron).
    Two,
    /// Exact for quartics (6 / 11 points; 3^3 Gauss points, degree 5).
    Four,
}

/// Integral of `f` over cell `c` (degree 4 on each simplex).
pub fn integrate_cell(mesh: &Mesh, c: usize, f: impl Fn(&Vec3) -> f64) -> f64 {
    integrate_cell_with(mesh, c, Degree::Four, f)
}

/// Integral of `f` over cell `c` with rules of `degree`: tensor Gauss rules on
/// hexahedra with planar faces (\[Q5]), rules on each simplex of the cell's
/// decomposition otherwise.
pub fn integrate_cell_with(mesh: &Mesh, c: usize, degree: Degree, f: impl Fn(&Vec3) -> f64) -> f64 {
    if mesh.cell_kind(c) == CellKind::Hex {
        if let Some(x) = planar_hex_nodes(mesh, c) {
            return integrate_trilinear(&x, degree, f);
        }
    }
    integrate_simplices(mesh, c, degree, f)
}

/// Nodes of hexahedron `c` if all its faces are planar (to 1e-12 of the
/// cell size): then the trilinear map of the reference cube is the cell
/// itself, the same region as its face-fan decomposition.
fn planar_hex_nodes(mesh: &Mesh, c: usize) -> Option<[Vec3; 8]> {
    let n = mesh.cell_nodes(c);
    let x: [Vec3; 8] = std::array::from_fn(|i| mesh.nodes()[n[i]]);
    let h = mesh.cell_diameter(c);
    let planar = mesh.cell_faces(c).iter().all(|&(f, _)| {
        let fnodes = mesh.face_nodes(f);
        let p = |i: usize| mesh.nodes()[fnodes[i]];
        let volume = (p(3) - p(0)).dot(&(p(1) - p(0)).cross(&(p(2) - p(0))));
        volume.abs() <= 1e-12 * h.powi(3)
    });
    planar.then_some(x)
}

/// Gauss-Legendre points and weights on [0, 1]: 2 points (degree 3) and 3 points (degree 5).
const GAUSS_2: [(f64, f64); 2] = [
    (0.211_324_865_405_187_1, 0.5),
    (0.788_675_134_594_812_9, 0.5),
];
const GAUSS_3: [(f64, f64); 3] = [
    (0.112_701_665_379_258_3, 5.0 / 18.0),
    (0.5, 8.0 / 18.0),
    (0.887_298_334_620_741_7, 5.0 / 18.0),
];

/// Integral over the trilinear image of [0,1]^3 with VTK hexahedron nodes `x`:
/// sum_q w_q f(x(q)) det J(q), 2^3 points for `Degree::Two`, 3^3 for `Four`.
fn integrate_trilinear(x: &[Vec3; 8], degree: Degree, f: impl Fn(&Vec3) -> f64) -> f64 {
    let rule: &[(f64, f64)] = match degree {
        Degree::Two => &GAUSS_2,
        Degree::Four => &GAUSS_3,
    };
    // Reference coordinates of the VTK nodes.
    const REF: [[f64; 3]; 8] = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
        [1.0, 0.0, 1.0],
        [1.0, 1.0, 1.0],
        [0.0, 1.0, 1.0],
    ];
    let mut sum = 0.0;
    for &(a, wa) in rule {
        for &(b, wb) in rule {
            for &(g, wg) in rule {
                let q = [a, b, g];
                let mut p = Vec3::zeros();
                let mut jac = nalgebra::Matrix3::<f64>::zeros();
                for (xi, r) in x.iter().zip(&REF) {
                    // N = prod_k (r_k q_k + (1 - r_k)(1 - q_k)); dN/dq_k = (2 r_k - 1) prod_{l != k}.
                    let t: [f64; 3] =
                        std::array::from_fn(|k| r[k] * q[k] + (1.0 - r[k]) * (1.0 - q[k]));
                    p += xi * (t[0] * t[1] * t[2]);
                    for k in 0..3 {
                        let d = (2.0 * r[k] - 1.0) * t[(k + 1) % 3] * t[(k + 2) % 3];
                        for i in 0..3 {
                            jac[(i, k)] += xi[i] * d;
                        }
                    }
                }
                sum += wa * wb * wg * jac.determinant() * f(&p);
            }
        }
    }
    sum
}

/// `integrate_cell_with` on the cell's simplex decomposition.
fn integrate_simplices(mesh: &Mesh, c: usize, degree: Degree, f: impl Fn(&Vec3) -> f64) -> f64 {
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
    fn gauss_rules_on_planar_hexahedra_agree_with_the_simplex_rules() {
        // Affinely sheared boxes (planar faces): Gauss on the trilinear map and
        // Keast on the 24-tetrahedron fan integrate the same polynomials exactly.
        let m = structured(
            &[2, 3, 2],
            &[0.0; 3],
            &[1.0; 3],
            Filling::Boxes,
            Distortion::None,
        )
        .unwrap()
        .map_nodes(|x| Vec3::new(x.x + 0.3 * x.y, x.y + 0.2 * x.z, x.z + 0.1 * x.x))
        .unwrap();
        let f = |x: &Vec3| x.x.powi(4) + x.y * x.y * x.z - 3.0 * x.x * x.z;
        for c in 0..m.n_cells() {
            assert!(planar_hex_nodes(&m, c).is_some());
            let g = integrate_cell_with(&m, c, Degree::Four, f);
            let t = integrate_simplices(&m, c, Degree::Four, f);
            assert!((g - t).abs() < 1e-14, "{g} vs {t}");
            let vol = integrate_cell_with(&m, c, Degree::Two, |_| 1.0);
            assert!((vol - m.cell_volume(c)).abs() < 1e-15, "{vol}");
        }
        // Non-planar faces (random node perturbation) use the simplex fan.
        let k = structured(
            &[2, 2, 2],
            &[0.0; 3],
            &[1.0; 3],
            Filling::Boxes,
            Distortion::Random {
                alpha: 0.2,
                seed: 3,
            },
        )
        .unwrap();
        assert!((0..k.n_cells()).any(|c| planar_hex_nodes(&k, c).is_none()));
        for c in 0..k.n_cells() {
            let vol = integrate_cell_with(&k, c, Degree::Two, |_| 1.0);
            assert!((vol - k.cell_volume(c)).abs() < 1e-14, "{vol}");
        }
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
