//! The vertex level of the 3D face systems (\[S2a] in docs/theory.md): an
//! auxiliary coarse space for the AMG preconditioner (Xu, "The auxiliary
//! space method and optimal multigrid preconditioning techniques for
//! unstructured grids", Computing 56, 1996).
//!
//! The hybridized RT0 system for the face pressures is the Crouzeix-Raviart
//! (nonconforming P1) system in disguise (Arnold & Brezzi, M2AN 19, 1985), and
//! the conforming P1 functions on the same mesh are a subspace of it: the face
//! mean of a linear function is the mean of its values at the face's vertices.
//! Interpolating vertex values to face pressures by that average (for the
//! bilinear Q1 functions on planar quadrilateral faces as well) gives a fixed,
//! geometric first coarsening whose Galerkin operator has the P1/Q1 stencil
//! (vertices sharing a cell), which smoothed aggregation then coarsens as it
//! would a finite-element Laplacian. Measured against aggregating the face
//! system directly (docs/solvers.md): 100^3 hexes 40 -> 30 CG iterations, 1.05M
//! tets 43 -> 40 with a cheaper set-up, rotated anisotropy 1e3 on 32^3 hexes
//! 362 -> 227; in 2D it was no better, so 2D meshes aggregate the face system.

use crate::mesh::Mesh;
use crate::sparse::{Col, Csr};

/// Prolongator from the vertices of the free faces `face_of` (row r of the
/// face system is face `face_of[r]`) to the face system: row r averages the
/// vertices of its face. Columns are those vertices in order of first
/// appearance (returned too: the vertex of each column); every row sums to 1,
/// so constants are interpolated exactly.
pub fn prolongator(mesh: &Mesh, face_of: &[usize]) -> (Csr, Vec<usize>) {
    const NONE: usize = usize::MAX;
    let mut column = vec![NONE; mesh.n_nodes()];
    let mut vertex_of = Vec::new();
    let mut ptr = Vec::with_capacity(face_of.len() + 1);
    ptr.push(0);
    let mut idx = Vec::new();
    let mut val = Vec::new();
    for &f in face_of {
        let nodes = mesh.face_nodes(f);
        let start = idx.len();
        for &v in nodes {
            if column[v] == NONE {
                column[v] = vertex_of.len();
                vertex_of.push(v);
            }
            idx.push(column[v] as Col);
        }
        idx[start..].sort_unstable();
        val.extend(std::iter::repeat_n(1.0 / nodes.len() as f64, nodes.len()));
        ptr.push(idx.len());
    }
    let p = Csr {
        n_rows: face_of.len(),
        n_cols: vertex_of.len(),
        ptr,
        idx,
        val,
    };
    (p, vertex_of)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::generate;
    use crate::tensor::Vec3;

    /// Each row averages its face's vertices: a linear function sampled at
    /// the vertices is interpolated to its value at the face centroid (exact
    /// for the face mean on triangles; on the planar faces of a structured hex
    /// mesh the centroid is the vertex mean too).
    #[test]
    fn interpolates_linear_functions_to_face_centroids() {
        for kind in ["tet-perturbed", "hex"] {
            let mesh = generate::named(kind, 3, 4).unwrap();
            // Free faces: the interior ones and every other boundary face.
            let face_of: Vec<usize> = (0..mesh.n_faces())
                .filter(|&f| !mesh.is_boundary_face(f) || f % 2 == 0)
                .collect();
            let (p, vertex_of) = prolongator(&mesh, &face_of);
            assert_eq!(p.n_rows, face_of.len());
            let lin = |x: Vec3| 1.0 + 2.0 * x.x - 3.0 * x.y + 0.5 * x.z;
            // Every vertex of a free face is a column, once.
            let mut seen = vertex_of.clone();
            seen.sort_unstable();
            seen.dedup();
            assert_eq!(seen.len(), vertex_of.len());
            for &f in &face_of {
                assert!(mesh
                    .face_nodes(f)
                    .iter()
                    .all(|v| seen.binary_search(v).is_ok()));
            }
            let x: Vec<f64> = vertex_of.iter().map(|&v| lin(mesh.nodes()[v])).collect();
            let mut y = vec![0.0; p.n_rows];
            p.matvec(&x, &mut y);
            for (r, &f) in face_of.iter().enumerate() {
                let exact = lin(mesh.face_centroid(f));
                assert!(
                    (y[r] - exact).abs() < 1e-12,
                    "{kind} face {f}: {} vs {exact}",
                    y[r]
                );
                let sum: f64 = p.val[p.ptr[r]..p.ptr[r + 1]].iter().sum();
                assert!((sum - 1.0).abs() < 1e-15);
            }
        }
    }
}
