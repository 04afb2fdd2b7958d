//! Pore-network model: from particle centres and radii to one anisotropic
//! permeability tensor per fluid cell (Cao et al. 2024, section 2, with the
//! corrections listed in docs/theory.md, \[N0]-\[N9]).
//!
//! Pipeline: Delaunay simplices of the (selected) particle centres plus extra
//! radius-0 points (given, and the particle-wall contact points of the
//! walls) -> sphericity filter -> pore ball per simplex, bounded by the
//! simplex, the other balls and the walls \[N10] -> merge
//! nested and coincident pores -> pipes A/B between neighbouring pores ->
//! pipes to cells by throat/centroid -> porosity, Kozeny-Carman kbar ->
//! K = d kbar / (sum V) sum V n n^T per cell.
//!
//! The same code runs in 2D (disks, triangles, 2x2 tensors with trace 2 kbar)
//! and 3D through the const dimension `D`; a 2D run builds no 3D structure.

pub mod cells;
pub mod files;
pub mod flow;
pub mod network;
pub mod overlap;
pub mod pipe;
pub mod pore;
pub mod spatial;
pub mod walls;

pub use cells::{CellTensor, FluidCells, MeanRadius, PorosityMethod};
pub use flow::NetworkFlow;
pub use network::{Network, NetworkParams, NetworkStats, Pipe, PoreBound};
pub use pipe::{BaconParams, PipeKind};
pub use pore::Ball;
pub use walls::Wall;

use crate::error::{Error, Result};
use crate::tensor::Permeability;
use nalgebra::{Matrix3, SVector};

/// Where the shape (the normalised tensor) of a cell's permeability comes
/// from \[N12].
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum TensorModel {
    /// The paper's Eq. 22: pipe directions weighted by pipe volume.
    #[serde(rename = "eq22")]
    Eq22,
    /// The network-flow tensor of the cell \[N11].
    #[serde(rename = "network")]
    Network,
}

/// Where the magnitude (trace / d) of a cell's permeability comes from \[N12].
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Magnitude {
    /// The paper's Kozeny-Carman kbar (Eq. 25d) \[N7].
    #[serde(rename = "kozeny-carman")]
    KozenyCarman,
    /// The network-flow tensor's own trace / d \[N11].
    #[serde(rename = "network")]
    Network,
}

impl std::str::FromStr for TensorModel {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "eq22" => Ok(TensorModel::Eq22),
            "network" => Ok(TensorModel::Network),
            o => Err(Error::Pnm(format!("model '{o}': use eq22 or network"))),
        }
    }
}

impl std::str::FromStr for Magnitude {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "kozeny-carman" => Ok(Magnitude::KozenyCarman),
            "network" => Ok(Magnitude::Network),
            o => Err(Error::Pnm(format!(
                "magnitude '{o}': use kozeny-carman or network"
            ))),
        }
    }
}

/// All parameters of the tensor builder.
#[derive(Debug, Clone, Copy, serde::Serialize, serde::Deserialize)]
pub struct PnmParams {
    pub network: NetworkParams,
    pub porosity: PorosityMethod,
    pub mean_radius: MeanRadius,
    /// Porosity cap of Kozeny-Carman (paper: 0.7).
    pub phi_cap: f64,
    /// Build the network from particles with radius >= this only (the
    /// coarse skeleton of a gap-graded mixture); porosity still counts all.
    pub network_radius_min: Option<f64>,
    /// A network particle whose surface is within this fraction of its
    /// radius from a wall gives a contact point on the wall \[N10].
    pub wall_contact_gap: f64,
    /// Shape and magnitude of the cell tensors \[N12].
    pub model: TensorModel,
    pub magnitude: Magnitude,
    /// Boundary layer of the network-flow solves where the network ends
    /// (default: one mean network-particle diameter) \[N11].
    pub flow_margin: Option<f64>,
}

impl PnmParams {
    /// The boundary layer of the network-flow solves: `flow_margin`, or one
    /// mean network-particle diameter \[N11].
    pub fn flow_margin_for(&self, network_radius_mean: f64) -> f64 {
        self.flow_margin.unwrap_or(2.0 * network_radius_mean)
    }
}

impl Default for PnmParams {
    fn default() -> Self {
        PnmParams {
            network: NetworkParams::default(),
            porosity: PorosityMethod::Overlap,
            mean_radius: MeanRadius::Global,
            phi_cap: 0.7,
            network_radius_min: None,
            wall_contact_gap: 0.05,
            model: TensorModel::Eq22,
            magnitude: Magnitude::KozenyCarman,
            flow_margin: None,
        }
    }
}

/// Particles: centres and radii, in D dimensions.
#[derive(Debug, Clone)]
pub struct Packing<const D: usize> {
    pub centers: Vec<SVector<f64, D>>,
    pub radii: Vec<f64>,
}

impl<const D: usize> Packing<D> {
    /// Checks finiteness and positive radii; errors name the particle.
    pub fn validate(&self) -> Result<()> {
        if self.centers.len() != self.radii.len() {
            return Err(Error::Pnm(format!(
                "{} centres but {} radii",
                self.centers.len(),
                self.radii.len()
            )));
        }
        for (i, (c, &r)) in self.centers.iter().zip(&self.radii).enumerate() {
            if c.iter().any(|v| !v.is_finite()) {
                return Err(Error::Pnm(format!(
                    "particle {i}: non-finite centre {:?}",
                    c.as_slice()
                )));
            }
            if !(r > 0.0) || !r.is_finite() {
                return Err(Error::Pnm(format!(
                    "particle {i}: radius {r} is not positive"
                )));
            }
        }
        Ok(())
    }
}

/// What the builder reports (printed as JSON by `seepage pnm`).
#[derive(Debug, Clone, serde::Serialize)]
pub struct PnmReport {
    pub dim: usize,
    pub particles: usize,
    /// Particles wholly outside the box of the cells: they count in no cell's
    /// porosity (they still carry network pores); a warning says so.
    pub particles_outside: usize,
    /// Points the network was built on (selected particles + extra points).
    pub network_points: usize,
    /// Mean radius of the network particles (not the extra points).
    pub network_radius_mean: f64,
    /// Delaunay simplices: tetrahedra in 3D, triangles in 2D.
    pub tetrahedra: usize,
    pub flat_removed: usize,
    pub pore_failures: usize,
    /// Pores centred on a face of their simplex (the paper's tangent ball
    /// lay outside it) \[N10].
    pub pores_on_face: usize,
    pub pores_shrunk_by_particles: usize,
    pub pores_shrunk_by_walls: usize,
    pub pores_dropped: usize,
    /// Particle-wall contact points added to the network.
    pub wall_contact_points: usize,
    pub pipes_too_long: usize,
    pub pores: usize,
    pub pipes_a: usize,
    pub pipes_b: usize,
    pub merged_c: usize,
    pub throats_clamped: usize,
    /// Pipes whose throat/centroid lies outside every cell (not assigned).
    pub pipes_outside: usize,
    pub cells: usize,
    pub cells_fallback: usize,
    /// Cells whose pipe volume exceeds their pore volume phi V (paper Eq. 13
    /// has the pipes fill the pores).
    pub cells_pipe_volume_over_pore_volume: usize,
    /// Largest and median per-cell ratio sum V_pipe / (phi V_cell).
    pub pipe_volume_ratio_max: f64,
    pub pipe_volume_ratio_median: f64,
    pub kbar_min: f64,
    pub kbar_max: f64,
    pub phi_min: f64,
    pub phi_max: f64,
    /// Violations of the cell-size rule (paper Eq. 11) and similar notes.
    pub warnings: Vec<String>,
    pub t_delaunay_s: f64,
    pub t_total_s: f64,
}

/// Network, per-cell tensors and report. The tensors are the model's raw
/// output (a cell crossed by pipes of one direction only gets a rank-one
/// Eq. 22 tensor); `permeabilities` is where they become a Darcy problem's.
#[derive(Debug, Clone)]
pub struct PnmResult<const D: usize> {
    pub network: Network<D>,
    pub cells: Vec<CellTensor>,
    pub report: PnmReport,
}

impl<const D: usize> PnmResult<D> {
    /// The cell tensors as a Darcy problem takes them: each checked to be
    /// finite, symmetric and positive definite; the first cell that is not
    /// is named, with its porosity and pipe count. Scenes, `seepage pnm` and
    /// the coupling all take their tensors from here.
    pub fn permeabilities(&self) -> Result<Vec<Permeability>> {
        self.cells
            .iter()
            .enumerate()
            .map(|(c, t)| {
                Permeability::new(D, t.k).map_err(|e| Error::Permeability {
                    cell: c,
                    reason: format!(
                        "the pore-network tensor is not usable ({e}); phi = {:.4}, {} pipes",
                        t.phi, t.pipes
                    ),
                })
            })
            .collect()
    }

    /// The cell porosities.
    pub fn porosities(&self) -> Vec<f64> {
        self.cells.iter().map(|c| c.phi).collect()
    }
}

/// Runs the whole pipeline. `extra_points` join the network as radius-0
/// points; `walls` bound the pores and add the contact points of the network
/// particles that touch them \[N10].
pub fn build<const D: usize>(
    packing: &Packing<D>,
    extra_points: &[SVector<f64, D>],
    walls: &[Wall<D>],
    fluid: &FluidCells,
    params: &PnmParams,
) -> Result<PnmResult<D>> {
    let t0 = std::time::Instant::now();
    assert!(D == 2 || D == 3, "the pore network is 2D or 3D");
    packing.validate()?;
    fluid.validate(D)?;
    let particles_outside = particles_outside_cells(packing, fluid)?;
    if let Some(i) = extra_points
        .iter()
        .position(|p| p.iter().any(|v| !v.is_finite()))
    {
        return Err(Error::Pnm(format!("extra point {i} is not finite")));
    }
    if !(params.phi_cap > 0.0 && params.phi_cap < 1.0) {
        return Err(Error::Pnm(format!(
            "phi_cap {} is not in (0, 1)",
            params.phi_cap
        )));
    }
    // Network points: the selected particles, then the extra points.
    let mut x = Vec::new();
    let mut r = Vec::new();
    for (c, &rad) in packing.centers.iter().zip(&packing.radii) {
        if params.network_radius_min.is_none_or(|m| rad >= m) {
            x.push(*c);
            r.push(rad);
        }
    }
    if !(params.wall_contact_gap >= 0.0 && params.wall_contact_gap.is_finite()) {
        return Err(Error::Pnm(format!(
            "wall_contact_gap {} is not a non-negative number",
            params.wall_contact_gap
        )));
    }
    let walls: Vec<Wall<D>> = walls
        .iter()
        .enumerate()
        .map(|(i, w)| w.validated(i))
        .collect::<Result<_>>()?;
    if let Some(m) = params.flow_margin.filter(|m| !(*m >= 0.0 && m.is_finite())) {
        return Err(Error::Pnm(format!(
            "flow_margin {m} is not a non-negative number"
        )));
    }
    for (i, c) in x.iter().enumerate() {
        if let Some(w) = walls.iter().position(|w| !(w.clearance(c) > 0.0)) {
            return Err(Error::Pnm(format!(
                "network particle {i} at {:?} is not on the fluid side of wall {w}",
                c.as_slice()
            )));
        }
    }
    if x.is_empty() {
        return Err(Error::Pnm(
            "no particle is large enough for the network (network_radius_min)".into(),
        ));
    }
    let network_radius_mean = r.iter().sum::<f64>() / r.len() as f64;
    let contacts = walls::contact_points(&walls, &x, &r, params.wall_contact_gap);
    let wall_contact_points = contacts.len();
    x.extend_from_slice(extra_points);
    x.extend(contacts);
    r.resize(x.len(), 0.0);
    let network = network::build(&x, &r, &params.network, &walls)?;

    let loc = match fluid {
        FluidCells::Mesh(m) => Some(cells::MeshLocator::new(m)),
        FluidCells::Grid { .. } => None,
    };
    let solids = cells::cell_solids(
        fluid,
        loc.as_ref(),
        &packing.centers,
        &packing.radii,
        params.porosity,
        None,
    )?;
    let (v, vnn, count, pipes_outside) = cells::pipe_sums(fluid, loc.as_ref(), &network.pipes);
    let r_global = packing.radii.iter().sum::<f64>() / packing.radii.len() as f64;
    // Network-flow tensors per cell, when the model or magnitude needs them.
    let uses_network =
        params.model == TensorModel::Network || params.magnitude == Magnitude::Network;
    let network_k: Option<Vec<Matrix3<f64>>> = if uses_network {
        let FluidCells::Grid { lo, hi, n } = fluid else {
            return Err(Error::NotImplemented(
                "network-flow cell tensors on a general mesh; use a Cartesian cell grid or model = \"eq22\", magnitude = \"kozeny-carman\"".into(),
            ));
        };
        let margin = params.flow_margin_for(network_radius_mean);
        let flows = flow::cell_permeabilities(&network, lo, hi, n, margin);
        Some(
            flows
                .into_iter()
                .map(|f| f.map(|f| f.k))
                .collect::<Result<_>>()?,
        )
    } else {
        None
    };
    let nc = fluid.n_cells(D);
    let mut out = Vec::with_capacity(nc);
    for c in 0..nc {
        let vol = fluid.cell_volume(D, c);
        let phi = 1.0 - solids.solid[c] / vol;
        if !(phi > 0.0) {
            return Err(Error::Pnm(format!(
                "cell {c}: porosity {phi:.4} <= 0 (solid volume {:.4e} in a cell of {vol:.4e}); \
                 the particles overlap too much or the cells are too small (paper Eq. 11)",
                solids.solid[c]
            )));
        }
        let r_e = match params.mean_radius {
            MeanRadius::Cell if solids.count[c] > 0 => {
                solids.radius_sum[c] / solids.count[c] as f64
            }
            _ => r_global,
        };
        let kbar = cells::kozeny_carman(phi, r_e, params.phi_cap);
        let pipe_volume_ratio = v[c] / (phi * vol);
        let fallback = !(v[c] > 0.0) && params.model == TensorModel::Eq22;
        let network_kbar = network_k.as_ref().map(|nk| nk[c].trace() / D as f64);
        // [N12] The magnitude (trace / d) of the cell tensor.
        let mean = match params.magnitude {
            Magnitude::KozenyCarman => kbar,
            Magnitude::Network => network_kbar.expect("computed above"),
        };
        // [N9] K = d kbar / (sum V) sum V n n^T, so trace K = d kbar.
        let k = if let (TensorModel::Network, Some(nk)) = (params.model, &network_k) {
            nk[c] * (mean / network_kbar.expect("computed above"))
        } else if fallback {
            let mut m = Matrix3::zeros();
            for i in 0..D {
                m[(i, i)] = mean;
            }
            m
        } else {
            vnn[c] * (D as f64 * mean / v[c])
        };
        if !(network_kbar.is_none_or(|m| m > 0.0) && k.iter().all(|v| v.is_finite())) {
            return Err(Error::Pnm(format!(
                "cell {c}: the network-flow tensor has trace {:e}; the cell holds too few connected pores (use larger cells or model = \"eq22\")",
                network_kbar.unwrap_or(f64::NAN) * D as f64
            )));
        }
        out.push(CellTensor {
            phi,
            kbar,
            k,
            pipes: count[c],
            fallback,
            pipe_volume_ratio,
            network_kbar,
        });
    }
    let mut warnings = eq11_warnings::<D>(fluid, &solids.r_max);
    if particles_outside > 0 {
        warnings.push(format!(
            "{particles_outside} of {} particles lie wholly outside the box of the cells: they count in no cell's porosity (their pores are still in the network)",
            packing.centers.len()
        ));
    }
    let mut ratios: Vec<f64> = out.iter().map(|c| c.pipe_volume_ratio).collect();
    ratios.sort_unstable_by(f64::total_cmp);
    let over: Vec<usize> = (0..nc)
        .filter(|&c| out[c].pipe_volume_ratio > 1.0)
        .collect();
    if let Some(&worst) = over.iter().max_by(|&&a, &&b| {
        out[a]
            .pipe_volume_ratio
            .total_cmp(&out[b].pipe_volume_ratio)
    }) {
        warnings.push(format!(
            "{} cells have more pipe volume than pore volume (paper Eq. 13 fills the pores with pipes); worst cell {worst}: {:.3} phi V",
            over.len(),
            out[worst].pipe_volume_ratio
        ));
    }
    let fold = |f: fn(&CellTensor) -> f64| {
        out.iter()
            .map(f)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(v), b.max(v))
            })
    };
    let (kbar_min, kbar_max) = fold(|c| c.kbar);
    let (phi_min, phi_max) = fold(|c| c.phi);
    let s = &network.stats;
    let report = PnmReport {
        dim: D,
        particles: packing.centers.len(),
        particles_outside,
        network_points: x.len(),
        network_radius_mean,
        tetrahedra: s.simplices,
        flat_removed: s.flat_removed,
        pore_failures: s.pore_failures,
        pores_on_face: s.pores_on_face,
        pores_shrunk_by_particles: s.pores_shrunk_by_particles,
        pores_shrunk_by_walls: s.pores_shrunk_by_walls,
        pores_dropped: s.pores_dropped,
        wall_contact_points,
        pipes_too_long: s.pipes_too_long,
        pores: network.pores.len(),
        pipes_a: s.pipes_a,
        pipes_b: s.pipes_b,
        merged_c: s.merged_c,
        throats_clamped: s.throats_clamped,
        pipes_outside,
        cells: nc,
        cells_fallback: out.iter().filter(|c| c.fallback).count(),
        cells_pipe_volume_over_pore_volume: over.len(),
        pipe_volume_ratio_max: ratios.last().copied().unwrap_or(0.0),
        pipe_volume_ratio_median: ratios.get(nc / 2).copied().unwrap_or(0.0),
        kbar_min,
        kbar_max,
        phi_min,
        phi_max,
        warnings,
        t_delaunay_s: s.t_delaunay_s,
        t_total_s: t0.elapsed().as_secs_f64(),
    };
    Ok(PnmResult {
        network,
        cells: out,
        report,
    })
}

/// The number of particles of `packing` whose sphere (disc) misses the box
/// of `fluid` (its bounding box for a mesh); an error if every particle
/// does: the cells would hold no solid at all (porosity 1 everywhere).
fn particles_outside_cells<const D: usize>(
    packing: &Packing<D>,
    fluid: &FluidCells,
) -> Result<usize> {
    let (lo, hi): ([f64; 3], [f64; 3]) = match fluid {
        FluidCells::Grid { lo, hi, .. } => (*lo, *hi),
        FluidCells::Mesh(m) => {
            let (l, h) = m.bounding_box();
            ([l.x, l.y, l.z], [h.x, h.y, h.z])
        }
    };
    let outside = |c: &SVector<f64, D>, r: f64| {
        let d2: f64 = (0..D)
            .map(|k| (lo[k] - c[k]).max(c[k] - hi[k]).max(0.0).powi(2))
            .sum();
        d2 >= r * r
    };
    let n = packing
        .centers
        .iter()
        .zip(&packing.radii)
        .filter(|(c, &r)| outside(c, r))
        .count();
    if n > 0 && n == packing.centers.len() {
        let (mut plo, mut phi) = ([f64::INFINITY; D], [f64::NEG_INFINITY; D]);
        for c in &packing.centers {
            for k in 0..D {
                plo[k] = plo[k].min(c[k]);
                phi[k] = phi[k].max(c[k]);
            }
        }
        return Err(Error::Pnm(format!(
            "no particle reaches the box of the cells {:?} - {:?}: all {n} particles (centres within {plo:?} - {phi:?}) lie outside it, which would leave every cell at porosity 1; check the box against the particle file",
            &lo[..D],
            &hi[..D]
        )));
    }
    Ok(n)
}

/// The cell-size rule of the particle centroid method (paper Eq. 11):
/// (a) d_c / dx > 5, the domain at least five cells wide; (b) dx / (2 r) > 3,
/// cells at least three largest particle diameters wide.
fn eq11_warnings<const D: usize>(fluid: &FluidCells, r_max: &[f64]) -> Vec<String> {
    let mut w = Vec::new();
    let (dx_min, dx_max, d_c) = match fluid {
        FluidCells::Grid { lo, hi, n } => {
            let h: Vec<f64> = (0..D).map(|k| (hi[k] - lo[k]) / n[k] as f64).collect();
            let width = (0..D).map(|k| hi[k] - lo[k]).fold(f64::INFINITY, f64::min);
            (
                h.iter().copied().fold(f64::INFINITY, f64::min),
                h.iter().copied().fold(0.0, f64::max),
                width,
            )
        }
        FluidCells::Mesh(m) => {
            let (lo, hi) = m.bounding_box();
            let width = (0..D).map(|k| hi[k] - lo[k]).fold(f64::INFINITY, f64::min);
            let sizes: Vec<f64> = (0..m.n_cells())
                .map(|c| m.cell_volume(c).powf(1.0 / D as f64))
                .collect();
            (
                sizes.iter().copied().fold(f64::INFINITY, f64::min),
                sizes.iter().copied().fold(0.0, f64::max),
                width,
            )
        }
    };
    if !(d_c / dx_max > 5.0) {
        w.push(format!(
            "paper Eq. 11a violated: the domain is {:.2} cells wide (should be > 5)",
            d_c / dx_max
        ));
    }
    let bad = r_max
        .iter()
        .filter(|&&r| r > 0.0 && !(dx_min / (2.0 * r) > 3.0))
        .count();
    if bad > 0 {
        let rm = r_max.iter().copied().fold(0.0, f64::max);
        w.push(format!(
            "paper Eq. 11b violated in {bad} cells: cell size {dx_min:.4e} is not > 3 particle diameters (largest {:.4e})",
            2.0 * rm
        ));
    }
    w
}
