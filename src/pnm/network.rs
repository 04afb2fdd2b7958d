//! The pore network of a packing (Cao et al. 2024, sections 2.1-2.2): Delaunay
//! simplices of the particle centres, the sphericity filter [N0], one pore
//! ball per simplex [N1], merging of nested and coincident pores, and one pipe
//! per pair of neighbouring pores [N2]-[N6].

use super::pipe::{bacon, classify, cylinder, BaconParams, PipeGeometry, PipeKind};
use super::pore::{pore_ball, Ball};
use crate::delaunay::{planar, tetrahedralize, NONE};
use crate::error::Result;
use nalgebra::SVector;
use rayon::prelude::*;

/// One pipe of the network, from pore `pores[0]` to pore `pores[1]`.
#[derive(Debug, Clone, Copy)]
pub struct Pipe<const D: usize> {
    pub pores: [u32; 2],
    pub kind: PipeKind,
    pub geometry: PipeGeometry,
    /// Unit vector from pore 0 to pore 1: the pipe direction n_p of Eq. 22.
    pub direction: SVector<f64, D>,
    /// Throat (type A) or cylinder centroid (type B): what assigns the pipe to a cell.
    pub point: SVector<f64, D>,
}

/// Counts reported by the builder.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct NetworkStats {
    /// Delaunay simplices (tetrahedra in 3D, triangles in 2D).
    pub simplices: usize,
    /// Simplices below the sphericity threshold, dropped [N0].
    pub flat_removed: usize,
    /// Simplices without an admissible tangent ball (overlapping particles).
    pub pore_failures: usize,
    /// Pores merged into a larger one (type C pairs and coincident pores).
    pub merged_c: usize,
    pub pipes_a: usize,
    pub pipes_b: usize,
    /// BACON throats moved to the end of the bond (see `PipeGeometry`).
    pub throats_clamped: usize,
    pub t_delaunay_s: f64,
}

/// Pores (after merging) and pipes.
#[derive(Debug, Clone)]
pub struct Network<const D: usize> {
    pub pores: Vec<Ball<D>>,
    pub pipes: Vec<Pipe<D>>,
    pub stats: NetworkStats,
}

/// Network-building parameters.
#[derive(Debug, Clone, Copy, serde::Serialize, serde::Deserialize)]
pub struct NetworkParams {
    /// Simplices with sphericity below this are dropped (paper: 0.1).
    pub sphericity_min: f64,
    pub bacon: BaconParams,
    /// Relative tolerance for coincident pores (same centre and radius).
    pub merge_tol: f64,
}

impl Default for NetworkParams {
    fn default() -> Self {
        NetworkParams {
            sphericity_min: 0.1,
            bacon: BaconParams::default(),
            merge_tol: 1e-9,
        }
    }
}

/// Sphericity of a simplex [N0] (paper Eq. 1): in 3D
/// theta = 4 pi (3V / 4 pi)^(2/3) / S (a regular tetrahedron gives 0.671); in
/// 2D the analogue 2 sqrt(pi A) / P, the perimeter of the disk of equal area
/// over the perimeter (an equilateral triangle gives 0.778).
pub fn sphericity<const D: usize>(x: &[SVector<f64, D>]) -> f64 {
    use std::f64::consts::PI;
    if D == 3 {
        let p = |k: usize| nalgebra::Vector3::new(x[k][0], x[k][1], x[k][2]);
        let (a, b, c, d) = (p(0), p(1), p(2), p(3));
        let v = ((b - a).cross(&(c - a)).dot(&(d - a)) / 6.0).abs();
        let s = 0.5
            * ((b - a).cross(&(c - a)).norm()
                + (b - a).cross(&(d - a)).norm()
                + (c - a).cross(&(d - a)).norm()
                + (c - b).cross(&(d - b)).norm());
        4.0 * PI * (3.0 * v / (4.0 * PI)).powf(2.0 / 3.0) / s
    } else {
        let (a, b, c) = (x[0], x[1], x[2]);
        let area = 0.5 * ((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])).abs();
        let per = (b - a).norm() + (c - b).norm() + (a - c).norm();
        2.0 * (PI * area).sqrt() / per
    }
}

/// Simplices (D+1 vertex ids each, flattened) and neighbours (same layout).
fn simplices<const D: usize>(pts: &[SVector<f64, D>]) -> Result<(Vec<u32>, Vec<u32>)> {
    if D == 3 {
        let p: Vec<[f64; 3]> = pts.iter().map(|v| [v[0], v[1], v[2]]).collect();
        let t = tetrahedralize(&p)?;
        Ok((
            t.tets.into_iter().flatten().collect(),
            t.neighbors.into_iter().flatten().collect(),
        ))
    } else {
        let p: Vec<[f64; 2]> = pts.iter().map(|v| [v[0], v[1]]).collect();
        let t = planar::triangulate(&p)?;
        Ok((
            t.tris.into_iter().flatten().collect(),
            t.neighbors.into_iter().flatten().collect(),
        ))
    }
}

/// Strict total order on pores used for merging: radius, then centre
/// (lexicographic), then id. Geometric first, so merging does not depend on
/// the numbering of particles.
fn greater<const D: usize>(balls: &[Ball<D>], a: u32, b: u32) -> bool {
    use std::cmp::Ordering::{Equal, Greater};
    let (x, y) = (&balls[a as usize], &balls[b as usize]);
    let mut o = x.radius.total_cmp(&y.radius);
    for k in 0..D {
        if o != Equal {
            break;
        }
        o = x.center[k].total_cmp(&y.center[k]);
    }
    if o == Equal {
        a > b
    } else {
        o == Greater
    }
}

fn find(parent: &mut [u32], mut a: u32) -> u32 {
    while parent[a as usize] != a {
        let g = parent[parent[a as usize] as usize];
        parent[a as usize] = g;
        a = g;
    }
    a
}

/// Builds the network of the balls (centres `x`, radii `r`; radius 0 for
/// extra points such as wall contacts).
pub fn build<const D: usize>(
    x: &[SVector<f64, D>],
    r: &[f64],
    params: &NetworkParams,
) -> Result<Network<D>> {
    let t0 = std::time::Instant::now();
    let (verts, nbrs) = simplices(x)?;
    let t_delaunay_s = t0.elapsed().as_secs_f64();
    let m = D + 1;
    let ns = verts.len() / m;
    let mut stats = NetworkStats {
        simplices: ns,
        t_delaunay_s,
        ..Default::default()
    };
    // Pore ball per simplex that passes the sphericity filter.
    let balls: Vec<std::result::Result<Ball<D>, bool>> = (0..ns)
        .into_par_iter()
        .map(|s| {
            let ids = &verts[s * m..(s + 1) * m];
            let mut xs = [SVector::<f64, D>::zeros(); 4];
            let mut rs = [0.0; 4];
            for (k, &i) in ids.iter().enumerate() {
                xs[k] = x[i as usize];
                rs[k] = r[i as usize];
            }
            if !(sphericity(&xs[..m]) >= params.sphericity_min) {
                return Err(true);
            }
            pore_ball(&xs[..m], &rs[..m]).ok_or(false)
        })
        .collect();
    stats.flat_removed = balls.iter().filter(|b| matches!(b, Err(true))).count();
    stats.pore_failures = balls.iter().filter(|b| matches!(b, Err(false))).count();
    let mut id = vec![NONE; ns];
    let mut pores: Vec<Ball<D>> = Vec::new();
    for (s, b) in balls.iter().enumerate() {
        if let Ok(b) = b {
            id[s] = pores.len() as u32;
            pores.push(*b);
        }
    }
    // Neighbouring pores: simplices sharing a face.
    let mut pairs: Vec<(u32, u32)> = Vec::new();
    for s in 0..ns {
        for k in 0..m {
            let t = nbrs[s * m + k];
            if t != NONE && (t as usize) > s && id[s] != NONE && id[t as usize] != NONE {
                pairs.push((id[s], id[t as usize]));
            }
        }
    }
    // Merge nested (type C) and coincident pores into the larger one, round by
    // round until none is left [N2]. Each pore goes to its greatest such
    // neighbour, so the result does not depend on the processing order.
    let np = pores.len();
    let mut parent: Vec<u32> = (0..np as u32).collect();
    loop {
        let mut target = vec![NONE; np];
        for &(a0, b0) in &pairs {
            let (a, b) = (find(&mut parent, a0), find(&mut parent, b0));
            if a == b {
                continue;
            }
            let (pa, pb) = (&pores[a as usize], &pores[b as usize]);
            let d = (pa.center - pb.center).norm();
            let big = pa.radius.max(pb.radius);
            let dr = (pa.radius - pb.radius).abs();
            let coincident = d <= params.merge_tol * big && dr <= params.merge_tol * big;
            if !(classify(d, pa.radius, pb.radius) == PipeKind::C || coincident) {
                continue;
            }
            let (small, large) = if greater(&pores, a, b) {
                (b, a)
            } else {
                (a, b)
            };
            let cur = target[small as usize];
            if cur == NONE || greater(&pores, large, cur) {
                target[small as usize] = large;
            }
        }
        let mut merged = 0;
        for s in 0..np {
            if target[s] != NONE {
                parent[s] = target[s];
                merged += 1;
            }
        }
        if merged == 0 {
            break;
        }
        stats.merged_c += merged;
    }
    // Compact the surviving pores and build one pipe per neighbouring pair.
    let mut new_id = vec![NONE; np];
    let mut kept = Vec::new();
    for p in 0..np as u32 {
        if find(&mut parent, p) == p {
            new_id[p as usize] = kept.len() as u32;
            kept.push(pores[p as usize]);
        }
    }
    let mut links: Vec<(u32, u32)> = pairs
        .iter()
        .filter_map(|&(a, b)| {
            let (a, b) = (
                new_id[find(&mut parent, a) as usize],
                new_id[find(&mut parent, b) as usize],
            );
            (a != b).then(|| (a.min(b), a.max(b)))
        })
        .collect();
    links.sort_unstable();
    links.dedup();
    let pipes: Vec<Pipe<D>> = links
        .par_iter()
        .map(|&(i, j)| {
            let (pi, pj) = (&kept[i as usize], &kept[j as usize]);
            let delta = pj.center - pi.center;
            let d = delta.norm();
            let kind = classify(d, pi.radius, pj.radius);
            let geometry = match kind {
                PipeKind::A => bacon(D, d, pi.radius, pj.radius, &params.bacon),
                _ => cylinder(D, d, pi.radius, pj.radius),
            };
            let direction = delta / d;
            Pipe {
                pores: [i, j],
                kind,
                geometry,
                direction,
                point: pi.center + direction * geometry.offset,
            }
        })
        .collect();
    stats.pipes_a = pipes.iter().filter(|p| p.kind == PipeKind::A).count();
    stats.pipes_b = pipes.iter().filter(|p| p.kind == PipeKind::B).count();
    stats.throats_clamped = pipes.iter().filter(|p| p.geometry.throat_clamped).count();
    Ok(Network {
        pores: kept,
        pipes,
        stats,
    })
}
