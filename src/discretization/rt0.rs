//! RT0 x P0 on triangles and tetrahedra \[D1].
//!
//! The basis function of local face i (opposite vertex a_i) with unit outward
//! flux is psi_i(x) = (x - a_i) / (d |K|). Its mass matrix is integrated exactly:
//!   int_K (x - a_i)^T A (x - a_j) dx = |K| [ (c - a_i)^T A (c - a_j) + tr(A S) ],
//! with c the centroid and S = sum_k (a_k - c)(a_k - c)^T / ((d+1)(d+2)) the
//! second-moment matrix of the simplex (Brezzi & Fortin 1991, ch. III; \[D1]).

use crate::error::{Error, Result};
use crate::mesh::{CellKind, Mesh};
use crate::tensor::{InversePermeability, Vec3};
use nalgebra::Matrix3;

/// Vertex opposite each local face, in `Mesh::cell_faces` order.
/// (Triangles fill the first three entries.)
fn opposite_vertices(mesh: &Mesh, c: usize) -> Result<[Vec3; 4]> {
    let n = mesh.cell_nodes(c);
    let x = |i: usize| mesh.nodes()[n[i]];
    match mesh.cell_kind(c) {
        // Edges (0,1), (1,2), (2,0) are opposite vertices 2, 0, 1.
        CellKind::Triangle => Ok([x(2), x(0), x(1), Vec3::zeros()]),
        // Local face i of a tetrahedron is opposite vertex i.
        CellKind::Tet => Ok([x(0), x(1), x(2), x(3)]),
        other => Err(Error::problem(format!(
            "rt0 needs triangles or tetrahedra, but cell {c} is a {other:?}: use method mvem"
        ))),
    }
}

/// Exact RT0 mass matrix  int_K A psi_i . psi_j  with A = mu K^-1, row-major
/// into `out` (n x n for the cell's n faces).
pub fn mass_matrix_into(
    mesh: &Mesh,
    c: usize,
    a: &InversePermeability,
    out: &mut [f64],
) -> Result<()> {
    let verts = opposite_vertices(mesh, c)?;
    let verts = &verts[..mesh.dim() + 1];
    let d = mesh.dim() as f64;
    let vol = mesh.cell_volume(c);
    let cen: Vec3 = verts.iter().sum::<Vec3>() / verts.len() as f64;
    let mut s = Matrix3::zeros();
    for v in verts {
        let r = v - cen;
        s += r * r.transpose();
    }
    s /= (d + 1.0) * (d + 2.0);
    let am = a.matrix();
    let tr = (am * s).trace();
    let n = verts.len();
    let scale = vol / (d * vol).powi(2);
    for i in 0..n {
        for j in 0..=i {
            let v = scale * ((cen - verts[i]).dot(&(am * (cen - verts[j]))) + tr);
            out[i * n + j] = v;
            out[j * n + i] = v;
        }
    }
    Ok(())
}
