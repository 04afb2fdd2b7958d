//! The pore network of a packing (Cao et al. 2024, sections 2.1-2.2): Delaunay
//! simplices of the particle centres, the sphericity filter \[N0], one pore
//! ball per simplex bounded by its simplex, its neighbours and the walls \[N1],
//! \[N10], merging of nested and coincident pores, and one pipe per pair of
//! neighbouring pores \[N2]-\[N6].

use super::pipe::{
    bacon, classify, cylinder, facet_hydraulic_factor, BaconParams, PipeGeometry, PipeKind,
};
use super::pore::{simplex_pore, Ball, PoreSite};
use super::spatial::BallGrid;
use super::walls::Wall;
use crate::delaunay::{planar, tetrahedralize, NONE};
use crate::error::{Error, Result};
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
    /// Distance between the pore centres.
    pub length: f64,
    /// Hydraulic conductance between the pore centres at viscosity 1 \[N11]:
    /// the hydraulic factors of the facets between them over the pipe length
    /// (flow rate per pressure difference: m^4 in 3D, m^3 per unit depth in 2D).
    pub conductance: f64,
    /// Throat (type A) or cylinder centroid (type B): what assigns the pipe to a cell.
    pub point: SVector<f64, D>,
}

/// Counts reported by the builder.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct NetworkStats {
    /// Delaunay simplices (tetrahedra in 3D, triangles in 2D).
    pub simplices: usize,
    /// Simplices below the sphericity threshold, dropped \[N0].
    pub flat_removed: usize,
    /// Simplices without an admissible tangent ball (overlapping particles).
    pub pore_failures: usize,
    /// Pores centred on a face of their simplex because the paper's tangent
    /// ball lies outside it (flat simplices at the hull, at walls) \[N10].
    pub pores_on_face: usize,
    /// Pores shrunk because a particle other than their simplex's vertices
    /// reached into them.
    pub pores_shrunk_by_particles: usize,
    /// Pores shrunk to stay on the fluid side of a wall.
    pub pores_shrunk_by_walls: usize,
    /// Pores dropped: centre on the solid side of a wall, or no clearance
    /// left after the shrinking.
    pub pores_dropped: usize,
    /// Pipes longer than the distance between the centroids of the simplices
    /// they join plus the reach of their pores (the extent of each pore's
    /// simplex and its merge radius): 0 when every pore centre lies in its
    /// simplex \[N10]; reported as a check.
    pub pipes_too_long: usize,
    /// Pores merged into a larger one (type C pairs and coincident pores).
    pub merged_c: usize,
    pub pipes_a: usize,
    pub pipes_b: usize,
    /// BACON throats moved to the end of the bond (see `PipeGeometry`).
    pub throats_clamped: usize,
    pub t_delaunay_s: f64,
}

/// How a pore was bounded (VTU point data `bounded`) \[N10].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PoreBound {
    /// The paper's tangent ball, inside its simplex and empty.
    Tangent = 0,
    /// Centred on a face of its simplex.
    Face = 1,
    /// Shrunk by a particle that is not a vertex of its simplex.
    Particle = 2,
    /// Shrunk by a wall.
    Wall = 3,
}

/// Pores (after merging) and pipes.
#[derive(Debug, Clone)]
pub struct Network<const D: usize> {
    pub pores: Vec<Ball<D>>,
    /// How each pore was bounded.
    pub bounds: Vec<PoreBound>,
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

impl NetworkParams {
    /// Refuses values outside their meaning: a sphericity (1 for the regular
    /// simplex) outside [0, 1], a BACON angle outside (0, pi/2) or a negative
    /// curvature exponent \[N3], a negative merge tolerance.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(Error::Pnm(m));
        if !(0.0..=1.0).contains(&self.sphericity_min) {
            return bad(format!(
                "sphericity_min (--sphericity) = {}: a sphericity lies in [0, 1]",
                self.sphericity_min
            ));
        }
        let beta = self.bacon.beta;
        if !(beta > 0.0 && beta < std::f64::consts::FRAC_PI_2) {
            return bad(format!(
                "bacon.beta (--bacon-beta-deg) = {} deg: the angle at which a bond meets its pore lies in (0, 90) deg",
                beta.to_degrees()
            ));
        }
        if !(self.bacon.n >= 0.0 && self.bacon.n.is_finite()) {
            return bad(format!(
                "bacon.n (--bacon-n) = {}: the curvature exponent must be finite and >= 0",
                self.bacon.n
            ));
        }
        if !(self.merge_tol >= 0.0 && self.merge_tol.is_finite()) {
            return bad(format!(
                "merge_tol = {}: must be finite and >= 0",
                self.merge_tol
            ));
        }
        Ok(())
    }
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

/// Sphericity of a simplex \[N0] (paper Eq. 1): in 3D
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

/// The tangent ball and the bounded pore of a simplex (`simplex_pore`).
type SimplexPores<const D: usize> = (Option<Ball<D>>, Option<(Ball<D>, PoreSite)>);

/// A simplex's final pore and how it was bounded, or why it has none.
type Bounded<const D: usize> = std::result::Result<(Ball<D>, PoreBound), Reject>;

/// Why a simplex has no pore.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Reject {
    /// Below the sphericity threshold [N0].
    Flat,
    /// No point of the simplex clear of its vertex balls.
    NoPore,
    /// Nothing left after the neighbours and walls bounded it.
    Dropped,
}

/// The simplex of each kept pore (the root of its merge class), in the
/// order of the kept pores.
fn kept_home(home: &[u32], new_id: &[u32], np: usize, parent: &mut [u32]) -> Vec<u32> {
    let mut out = vec![0u32; new_id.iter().filter(|&&v| v != NONE).count()];
    for p in 0..np as u32 {
        if find(parent, p) == p {
            out[new_id[p as usize] as usize] = home[p as usize];
        }
    }
    out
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

/// Root of `a` in a union-find forest, halving the path on the way.
pub(super) fn find(parent: &mut [u32], mut a: u32) -> u32 {
    while parent[a as usize] != a {
        let g = parent[parent[a as usize] as usize];
        parent[a as usize] = g;
        a = g;
    }
    a
}

/// Builds the network of the balls (centres `x`, radii `r`; radius 0 for
/// extra points such as wall contacts), its pores bounded by `walls`.
pub fn build<const D: usize>(
    x: &[SVector<f64, D>],
    r: &[f64],
    params: &NetworkParams,
    walls: &[Wall<D>],
) -> Result<Network<D>> {
    params.validate()?;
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
    let grid = BallGrid::new(x);
    let r_max = r.iter().copied().fold(0.0, f64::max);
    let centroid = |s: usize| -> SVector<f64, D> {
        verts[s * m..(s + 1) * m]
            .iter()
            .map(|&i| x[i as usize])
            .sum::<SVector<f64, D>>()
            / m as f64
    };
    // Pore ball per simplex that passes the sphericity filter, bounded by the
    // simplex [N10]: the tangent ball and the bounded pore of each.
    let found: Vec<Option<SimplexPores<D>>> = (0..ns)
        .into_par_iter()
        .map(|s| {
            let ids = &verts[s * m..(s + 1) * m];
            let mut xs = [SVector::<f64, D>::zeros(); 4];
            let mut rs = [0.0; 4];
            for (k, &i) in ids.iter().enumerate() {
                xs[k] = x[i as usize];
                rs[k] = r[i as usize];
            }
            (sphericity(&xs[..m]) >= params.sphericity_min)
                .then(|| simplex_pore(&xs[..m], &rs[..m]))
        })
        .collect();
    // Neighbouring simplices with the same tangent ball (cospherical balls, as
    // in a lattice, where any split of a cube is Delaunay) share one pore:
    // when the ball's centre lies in one of them, it is the pore of all.
    let same = |a: &Ball<D>, b: &Ball<D>| {
        let big = a.radius.max(b.radius);
        (a.center - b.center).norm() <= params.merge_tol * big
            && (a.radius - b.radius).abs() <= params.merge_tol * big
    };
    let mut group: Vec<u32> = (0..ns as u32).collect();
    for s in 0..ns {
        let Some((Some(a), _)) = &found[s] else {
            continue;
        };
        for k in 0..m {
            let t = nbrs[s * m + k];
            if t == NONE || (t as usize) < s {
                continue;
            }
            if let Some((Some(b), _)) = &found[t as usize] {
                if same(a, b) {
                    let (ra, rb) = (find(&mut group, s as u32), find(&mut group, t));
                    group[ra.max(rb) as usize] = ra.min(rb);
                }
            }
        }
    }
    let mut shared: Vec<Option<Ball<D>>> = vec![None; ns];
    for s in 0..ns {
        if let Some((_, Some((b, PoreSite::Tangent)))) = &found[s] {
            let g = find(&mut group, s as u32) as usize;
            shared[g].get_or_insert(*b);
        }
    }
    let roots: Vec<u32> = (0..ns as u32).map(|s| find(&mut group, s)).collect();
    // Then bounded by every other ball and by the walls.
    let balls: Vec<Bounded<D>> = (0..ns)
        .into_par_iter()
        .map(|s| {
            let Some((tangent, pore)) = &found[s] else {
                return Err(Reject::Flat);
            };
            let (mut ball, mut bound) = match (shared[roots[s] as usize], pore) {
                (_, Some((b, PoreSite::Tangent))) => (*b, PoreBound::Tangent),
                (Some(b), _) if tangent.is_some() => (b, PoreBound::Tangent),
                (_, Some((b, PoreSite::Face))) => (*b, PoreBound::Face),
                _ => return Err(Reject::NoPore),
            };
            let mut clear = ball.radius;
            grid.near(&ball.center, ball.radius + r_max, |j| {
                clear = clear.min((ball.center - x[j]).norm() - r[j]);
            });
            if clear < ball.radius * (1.0 - 1e-12) {
                ball.radius = clear;
                bound = PoreBound::Particle;
            }
            for w in walls {
                let c = w.clearance(&ball.center);
                if c < ball.radius {
                    ball.radius = c;
                    bound = PoreBound::Wall;
                }
            }
            if !(ball.radius > 0.0) {
                return Err(Reject::Dropped);
            }
            Ok((ball, bound))
        })
        .collect();
    drop(found);
    let count = |f: &dyn Fn(&Bounded<D>) -> bool| balls.iter().filter(|b| f(b)).count();
    stats.flat_removed = count(&|b| matches!(b, Err(Reject::Flat)));
    stats.pore_failures = count(&|b| matches!(b, Err(Reject::NoPore)));
    stats.pores_dropped = count(&|b| matches!(b, Err(Reject::Dropped)));
    stats.pores_on_face = count(&|b| matches!(b, Ok((_, PoreBound::Face))));
    stats.pores_shrunk_by_particles = count(&|b| matches!(b, Ok((_, PoreBound::Particle))));
    stats.pores_shrunk_by_walls = count(&|b| matches!(b, Ok((_, PoreBound::Wall))));
    let mut id = vec![NONE; ns];
    let mut pores: Vec<Ball<D>> = Vec::new();
    let mut bounds: Vec<PoreBound> = Vec::new();
    let mut home: Vec<u32> = Vec::new(); // the simplex of each pore
    for (s, b) in balls.iter().enumerate() {
        if let Ok((b, how)) = b {
            id[s] = pores.len() as u32;
            pores.push(*b);
            bounds.push(*how);
            home.push(s as u32);
        }
    }
    // Neighbouring pores: simplices sharing a face.
    let mut pairs: Vec<(u32, u32)> = Vec::new();
    // Per pair: the distance of the simplex centroids and the facet they
    // share (simplex s, the face opposite its vertex k).
    let mut pair_span: Vec<(f64, u32, u8)> = Vec::new();
    for s in 0..ns {
        for k in 0..m {
            let t = nbrs[s * m + k];
            if t != NONE && (t as usize) > s && id[s] != NONE && id[t as usize] != NONE {
                pairs.push((id[s], id[t as usize]));
                pair_span.push((
                    (centroid(s) - centroid(t as usize)).norm(),
                    s as u32,
                    k as u8,
                ));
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
    let mut kept_bounds = Vec::new();
    for p in 0..np as u32 {
        if find(&mut parent, p) == p {
            new_id[p as usize] = kept.len() as u32;
            kept.push(pores[p as usize]);
            kept_bounds.push(bounds[p as usize]);
        }
    }
    // Reach of a kept pore: how far its centre may lie from the centroid of
    // any simplex merged into it, given that it lies in its own simplex (the
    // extent of that simplex around its centroid, plus the merge radius: the
    // distance from that centroid to the farthest merged simplex's centroid).
    let extent = |s: usize| -> f64 {
        let g = centroid(s);
        verts[s * m..(s + 1) * m]
            .iter()
            .map(|&i| (x[i as usize] - g).norm())
            .fold(0.0, f64::max)
    };
    let mut reach: Vec<f64> = kept_home(&home, &new_id, np, &mut parent)
        .into_iter()
        .map(|s| extent(s as usize))
        .collect();
    let mut merge_radius = vec![0.0f64; kept.len()];
    for p in 0..np as u32 {
        let root = find(&mut parent, p);
        let k = new_id[root as usize] as usize;
        let d =
            (centroid(home[p as usize] as usize) - centroid(home[root as usize] as usize)).norm();
        merge_radius[k] = merge_radius[k].max(d);
    }
    for (r, m) in reach.iter_mut().zip(&merge_radius) {
        *r += m;
    }
    // One link per pair of kept pores, with the largest centroid distance of
    // the simplex pairs that join them and the sum of their facets' hydraulic
    // factors (facets in parallel).
    let joins: Vec<(u32, u32, f64, u32, u8)> = pairs
        .iter()
        .zip(&pair_span)
        .filter_map(|(&(a, b), &(span, s, k))| {
            let (a, b) = (
                new_id[find(&mut parent, a) as usize],
                new_id[find(&mut parent, b) as usize],
            );
            (a != b).then(|| (a.min(b), a.max(b), span, s, k))
        })
        .collect();
    // The hydraulic factor of each facet between its two final pores [N11].
    let facet_factor = |&(a, b, _, s, k): &(u32, u32, f64, u32, u8)| -> f64 {
        let mut fx = [SVector::<f64, D>::zeros(); 3];
        let mut fr = [0.0; 3];
        let ids = &verts[s as usize * m..(s as usize + 1) * m];
        for (slot, &v) in ids
            .iter()
            .enumerate()
            .filter(|&(j, _)| j != k as usize)
            .map(|(_, v)| v)
            .enumerate()
        {
            fx[slot] = x[v as usize];
            fr[slot] = r[v as usize];
        }
        facet_hydraulic_factor(
            &fx[..D],
            &fr[..D],
            &kept[a as usize].center,
            &kept[b as usize].center,
        )
    };
    let mut joins: Vec<(u32, u32, f64, f64)> = joins
        .par_iter()
        .map(|j| (j.0, j.1, j.2, facet_factor(j)))
        .collect();
    joins.sort_unstable_by(|p, q| (p.0, p.1).cmp(&(q.0, q.1)).then(p.2.total_cmp(&q.2)));
    let mut links: Vec<(u32, u32, f64, f64)> = Vec::with_capacity(joins.len());
    for j in joins {
        match links.last_mut() {
            Some(l) if (l.0, l.1) == (j.0, j.1) => {
                l.2 = l.2.max(j.2);
                l.3 += j.3;
            }
            _ => links.push(j),
        }
    }
    stats.pipes_too_long = links
        .iter()
        .filter(|&&(i, j, span, _)| {
            let d = (kept[i as usize].center - kept[j as usize].center).norm();
            d > (span + reach[i as usize] + reach[j as usize]) * (1.0 + 1e-12)
        })
        .count();
    let pipes: Vec<Pipe<D>> = links
        .par_iter()
        .map(|&(i, j, _, factor)| {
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
                length: d,
                conductance: factor / d,
                point: pi.center + direction * geometry.offset,
            }
        })
        .collect();
    stats.pipes_a = pipes.iter().filter(|p| p.kind == PipeKind::A).count();
    stats.pipes_b = pipes.iter().filter(|p| p.kind == PipeKind::B).count();
    stats.throats_clamped = pipes.iter().filter(|p| p.geometry.throat_clamped).count();
    Ok(Network {
        pores: kept,
        bounds: kept_bounds,
        pipes,
        stats,
    })
}
