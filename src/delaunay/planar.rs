//! 2D Delaunay triangulation through spade (exact predicates, robust on
//! cocircular input), returned in the same index form as the 3D code.

use super::NONE;
use crate::error::{Error, Result};
use spade::{DelaunayTriangulation, Point2, Triangulation as _};

/// Triangles counter-clockwise; `neighbors[t][i]` is across the edge opposite
/// vertex i, or [`NONE`] on the hull.
#[derive(Debug, Clone)]
pub struct Triangulation {
    pub tris: Vec<[u32; 3]>,
    pub neighbors: Vec<[u32; 3]>,
}

/// Delaunay triangulation of `points`; errors name non-finite or duplicate
/// points and report fewer than 3 points or all points collinear.
pub fn triangulate(points: &[[f64; 2]]) -> Result<Triangulation> {
    super::validate(points, 3, "2D Delaunay triangulation")?;
    let verts: Vec<Point2<f64>> = points.iter().map(|p| Point2::new(p[0], p[1])).collect();
    let dt = DelaunayTriangulation::<Point2<f64>>::bulk_load_stable(verts)
        .map_err(|e| Error::Pnm(format!("2D Delaunay triangulation failed: {e:?}")))?;
    if dt.num_inner_faces() == 0 {
        return Err(Error::Pnm("all points are collinear".into()));
    }
    // Inner faces have handle indices 1..; map them to 0-based triangle ids.
    let mut tris = Vec::with_capacity(dt.num_inner_faces());
    let mut neighbors = Vec::with_capacity(dt.num_inner_faces());
    for f in dt.inner_faces() {
        let v = f.vertices();
        tris.push(v.map(|h| h.fix().index() as u32));
        let e = f.adjacent_edges();
        neighbors.push(std::array::from_fn(|k| {
            e[(k + 1) % 3]
                .rev()
                .face()
                .as_inner()
                .map(|g| (g.fix().index() - 1) as u32)
                .unwrap_or(NONE)
        }));
    }
    Ok(Triangulation { tris, neighbors })
}
