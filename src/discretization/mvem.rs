//! Lowest-order mixed virtual element (mimetic) mass matrix [D2]
//! (Beirao da Veiga, Lipnikov, Manzini 2014, ch. 5; as PorePy's pp.MVEM):
//!
//!   M_K = (1/|K|) R A R^T + s (I - N (N^T N)^-1 N^T),
//!
//! with A = mu K^-1, rows of N the outward area vectors |f| n_f, rows of R the
//! offsets x_f - x_K. Consistency: M_K N = R A whenever N^T R = |K| I (exact for
//! planar faces), which makes the method exact for linear pressures on any
//! polygon or polyhedron. The stabilisation scale is s = tr((1/|K|) R A R^T) / n_f,
//! invariant under rotation of mesh and tensor together.

use crate::mesh::Mesh;
use crate::tensor::InversePermeability;
use nalgebra::DMatrix;

/// MVEM mass matrix for cell `c` with A = mu K^-1.
pub fn mass_matrix(mesh: &Mesh, c: usize, a: &InversePermeability) -> DMatrix<f64> {
    let d = mesh.dim();
    let faces = mesh.cell_faces(c);
    let nf = faces.len();
    let vol = mesh.cell_volume(c);
    let xc = mesh.cell_centroid(c);
    let mut n = DMatrix::zeros(nf, d);
    let mut r = DMatrix::zeros(nf, d);
    for (i, &(f, s)) in faces.iter().enumerate() {
        let nv = mesh.face_normal(f) * (s * mesh.face_area(f));
        let rv = mesh.face_centroid(f) - xc;
        for k in 0..d {
            n[(i, k)] = nv[k];
            r[(i, k)] = rv[k];
        }
    }
    let am = DMatrix::from_fn(d, d, |i, j| a.matrix()[(i, j)]);
    let consistency = &r * am * r.transpose() / vol;
    let scale = consistency.trace() / nf as f64;
    // Projector onto range(N) from a thin QR factorization (better conditioned
    // than forming (N^T N)^-1 on skewed cells).
    let q = n.qr().q();
    let proj = &q * q.transpose();
    let stab = (DMatrix::identity(nf, nf) - proj) * scale;
    let m = consistency + stab;
    (&m + m.transpose()) * 0.5
}
