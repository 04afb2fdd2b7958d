//! Lowest-order mixed virtual element (mimetic) mass matrix \[D2]
//! (Beirao da Veiga, Lipnikov, Manzini 2014, ch. 5; as PorePy's pp.MVEM):
//!
//!   M_K = M0 + (I - P) D (I - P),   M0 = (1/|K|) R A R^T,
//!
//! with A = mu K^-1, rows of N the outward area vectors |f| n_f, rows of R the
//! offsets x_f - x_K, P the orthogonal projector onto range(N). Consistency:
//! M_K N = R A whenever N^T R = |K| I (exact for planar faces), which makes
//! the method exact for linear pressures on any polygon or polyhedron.
//! The stabilisation is per face, D = (2/3) diag(M0) (a "dofi-dofi" scaling):
//! each flux mode is penalised on the scale of its own face's entry of
//! A, so a face across the weak direction of a strongly anisotropic K is not
//! stiffened by the strong one (the scalar tr(M0)/n_f did that: FVCA6 test 3,
//! K = diag(1, 1, 1e3), pressure error 70 -> 0.79 on 2^3 cubes and 42.7 ->
//! 0.12 on 8^3). The factor 2/3 makes M_K the RT0 mass matrix on rectangles
//! and boxes with a diagonal K (there (I - P) spans the divergence mode of
//! each pair of opposite faces, where RT0's eigenvalue is a_k / (6 h) and
//! diag(M0) gives a_k / (4 h)). Invariant under rotation of mesh and tensor
//! together.

use super::with_scratch;
use crate::mesh::Mesh;
use crate::tensor::InversePermeability;

/// D = STABILISATION diag(M0): 2/3 reproduces RT0 on boxes (module docs).
const STABILISATION: f64 = 2.0 / 3.0;

/// MVEM mass matrix for cell `c` with A = mu K^-1, row-major into `out`
/// (n_f x n_f).
pub fn mass_matrix_into(mesh: &Mesh, c: usize, a: &InversePermeability, out: &mut [f64]) {
    let d = mesh.dim();
    let faces = mesh.cell_faces(c);
    let nf = faces.len();
    debug_assert_eq!(out.len(), nf * nf);
    let vol = mesh.cell_volume(c);
    let xc = mesh.cell_centroid(c);
    let am = a.matrix();
    let offset = |i: usize| mesh.face_centroid(faces[i].0) - xc;
    // Consistency M0 = (1/|K|) R A R^T.
    for i in 0..nf {
        let ar = am * offset(i);
        for j in 0..nf {
            out[i * nf + j] = offset(j).dot(&ar) / vol;
        }
    }
    // Projector onto range(N) from an orthonormal basis of the columns of N,
    // by Gram-Schmidt with one reorthogonalisation (as stable as Householder QR
    // for d <= 3 columns, and better conditioned than (N^T N)^-1 on skewed cells).
    with_scratch(nf * d + nf * nf + nf, |buf| {
        let (q, rest) = buf.split_at_mut(nf * d);
        let (pm, diag) = rest.split_at_mut(nf * nf);
        for i in 0..nf {
            diag[i] = STABILISATION * out[i * nf + i];
        }
        for (i, &(f, s)) in faces.iter().enumerate() {
            let nv = mesh.face_normal(f) * (s * mesh.face_area(f));
            for k in 0..d {
                q[k * nf + i] = nv[k];
            }
        }
        let mut rank = 0;
        for k in 0..d {
            let norm0 = (0..nf).map(|i| q[k * nf + i].powi(2)).sum::<f64>().sqrt();
            for _ in 0..2 {
                for j in 0..rank {
                    let dot: f64 = (0..nf).map(|i| q[j * nf + i] * q[k * nf + i]).sum();
                    for i in 0..nf {
                        q[k * nf + i] -= dot * q[j * nf + i];
                    }
                }
            }
            let norm = (0..nf).map(|i| q[k * nf + i].powi(2)).sum::<f64>().sqrt();
            if norm > 1e-12 * norm0 {
                for i in 0..nf {
                    q[rank * nf + i] = q[k * nf + i] / norm;
                }
                rank += 1;
            }
        }
        // pm = I - P, then out += (I - P) D (I - P).
        for i in 0..nf {
            for j in 0..nf {
                let proj: f64 = (0..rank).map(|k| q[k * nf + i] * q[k * nf + j]).sum();
                let identity = if i == j { 1.0 } else { 0.0 };
                pm[i * nf + j] = identity - proj;
            }
        }
        for i in 0..nf {
            for j in 0..nf {
                let v: f64 = (0..nf)
                    .map(|k| pm[i * nf + k] * diag[k] * pm[k * nf + j])
                    .sum();
                out[i * nf + j] += v;
            }
        }
    });
    for i in 0..nf {
        for j in 0..i {
            let v = 0.5 * (out[i * nf + j] + out[j * nf + i]);
            out[i * nf + j] = v;
            out[j * nf + i] = v;
        }
    }
}
