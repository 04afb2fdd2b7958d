//! Two-point flux approximation written as a mixed method with a diagonal
//! local mass matrix [D3]: M_K = diag(mu / t_{K,f}) with the half transmissibility
//!
//!   t_{K,f} = |f| (n_f . K c_{K,f}) / |c_{K,f}|^2,   c_{K,f} = x_f - x_K.
//!
//! Eliminating the fluxes gives the classical TPFA scheme with harmonic
//! averaging, T_f = (1/t_{K,f} + 1/t_{L,f})^-1 (Aavatsmark 2002; MRST). TPFA is
//! consistent only on K-orthogonal meshes: on distorted meshes with a full
//! tensor its error does not converge, which the benchmarks show.

use super::LocalWarnings;
use crate::mesh::Mesh;
use crate::tensor::Permeability;

/// Diagonal TPFA mass matrix for cell `c`, row-major into `out` (n_f x n_f).
pub fn mass_matrix_into(
    mesh: &Mesh,
    c: usize,
    k: &Permeability,
    mu: f64,
    warnings: &mut LocalWarnings,
    out: &mut [f64],
) {
    let faces = mesh.cell_faces(c);
    let xc = mesh.cell_centroid(c);
    let nf = faces.len();
    out.iter_mut().for_each(|v| *v = 0.0);
    for (i, &(f, s)) in faces.iter().enumerate() {
        let cvec = mesh.face_centroid(f) - xc;
        let n = mesh.face_normal(f) * s;
        let mut t = mesh.face_area(f) * n.dot(&k.apply(&cvec)) / cvec.norm_squared();
        if !(t > 0.0) {
            warnings.tpfa_nonpositive_half_transmissibilities += 1;
            t = t.abs().max(f64::MIN_POSITIVE);
        }
        out[i * nf + i] = mu / t;
    }
}
