//! The coupled loop of Cao et al. 2024 (section 3, Fig. 8) over any
//! `ParticleBackend`: particles -> cell porosity \[N8] -> cell permeability
//! (Kozeny-Carman \[N7], or the pore-network tensor \[N9]-\[N12]) -> steady
//! Darcy re-solve through a `solve::Session` -> cell fluxes and pressure
//! gradients -> fluid forces \[F1]-\[F4] -> DEM steps. Forces are refreshed
//! every coupling interval; the Darcy problem is re-solved every
//! `solve_every` intervals and the pore network rebuilt every `pnm_every`.

use super::forces::{darcy_drag, di_felice_drag, fluid_force, pressure_gradient, RelativeVelocity};
use crate::discretization::Method;
use crate::error::{Error, Result};
use crate::particles::{ParticleBackend, Removed};
use crate::pnm::cells::{
    cell_porosity_from, cell_solids, kozeny_carman, locate, Located, MeshLocator,
};
use crate::pnm::{FluidCells, PnmParams, PorosityMethod, Wall};
use crate::postprocess::{cell_velocities, rt0_in_simplex};
use crate::problem::Problem;
use crate::solve::{Session, SessionOptions, SolveInfo};
use crate::tensor::{InversePermeability, Permeability, Vec3};
use nalgebra::SVector;
use rayon::prelude::*;
use std::collections::HashMap;
use std::time::Instant;

/// Where the cell permeability comes from.
#[derive(Debug, Clone)]
pub enum PermeabilityModel {
    /// Isotropic Kozeny-Carman per cell \[N7], phi capped at `phi_cap` (as
    /// PFC and FiPy couplings do), with the mean radius of all particles.
    Conventional,
    /// The pore-network tensor per cell \[N9]-\[N12], built on the particles
    /// with radius >= `params.network_radius_min` and bounded by `walls`.
    PoreNetwork {
        params: PnmParams,
        walls: Vec<Wall<3>>,
    },
}

/// The drag law \[F1], \[F3].
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DragLaw {
    DiFelice,
    DarcyConsistent,
}

/// When the pore network is rebuilt (pore-network model) \[F5].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RebuildPolicy {
    /// Every `pnm_every` re-solves (the paper's fixed coupling interval).
    #[default]
    Interval,
    /// At a re-solve where a network particle has moved more than
    /// `drift_fraction` x the smallest diameter since the last rebuild.
    Drift,
}

/// Where the fluid velocity at a particle comes from \[F7].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum VelocityAt {
    /// The cell's mean Darcy flux \[P1].
    #[default]
    CellMean,
    /// The RT0 field of the face fluxes at the particle's centre \[P1]
    /// (simplex cells only).
    Rt0,
}

/// Parameters of the coupled loop.
#[derive(Debug, Clone)]
pub struct CouplingParams {
    pub permeability: PermeabilityModel,
    pub drag: DragLaw,
    pub slip: RelativeVelocity,
    /// Kozeny-Carman porosity cap (paper: 0.7).
    pub phi_cap: f64,
    pub porosity: PorosityMethod,
    pub velocity: VelocityAt,
    /// Coupling interval \[s]: the fluid forces are refreshed after each.
    pub interval: f64,
    /// Re-solve the Darcy problem every this many intervals.
    pub solve_every: usize,
    /// Rebuild the pore network every this many re-solves (pore-network
    /// model, `RebuildPolicy::Interval`).
    pub pnm_every: usize,
    pub pnm_rebuild: RebuildPolicy,
    /// Between two rebuilds of the pore network, a re-solve at which a
    /// network particle has moved more than this fraction of the smallest
    /// particle diameter since the last rebuild is counted in `drift()`:
    /// the network no longer describes the packing (rebuild more often).
    pub drift_fraction: f64,
}

impl Default for CouplingParams {
    fn default() -> Self {
        CouplingParams {
            permeability: PermeabilityModel::Conventional,
            drag: DragLaw::DiFelice,
            slip: RelativeVelocity::Superficial,
            phi_cap: 0.7,
            porosity: PorosityMethod::Overlap,
            velocity: VelocityAt::CellMean,
            interval: 1e-3,
            solve_every: 1,
            pnm_every: 1,
            pnm_rebuild: RebuildPolicy::Interval,
            drift_fraction: 0.25,
        }
    }
}

/// The fluid fields per cell at the last re-solve (the tensors are the
/// session's: `Coupler::session().problem().permeability`).
#[derive(Debug, Clone)]
pub struct FluidState {
    pub porosity: Vec<f64>,
    /// Darcy flux (superficial velocity) per cell.
    pub flux: Vec<Vec3>,
    /// Total pressure gradient per cell (hydrostatic part included).
    pub pressure_gradient: Vec<Vec3>,
    pub pressure: Vec<f64>,
    /// Face fluxes of the last solve (along face normals).
    pub face_flux: Vec<f64>,
    pub solve: SolveInfo,
}

/// Wall-clock seconds spent in each part of the loop since the start of the
/// run (restored with a checkpoint).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Costs {
    /// The back end's `advance` and the erosion removals.
    pub dem_s: f64,
    /// Cell porosities from the particles \[N8].
    pub porosity_s: f64,
    /// Cell tensors: Kozeny-Carman \[N7] or the pore network \[N9]-\[N12].
    pub permeability_s: f64,
    /// The Darcy re-solve and the per-cell fields.
    pub solve_s: f64,
    /// The fluid forces \[F1]-\[F4].
    pub forces_s: f64,
}

/// How far the packing drifted from the last pore network (see
/// `CouplingParams::drift_fraction`), and how well the networks filled the
/// cells.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Drift {
    /// Re-solves between rebuilds at which the drift exceeded the threshold
    /// (`RebuildPolicy::Interval`; under `Drift` such a re-solve rebuilds).
    pub resolves_exceeded: usize,
    /// Pore networks built (the first re-solve's included).
    #[serde(default)]
    pub rebuilds: usize,
    /// The largest displacement of a network particle since its rebuild \[m] ...
    pub worst: f64,
    /// ... at this time \[s].
    pub worst_time: f64,
    /// The threshold: `drift_fraction` x the smallest diameter \[m].
    pub threshold: f64,
    /// The most cells of one rebuild whose pipes spanned fewer than three
    /// directions (singular Eq. 22 tensor) and took K = kbar I instead.
    #[serde(default)]
    pub rank_deficient_cells_max: usize,
}

/// The coupled stepper: a Darcy session on a fixed mesh and the cells the
/// particles are counted in.
pub struct Coupler<'m> {
    session: Session<'m>,
    cells: FluidCells<'m>,
    locator: Option<MeshLocator>,
    params: CouplingParams,
    /// `None` only inside `new`, before the first re-solve.
    state: Option<FluidState>,
    /// K^-1 of each cell, for the forces (updated with the tensors).
    inverse: Vec<InversePermeability>,
    /// Coupling intervals done, and re-solves done.
    intervals: usize,
    solves: usize,
    /// Particles eroded: removed by the back end (its own domain) or by the
    /// coupler (their centre left every fluid cell: an outlet, a hole of a
    /// perforated plate), in the order of removal.
    eroded: Vec<Removed>,
    /// (id, |drag|) of each particle inside the cells at the last force
    /// refresh [N].
    drag: Vec<(u64, f64)>,
    costs: Costs,
    drift: Drift,
    /// Centres of the network particles at the last rebuild, by id.
    network_at_rebuild: Vec<(u64, [f64; 3])>,
    /// Per cell, the last network's tensor shape and magnitude [F5].
    network: Vec<NetworkCell>,
    /// The last pore network built and its time, for output (not in the
    /// checkpoint).
    last_network: Option<(f64, crate::pnm::Network<3>)>,
    /// The fluid cells of every particle centre, and the centres they were
    /// found for: the erosion check, the porosity and the next force refresh
    /// see the same centres, so one point location serves the three (not in
    /// the checkpoint: it is recomputed from the centres).
    located: (Vec<[f64; 3]>, Vec<Located>),
}

/// A cell's tensor from the last pore network, split as K = kbar S [N9]:
/// the shape S = K / kbar (trace d for Eq. 22 with Kozeny-Carman), None when
/// the pipes spanned fewer than three directions (then S = I), and the
/// magnitude kbar of that build. Between rebuilds the shape stays and a
/// Kozeny-Carman magnitude follows the cell's current porosity.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
struct NetworkCell {
    shape: Option<[f64; 9]>,
    kbar: f64,
}

impl<'m> Coupler<'m> {
    /// A coupler for `problem` (its tensors are replaced at the first
    /// re-solve), counting particles in `cells` (a grid matching the mesh's
    /// cells one to one, or the mesh itself), and the first re-solve for the
    /// particles of `backend`.
    pub fn new(
        problem: Problem<'m>,
        method: Method,
        options: SessionOptions,
        cells: FluidCells<'m>,
        params: CouplingParams,
        backend: &dyn ParticleBackend,
    ) -> Result<Self> {
        let locator = Self::checked(&problem, &cells, &params)?;
        // A particle outside every cell at the start would be counted as
        // eroded at the first interval: the mesh does not cover the specimen.
        if let Some((id, x)) = backend
            .ids()
            .iter()
            .zip(backend.positions())
            .find(|(_, x)| locate(&cells, locator.as_ref(), 3, &x[..]).n == 0)
        {
            return Err(Error::Particles(format!(
                "particle {id} at {x:?} lies outside every fluid cell at the start of the coupling (the fluid mesh must cover the specimen)"
            )));
        }
        let session = Session::new(problem, method, options)?;
        let mut coupler = Coupler {
            session,
            cells,
            locator,
            params,
            state: None,
            inverse: Vec::new(),
            intervals: 0,
            solves: 0,
            eroded: Vec::new(),
            drag: Vec::new(),
            costs: Costs::default(),
            drift: Drift::default(),
            network_at_rebuild: Vec::new(),
            network: Vec::new(),
            last_network: None,
            located: (Vec::new(), Vec::new()),
        };
        coupler.resolve(backend)?;
        coupler.drag = coupler.forces_and_drag(backend).1;
        Ok(coupler)
    }

    /// The checks of `new` and `restore`, the point locator of a mesh.
    fn checked(
        problem: &Problem<'m>,
        cells: &FluidCells<'m>,
        params: &CouplingParams,
    ) -> Result<Option<MeshLocator>> {
        let mesh = problem.mesh();
        if mesh.dim() != 3 {
            return Err(Error::NotImplemented(
                "the coupled loop in 2D (the particle back ends are 3D)".into(),
            ));
        }
        if cells.n_cells(3) != mesh.n_cells() {
            return Err(Error::problem(format!(
                "the particle cells ({}) do not match the mesh's {} cells",
                cells.n_cells(3),
                mesh.n_cells()
            )));
        }
        let p = params;
        if !(p.interval > 0.0 && p.interval.is_finite())
            || p.solve_every == 0
            || p.pnm_every == 0
            || !(p.phi_cap > 0.0 && p.phi_cap < 1.0)
            || !(p.drift_fraction > 0.0 && p.drift_fraction.is_finite())
        {
            return Err(Error::problem(format!(
                "coupling: interval {} must be positive, solve_every {} and pnm_every {} at least 1, phi_cap {} in (0, 1), drift_fraction {} positive",
                p.interval, p.solve_every, p.pnm_every, p.phi_cap, p.drift_fraction
            )));
        }
        if p.velocity == VelocityAt::Rt0 {
            if let Some(c) =
                (0..mesh.n_cells()).find(|&c| mesh.cell_kind(c) != crate::mesh::CellKind::Tet)
            {
                return Err(Error::problem(format!(
                    "coupling: the RT0 velocity at the particles needs tetrahedra; cell {c} is a {:?} (use the cell-mean velocity)",
                    mesh.cell_kind(c)
                )));
            }
        }
        Ok(match cells {
            FluidCells::Mesh(m) => Some(MeshLocator::new(m)),
            FluidCells::Grid { .. } => None,
        })
    }

    pub fn state(&self) -> &FluidState {
        self.state.as_ref().expect("solved in new")
    }

    pub fn session(&self) -> &Session<'m> {
        &self.session
    }

    /// Porosity and permeability from the particles, then the Darcy
    /// re-solve and the per-cell fields.
    pub fn resolve(&mut self, backend: &dyn ParticleBackend) -> Result<()> {
        let t0 = Instant::now();
        let x: Vec<SVector<f64, 3>> = backend
            .positions()
            .iter()
            .map(|p| SVector::<f64, 3>::from(*p))
            .collect();
        let r = backend.radii();
        if r.is_empty() {
            return Err(Error::Particles("the coupled loop has no particles".into()));
        }
        let located = self.located(backend.positions());
        let solids = cell_solids::<3>(
            &self.cells,
            self.locator.as_ref(),
            &x,
            r,
            self.params.porosity,
            Some(&located),
        )?;
        let (porosity, cell_radius) = cell_porosity_from(&self.cells, 3, solids)?;
        let t1 = Instant::now();
        self.costs.porosity_s += (t1 - t0).as_secs_f64();
        // [N7] takes the mean radius of all particles.
        let r_mean = r.iter().sum::<f64>() / r.len() as f64;
        let rebuild = match self.params.permeability {
            PermeabilityModel::Conventional => false,
            PermeabilityModel::PoreNetwork { .. } => self.rebuild_due(backend),
        };
        let k: Vec<Permeability> = match &self.params.permeability {
            PermeabilityModel::Conventional => {
                // A cell without particles takes the capped value.
                porosity
                    .iter()
                    .enumerate()
                    .map(|(c, &phi)| {
                        Permeability::isotropic(3, kozeny_carman(phi, r_mean, self.params.phi_cap))
                            .map_err(|e| Error::Permeability {
                                cell: c,
                                reason: format!("Kozeny-Carman at phi = {phi}: {e}"),
                            })
                    })
                    .collect::<Result<Vec<_>>>()?
            }
            PermeabilityModel::PoreNetwork { params, walls } => {
                let rmin = params.network_radius_min.unwrap_or(0.0);
                if rebuild {
                    let packing = crate::pnm::Packing {
                        centers: x.clone(),
                        radii: r.to_vec(),
                    };
                    let built = crate::pnm::build(&packing, &[], walls, &self.cells, params)?;
                    self.network_at_rebuild = backend
                        .ids()
                        .iter()
                        .zip(backend.positions())
                        .zip(r)
                        .filter(|(_, &ri)| ri >= rmin)
                        .map(|((&id, &p), _)| (id, p))
                        .collect();
                    let (network, rank_deficient) = network_cells(&built.cells)?;
                    self.network = network;
                    self.last_network = Some((backend.time(), built.network));
                    self.drift.rebuilds += 1;
                    self.drift.rank_deficient_cells_max =
                        self.drift.rank_deficient_cells_max.max(rank_deficient);
                }
                // [N7] Kozeny-Carman with the radius the builder takes.
                let radius = |c: usize| match params.mean_radius {
                    crate::pnm::MeanRadius::Cell if cell_radius[c] > 0.0 => cell_radius[c],
                    _ => r_mean,
                };
                let follows_porosity = params.magnitude == crate::pnm::Magnitude::KozenyCarman;
                self.network_tensors(&porosity, r_mean, |c, phi| {
                    if follows_porosity {
                        kozeny_carman(phi, radius(c), params.phi_cap)
                    } else {
                        self.network[c].kbar
                    }
                })?
            }
        };
        let t2 = Instant::now();
        self.costs.permeability_s += (t2 - t1).as_secs_f64();
        self.inverse = k.iter().map(|k| k.inverse()).collect();
        self.session.set_permeability(k)?;
        let sol = self.session.solve()?;
        let mesh = self.session.problem().mesh();
        let fluid = self.session.problem().fluid();
        let flux = cell_velocities(mesh, &sol.flux);
        let pressure_gradient = flux
            .iter()
            .zip(&self.inverse)
            .map(|(q, ki)| pressure_gradient(q, ki, fluid))
            .collect();
        self.state = Some(FluidState {
            porosity,
            flux,
            pressure_gradient,
            pressure: sol.pressure,
            face_flux: sol.flux,
            solve: sol.info,
        });
        self.solves += 1;
        self.costs.solve_s += t2.elapsed().as_secs_f64();
        Ok(())
    }

    /// The pore network's cell tensors as the Darcy problem takes them
    /// [F5], K = kbar(c, phi) S with the last network's shapes: a cell at or
    /// above the porosity cap takes the capped isotropic value (the paper:
    /// above 0.7 a fixed value; its few pipes do not make a tensor); a cell
    /// whose network tensor was singular, K = kbar I.
    fn network_tensors(
        &self,
        porosity: &[f64],
        r_mean: f64,
        kbar: impl Fn(usize, f64) -> f64,
    ) -> Result<Vec<Permeability>> {
        let cap = self.params.phi_cap;
        let capped = kozeny_carman(cap, r_mean, cap);
        self.network
            .iter()
            .zip(porosity)
            .enumerate()
            .map(|(c, (cell, &phi))| {
                let m = kbar(c, phi);
                let k = if phi >= cap {
                    Permeability::isotropic(3, capped)
                } else if let Some(shape) = &cell.shape {
                    Permeability::from_row_major(3, &shape.map(|v| v * m))
                } else {
                    Permeability::isotropic(3, m)
                };
                k.map_err(|e| Error::Permeability {
                    cell: c,
                    reason: format!("the pore-network tensor is not usable ({e}); phi = {phi:.4}"),
                })
            })
            .collect()
    }

    /// Whether this re-solve rebuilds the pore network (`RebuildPolicy`);
    /// between rebuilds under `Interval`, a drift above the threshold is
    /// counted in `drift`.
    fn rebuild_due(&mut self, backend: &dyn ParticleBackend) -> bool {
        if self.network.is_empty() {
            return true;
        }
        match self.params.pnm_rebuild {
            RebuildPolicy::Interval => {
                let due = self.solves.is_multiple_of(self.params.pnm_every);
                if !due && self.record_drift(backend) > self.drift.threshold {
                    self.drift.resolves_exceeded += 1;
                }
                due
            }
            RebuildPolicy::Drift => self.record_drift(backend) > self.drift.threshold,
        }
    }

    /// The largest displacement of a network particle since the last
    /// rebuild; the worst one is kept in `drift`.
    fn record_drift(&mut self, backend: &dyn ParticleBackend) -> f64 {
        let d_min = 2.0
            * backend
                .radii()
                .iter()
                .copied()
                .fold(f64::INFINITY, f64::min);
        self.drift.threshold = self.params.drift_fraction * d_min;
        let now: HashMap<u64, [f64; 3]> = backend
            .ids()
            .iter()
            .copied()
            .zip(backend.positions().iter().copied())
            .collect();
        // A network particle eroded since the rebuild has left for good: it
        // is not drift of the skeleton that remains.
        let moved = self
            .network_at_rebuild
            .iter()
            .filter_map(|(id, a)| {
                now.get(id)
                    .map(|b| (Vec3::from(*b) - Vec3::from(*a)).norm())
            })
            .fold(0.0, f64::max);
        if moved > self.drift.worst {
            self.drift.worst = moved;
            self.drift.worst_time = backend.time();
        }
        moved
    }

    /// The cells of the particle centres `x`: the cached ones when `x` is,
    /// bit for bit, what they were found for.
    fn located(&self, x: &[[f64; 3]]) -> std::borrow::Cow<'_, [Located]> {
        if self.located.0.as_slice() == x {
            std::borrow::Cow::Borrowed(&self.located.1)
        } else {
            std::borrow::Cow::Owned(
                x.par_iter()
                    .with_min_len(256)
                    .map(|p| locate(&self.cells, self.locator.as_ref(), 3, p))
                    .collect(),
            )
        }
    }

    /// The fluid force on every particle of `backend` (in its order) from
    /// the current fields \[F4]; particles outside the cells feel none.
    pub fn forces(&self, backend: &dyn ParticleBackend) -> Vec<[f64; 3]> {
        self.forces_and_drag(backend).0
    }

    /// The forces of `forces` and (id, |drag|) of the particles inside the cells.
    fn forces_and_drag(&self, backend: &dyn ParticleBackend) -> (Vec<[f64; 3]>, Vec<(u64, f64)>) {
        let fluid = self.session.problem().fluid();
        let mesh = self.session.problem().mesh();
        let s = self.state();
        let (x, r, v, ids) = (
            backend.positions(),
            backend.radii(),
            backend.velocities(),
            backend.ids(),
        );
        let located = self.located(x);
        // Each particle on its own (in parallel; no sums across particles).
        type ForceAndDrag = ([f64; 3], Option<(u64, f64)>);
        let per: Vec<ForceAndDrag> = (0..x.len())
            .into_par_iter()
            .with_min_len(256)
            .map(|i| {
                let at = located[i];
                if at.n == 0 {
                    return ([0.0; 3], None);
                }
                // On a shared face, the mean of the forces each cell gives.
                let (r, v) = (r[i], Vec3::from(v[i]));
                let mut f = Vec3::zeros();
                let mut fd = Vec3::zeros();
                for (c, w) in at.iter() {
                    // [F7] The flux at the particle and the pressure gradient it gives.
                    let (q, grad_p) = match self.params.velocity {
                        VelocityAt::CellMean => (s.flux[c], s.pressure_gradient[c]),
                        VelocityAt::Rt0 => {
                            let q = rt0_in_simplex(mesh, &s.face_flux, c, &Vec3::from(x[i]));
                            (q, pressure_gradient(&q, &self.inverse[c], fluid))
                        }
                    };
                    let (q, n) = (&q, s.porosity[c]);
                    let drag = match self.params.drag {
                        DragLaw::DiFelice => {
                            di_felice_drag(r, &self.params.slip.of(q, n, &v), n, fluid)
                        }
                        DragLaw::DarcyConsistent => {
                            // The porosity the cell's K was computed with
                            // (capped): a nearly empty cell would otherwise
                            // load its whole exchange onto its few particles
                            // (n^2 / (1 - n) -> infinity).
                            let nk = n.min(self.params.phi_cap);
                            darcy_drag(r, &(q / nk - v), nk, &self.inverse[c], fluid)
                        }
                    };
                    f += fluid_force(&drag, r, &grad_p) * w;
                    fd += drag * w;
                }
                (f.into(), Some((ids[i], fd.norm())))
            })
            .collect();
        let drags = per.iter().filter_map(|(_, d)| *d).collect();
        (per.into_iter().map(|(f, _)| f).collect(), drags)
    }

    /// `intervals` coupling intervals \[F5]: forces set, the back end advanced by
    /// one interval, the particles that left the fluid cells removed through
    /// the trait (erosion), the Darcy problem re-solved every `solve_every`.
    pub fn advance(&mut self, backend: &mut dyn ParticleBackend, intervals: usize) -> Result<()> {
        for _ in 0..intervals {
            let t0 = Instant::now();
            let (f, drag) = self.forces_and_drag(backend);
            self.drag = drag;
            backend.set_fluid_forces(&f, None)?;
            let t1 = Instant::now();
            self.costs.forces_s += (t1 - t0).as_secs_f64();
            let report = backend.advance(self.params.interval)?;
            self.eroded.extend(report.removed);
            let ids = backend.ids();
            let located = self.located(backend.positions()).into_owned();
            let gone: Vec<u64> = located
                .iter()
                .zip(ids)
                .filter(|(at, _)| at.n == 0)
                .map(|(_, &id)| id)
                .collect();
            if gone.is_empty() {
                self.located = (backend.positions().to_vec(), located);
            } else {
                self.eroded.extend(backend.remove(&gone)?);
            }
            self.costs.dem_s += t1.elapsed().as_secs_f64();
            self.intervals += 1;
            if self.intervals.is_multiple_of(self.params.solve_every) {
                self.resolve(backend)?;
            }
        }
        Ok(())
    }

    /// Coupling intervals done.
    pub fn intervals(&self) -> usize {
        self.intervals
    }

    /// The particles eroded so far (see `advance`).
    pub fn eroded(&self) -> &[Removed] {
        &self.eroded
    }

    /// (id, |drag| \[N]) of every particle inside the cells at the last force
    /// refresh (at the start: the forces of the first solve).
    pub fn drag(&self) -> &[(u64, f64)] {
        &self.drag
    }

    /// Bounds the next pore networks by `walls` (the back end's walls as
    /// they stand, when servo walls move); no effect in the conventional
    /// model.
    pub fn set_network_walls(&mut self, walls: Vec<Wall<3>>) {
        if let PermeabilityModel::PoreNetwork { walls: w, .. } = &mut self.params.permeability {
            *w = walls;
        }
    }

    /// The pore network of the last rebuild and its time (pore-network
    /// model; None before the first and after a restore until the next).
    pub fn network(&self) -> Option<&(f64, crate::pnm::Network<3>)> {
        self.last_network.as_ref()
    }

    /// Where the time went (see `Costs`).
    pub fn costs(&self) -> &Costs {
        &self.costs
    }

    /// How far the packing drifted from the pore networks (zero in the
    /// conventional model, and with `pnm_every` = 1).
    pub fn drift(&self) -> &Drift {
        &self.drift
    }

    /// The coupler's state with the back end's: `restore` continues from it
    /// bit-identically \[F6]. The session's warm start and reused preconditioner
    /// are dropped here, so that the next solve starts cold in this run as
    /// in a restored one.
    pub fn checkpoint(&mut self, backend: &dyn ParticleBackend) -> Result<Vec<u8>> {
        self.session.forget_history();
        let s = self.state();
        let image = Image {
            intervals: self.intervals,
            solves: self.solves,
            eroded: self.eroded.clone(),
            drag: self.drag.clone(),
            costs: self.costs,
            drift: self.drift,
            network_at_rebuild: self.network_at_rebuild.clone(),
            network: self.network.clone(),
            permeability: self
                .session
                .problem()
                .permeability()
                .iter()
                .map(|k| {
                    let m = k.matrix();
                    std::array::from_fn(|i| m[(i / 3, i % 3)])
                })
                .collect(),
            porosity: s.porosity.clone(),
            flux: s.flux.iter().map(|v| (*v).into()).collect(),
            pressure_gradient: s.pressure_gradient.iter().map(|v| (*v).into()).collect(),
            pressure: s.pressure.clone(),
            face_flux: s.face_flux.clone(),
            solve: s.solve.clone(),
        };
        let json = serde_json::to_vec(&image)
            .map_err(|e| Error::Particles(format!("coupler checkpoint: {e}")))?;
        let engine = backend.checkpoint()?;
        let mut out = Vec::with_capacity(CHECKPOINT_MAGIC.len() + 16 + json.len() + engine.len());
        out.extend_from_slice(CHECKPOINT_MAGIC);
        for part in [&json, &engine] {
            out.extend_from_slice(&(part.len() as u64).to_le_bytes());
            out.extend_from_slice(part);
        }
        Ok(out)
    }

    /// A coupler and back end continued from `checkpoint` bytes: `problem`,
    /// `cells` and `params` must be those of the checkpointed run (the
    /// tensors come from the checkpoint). Truncated or foreign bytes are an
    /// error and leave `backend` unchanged.
    #[allow(clippy::too_many_arguments)]
    pub fn restore(
        problem: Problem<'m>,
        method: Method,
        options: SessionOptions,
        cells: FluidCells<'m>,
        params: CouplingParams,
        backend: &mut dyn ParticleBackend,
        bytes: &[u8],
    ) -> Result<Self> {
        let bad = |what: &str| Error::Particles(format!("coupler checkpoint: {what}"));
        let rest = bytes
            .strip_prefix(CHECKPOINT_MAGIC.as_slice())
            .ok_or_else(|| bad("not a coupler checkpoint (wrong magic)"))?;
        let mut parts = Vec::new();
        let mut rest = rest;
        for _ in 0..2 {
            let (len, tail) = rest
                .split_first_chunk::<8>()
                .ok_or_else(|| bad("truncated"))?;
            let len = u64::from_le_bytes(*len) as usize;
            if tail.len() < len {
                return Err(bad("truncated"));
            }
            parts.push(&tail[..len]);
            rest = &tail[len..];
        }
        if !rest.is_empty() {
            return Err(bad("trailing bytes"));
        }
        let image: Image = serde_json::from_slice(parts[0]).map_err(|e| bad(&e.to_string()))?;
        let n = problem.mesh().n_cells();
        let nf = problem.mesh().n_faces();
        if [
            image.permeability.len(),
            image.porosity.len(),
            image.flux.len(),
            image.pressure_gradient.len(),
            image.pressure.len(),
        ]
        .iter()
        .any(|&l| l != n)
            || image.face_flux.len() != nf
        {
            return Err(bad(&format!(
                "its fields do not match this mesh's {n} cells and {nf} faces"
            )));
        }
        let permeability = image
            .permeability
            .iter()
            .enumerate()
            .map(|(c, e)| {
                Permeability::from_row_major(3, e).map_err(|err| Error::Permeability {
                    cell: c,
                    reason: format!("in the coupler checkpoint: {err}"),
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let mut problem = problem;
        problem.set_permeability(permeability)?;
        let locator = Self::checked(&problem, &cells, &params)?;
        let mut session = Session::new(problem, method, options)?;
        backend.restore(parts[1])?;
        let inverse = session
            .problem()
            .permeability()
            .iter()
            .map(|k| k.inverse())
            .collect();
        session.forget_history();
        Ok(Coupler {
            session,
            cells,
            locator,
            params,
            state: Some(FluidState {
                porosity: image.porosity,
                flux: image.flux.into_iter().map(Vec3::from).collect(),
                pressure_gradient: image
                    .pressure_gradient
                    .into_iter()
                    .map(Vec3::from)
                    .collect(),
                pressure: image.pressure,
                face_flux: image.face_flux,
                solve: image.solve,
            }),
            inverse,
            intervals: image.intervals,
            solves: image.solves,
            eroded: image.eroded,
            drag: image.drag,
            costs: image.costs,
            drift: image.drift,
            network_at_rebuild: image.network_at_rebuild,
            network: image.network,
            last_network: None,
            located: (Vec::new(), Vec::new()),
        })
    }
}

/// The shapes and magnitudes of a network's cell tensors (see
/// `NetworkCell`), and how many cells had a singular tensor (pipes along
/// fewer than three directions); a non-finite tensor is an error naming the
/// cell.
fn network_cells(cells: &[crate::pnm::cells::CellTensor]) -> Result<(Vec<NetworkCell>, usize)> {
    let mut singular = 0;
    let out = cells
        .iter()
        .enumerate()
        .map(|(c, t)| {
            let usable = Permeability::new(3, t.k).is_ok() && t.kbar > 0.0;
            let finite = t.k.iter().all(|v| v.is_finite()) && t.kbar > 0.0;
            if !(usable || finite) {
                return Err(Error::Permeability {
                    cell: c,
                    reason: format!(
                        "the pore-network tensor is not finite (kbar {:e}); phi = {:.4}, {} pipes",
                        t.kbar, t.phi, t.pipes
                    ),
                });
            }
            singular += usize::from(!usable);
            Ok(NetworkCell {
                shape: usable.then(|| std::array::from_fn(|i| t.k[(i / 3, i % 3)] / t.kbar)),
                kbar: t.kbar,
            })
        })
        .collect::<Result<Vec<_>>>()?;
    Ok((out, singular))
}

const CHECKPOINT_MAGIC: &[u8; 8] = b"SEEPCPL1";

/// The coupler's part of a checkpoint (JSON: `serde_json` writes every f64
/// so that it reads back to the same bits).
#[derive(serde::Serialize, serde::Deserialize)]
struct Image {
    intervals: usize,
    solves: usize,
    eroded: Vec<Removed>,
    drag: Vec<(u64, f64)>,
    costs: Costs,
    drift: Drift,
    network_at_rebuild: Vec<(u64, [f64; 3])>,
    #[serde(default)]
    network: Vec<NetworkCell>,
    /// Row-major tensors of the session's problem.
    permeability: Vec<[f64; 9]>,
    porosity: Vec<f64>,
    flux: Vec<[f64; 3]>,
    pressure_gradient: Vec<[f64; 3]>,
    pressure: Vec<f64>,
    face_flux: Vec<f64>,
    solve: SolveInfo,
}
