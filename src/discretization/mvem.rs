//! Lowest-order mixed virtual element (mimetic) mass matrix \[D2]
//! (Beirao da Veiga, Lipnikov, Manzini 2014, ch. 5; as PorePy's pp.MVEM):
//!
//!   M_K = (1/|K|) R A R^T + s (I - N (N^T N)^-1 N^T),
//!
//! with A = mu K^-1, rows of N the outward area vectors |f| n_f, rows of R the
//! offsets x_f - x_K. Consistency: M_K N = R A whenever N^T R = |K| I (exact for
//! planar faces), which makes the method exact for linear pressures on any
//! polygon or polyhedron. The stabilisation scale is s = tr((1/|K|) R A R^T) / n_f,
//! invariant under rotation of mesh and tensor together.

use super::with_scratch;
use crate::mesh::Mesh;
use crate::tensor::InversePermeability;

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
    // Consistency (1/|K|) R A R^T, and its trace for the stabilisation scale.
    let mut trace = 0.0;
    for i in 0..nf {
        let ar = am * offset(i);
        for j in 0..nf {
            out[i * nf + j] = offset(j).dot(&ar) / vol;
        }
        trace += out[i * nf + i];
    }
    let scale = trace / nf as f64;
    // Projector onto range(N) from an orthonormal basis of the columns of N,
    // by Gram-Schmidt with one reorthogonalisation (as stable as Householder QR
    // for d <= 3 columns, and better conditioned than (N^T N)^-1 on skewed cells).
    with_scratch(nf * d, |q| {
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
        for i in 0..nf {
            for j in 0..nf {
                let proj: f64 = (0..rank).map(|k| q[k * nf + i] * q[k * nf + j]).sum();
                let identity = if i == j { 1.0 } else { 0.0 };
                out[i * nf + j] += scale * (identity - proj);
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
