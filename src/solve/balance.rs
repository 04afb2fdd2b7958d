//! Cell balance to round-off for a face solve that is only as accurate as its
//! tolerance \[S1b]. The averaged face fluxes of an inexact solve leave each
//! cell out of balance by half the flux jumps on its faces. A spanning forest
//! of the dual graph (cells joined by interior faces) rooted at the pressure
//! faces carries each cell's imbalance through one face to its parent, leaves
//! first, and out through a pressure face, whose flux is free: afterwards
//! every cell balances exactly, the fluxes move by the imbalances summed over
//! subtrees (of the order of the solver's tolerance), and prescribed boundary
//! fluxes are never touched. The forest depends on the mesh and the set of
//! pressure faces only, so a solver builds it once.

use crate::mesh::{Mesh, NO_CELL};
use rayon::prelude::*;

const NONE: usize = usize::MAX;

/// Breadth-first spanning forest of the cells from the pressure faces.
pub struct BalanceForest {
    /// Cells in breadth-first order: the roots (cells with a pressure face)
    /// first, every cell after its parent.
    order: Vec<usize>,
    /// Per cell: the face to its parent (or its root pressure face); the
    /// cell sees it with sign +1 if it is the face's `face_cells(f)[0]`
    /// (the mesh's convention), -1 otherwise.
    parent: Vec<usize>,
}

impl BalanceForest {
    /// The forest whose roots are the boundary faces `is_pressure_face`
    /// selects; `None` if some cell is not connected through interior faces
    /// to any of them (its imbalance would have nowhere to go).
    pub fn new(mesh: &Mesh, is_pressure_face: impl Fn(usize) -> bool) -> Option<BalanceForest> {
        let nc = mesh.n_cells();
        let mut parent = vec![NONE; nc];
        let mut order = Vec::with_capacity(nc);
        for (c, slot) in parent.iter_mut().enumerate() {
            let root = mesh
                .cell_faces(c)
                .iter()
                .find(|&&(f, _)| mesh.is_boundary_face(f) && is_pressure_face(f));
            if let Some(&(f, _)) = root {
                *slot = f;
                order.push(c);
            }
        }
        let mut head = 0;
        while head < order.len() {
            let c = order[head];
            head += 1;
            for &(f, _) in mesh.cell_faces(c) {
                let [a, b] = mesh.face_cells(f);
                if b == NO_CELL {
                    continue;
                }
                let d = if a == c { b } else { a };
                if parent[d] == NONE {
                    parent[d] = f;
                    order.push(d);
                }
            }
        }
        (order.len() == nc).then_some(BalanceForest { order, parent })
    }

    /// Corrects the face fluxes `flux` (one per face, along the face normal)
    /// so that every cell c balances its integrated source:
    /// sum_f s_cf flux_f = source_c to round-off. Only the forest's faces
    /// change; each absorbs the imbalance of the subtree behind it.
    pub fn correct(&self, mesh: &Mesh, source: &[f64], flux: &mut [f64]) {
        let mut excess: Vec<f64> = (0..mesh.n_cells())
            .into_par_iter()
            .with_min_len(4096)
            .map(|c| {
                mesh.cell_faces(c)
                    .iter()
                    .map(|&(f, s)| s * flux[f])
                    .sum::<f64>()
                    - source[c]
            })
            .collect();
        // Leaves first: a cell's excess holds its own and its subtree's
        // when it is passed on.
        for &c in self.order.iter().rev() {
            let f = self.parent[c];
            let e = excess[c];
            let [a, b] = mesh.face_cells(f);
            if a == c {
                flux[f] -= e;
                if b != NO_CELL {
                    excess[b] += e;
                }
            } else {
                flux[f] += e;
                excess[a] += e;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::generate::named;

    fn imbalance(mesh: &Mesh, source: &[f64], flux: &[f64]) -> f64 {
        (0..mesh.n_cells())
            .map(|c| {
                let (div, size) = mesh
                    .cell_faces(c)
                    .iter()
                    .fold((0.0, source[c].abs()), |(d, m), &(f, s)| {
                        (d + s * flux[f], m + flux[f].abs())
                    });
                (div - source[c]).abs() / size
            })
            .fold(0.0, f64::max)
    }

    /// Any flux field is made conservative; only interior faces and the
    /// pressure faces move, the other boundary faces keep their fluxes.
    #[test]
    fn every_cell_balances_after_the_correction() {
        for kind in ["tri-perturbed", "hex-perturbed", "tet"] {
            let dim = if kind.starts_with("tri") { 2 } else { 3 };
            let mesh = named(kind, dim, 6).unwrap();
            // Pressure on the faces with x < 0.01 (one side of the box).
            let pressure = |f: usize| mesh.face_centroid(f).x < 1e-2;
            let forest = BalanceForest::new(&mesh, pressure).expect("connected");
            let flux0: Vec<f64> = (0..mesh.n_faces())
                .map(|f| ((f * 7919) % 101) as f64 / 50.0 - 1.0)
                .collect();
            let source: Vec<f64> = (0..mesh.n_cells())
                .map(|c| ((c * 31) % 13) as f64 / 6.0 - 1.0)
                .collect();
            assert!(imbalance(&mesh, &source, &flux0) > 0.1);
            let mut flux = flux0.clone();
            forest.correct(&mesh, &source, &mut flux);
            let after = imbalance(&mesh, &source, &flux);
            assert!(after < 1e-14, "{kind}: imbalance {after:e}");
            for f in mesh.boundary_faces().filter(|&f| !pressure(f)) {
                assert_eq!(flux[f], flux0[f], "{kind}: boundary face {f} changed");
            }
        }
    }

    #[test]
    fn no_forest_without_pressure_faces() {
        let mesh = named("quad", 2, 4).unwrap();
        assert!(BalanceForest::new(&mesh, |_| false).is_none());
    }
}
