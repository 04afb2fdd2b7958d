//! Delaunay tetrahedralization of points in 3D (and, in `planar`, triangulation
//! in 2D through spade).
//!
//! Incremental Bowyer–Watson insertion (Bowyer 1981, Watson 1981) in BRIO +
//! Hilbert order, visibility walk for point location, and exact adaptive
//! predicates (Shewchuk 1997, through the `robust` crate). Points outside the
//! current hull are handled with "ghost" tetrahedra that join each hull face to
//! a vertex at infinity, so no bounding box is needed and the hull is exact.
//!
//! Degenerate input (four or more cospherical points, as in every cube of a
//! simple cubic lattice) is resolved by symbolic perturbation of the lifting
//! map: point q is lifted to |q|^2 + eps^(rank q), ranks in lexicographic
//! order (Edelsbrunner & Mücke 1990; Devillers & Teillaud 2011, the scheme
//! CGAL uses). The result is a triangulation of the convex hull with no
//! zero-volume tetrahedron that is Delaunay for the unperturbed points, and it
//! does not depend on the order of the input.

mod exact;
mod hilbert;
pub mod planar;

pub use hilbert::brio_order;

use crate::error::{Error, Result};
use robust::Coord3D;

/// Marks "no tetrahedron" (a hull face) in neighbour lists.
pub const NONE: u32 = u32::MAX;
/// The vertex at infinity of ghost tetrahedra.
const INF: u32 = u32::MAX;
/// Vertex entry of a freed tetrahedron slot.
const DEAD: u32 = u32::MAX - 1;
/// Conflict-cache states (low two bits of `Builder::mark`).
const TESTED: u32 = 1;
const CONFLICT: u32 = 2;
const QUEUED: u32 = 3;

/// A tetrahedralization. Tetrahedra are positively oriented:
/// det[b - a, c - a, d - a] > 0 (the VTK convention); `neighbors[t][i]` is the
/// tetrahedron across the face opposite vertex i, or [`NONE`] on the hull.
#[derive(Debug, Clone)]
pub struct Tetrahedralization {
    pub tets: Vec<[u32; 4]>,
    pub neighbors: Vec<[u32; 4]>,
    /// Tetrahedra whose exact orientation is zero; 0 by construction, counted
    /// so that benchmarks can report it against other codes.
    pub flat: usize,
}

impl Tetrahedralization {
    /// Checks the structure against `points`: every tetrahedron positively
    /// oriented, neighbours reciprocal and sharing a face, and every interior
    /// face locally Delaunay (the opposite vertex not strictly inside the
    /// circumsphere). Returns the total volume, which equals the hull volume.
    pub fn verify(&self, points: &[[f64; 3]]) -> std::result::Result<f64, String> {
        let p = |i: u32| &points[i as usize];
        let mut volume = 0.0;
        for (t, w) in self.tets.iter().enumerate() {
            let o = orient(p(w[0]), p(w[1]), p(w[2]), p(w[3]));
            if !(o > 0.0) {
                return Err(format!("tetrahedron {t} {w:?} has orientation {o}"));
            }
            volume += tet_volume(p(w[0]), p(w[1]), p(w[2]), p(w[3]));
            for i in 0..4 {
                let nb = self.neighbors[t][i];
                if nb == NONE {
                    continue;
                }
                let Some(back) = self.neighbors[nb as usize]
                    .iter()
                    .position(|&x| x == t as u32)
                else {
                    return Err(format!("tetrahedron {nb} does not point back to {t}"));
                };
                let u = self.tets[nb as usize];
                let shared = (0..4).filter(|&k| k != i).all(|k| u.contains(&w[k]));
                if !shared || u.contains(&w[i]) {
                    return Err(format!("tetrahedra {t} and {nb} do not share face {i}"));
                }
                let s = insphere(p(w[0]), p(w[1]), p(w[2]), p(w[3]), p(u[back]));
                if s > 0.0 {
                    return Err(format!(
                        "face {i} of tetrahedron {t} is not locally Delaunay (vertex {} inside)",
                        u[back]
                    ));
                }
            }
        }
        Ok(volume)
    }
}

/// Volume of the tetrahedron (a, b, c, d), positive for positive orientation.
pub fn tet_volume(a: &[f64; 3], b: &[f64; 3], c: &[f64; 3], d: &[f64; 3]) -> f64 {
    let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
    let w = [d[0] - a[0], d[1] - a[1], d[2] - a[2]];
    (u[0] * (v[1] * w[2] - v[2] * w[1]) - u[1] * (v[0] * w[2] - v[2] * w[0])
        + u[2] * (v[0] * w[1] - v[1] * w[0]))
        / 6.0
}

fn c3(p: &[f64; 3]) -> Coord3D<f64> {
    Coord3D {
        x: p[0],
        y: p[1],
        z: p[2],
    }
}

/// Exact sign of det[b - a, c - a, d - a] (six times the signed volume).
/// Shewchuk's orient3d has the opposite sign convention.
#[inline]
pub fn orient(a: &[f64; 3], b: &[f64; 3], c: &[f64; 3], d: &[f64; 3]) -> f64 {
    -robust::orient3d(c3(a), c3(b), c3(c), c3(d))
}

/// Exact in-sphere test for a positively oriented (`orient` > 0) tetrahedron:
/// positive when e is strictly inside its circumsphere.
#[inline]
fn insphere(a: &[f64; 3], b: &[f64; 3], c: &[f64; 3], d: &[f64; 3], e: &[f64; 3]) -> f64 {
    -robust::insphere(c3(a), c3(b), c3(c), c3(d), c3(e))
}

fn lex_less(a: &[f64; 3], b: &[f64; 3]) -> bool {
    a.partial_cmp(b) == Some(std::cmp::Ordering::Less)
}

/// Checks Delaunay input in any dimension: finite coordinates, at least
/// `min` points, no duplicates. Errors name the points.
pub(crate) fn validate<const D: usize>(points: &[[f64; D]], min: usize, what: &str) -> Result<()> {
    if let Some(i) = points.iter().position(|p| p.iter().any(|c| !c.is_finite())) {
        return Err(Error::Pnm(format!(
            "point {i} has a non-finite coordinate {:?}",
            points[i]
        )));
    }
    if points.len() < min {
        return Err(Error::Pnm(format!(
            "a {what} needs at least {min} points, got {}",
            points.len()
        )));
    }
    let mut idx: Vec<u32> = (0..points.len() as u32).collect();
    idx.sort_unstable_by(|&a, &b| {
        points[a as usize]
            .partial_cmp(&points[b as usize])
            .unwrap()
            .then(a.cmp(&b))
    });
    for w in idx.windows(2) {
        if points[w[0] as usize] == points[w[1] as usize] {
            return Err(Error::Pnm(format!(
                "points {} and {} coincide at {:?}",
                w[0], w[1], points[w[0] as usize]
            )));
        }
    }
    Ok(())
}

/// Delaunay tetrahedralization of `points` (ids are indices into `points`).
/// Errors name the offending points: non-finite, duplicate, fewer than four,
/// or all coplanar.
pub fn tetrahedralize(points: &[[f64; 3]]) -> Result<Tetrahedralization> {
    validate(points, 4, "3D Delaunay tetrahedralization")?;
    if points.len() > (DEAD - 1) as usize {
        return Err(Error::Pnm(format!("{} points is too many", points.len())));
    }
    let order = brio_order(points);
    let mut b = Builder::new(points);
    let start = b.initial_tetrahedron(&order)?;
    for (k, &pi) in order.iter().enumerate() {
        if start.contains(&k) {
            continue;
        }
        b.insert(pi);
    }
    Ok(b.finish())
}

struct Builder<'a> {
    p: &'a [[f64; 3]],
    v: Vec<[u32; 4]>,
    n: Vec<[u32; 4]>,
    free: Vec<u32>,
    /// Conflict-test cache per tetrahedron: (epoch << 2) | TESTED, CONFLICT or QUEUED.
    mark: Vec<u32>,
    epoch: u32,
    last: u32,
    rng: crate::rng::Rng,
    stack: Vec<u32>,
    cavity: Vec<u32>,
    boundary: Vec<(u32, u8, u32)>,
    /// Edge-matching table: (edge key, tetrahedron, face, stamp).
    edge_table: Vec<(u64, u32, u32, u32)>,
    scratch: exact::Scratch,
}

impl<'a> Builder<'a> {
    fn new(p: &'a [[f64; 3]]) -> Self {
        let cap = 7 * p.len() + 16;
        Builder {
            p,
            v: Vec::with_capacity(cap),
            n: Vec::with_capacity(cap),
            free: Vec::new(),
            mark: Vec::with_capacity(cap),
            epoch: 0,
            last: 0,
            rng: crate::rng::Rng::new(1),
            stack: Vec::new(),
            cavity: Vec::new(),
            boundary: Vec::new(),
            edge_table: Vec::new(),
            scratch: exact::Scratch::default(),
        }
    }

    #[inline]
    fn pt(&self, i: u32) -> &[f64; 3] {
        &self.p[i as usize]
    }

    /// `orient` of tetrahedron `t` with vertex `i` replaced by point `q`.
    #[inline]
    fn orient_with(&self, t: u32, i: usize, q: u32) -> f64 {
        let mut w = self.v[t as usize];
        w[i] = q;
        orient(self.pt(w[0]), self.pt(w[1]), self.pt(w[2]), self.pt(w[3]))
    }

    /// Picks four non-coplanar points among the first of `order`, builds the
    /// first tetrahedron and its four ghosts. Returns the positions used.
    fn initial_tetrahedron(&mut self, order: &[u32]) -> Result<[usize; 4]> {
        let p = |k: usize| &self.p[order[k] as usize];
        let i0 = 0;
        let i1 = 1;
        let collinear = |a: &[f64; 3], b: &[f64; 3], c: &[f64; 3]| {
            let proj = |x: usize, y: usize| {
                robust::orient2d(
                    robust::Coord { x: a[x], y: a[y] },
                    robust::Coord { x: b[x], y: b[y] },
                    robust::Coord { x: c[x], y: c[y] },
                ) == 0.0
            };
            proj(0, 1) && proj(1, 2) && proj(0, 2)
        };
        let i2 = (2..order.len())
            .find(|&k| !collinear(p(i0), p(i1), p(k)))
            .ok_or_else(|| Error::Pnm("all points are collinear".into()))?;
        let i3 = (2..order.len())
            .find(|&k| k != i2 && orient(p(i0), p(i1), p(i2), p(k)) != 0.0)
            .ok_or_else(|| {
                Error::Pnm(format!(
                    "all points are coplanar (with points {}, {}, {}): use the 2D variant",
                    order[i0], order[i1], order[i2]
                ))
            })?;
        let mut t = [order[i0], order[i1], order[i2], order[i3]];
        if orient(self.pt(t[0]), self.pt(t[1]), self.pt(t[2]), self.pt(t[3])) < 0.0 {
            t.swap(0, 1);
        }
        self.v.push(t);
        self.n.push([1, 2, 3, 4]);
        self.mark.push(0);
        for i in 0..4 {
            // Ghost across face i: replace vertex i by infinity and flip the
            // orientation, so that "INF replaced by q" is positive for q outside.
            let mut g = t;
            g[i] = INF;
            let (a, b) = match i {
                0 => (1, 2),
                _ => (0, if i == 1 { 2 } else { 1 }),
            };
            g.swap(a, b);
            self.v.push(g);
            self.n.push([NONE; 4]);
            self.mark.push(0);
        }
        // Wire ghosts to the finite tetrahedron and to each other.
        for g in 1..5u32 {
            let j = self.v[g as usize].iter().position(|&x| x == INF).unwrap();
            self.n[g as usize][j] = 0;
        }
        self.link_all_by_faces(&[1, 2, 3, 4]);
        self.last = 0;
        Ok([i0, i1, i2, i3])
    }

    /// Connects tetrahedra of `ts` that share a face (used once, at start).
    fn link_all_by_faces(&mut self, ts: &[u32]) {
        for &a in ts {
            for &b in ts {
                if a == b {
                    continue;
                }
                for i in 0..4 {
                    let mut fa: Vec<u32> = (0..4)
                        .filter(|&k| k != i)
                        .map(|k| self.v[a as usize][k])
                        .collect();
                    fa.sort_unstable();
                    let vb = self.v[b as usize];
                    if fa.iter().all(|x| vb.contains(x)) {
                        self.n[a as usize][i] = b;
                    }
                }
            }
        }
    }

    /// Conflict of the finite tetrahedron `t` with point `q` under the
    /// symbolic perturbation (see the module comment).
    fn finite_conflict(&mut self, t: u32, q: u32) -> bool {
        let w = self.v[t as usize];
        let p = self.p;
        let pt = |i: u32| &p[i as usize];
        // Our orientation is opposite to Shewchuk's, hence the minus sign.
        let s = -exact::insphere(
            &mut self.scratch,
            pt(w[0]),
            pt(w[1]),
            pt(w[2]),
            pt(w[3]),
            pt(q),
        );
        if s != 0.0 {
            return s > 0.0;
        }
        // Cospherical: the sign is that of the derivative of the lifted
        // determinant by the lift of the most perturbed point (largest in
        // lexicographic order) whose coefficient is non-zero. For vertex i the
        // coefficient is orient(t with vertex i replaced by q); for q itself it
        // is -orient(t) < 0 (outside).
        // Visit the five points from lexicographically largest down.
        let five = [w[0], w[1], w[2], w[3], q];
        let mut done = [false; 5];
        for _ in 0..5 {
            let mut best = usize::MAX;
            for k in 0..5 {
                if !done[k] && (best == usize::MAX || lex_less(pt(five[best]), pt(five[k]))) {
                    best = k;
                }
            }
            done[best] = true;
            if best == 4 {
                return false;
            }
            let o = self.orient_with(t, best, q);
            if o != 0.0 {
                return o > 0.0;
            }
        }
        unreachable!("the perturbation always decides")
    }

    fn conflict(&mut self, t: u32, q: u32) -> bool {
        let m = self.mark[t as usize];
        if m >> 2 == self.epoch {
            return m & CONFLICT != 0;
        }
        let w = self.v[t as usize];
        let c = match w.iter().position(|&x| x == INF) {
            None => self.finite_conflict(t, q),
            Some(j) => {
                let o = self.orient_with(t, j, q);
                if o != 0.0 {
                    o > 0.0
                } else {
                    // On the plane of a hull face: in conflict exactly when the
                    // finite tetrahedron behind that face is.
                    let f = self.n[t as usize][j];
                    self.conflict(f, q)
                }
            }
        };
        self.mark[t as usize] = (self.epoch << 2) | if c { CONFLICT } else { TESTED };
        c
    }

    /// Visibility walk from the last created tetrahedron to one that contains
    /// `q`, or to a ghost whose hull face `q` sees.
    fn locate(&mut self, q: u32) -> u32 {
        let mut t = self.last;
        'walk: loop {
            let start = self.rng.below(4) as usize;
            for k in 0..4 {
                let i = (start + k) & 3;
                if self.orient_with(t, i, q) < 0.0 {
                    t = self.n[t as usize][i];
                    if self.v[t as usize].contains(&INF) {
                        return t;
                    }
                    continue 'walk;
                }
            }
            return t;
        }
    }

    fn alloc(&mut self, v: [u32; 4]) -> u32 {
        if let Some(t) = self.free.pop() {
            self.v[t as usize] = v;
            self.n[t as usize] = [NONE; 4];
            t
        } else {
            self.v.push(v);
            self.n.push([NONE; 4]);
            self.mark.push(0);
            (self.v.len() - 1) as u32
        }
    }

    fn insert(&mut self, q: u32) {
        let t0 = self.locate(q);
        self.epoch += 1;
        self.mark[t0 as usize] = (self.epoch << 2) | QUEUED;
        self.stack.clear();
        self.cavity.clear();
        self.boundary.clear();
        self.stack.push(t0);
        while let Some(t) = self.stack.pop() {
            self.cavity.push(t);
            for i in 0..4 {
                let nb = self.n[t as usize][i];
                if self.conflict(nb, q) {
                    let m = &mut self.mark[nb as usize];
                    if *m & QUEUED != QUEUED {
                        *m |= QUEUED;
                        self.stack.push(nb);
                    }
                } else {
                    self.boundary.push((t, i as u8, nb));
                }
            }
        }
        // Star the cavity from q: one new tetrahedron per boundary face. The
        // three faces of a new tetrahedron through q are matched with those of
        // its new neighbours by their two other vertices (an edge of the
        // cavity boundary, shared by exactly two boundary faces), through a
        // small open-addressing table that is cleared by stamping.
        let boundary = std::mem::take(&mut self.boundary);
        let want = (boundary.len() * 4).next_power_of_two().max(64);
        if self.edge_table.len() < want {
            self.edge_table = vec![(0, 0, 0, 0); want];
        }
        let mask = self.edge_table.len() - 1;
        let shift = 64 - self.edge_table.len().trailing_zeros();
        let stamp = self.epoch;
        let mut open = 0usize;
        for &(t, i, nb) in &boundary {
            let i = i as usize;
            let mut w = self.v[t as usize];
            w[i] = q;
            let nt = self.alloc(w);
            self.n[nt as usize][i] = nb;
            let back = self.n[nb as usize].iter().position(|&x| x == t).unwrap();
            self.n[nb as usize][back] = nt;
            for j in 0..4 {
                if j == i {
                    continue;
                }
                let (mut a, mut b) = (u32::MAX, u32::MAX);
                for k in 0..4 {
                    if k != i && k != j {
                        if a == u32::MAX {
                            a = w[k];
                        } else {
                            b = w[k];
                        }
                    }
                }
                let key = (u64::from(a.min(b)) << 32) | u64::from(a.max(b));
                let mut h = (key.wrapping_mul(0x9e37_79b9_7f4a_7c15) >> shift) as usize;
                loop {
                    let e = &mut self.edge_table[h];
                    if e.3 != stamp {
                        *e = (key, nt, j as u32, stamp);
                        open += 1;
                        break;
                    }
                    if e.0 == key && e.1 != NONE {
                        let (ot, oj) = (e.1, e.2 as usize);
                        e.1 = NONE; // matched: leave a tombstone for probing
                        open -= 1;
                        self.n[nt as usize][j] = ot;
                        self.n[ot as usize][oj] = nt;
                        break;
                    }
                    h = (h + 1) & mask;
                }
            }
            if !w.contains(&INF) {
                self.last = nt;
            }
        }
        debug_assert_eq!(open, 0, "cavity boundary is not closed");
        self.boundary = boundary;
        for k in 0..self.cavity.len() {
            let t = self.cavity[k];
            self.v[t as usize] = [DEAD; 4];
            self.free.push(t);
        }
    }

    fn finish(self) -> Tetrahedralization {
        let mut new_id = vec![NONE; self.v.len()];
        let mut tets = Vec::new();
        for (t, w) in self.v.iter().enumerate() {
            if w[0] != DEAD && !w.contains(&INF) {
                new_id[t] = tets.len() as u32;
                tets.push(*w);
            }
        }
        let mut neighbors = Vec::with_capacity(tets.len());
        for (t, w) in self.v.iter().enumerate() {
            if new_id[t] != NONE {
                let _ = w;
                neighbors.push(self.n[t].map(|nb| new_id[nb as usize]));
            }
        }
        let flat = tets
            .iter()
            .filter(|w| {
                orient(
                    &self.p[w[0] as usize],
                    &self.p[w[1] as usize],
                    &self.p[w[2] as usize],
                    &self.p[w[3] as usize],
                ) == 0.0
            })
            .count();
        Tetrahedralization {
            tets,
            neighbors,
            flat,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lifted_det(q: [[f64; 3]; 5]) -> f64 {
        let m = nalgebra::Matrix5::from_fn(|r, c| match c {
            0..=2 => q[r][c],
            3 => q[r][0].powi(2) + q[r][1].powi(2) + q[r][2].powi(2),
            _ => 1.0,
        });
        m.determinant()
    }

    #[test]
    fn insphere_sign_is_minus_the_lifted_determinant() {
        // The perturbation rule is derived from the lifted 5x5 determinant L;
        // check the sign relation it relies on: insphere = -L in our convention.
        let mut rng = crate::rng::Rng::new(7);
        let mut u = || rng.uniform();
        for _ in 0..200 {
            let q: [[f64; 3]; 5] = std::array::from_fn(|_| [u(), u(), u()]);
            if orient(&q[0], &q[1], &q[2], &q[3]) <= 0.0 {
                continue;
            }
            let l = lifted_det(q);
            if l.abs() < 1e-6 {
                continue;
            }
            let s = insphere(&q[0], &q[1], &q[2], &q[3], &q[4]);
            assert_eq!(s > 0.0, l < 0.0, "L = {l}, insphere = {s}");
        }
    }
}
