//! Permeability tensors. `Permeability` (K) and `InversePermeability` (K^-1)
//! are distinct types so that one can never be passed where the other is meant
//! (the PorePy/PyGeoN key clash; see docs/conventions.md).
//!
//! Tensors are stored as 3x3 matrices; in 2D the third row and column are zero
//! and only the leading 2x2 block has meaning. Vectors in a 2D mesh have z = 0,
//! so the padding never contributes.

use nalgebra::{Matrix2, Matrix3, Vector3};

/// 3-vector used for points, normals and velocities (z = 0 in 2D).
pub type Vec3 = Vector3<f64>;

/// Relative tolerance for symmetry: |K_ij - K_ji| <= SYM_TOL * max |K_ij|.
pub const SYM_TOL: f64 = 1e-12;

/// Why a tensor was rejected. Converted to `Error::Permeability` with the cell
/// id where there is a cell; `?` in a function returning `seepage::Result`
/// converts it to `Error::Tensor` (the `From` impl is in lib.rs).
#[derive(Debug, Clone, PartialEq)]
pub enum TensorError {
    NotFinite,
    NotSymmetric { max_asymmetry: f64 },
    NotPositiveDefinite { eigenvalues: Vec<f64> },
    BadDimension(usize),
    NotOrthonormal,
}

impl std::fmt::Display for TensorError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            TensorError::NotFinite => write!(f, "entries are not all finite"),
            TensorError::NotSymmetric { max_asymmetry } => {
                write!(f, "not symmetric (max |K_ij - K_ji| = {max_asymmetry:e})")
            }
            TensorError::NotPositiveDefinite { eigenvalues } => {
                write!(f, "not positive definite, eigenvalues {eigenvalues:?}")
            }
            TensorError::BadDimension(d) => write!(f, "dimension {d} is not 2 or 3"),
            TensorError::NotOrthonormal => write!(f, "principal axes are not orthonormal"),
        }
    }
}

impl std::error::Error for TensorError {}

/// Eigenvalues of the leading dim x dim block of a symmetric matrix, ascending.
pub fn sym_eigenvalues(dim: usize, m: &Matrix3<f64>) -> Vec<f64> {
    let mut ev: Vec<f64> = if dim == 2 {
        let b = Matrix2::new(m[(0, 0)], m[(0, 1)], m[(1, 0)], m[(1, 1)]);
        b.symmetric_eigenvalues().iter().copied().collect()
    } else {
        m.symmetric_eigenvalues().iter().copied().collect()
    };
    ev.sort_by(|a, b| a.total_cmp(b));
    ev
}

fn validate_spd(dim: usize, m: &Matrix3<f64>) -> Result<Matrix3<f64>, TensorError> {
    if dim != 2 && dim != 3 {
        return Err(TensorError::BadDimension(dim));
    }
    let mut b = Matrix3::zeros();
    for i in 0..dim {
        for j in 0..dim {
            b[(i, j)] = m[(i, j)];
        }
    }
    if b.iter().any(|x| !x.is_finite()) {
        return Err(TensorError::NotFinite);
    }
    let scale = b.iter().fold(0.0f64, |a, x| a.max(x.abs()));
    let asym = (b - b.transpose())
        .iter()
        .fold(0.0f64, |a, x| a.max(x.abs()));
    if asym > SYM_TOL * scale {
        return Err(TensorError::NotSymmetric {
            max_asymmetry: asym,
        });
    }
    // Symmetrize exactly so that downstream matrices are symmetric to the bit.
    // Halves first: the sum of two entries near f64::MAX would overflow.
    let b = b * 0.5 + b.transpose() * 0.5;
    if clearly_well_conditioned_spd(dim, &b) {
        return Ok(b);
    }
    let ev = sym_eigenvalues(dim, &b);
    // Positive definite with a margin: the smallest eigenvalue must exceed
    // round-off relative to the largest, else K^-1 is meaningless.
    if ev[0] <= f64::EPSILON * ev[dim - 1].abs() * 16.0 || ev[0] <= 0.0 {
        return Err(TensorError::NotPositiveDefinite { eigenvalues: ev });
    }
    Ok(b)
}

/// Cheap sufficient test for "SPD with lambda_min > 1e-10 lambda_max": all
/// LDL^T pivots positive (Sylvester), and the bounds lambda_min >= 1/tr(A^-1) =
/// det A / (sum of principal (dim-1)-minors) and lambda_max <= tr A (Horn &
/// Johnson, Matrix Analysis, 4.2 and 7.2) are 1e10 apart at most. A tensor that
/// fails it is judged by its eigenvalues; at this condition the margin test
/// below (16 eps) is passed by a wide gap, so both paths agree.
fn clearly_well_conditioned_spd(dim: usize, a: &Matrix3<f64>) -> bool {
    let tr = (0..dim).map(|i| a[(i, i)]).sum::<f64>();
    let (det, minors) = if dim == 2 {
        let d1 = a[(0, 0)];
        let d2 = a[(1, 1)] - a[(0, 1)] * a[(0, 1)] / d1;
        if !(d1 > 0.0 && d2 > 0.0) {
            return false;
        }
        (d1 * d2, tr)
    } else {
        let d1 = a[(0, 0)];
        if !(d1 > 0.0) {
            return false;
        }
        let (l21, l31) = (a[(1, 0)] / d1, a[(2, 0)] / d1);
        let d2 = a[(1, 1)] - l21 * a[(1, 0)];
        if !(d2 > 0.0) {
            return false;
        }
        let l32 = (a[(2, 1)] - l31 * a[(1, 0)]) / d2;
        let d3 = a[(2, 2)] - l31 * a[(2, 0)] - l32 * l32 * d2;
        if !(d3 > 0.0) {
            return false;
        }
        let m = a[(0, 0)] * a[(1, 1)] - a[(0, 1)] * a[(0, 1)] + a[(0, 0)] * a[(2, 2)]
            - a[(0, 2)] * a[(0, 2)]
            + a[(1, 1)] * a[(2, 2)]
            - a[(1, 2)] * a[(1, 2)];
        (d1 * d2 * d3, m)
    };
    minors > 0.0 && det / minors > 1e-10 * tr
}

/// The rotation R_z(a) R_y(b) R_x(c) for angles `[a, b, c]` in degrees.
pub fn rotation_zyx(angles_deg: [f64; 3]) -> Matrix3<f64> {
    let [a, b, c] = angles_deg.map(f64::to_radians);
    let rz = Matrix3::new(a.cos(), -a.sin(), 0.0, a.sin(), a.cos(), 0.0, 0.0, 0.0, 1.0);
    let ry = Matrix3::new(b.cos(), 0.0, b.sin(), 0.0, 1.0, 0.0, -b.sin(), 0.0, b.cos());
    let rx = Matrix3::new(1.0, 0.0, 0.0, 0.0, c.cos(), -c.sin(), 0.0, c.sin(), c.cos());
    rz * ry * rx
}

/// Symmetric positive definite permeability tensor K [m^2].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Permeability {
    dim: usize,
    k: Matrix3<f64>,
}

/// Inverse permeability K^-1 [1/m^2]; obtained only from `Permeability::inverse`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InversePermeability {
    dim: usize,
    kinv: Matrix3<f64>,
}

impl Permeability {
    /// Full symmetric matrix (only the leading dim x dim block is read).
    pub fn new(dim: usize, m: Matrix3<f64>) -> Result<Self, TensorError> {
        Ok(Permeability {
            dim,
            k: validate_spd(dim, &m)?,
        })
    }
    /// K = k I.
    pub fn isotropic(dim: usize, k: f64) -> Result<Self, TensorError> {
        Self::new(dim, Matrix3::identity() * k)
    }
    /// K = diag(values); values.len() is the dimension.
    pub fn diagonal(values: &[f64]) -> Result<Self, TensorError> {
        let mut m = Matrix3::zeros();
        for (i, v) in values.iter().enumerate().take(3) {
            m[(i, i)] = *v;
        }
        Self::new(values.len(), m)
    }
    /// Row-major full matrix with dim*dim entries.
    pub fn from_row_major(dim: usize, entries: &[f64]) -> Result<Self, TensorError> {
        if entries.len() != dim * dim {
            return Err(TensorError::BadDimension(dim));
        }
        let mut m = Matrix3::zeros();
        for i in 0..dim {
            for j in 0..dim {
                m[(i, j)] = entries[i * dim + j];
            }
        }
        Self::new(dim, m)
    }
    /// 2D: principal values (k1, k2) with the k1 axis at angle `theta` \[rad] from x.
    pub fn principal_2d(k1: f64, k2: f64, theta: f64) -> Result<Self, TensorError> {
        let (s, c) = theta.sin_cos();
        let r = Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 0.0);
        let d = Matrix3::from_diagonal(&Vec3::new(k1, k2, 0.0));
        Self::new(2, r * d * r.transpose())
    }
    /// 3D: principal values along the columns of the orthonormal matrix `axes`.
    pub fn principal_3d(values: [f64; 3], axes: Matrix3<f64>) -> Result<Self, TensorError> {
        let orth = (axes.transpose() * axes - Matrix3::identity()).abs().max();
        if orth > 1e-10 {
            return Err(TensorError::NotOrthonormal);
        }
        let d = Matrix3::from_diagonal(&Vec3::from(values));
        Self::new(3, axes * d * axes.transpose())
    }
    /// 3D: principal values along the axes rotated by the intrinsic angles
    /// `[z, y, x]` in degrees, R = R_z(a) R_y(b) R_x(c) (the scenes'
    /// `principal` + `angles_deg`; a "yaw, pitch, roll" sequence).
    pub fn principal_3d_angles(
        values: [f64; 3],
        angles_deg: [f64; 3],
    ) -> Result<Self, TensorError> {
        Self::principal_3d(values, rotation_zyx(angles_deg))
    }
    pub fn dim(&self) -> usize {
        self.dim
    }
    /// The 3x3 storage (zero third row/column in 2D).
    pub fn matrix(&self) -> &Matrix3<f64> {
        &self.k
    }
    /// Eigenvalues, ascending.
    pub fn eigenvalues(&self) -> Vec<f64> {
        sym_eigenvalues(self.dim, &self.k)
    }
    /// K v.
    pub fn apply(&self, v: &Vec3) -> Vec3 {
        self.k * v
    }
    /// a K for a > 0 (scaling property).
    pub fn scaled(&self, a: f64) -> Result<Self, TensorError> {
        Self::new(self.dim, self.k * a)
    }
    /// R K R^T for an orthogonal R (rotation equivariance).
    pub fn rotated(&self, r: &Matrix3<f64>) -> Result<Self, TensorError> {
        Self::new(self.dim, r * self.k * r.transpose())
    }
    /// K^-1 of the leading dim x dim block.
    pub fn inverse(&self) -> InversePermeability {
        let mut kinv = Matrix3::zeros();
        if self.dim == 2 {
            let b = Matrix2::new(
                self.k[(0, 0)],
                self.k[(0, 1)],
                self.k[(1, 0)],
                self.k[(1, 1)],
            );
            // Validated SPD, so the inverse exists.
            let bi = b.try_inverse().unwrap_or_else(Matrix2::zeros);
            for i in 0..2 {
                for j in 0..2 {
                    kinv[(i, j)] = bi[(i, j)];
                }
            }
        } else {
            kinv = self.k.try_inverse().unwrap_or_else(Matrix3::zeros);
        }
        kinv = (kinv + kinv.transpose()) * 0.5;
        InversePermeability {
            dim: self.dim,
            kinv,
        }
    }
}

impl InversePermeability {
    pub fn dim(&self) -> usize {
        self.dim
    }
    pub fn matrix(&self) -> &Matrix3<f64> {
        &self.kinv
    }
    /// K^-1 scaled by a (used for mu K^-1).
    pub fn scaled(&self, a: f64) -> Self {
        InversePermeability {
            dim: self.dim,
            kinv: self.kinv * a,
        }
    }
    /// K^-1 v.
    pub fn apply(&self, v: &Vec3) -> Vec3 {
        self.kinv * v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_asymmetric_and_indefinite() {
        let m = Matrix3::new(1.0, 0.5, 0.0, 0.4, 1.0, 0.0, 0.0, 0.0, 1.0);
        assert!(matches!(
            Permeability::new(3, m),
            Err(TensorError::NotSymmetric { .. })
        ));
        let m = Matrix3::new(1.0, 2.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        match Permeability::new(3, m) {
            Err(TensorError::NotPositiveDefinite { eigenvalues }) => {
                assert!((eigenvalues[0] + 1.0).abs() < 1e-12)
            }
            other => panic!("expected indefinite, got {other:?}"),
        }
        assert!(Permeability::isotropic(2, f64::NAN).is_err());
        assert!(Permeability::isotropic(2, 0.0).is_err());
    }

    #[test]
    fn fast_acceptance_agrees_with_eigenvalues() {
        // Accepted by the cheap test only when the eigenvalues accept it too,
        // across condition numbers 1 .. 1e16 and random rotations.
        let mut rng = crate::rng::Rng::new(7);
        let mut rnd = || rng.uniform();
        for e in 0..=16 {
            for _ in 0..20 {
                let (a, b, c) = (rnd() * 6.3, rnd() * 6.3, rnd() * 6.3);
                let r = nalgebra::Rotation3::from_euler_angles(a, b, c).into_inner();
                let d = Matrix3::from_diagonal(&Vec3::new(1.0, 10f64.powi(-e), 0.5));
                let m = r * d * r.transpose();
                let m = (m + m.transpose()) * 0.5;
                let ev = sym_eigenvalues(3, &m);
                if clearly_well_conditioned_spd(3, &m) {
                    assert!(ev[0] > 1e-11 * ev[2], "e = {e}: {ev:?}");
                }
                if e <= 8 {
                    assert!(clearly_well_conditioned_spd(3, &m), "e = {e}");
                }
            }
        }
        let m = Matrix3::new(1.0, 2.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0, 0.0);
        assert!(!clearly_well_conditioned_spd(2, &m));
        let m = Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -1e-30);
        assert!(!clearly_well_conditioned_spd(3, &m));
    }

    #[test]
    fn inverse_times_k_is_identity() {
        let k = Permeability::from_row_major(3, &[1.0, 0.5, 0.0, 0.5, 1.0, 0.5, 0.0, 0.5, 1.0])
            .unwrap();
        let p = k.matrix() * k.inverse().matrix();
        assert!((p - Matrix3::identity()).abs().max() < 1e-14);
        let k2 = Permeability::principal_2d(1.0, 1e-3, 0.3).unwrap();
        let p2 = k2.matrix() * k2.inverse().matrix();
        assert!((p2[(0, 0)] - 1.0).abs() < 1e-12 && (p2[(1, 1)] - 1.0).abs() < 1e-12);
        assert_eq!(p2[(2, 2)], 0.0);
        let ev = k2.eigenvalues();
        assert!((ev[0] - 1e-3).abs() < 1e-15 && (ev[1] - 1.0).abs() < 1e-14);
    }
}
