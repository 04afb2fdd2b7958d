//! Two-point flux approximation written as a mixed method with a diagonal
//! local mass matrix \[D3]: M_K = diag(mu / t_{K,f}) with the half transmissibility
//!
//!   t_{K,f} = |f| (n_f . K c_{K,f}) / |c_{K,f}|^2,   c_{K,f} = x_f - x_K.
//!
//! Eliminating the fluxes gives the classical TPFA scheme with harmonic
//! averaging, T_f = (1/t_{K,f} + 1/t_{L,f})^-1 (Aavatsmark 2002; MRST). TPFA is
//! consistent only on K-orthogonal meshes: on distorted meshes with a full
//! tensor its error does not converge, which the benchmarks show.

use super::LocalWarnings;
use crate::mesh::{Mesh, NO_CELL};
use crate::tensor::Permeability;
use rayon::prelude::*;

/// A face is counted as not K-orthogonal when K n and the line between the
/// cell centres are more than this many degrees apart on either side.
pub const K_ORTHOGONALITY_WARN_DEG: f64 = 1.0;

/// The K-orthogonality angle of face `f` \[degrees]: the larger over its
/// cells K of the angle between K_K n_f and d_f, where d_f joins the centres
/// of the two cells (on the boundary, the cell centre and the face centroid),
/// n_f and d_f pointing the same way. TPFA \[D3] is consistent only where it is 0.
pub fn k_angle_deg(mesh: &Mesh, permeability: &[Permeability], f: usize) -> f64 {
    let [a, b] = mesh.face_cells(f);
    let n = mesh.face_normal(f);
    let xa = mesh.cell_centroid(a);
    let d = if b == NO_CELL {
        mesh.face_centroid(f) - xa
    } else {
        mesh.cell_centroid(b) - xa
    };
    let angle = |c: usize| {
        let v = permeability[c].apply(&n);
        v.cross(&d).norm().atan2(v.dot(&d)).to_degrees()
    };
    if b == NO_CELL {
        angle(a)
    } else {
        angle(a).max(angle(b))
    }
}

/// Measures the K-orthogonality of every face (`k_angle_deg`) into
/// `warnings`: the faces above `K_ORTHOGONALITY_WARN_DEG`, the largest angle
/// and its face (the lowest such face on ties).
pub fn record_k_orthogonality(
    mesh: &Mesh,
    permeability: &[Permeability],
    warnings: &mut LocalWarnings,
) {
    let (count, worst, face) = (0..mesh.n_faces())
        .into_par_iter()
        .with_min_len(4096)
        .map(|f| {
            let a = k_angle_deg(mesh, permeability, f);
            ((a > K_ORTHOGONALITY_WARN_DEG) as usize, a, f)
        })
        .reduce(
            || (0, f64::NEG_INFINITY, usize::MAX),
            |x, y| {
                let best = if y.1 > x.1 || (y.1 == x.1 && y.2 < x.2) {
                    y
                } else {
                    x
                };
                (x.0 + y.0, best.1, best.2)
            },
        );
    warnings.tpfa_non_k_orthogonal_faces = count;
    warnings.tpfa_max_k_angle_deg = worst.max(0.0);
    warnings.tpfa_worst_k_angle_face = if face == usize::MAX { 0 } else { face };
}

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
