//! From the network to one permeability tensor per fluid cell (Cao et al.
//! 2024, sections 2.3-2.4 and Eq. 25): pipes assigned to cells by their
//! throat or centroid (the particle centroid method), cell porosity,
//! Kozeny-Carman mean permeability \[N7] and the pipe-weighted tensor \[N9].

use super::network::Pipe;
use super::overlap::{ball_box, disk_rectangle};
use crate::error::{Error, Result};
use crate::mesh::Mesh;
use crate::tensor::Vec3;
use nalgebra::{Matrix3, SVector};
use rayon::prelude::*;

/// The fluid cells.
#[derive(Debug, Clone, Copy)]
pub enum FluidCells<'a> {
    /// Axis-aligned Cartesian grid (first D entries used), cells numbered
    /// x fastest. Exact overlap porosity; a point on a cell face (to a
    /// relative 1e-9 of the cell size) is shared equally by the cells that
    /// meet there, so that symmetric packings give symmetric tensors.
    Grid {
        lo: [f64; 3],
        hi: [f64; 3],
        n: [usize; 3],
    },
    /// Any Darcy mesh of the same dimension: point location in its (convex)
    /// cells; porosity from particle centres only.
    Mesh(&'a Mesh),
}

/// How the cell porosity is computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PorosityMethod {
    /// Exact volume of each particle inside each cell (default).
    Overlap,
    /// Whole particle volume in the cell that holds its centre.
    Centroid,
    /// On any mesh: a particle inside its centre's cell counts there whole;
    /// one that crosses a single face plane of it gives the spherical cap
    /// beyond to the neighbour (exact while the cap stays in that cell);
    /// one that crosses more is split by a fixed quadrature of the ball
    /// (`BALL_SHELLS` x `BALL_DIRECTIONS` equal-volume points located one by
    /// one). The part outside every cell is dropped. Exact volume
    /// sums; the cube shares of tests/porosity_sampled.rs come within 1.2 %
    /// of the mean particle volume (1.6 % for another random set).
    Sampled,
}

/// The sampled ball of `PorosityMethod::Sampled`: shells of equal volume ...
pub const BALL_SHELLS: usize = 8;
/// ... with this many points each (a spherical Fibonacci set in 3D, equal
/// angles in 2D, turned by the golden angle from shell to shell).
pub const BALL_DIRECTIONS: usize = 64;

impl std::str::FromStr for PorosityMethod {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "overlap" => Ok(PorosityMethod::Overlap),
            "centroid" => Ok(PorosityMethod::Centroid),
            "sampled" => Ok(PorosityMethod::Sampled),
            o => Err(Error::Pnm(format!(
                "porosity '{o}': use overlap, centroid or sampled"
            ))),
        }
    }
}

/// Which particle radius enters Kozeny-Carman.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MeanRadius {
    /// Mean radius of all particles (the paper and PFC).
    Global,
    /// Mean radius of the particles centred in the cell (global if none).
    Cell,
}

impl std::str::FromStr for MeanRadius {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "global" => Ok(MeanRadius::Global),
            "cell" => Ok(MeanRadius::Cell),
            o => Err(Error::Pnm(format!("mean radius '{o}': use global or cell"))),
        }
    }
}

/// Permeability of one fluid cell.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CellTensor {
    pub phi: f64,
    pub kbar: f64,
    /// Full tensor; in 2D the third row and column are zero.
    pub k: Matrix3<f64>,
    /// Number of pipes assigned (fractional where a throat lies on a face).
    pub pipes: f64,
    /// No pipe in the cell: K = kbar I.
    pub fallback: bool,
    /// Pipe volume over pore volume, sum V_pipe / (phi V_cell): at most 1 when
    /// the pipes fit the pores as paper Eq. 13 assumes.
    pub pipe_volume_ratio: f64,
    /// The cell's network-flow trace / d, when the model or magnitude uses
    /// the network \[N11].
    pub network_kbar: Option<f64>,
}

/// Kozeny-Carman mean permeability \[N7] (paper Eq. 25d):
/// kbar = phi^3 (2 r_e)^2 / (180 (1 - phi)^2), with phi capped at `cap`.
pub fn kozeny_carman(phi: f64, r_e: f64, cap: f64) -> f64 {
    let p = phi.min(cap);
    p.powi(3) * (2.0 * r_e).powi(2) / (180.0 * (1.0 - p).powi(2))
}

/// Relative tolerance for a point on a grid face.
const FACE_TOL: f64 = 1e-9;

impl FluidCells<'_> {
    pub fn n_cells(&self, dim: usize) -> usize {
        match self {
            FluidCells::Grid { n, .. } => n[..dim].iter().product(),
            FluidCells::Mesh(m) => m.n_cells(),
        }
    }

    pub fn cell_volume(&self, dim: usize, c: usize) -> f64 {
        match self {
            FluidCells::Grid { lo, hi, n } => {
                (0..dim).map(|k| (hi[k] - lo[k]) / n[k] as f64).product()
            }
            FluidCells::Mesh(m) => m.cell_volume(c),
        }
    }

    /// Checks the grid against the dimension.
    pub fn validate(&self, dim: usize) -> Result<()> {
        match self {
            FluidCells::Grid { lo, hi, n } => {
                if n[..dim].iter().map(|&v| v as u64).product::<u64>() > u32::MAX as u64 {
                    return Err(Error::Pnm(format!(
                        "cell grid {:?} has more than 2^32 cells",
                        &n[..dim]
                    )));
                }
                for k in 0..dim {
                    if !(hi[k] > lo[k]) || !lo[k].is_finite() || !hi[k].is_finite() || n[k] == 0 {
                        return Err(Error::Pnm(format!(
                            "cell grid axis {k}: box [{}, {}] with {} cells is empty",
                            lo[k], hi[k], n[k]
                        )));
                    }
                }
                Ok(())
            }
            FluidCells::Mesh(m) if m.dim() != dim => Err(Error::Pnm(format!(
                "the mesh is {}D but the particles are {dim}D",
                m.dim()
            ))),
            FluidCells::Mesh(_) => Ok(()),
        }
    }

    /// Cell box of grid cell `c`.
    fn grid_box(
        lo: &[f64; 3],
        hi: &[f64; 3],
        n: &[usize; 3],
        dim: usize,
        c: usize,
    ) -> ([f64; 3], [f64; 3]) {
        let mut idx = [0usize; 3];
        let mut rest = c;
        for k in 0..dim {
            idx[k] = rest % n[k];
            rest /= n[k];
        }
        let mut a = [0.0; 3];
        let mut b = [0.0; 3];
        for k in 0..dim {
            let h = (hi[k] - lo[k]) / n[k] as f64;
            a[k] = lo[k] + h * idx[k] as f64;
            b[k] = if idx[k] + 1 == n[k] {
                hi[k]
            } else {
                lo[k] + h * (idx[k] + 1) as f64
            };
        }
        (a, b)
    }
}

/// Cells holding a point, sharing it equally (up to 2^D cells on grid
/// faces, edges and corners); empty when the point is outside all cells.
#[derive(Debug, Clone, Copy, Default)]
pub struct Located {
    pub n: u8,
    cells: [u32; 8],
}

impl Located {
    /// (cell, weight) pairs; the weights sum to 1.
    pub fn iter(&self) -> impl Iterator<Item = (usize, f64)> + '_ {
        let w = 1.0 / self.n.max(1) as f64;
        self.cells[..self.n as usize]
            .iter()
            .map(move |&c| (c as usize, w))
    }
}

/// The cells of `cells` holding the point `x` (`loc` for a mesh, from
/// `MeshLocator::new`), with equal weights on shared grid faces.
pub fn locate(cells: &FluidCells, loc: Option<&MeshLocator>, dim: usize, x: &[f64]) -> Located {
    let mut out = Located::default();
    match cells {
        FluidCells::Grid { lo, hi, n } => {
            // Per axis: one index, or two on a face (to FACE_TOL of the cell size).
            let mut axes = [[0usize; 2]; 3];
            let mut count = [0usize; 3];
            for k in 0..dim {
                let s = (x[k] - lo[k]) / (hi[k] - lo[k]) * n[k] as f64;
                let i = s.floor();
                let f = s - i;
                let i = i as i64;
                let other = if f < FACE_TOL {
                    Some(i - 1)
                } else if 1.0 - f < FACE_TOL {
                    Some(i + 1)
                } else {
                    None
                };
                for j in std::iter::once(i).chain(other) {
                    if j >= 0 && (j as usize) < n[k] {
                        axes[k][count[k]] = j as usize;
                        count[k] += 1;
                    }
                }
                if count[k] == 0 {
                    return out;
                }
            }
            out.n = 1;
            let mut stride = 1;
            for k in 0..dim {
                let prev = out.n as usize;
                let mut next = [0u32; 8];
                let mut m = 0;
                for &c in &out.cells[..prev] {
                    for &j in &axes[k][..count[k]] {
                        next[m] = c + (j * stride) as u32;
                        m += 1;
                    }
                }
                out.cells = next;
                out.n = m as u8;
                stride *= n[k];
            }
            out
        }
        FluidCells::Mesh(m) => {
            if let Some(c) = loc.and_then(|l| l.find(m, x)) {
                out.cells[0] = c as u32;
                out.n = 1;
            }
            out
        }
    }
}

/// Point location in a mesh of convex cells: a uniform bucket grid of cell
/// bounding boxes, then the face half-space test.
pub struct MeshLocator {
    lo: Vec3,
    h: Vec3,
    n: [usize; 3],
    buckets: Vec<Vec<u32>>,
    /// Every cell's face planes as (outward unit normal, offset): p is on
    /// the inner side of a plane when n.p <= offset. Kept together per cell
    /// (`plane_start`), so that a containment test reads one short run of
    /// memory instead of the mesh's face tables.
    planes: Vec<[f64; 4]>,
    plane_start: Vec<u32>,
    /// Per cell: the half-space tolerance, 1e-12 of its diameter.
    tol: Vec<f64>,
}

impl MeshLocator {
    /// The bucket grid of `m`'s cells.
    pub fn new(m: &Mesh) -> Self {
        let (lo, hi) = m.bounding_box();
        let dim = m.dim();
        let mut planes = Vec::new();
        let mut plane_start = vec![0u32];
        let mut tol = Vec::with_capacity(m.n_cells());
        for c in 0..m.n_cells() {
            tol.push(1e-12 * m.cell_diameter(c));
            for &(f, sign) in m.cell_faces(c) {
                let nrm = m.face_normal(f) * sign;
                planes.push([nrm[0], nrm[1], nrm[2], nrm.dot(&m.face_centroid(f))]);
            }
            plane_start.push(planes.len() as u32);
        }
        // About one bucket per cell, and at least 16 per axis: the few large
        // cells of a coarse mesh then share few buckets.
        let per = (m.n_cells() as f64).powf(1.0 / dim as f64).ceil().max(16.0) as usize;
        let mut n = [1usize; 3];
        let mut h = Vec3::new(1.0, 1.0, 1.0);
        for k in 0..dim {
            n[k] = per;
            h[k] = ((hi[k] - lo[k]) / per as f64).max(f64::MIN_POSITIVE);
        }
        let mut buckets = vec![Vec::new(); n[0] * n[1] * n[2]];
        let mut locator = MeshLocator {
            lo,
            h,
            n,
            buckets: Vec::new(),
            planes,
            plane_start,
            tol,
        };
        for c in 0..m.n_cells() {
            let mut a = [0usize; 3];
            let mut b = [0usize; 3];
            for k in 0..dim {
                let xs = m.cell_nodes(c).iter().map(|&v| m.nodes()[v][k]);
                let (mn, mx) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                    (a.min(v), b.max(v))
                });
                a[k] = (((mn - lo[k]) / h[k]).floor().max(0.0) as usize).min(n[k] - 1);
                b[k] = (((mx - lo[k]) / h[k]).floor().max(0.0) as usize).min(n[k] - 1);
            }
            for i in a[0]..=b[0] {
                for j in a[1]..=b[1] {
                    for l in a[2]..=b[2] {
                        if !locator.separated(c, [i, j, l], dim) {
                            buckets[i + n[0] * (j + n[1] * l)].push(c as u32);
                        }
                    }
                }
            }
        }
        locator.buckets = buckets;
        locator
    }

    /// Whether a face plane of cell c leaves the whole box of bucket `b`
    /// outside the cell (its bounding box overlaps the bucket, the cell does
    /// not). The buckets along the grid's edges reach one bucket further,
    /// as `bucket` clamps there.
    fn separated(&self, c: usize, b: [usize; 3], dim: usize) -> bool {
        let mut lo = [0.0; 3];
        let mut hi = [0.0; 3];
        for k in 0..dim {
            let first = if b[k] == 0 { -1.0 } else { b[k] as f64 };
            let last = if b[k] + 1 == self.n[k] {
                b[k] as f64 + 2.0
            } else {
                b[k] as f64 + 1.0
            };
            lo[k] = self.lo[k] + first * self.h[k];
            hi[k] = self.lo[k] + last * self.h[k];
        }
        let margin = self.tol[c] + 1e-9 * (0..dim).map(|k| self.h[k]).fold(0.0, f64::max);
        self.cell_planes(c).iter().any(|q| {
            // The box's corner least far along the normal.
            let nearest: f64 = (0..dim)
                .map(|k| q[k] * if q[k] >= 0.0 { lo[k] } else { hi[k] })
                .sum();
            nearest - q[3] > margin
        })
    }

    /// The face planes of cell c (see `planes`).
    fn cell_planes(&self, c: usize) -> &[[f64; 4]] {
        &self.planes[self.plane_start[c] as usize..self.plane_start[c + 1] as usize]
    }

    /// The bucket of a coordinate along axis k, clamped to the grid; None
    /// more than one bucket outside it.
    fn bucket(&self, k: usize, v: f64) -> Option<usize> {
        let s = ((v - self.lo[k]) / self.h[k]).floor();
        if s < -1.0 || s > self.n[k] as f64 {
            return None;
        }
        Some((s.max(0.0) as usize).min(self.n[k] - 1))
    }

    /// Whether cell c holds p (every face plane within the cell's tolerance).
    fn contains(&self, c: usize, p: &Vec3) -> bool {
        let tol = self.tol[c];
        self.cell_planes(c)
            .iter()
            .all(|q| q[0] * p[0] + q[1] * p[1] + q[2] * p[2] <= q[3] + tol)
    }

    fn point(m: &Mesh, x: &[f64]) -> Vec3 {
        let mut p = Vec3::zeros();
        for k in 0..m.dim() {
            p[k] = x[k];
        }
        p
    }

    fn find(&self, m: &Mesh, x: &[f64]) -> Option<usize> {
        let mut b = [0usize; 3];
        for k in 0..m.dim() {
            b[k] = self.bucket(k, x[k])?;
        }
        let p = Self::point(m, x);
        self.buckets[b[0] + self.n[0] * (b[1] + self.n[1] * b[2])]
            .iter()
            .map(|&c| c as usize)
            .find(|&c| self.contains(c, &p))
    }

    /// The cells of the buckets that the box [lo, hi] touches, in increasing
    /// order without repeats: every cell that can hold a point of the box.
    fn candidates(&self, m: &Mesh, lo: &[f64], hi: &[f64], out: &mut Vec<u32>) {
        out.clear();
        let mut a = [0usize; 3];
        let mut b = [0usize; 3];
        for k in 0..m.dim() {
            a[k] = self.bucket(k, lo[k].max(self.lo[k])).unwrap_or(0);
            b[k] = self.bucket(k, hi[k]).unwrap_or(self.n[k] - 1);
        }
        for l in a[2]..=b[2] {
            for j in a[1]..=b[1] {
                for i in a[0]..=b[0] {
                    out.extend_from_slice(&self.buckets[i + self.n[0] * (j + self.n[1] * l)]);
                }
            }
        }
        out.sort_unstable();
        out.dedup();
    }
}

/// Per-cell inputs gathered from the particles.
pub(crate) struct CellSolids {
    pub solid: Vec<f64>,
    pub radius_sum: Vec<f64>,
    pub count: Vec<usize>,
    pub r_max: Vec<f64>,
}

/// Solid volume, radius sums and largest radius per cell; `located`, when
/// given, holds the cells of every centre (`locate`), found by the caller.
pub(crate) fn cell_solids<const D: usize>(
    cells: &FluidCells,
    loc: Option<&MeshLocator>,
    x: &[SVector<f64, D>],
    r: &[f64],
    porosity: PorosityMethod,
    located: Option<&[Located]>,
) -> Result<CellSolids> {
    if let Some(l) = located {
        if l.len() != x.len() {
            return Err(Error::Pnm(format!(
                "{} located centres for {} particles",
                l.len(),
                x.len()
            )));
        }
    }
    let nc = cells.n_cells(D);
    let ball_volume = |r: f64| ball_volume(D, r);
    if porosity == PorosityMethod::Overlap && matches!(cells, FluidCells::Mesh(_)) {
        return Err(Error::NotImplemented(
            "overlap porosity on a general mesh; use porosity = \"sampled\" or \"centroid\", or a Cartesian cell grid".into(),
        ));
    }
    let own_locator;
    let loc = match (cells, loc) {
        (FluidCells::Mesh(m), None) => {
            own_locator = MeshLocator::new(m);
            Some(&own_locator)
        }
        _ => loc,
    };
    let ball = (porosity == PorosityMethod::Sampled).then(|| unit_ball_points(D));
    // One particle's shares (cell, volume), appended to `out`.
    let shares_of = |p: usize, at: &Located, out: &mut Vec<(u32, f64)>| {
        let xp = x[p].as_slice();
        if porosity == PorosityMethod::Centroid {
            return;
        }
        match cells {
            // On a grid, `Sampled` is the exact overlap too.
            FluidCells::Grid { lo, hi, n } => {
                if grid_quick_shares(lo, hi, n, D, xp, r[p], out) {
                    return;
                }
                let mut a = [0usize; 3];
                let mut b = [0usize; 3];
                for k in 0..D {
                    let h = (hi[k] - lo[k]) / n[k] as f64;
                    let i0 = ((xp[k] - r[p] - lo[k]) / h).floor().max(0.0) as usize;
                    let i1 = (((xp[k] + r[p] - lo[k]) / h).floor().max(0.0) as usize).min(n[k] - 1);
                    a[k] = i0.min(n[k] - 1);
                    b[k] = i1;
                }
                let (kmax, kmin) = if D == 3 { (b[2], a[2]) } else { (0, 0) };
                for kk in kmin..=kmax {
                    for j in a[1]..=b[1] {
                        for i in a[0]..=b[0] {
                            let c = i + n[0] * (j + n[1] * kk);
                            let (bl, bh) = FluidCells::grid_box(lo, hi, n, D, c);
                            let v = if D == 3 {
                                ball_box([xp[0], xp[1], xp[2]], r[p], bl, bh)
                            } else {
                                disk_rectangle([xp[0], xp[1]], r[p], [bl[0], bl[1]], [bh[0], bh[1]])
                            };
                            out.push((c as u32, v));
                        }
                    }
                }
            }
            FluidCells::Mesh(m) => {
                if let Some(ball) = &ball {
                    sampled_shares(m, loc, at, xp, r[p], ball_volume(r[p]), ball, out);
                }
            }
        }
    };
    // The particles in fixed chunks in parallel, each chunk's shares in one
    // buffer, then summed in particle order: the sums (and every porosity)
    // do not depend on the thread count.
    const CHUNK: usize = 256;
    type Chunk = (Vec<Located>, Vec<usize>, Vec<(u32, f64)>);
    let chunks: Vec<Chunk> = (0..x.len().div_ceil(CHUNK))
        .into_par_iter()
        .map(|k| {
            let range = k * CHUNK..((k + 1) * CHUNK).min(x.len());
            let mut at = Vec::with_capacity(range.len());
            let mut ends = Vec::with_capacity(range.len());
            let mut shares = Vec::with_capacity(2 * range.len());
            for p in range {
                let here = match located {
                    Some(l) => l[p],
                    None => locate(cells, loc, D, x[p].as_slice()),
                };
                shares_of(p, &here, &mut shares);
                at.push(here);
                ends.push(shares.len());
            }
            (at, ends, shares)
        })
        .collect();
    let mut acc = CellSolids {
        solid: vec![0.0; nc],
        radius_sum: vec![0.0; nc],
        count: vec![0; nc],
        r_max: vec![0.0; nc],
    };
    for (k, (at, ends, shares)) in chunks.iter().enumerate() {
        let mut start = 0;
        for (j, (here, &end)) in at.iter().zip(ends).enumerate() {
            let p = k * CHUNK + j;
            // The centre's cell(s): radius statistics and centroid porosity.
            for (c, w) in here.iter() {
                acc.radius_sum[c] += w * r[p];
                acc.count[c] += 1;
                acc.r_max[c] = acc.r_max[c].max(r[p]);
                if porosity == PorosityMethod::Centroid {
                    acc.solid[c] += w * ball_volume(r[p]);
                }
            }
            for &(c, v) in &shares[start..end] {
                acc.solid[c as usize] += v;
            }
            start = end;
        }
    }
    Ok(acc)
}

/// The volume of a ball (area of a disk) of radius r.
fn ball_volume(dim: usize, r: f64) -> f64 {
    if dim == 3 {
        4.0 / 3.0 * std::f64::consts::PI * r.powi(3)
    } else {
        std::f64::consts::PI * r * r
    }
}

/// The part of a ball (disk) of radius r beyond a plane (line) at distance
/// d < r from its centre: the cap pi h^2 (3r - h) / 3 with h = r - d, in 2D
/// the segment r^2 a - d s, s = sqrt(h (2r - h)) the half chord and
/// a = atan2(s, d) the half angle (written with h so that a cap of height
/// near 0 does not come from acos near 1).
fn ball_cap(dim: usize, r: f64, d: f64) -> f64 {
    let h = r - d;
    if dim == 3 {
        std::f64::consts::PI * h * h * (3.0 * r - h) / 3.0
    } else {
        let s = (h * (2.0 * r - h)).sqrt();
        r * r * s.atan2(d) - d * s
    }
}

/// The exact overlaps of a ball with the grid cells when they are simple:
/// the whole ball in its centre's cell when it crosses none of the cell's
/// face planes, or that cell less the cap beyond the one plane it crosses
/// and the cap in the neighbour (outside the grid: dropped). The cap is
/// pi h^2 (3r - h) / 3 with h = r - d (2D: the circular segment
/// r^2 acos(d/r) - d sqrt(r^2 - d^2)); it lies in the neighbour whole while
/// the neighbour is at least r wide across the face, since the ball crosses
/// no other plane. Appends the shares to `out` and returns true, or returns
/// false (appending nothing) when the general integrals are needed.
fn grid_quick_shares(
    lo: &[f64; 3],
    hi: &[f64; 3],
    n: &[usize; 3],
    dim: usize,
    x: &[f64],
    r: f64,
    out: &mut Vec<(u32, f64)>,
) -> bool {
    let volume = ball_volume(dim, r);
    let mut idx = [0usize; 3];
    let mut stride = [1usize; 3];
    let mut c = 0;
    for k in 0..dim {
        let h = (hi[k] - lo[k]) / n[k] as f64;
        let s = ((x[k] - lo[k]) / h).floor();
        if !(s >= 0.0 && s < n[k] as f64) {
            return false;
        }
        idx[k] = s as usize;
        if k > 0 {
            stride[k] = stride[k - 1] * n[k - 1];
        }
        c += idx[k] * stride[k];
    }
    let (a, b) = FluidCells::grid_box(lo, hi, n, dim, c);
    // (axis, side, distance) of the face planes the ball crosses.
    let mut crossed = None;
    for k in 0..dim {
        for (side, d) in [(0, x[k] - a[k]), (1, b[k] - x[k])] {
            if d < 0.0 {
                return false;
            }
            if d < r {
                if crossed.is_some() {
                    return false;
                }
                crossed = Some((k, side, d));
            }
        }
    }
    let Some((k, side, d)) = crossed else {
        out.push((c as u32, volume));
        return true;
    };
    let cap = ball_cap(dim, r, d);
    let neighbour = if side == 0 {
        idx[k].checked_sub(1)
    } else {
        Some(idx[k] + 1).filter(|&i| i < n[k])
    };
    if neighbour.is_some() && (hi[k] - lo[k]) / (n[k] as f64) < r {
        return false;
    }
    out.push((c as u32, volume - cap));
    if let Some(i) = neighbour {
        out.push(((c - idx[k] * stride[k] + i * stride[k]) as u32, cap));
    }
    true
}

/// Whether the regions beyond two face planes meet inside a ball: the
/// planes at distances si, sj < r from its centre with unit outward normals
/// at cosine g. The nearest point of {n_i.y >= s_i, n_j.y >= s_j} to the
/// centre is the foot on one plane when it lies beyond the other (then the
/// caps meet, that foot being inside the ball), else the nearest point of
/// the planes' intersection line, at |a n_i + b n_j| with a + g b = s_i,
/// g a + b = s_j. Opposite parallel planes of a convex cell never meet.
fn caps_disjoint(g: f64, si: f64, sj: f64, r: f64) -> bool {
    let det = 1.0 - g * g;
    if det <= 1e-12 {
        return g < 0.0;
    }
    if si * g >= sj || sj * g >= si {
        return false;
    }
    let a = (si - g * sj) / det;
    let b = (sj - g * si) / det;
    a * a + b * b + 2.0 * g * a * b >= r * r
}

/// The points of the sampled unit ball (`PorosityMethod::Sampled`), in D
/// coordinates padded with zeros: shell k at radius ((k + 1/2) / K)^(1/D)
/// (equal volumes), directions spread evenly on the sphere (circle).
fn unit_ball_points(dim: usize) -> Vec<[f64; 3]> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    let mut pts = Vec::with_capacity(BALL_SHELLS * BALL_DIRECTIONS);
    for k in 0..BALL_SHELLS {
        let rho = ((k as f64 + 0.5) / BALL_SHELLS as f64).powf(1.0 / dim as f64);
        let turn = golden * k as f64;
        for j in 0..BALL_DIRECTIONS {
            let t = (j as f64 + 0.5) / BALL_DIRECTIONS as f64;
            pts.push(if dim == 3 {
                let z = 1.0 - 2.0 * t;
                let s = (1.0 - z * z).sqrt();
                let a = golden * j as f64 + turn;
                [rho * s * a.cos(), rho * s * a.sin(), rho * z]
            } else {
                let a = 2.0 * std::f64::consts::PI * t + turn;
                [rho * a.cos(), rho * a.sin(), 0.0]
            });
        }
    }
    pts
}

/// A particle's volume shares on a mesh (`PorosityMethod::Sampled`) [N8]:
/// all of `volume` to its centre's cell when the ball lies inside it (every
/// face plane at least r away; the cells are convex); the ball less the caps
/// beyond the face planes it crosses, each cap to the neighbour across its
/// face, when no two caps overlap inside the ball; else the ball's sample
/// points located one by one, each carrying volume / points.
#[allow(clippy::too_many_arguments)]
fn sampled_shares(
    m: &Mesh,
    loc: Option<&MeshLocator>,
    at: &Located,
    x: &[f64],
    r: f64,
    volume: f64,
    ball: &[[f64; 3]],
    out: &mut Vec<(u32, f64)>,
) {
    let Some(loc) = loc else { return };
    let dim = m.dim();
    let mut centre = Vec3::zeros();
    for k in 0..dim {
        centre[k] = x[k];
    }
    if at.n == 1 {
        let c = at.iter().next().expect("one cell").0;
        // The face planes the ball crosses: (face, outward normal, distance).
        let mut crossed = [(0usize, Vec3::zeros(), 0.0f64); 8];
        let mut count = 0;
        let mut simple = true;
        for (&(f, _), q) in m.cell_faces(c).iter().zip(loc.cell_planes(c)) {
            let n = Vec3::new(q[0], q[1], q[2]);
            let d = q[3] - n.dot(&centre);
            if d < r {
                if count == crossed.len() || d < 0.0 {
                    simple = false;
                    break;
                }
                crossed[count] = (f, n, d);
                count += 1;
            }
        }
        let crossed = &crossed[..count];
        // Each cap beyond a crossed plane goes to the neighbour across that
        // face (outside the mesh on the boundary) when no two caps overlap
        // inside the ball: then the ball's part in its cell is exactly the
        // ball less the caps (the cell is the intersection of its face
        // half-spaces). V_cap = pi h^2 (3 r - h) / 3 with h = r - d (in 2D
        // the circular segment r^2 acos(d / r) - d sqrt(r^2 - d^2)).
        let disjoint = |i: usize, j: usize| {
            let ((_, ni, si), (_, nj, sj)) = (crossed[i], crossed[j]);
            caps_disjoint(ni.dot(&nj), si, sj, r)
        };
        if simple && (0..count).all(|i| (i + 1..count).all(|j| disjoint(i, j))) {
            // The centre's cell first, its share the ball less the caps.
            let own = out.len();
            out.push((c as u32, volume));
            for &(f, _, d) in crossed {
                let cap = ball_cap(dim, r, d);
                out[own].1 -= cap;
                let [a, b] = m.face_cells(f);
                let other = if a == c { b } else { a };
                if other != crate::mesh::NO_CELL {
                    out.push((other as u32, cap));
                }
            }
            return;
        }
    }
    let w = volume / ball.len() as f64;
    // The cells that can hold a sample point: those of the buckets under the
    // ball's box that no face plane separates from the ball, the centre's
    // cell first (it holds most points; a point on a shared face, where the
    // order would matter, has measure zero). Of each, only the planes that
    // cut the ball can reject a point x + r q: (n, n.x - offset), the point
    // being inside when n.x - offset + r n.q <= 0; every other plane is at
    // least r away on the inner side.
    let mut candidates = Vec::new();
    let lo: Vec<f64> = (0..dim).map(|k| x[k] - r).collect();
    let hi: Vec<f64> = (0..dim).map(|k| x[k] + r).collect();
    loc.candidates(m, &lo, &hi, &mut candidates);
    let own = at.iter().next().map(|(c, _)| c as u32);
    if let Some(own) = own {
        candidates.retain(|&c| c != own);
        candidates.insert(0, own);
    }
    let mut cells = Vec::with_capacity(candidates.len());
    let mut cuts: Vec<[f64; 4]> = Vec::new();
    let mut ends = Vec::with_capacity(candidates.len());
    'cells: for &c in &candidates {
        let start = cuts.len();
        let tol = loc.tol[c as usize];
        for q in loc.cell_planes(c as usize) {
            let a = q[0] * centre[0] + q[1] * centre[1] + q[2] * centre[2] - q[3] - tol;
            if a >= r {
                cuts.truncate(start);
                continue 'cells;
            }
            if a > -r {
                cuts.push([q[0], q[1], q[2], a]);
            }
        }
        cells.push(c);
        ends.push(cuts.len());
    }
    let mut points = vec![0u32; cells.len()];
    for q in ball {
        let mut start = 0;
        for (i, &end) in ends.iter().enumerate() {
            let inside = cuts[start..end]
                .iter()
                .all(|u| u[3] + r * (u[0] * q[0] + u[1] * q[1] + u[2] * q[2]) <= 0.0);
            if inside {
                points[i] += 1;
                break;
            }
            start = end;
        }
    }
    for (&c, &k) in cells.iter().zip(&points) {
        if k > 0 {
            out.push((c, k as f64 * w));
        }
    }
}

/// Weighted sums of pipe volumes per cell: (sum w V, sum w V n n^T, sum w).
pub(crate) fn pipe_sums<const D: usize>(
    cells: &FluidCells,
    loc: Option<&MeshLocator>,
    pipes: &[Pipe<D>],
) -> (Vec<f64>, Vec<Matrix3<f64>>, Vec<f64>, usize) {
    let nc = cells.n_cells(D);
    let mut v = vec![0.0; nc];
    let mut vnn = vec![Matrix3::zeros(); nc];
    let mut count = vec![0.0; nc];
    let mut outside = 0;
    let located: Vec<Located> = pipes
        .par_iter()
        .map(|p| locate(cells, loc, D, p.point.as_slice()))
        .collect();
    for (p, cs) in pipes.iter().zip(&located) {
        if cs.n == 0 {
            outside += 1;
        }
        let mut nn = Matrix3::zeros();
        for i in 0..D {
            for j in 0..D {
                nn[(i, j)] = p.direction[i] * p.direction[j];
            }
        }
        for (c, w) in cs.iter() {
            v[c] += w * p.geometry.volume;
            vnn[c] += nn * (w * p.geometry.volume);
            count[c] += w;
        }
    }
    (v, vnn, count, outside)
}

/// Porosity and mean particle radius of every cell \[N8]: phi = 1 - solid
/// volume / cell volume (exact sphere-cell overlap on a grid, or the
/// centroid rule), the mean radius of the particles centred in the cell
/// (0 where none is). Fails naming the first cell with phi <= 0.
pub fn cell_porosity<const D: usize>(
    cells: &FluidCells,
    x: &[SVector<f64, D>],
    r: &[f64],
    method: PorosityMethod,
) -> Result<(Vec<f64>, Vec<f64>)> {
    let loc = match cells {
        FluidCells::Mesh(m) => Some(MeshLocator::new(m)),
        FluidCells::Grid { .. } => None,
    };
    cell_porosity_located(cells, loc.as_ref(), x, r, method)
}

/// `cell_porosity` with the locator of a mesh's cells built once by the
/// caller (`MeshLocator::new`; None for a grid).
pub fn cell_porosity_located<const D: usize>(
    cells: &FluidCells,
    loc: Option<&MeshLocator>,
    x: &[SVector<f64, D>],
    r: &[f64],
    method: PorosityMethod,
) -> Result<(Vec<f64>, Vec<f64>)> {
    cell_porosity_from(cells, D, cell_solids(cells, loc, x, r, method, None)?)
}

/// Porosity and mean radius per cell from the particles' `CellSolids`.
pub(crate) fn cell_porosity_from(
    cells: &FluidCells,
    dim: usize,
    s: CellSolids,
) -> Result<(Vec<f64>, Vec<f64>)> {
    let mut phi = Vec::with_capacity(s.solid.len());
    for (c, &solid) in s.solid.iter().enumerate() {
        let vol = cells.cell_volume(dim, c);
        let p = 1.0 - solid / vol;
        if !(p > 0.0) {
            return Err(Error::Pnm(format!(
                "cell {c}: porosity {p:.4} <= 0 (solid volume {solid:.4e} in a cell of {vol:.4e})"
            )));
        }
        phi.push(p);
    }
    let mean = (0..phi.len())
        .map(|c| {
            if s.count[c] > 0 {
                s.radius_sum[c] / s.count[c] as f64
            } else {
                0.0
            }
        })
        .collect();
    Ok((phi, mean))
}
