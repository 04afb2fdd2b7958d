//! Coupled scenes (TOML): `seepage couple SCENE.toml`. A fixed fluid mesh
//! with its boundary conditions (the tables of a Darcy scene: `[mesh]`,
//! `[fluid]`, `[[boundary]]`, `[solver]`), particles (`[particles]`, the
//! specimen forms of `seepage settle`), contacts and walls for the built-in
//! DEM engine (`[contact]`, `[wall_contact]`, `[[walls]]`, `[dem]`), an
//! optional settling stage before the fluid is switched on (`[settle]`), and
//! the coupled loop (`[coupling]`, `src/coupling`). The run writes, as it
//! goes and atomically: a time series (CSV), the eroded particles (CSV),
//! per-layer counts and drag snapshots (CSV, when asked), a ParaView series
//! (.pvd of particle and fluid-cell VTUs) and a checkpoint from which
//! `--resume` continues bit-identically. See `scenes/pfc_box.toml`.

use super::dem_scene::{ContactSpec, SpecimenSpec};
use super::output::OutputSpec;
use super::progress::Progress;
use super::scene::{
    BoundarySpec, FluidSpec, LoadedScene, MediumSpec, MeshSpec, PermeabilitySpec, Scene,
    SolverSpec, TensorSpec,
};
use crate::app::particles::{BackendKind, SceneParticles};
use crate::coupling::forces::RelativeVelocity;
use crate::coupling::{
    Coupler, CouplingParams, DragLaw, PermeabilityModel, RebuildPolicy, VelocityAt,
};
use crate::error::{Error, Result};
use crate::mesh::Mesh;
use crate::particles::engine::{LateralServo, Platen};
use crate::particles::{
    contacts_per_particle, ContactModel, Engine, EngineConfig, ParticleBackend, ParticleInit, Wall,
};
use crate::pnm::{Magnitude, PnmParams, PorosityMethod, TensorModel};
use crate::solve::SessionOptions;
use crate::tensor::Vec3;
use crate::textio::write_atomic;
use crate::vtu::{write_particles_vtu, write_pvd, write_vtu, CellField};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// A coupled scene: the tables of the TOML file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CoupledSpec {
    pub mesh: MeshSpec,
    #[serde(default)]
    pub fluid: FluidSpec,
    #[serde(default)]
    pub boundary: Vec<BoundarySpec>,
    #[serde(default)]
    pub solver: SolverSpec,
    pub particles: SpecimenSpec,
    pub contact: ContactSpec,
    /// Particle-wall contacts; `contact` when absent.
    pub wall_contact: Option<ContactSpec>,
    /// The walls the particles meet (the engine's wall forms).
    #[serde(default)]
    pub walls: Vec<Wall>,
    pub dem: DemSpec,
    pub settle: Option<SettleSpec>,
    pub coupling: CouplingSpec,
    #[serde(default)]
    pub run: CoupledRunSpec,
    #[serde(default)]
    pub output: OutputSpec,
}

/// `[dem]`: the engine settings besides contacts and walls.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DemSpec {
    /// Gravity on the particles [m/s^2] (required: a coupled scene says
    /// whether it has gravity).
    pub gravity: [f64; 3],
    /// Time step \[s]; default `dt_safety` x the critical estimate.
    pub dt: Option<f64>,
    pub dt_safety: Option<f64>,
    /// PFC's local damping \[M7] during the coupled run (default 0).
    #[serde(default)]
    pub local_damping: f64,
    /// A servo platen holding a confining stress \[M8].
    pub platen: Option<Platen>,
    /// A servo cylinder holding a lateral stress \[M10].
    pub lateral: Option<LateralServo>,
    /// The particle back end: "builtin" (default) or "lammps" (a build
    /// with the `lammps` feature, under `mpirun -np N`).
    #[serde(default)]
    pub backend: BackendKind,
}

/// `[settle]`: the specimen settles under gravity (no fluid) before the
/// coupling starts; a perforated plate is closed (a solid plane at its
/// height) while it settles, as the paper's specimens stand on a wall that
/// is then replaced by the plate (Cao et al. 2024, section 4.1).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SettleSpec {
    /// Simulated settling time \[s].
    pub duration: f64,
    /// Local damping while settling (default 0.7, PFC's quasi-static value).
    pub local_damping: Option<f64>,
}

/// Which cell permeability the loop uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    /// Isotropic Kozeny-Carman per cell, phi capped \[N7].
    Conventional,
    /// The pore-network tensor per cell \[N9]-\[N12].
    Pnm,
}

/// `[coupling]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CouplingSpec {
    pub mode: Mode,
    /// "di-felice" (default) or "darcy-consistent".
    pub drag: Option<DragLaw>,
    /// "superficial" (default: w = q - n v) or "pfc" (w = q - v) \[F2].
    pub slip: Option<RelativeVelocity>,
    /// Kozeny-Carman porosity cap (default 0.7, the paper's).
    pub phi_cap: Option<f64>,
    /// "overlap" (default, exact sphere-cell volumes) or "centroid".
    pub porosity: Option<PorosityMethod>,
    /// The fluid velocity at a particle: "cell-mean" (default) or "rt0"
    /// (the RT0 field at its centre; tetrahedral meshes) \[F7].
    pub velocity: Option<VelocityAt>,
    /// DEM steps per coupling interval N_f: the fluid forces are refreshed
    /// after each interval.
    pub steps_per_interval: u64,
    /// Darcy re-solve every this many intervals N_s (default 1).
    pub solve_every: Option<usize>,
    /// Pore-network rebuild every this many re-solves N_p (default 1).
    pub pnm_every: Option<usize>,
    /// "interval" (default: every `pnm_every` re-solves) or "drift" (when a
    /// network particle has moved more than `drift_fraction` of the smallest
    /// diameter since the last rebuild) \[F5].
    pub pnm_rebuild: Option<RebuildPolicy>,
    /// Drift threshold, a fraction of the smallest diameter (default 0.25):
    /// a warning under "interval", the rebuild trigger under "drift".
    pub drift_fraction: Option<f64>,
    /// Warm-start the re-solves from the previous one (default false).
    pub warm_start: Option<bool>,
    /// Precondition re-solves with the previous factorization (default false).
    pub reuse_preconditioner: Option<bool>,
    /// Inexact re-solves to this face-system tolerance (default: exact).
    pub inexact: Option<f64>,
    /// `[coupling.pnm]`: the pore-network options of the `pnm` mode.
    pub pnm: Option<CouplingPnmSpec>,
}

/// `[coupling.pnm]`.
#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct CouplingPnmSpec {
    /// Build the network on the particles with radius >= this \[m] (the coarse
    /// skeleton, paper section 4.1); all particles when absent.
    pub network_radius_min: Option<f64>,
    /// "Eq22" (default) or "Network" \[N12].
    pub model: Option<TensorModel>,
    /// "KozenyCarman" (default) or "Network" \[N12].
    pub magnitude: Option<Magnitude>,
    pub sphericity_min: Option<f64>,
    pub wall_contact_gap: Option<f64>,
    pub flow_margin: Option<f64>,
}

/// `[run]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CoupledRunSpec {
    /// DEM steps of the coupled run (a multiple of steps_per_interval);
    /// `--steps` overrides.
    pub steps: Option<u64>,
    /// A time-series row every this many intervals (default 10).
    #[serde(default = "ten")]
    pub output_every: usize,
    /// Particle and fluid VTUs every this many intervals (default: at the
    /// start and the end only).
    pub vtu_every: Option<usize>,
    /// A checkpoint every this many intervals (default 50; also at the end).
    #[serde(default = "fifty")]
    pub checkpoint_every: usize,
    /// Particles of diameter <= this are fines \[m] (eroded fines %, layers).
    pub fines_diameter_max: Option<f64>,
    /// Per-layer counts in this many equal layers of the mesh's z range.
    pub layers: Option<usize>,
    /// Times \[s] of the drag snapshots (each at the first row at or after it).
    #[serde(default)]
    pub drag_times: Vec<f64>,
    /// The pore network of each rebuild as a VTU in the collection (pnm
    /// mode; default false: 18 MB a rebuild for the PFC box's 16,000 balls).
    #[serde(default)]
    pub network_vtu: bool,
}
fn ten() -> usize {
    10
}
fn fifty() -> usize {
    50
}
impl Default for CoupledRunSpec {
    fn default() -> Self {
        CoupledRunSpec {
            steps: None,
            output_every: ten(),
            vtu_every: None,
            checkpoint_every: fifty(),
            fines_diameter_max: None,
            network_vtu: false,
            layers: None,
            drag_times: Vec::new(),
        }
    }
}

/// What the command line changes.
#[derive(Debug, Default, Clone)]
pub struct CoupleOptions {
    pub steps: Option<u64>,
    pub mode: Option<Mode>,
    pub out: Option<PathBuf>,
    pub resume: bool,
    /// Draw a progress bar on stderr when it is a terminal.
    pub progress: bool,
    /// The particle back end (overrides dem.backend).
    pub backend: Option<BackendKind>,
}

/// One row of the time series (and the final summary's fields).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Row {
    pub steps: u64,
    pub t: f64,
    pub particles: usize,
    pub eroded_count: usize,
    pub eroded_mass: f64,
    /// Eroded fines mass / initial fines mass x 100 (NaN-free: 0 without fines).
    pub eroded_fines_percent: f64,
    /// Largest particle displacement since the start of the coupled run \[m].
    pub max_displacement: f64,
    /// Largest cell Darcy flux magnitude [m/s].
    pub max_velocity: f64,
    pub max_pressure: f64,
    /// Volume flow into / out of the domain through all boundary faces [m^3/s].
    pub inflow: f64,
    pub outflow: f64,
    /// Mean over cells of trace K / 3 [m^2].
    pub k_mean: f64,
    /// Mean over cells of the smallest and largest eigenvalue of K [m^2].
    pub k_min_mean: f64,
    pub k_max_mean: f64,
    pub porosity_mean: f64,
    pub porosity_min: f64,
    pub porosity_max: f64,
    /// Mean |drag| of the particles in the cells at the last force refresh \[N].
    pub drag_mean: f64,
    /// Mean pressure of the cells next to the faces where fluid enters \[Pa].
    pub inlet_pressure_mean: f64,
    /// The servo platen's and the servo cylinder's stress \[Pa] \[M8], \[M10]
    /// (null without one, or without a particle touching the cylinder).
    #[serde(default)]
    pub platen_stress: Option<f64>,
    #[serde(default)]
    pub lateral_stress: Option<f64>,
}

/// The summary (`<stem>.json`, and the one-line JSON of `--json`).
#[derive(Debug, Serialize)]
pub struct CoupledSummary {
    pub scene: String,
    pub mode: Mode,
    /// The particle back end and its MPI ranks (1 for the built-in engine).
    pub backend: BackendKind,
    pub ranks: usize,
    /// This process's rank: only rank 0 writes and reports.
    #[serde(skip)]
    pub rank: usize,
    #[serde(flatten)]
    pub row: Row,
    pub dt: f64,
    pub cells: usize,
    pub boundary_outflow: std::collections::BTreeMap<String, f64>,
    pub drift: crate::coupling::Drift,
    /// What a user should know about the run, in words.
    pub warnings: Vec<String>,
    pub resumed_from: Option<f64>,
    pub t_wall_s: f64,
    pub t_settle_s: f64,
    pub t_dem_s: f64,
    pub t_porosity_s: f64,
    pub t_pnm_s: f64,
    pub t_solve_s: f64,
    pub t_forces_s: f64,
    pub t_output_s: f64,
    pub series: String,
    pub eroded: String,
    pub pvd: String,
    pub checkpoint: String,
}

/// A coupled scene with its text (for line numbers) and directory.
pub struct CoupledScene {
    pub spec: CoupledSpec,
    /// The Darcy tables as a Darcy scene (mesh, fluid, boundaries, solver).
    darcy: LoadedScene,
    name: String,
    base: PathBuf,
}

/// The app's part of a checkpoint: what the outputs need besides the coupler.
#[derive(Serialize, Deserialize)]
struct RunImage {
    mode: Mode,
    start: Vec<(u64, [f64; 3])>,
    /// The fines' initial layer by id, the layers' z range (the specimen's
    /// extent at the start), and the initial fines mass.
    initial_layer: Vec<(u64, usize)>,
    layer_range: (f64, f64),
    fines_mass0: f64,
    rows: Vec<Row>,
    layer_rows: Vec<LayerRow>,
    drag_rows: Vec<DragRow>,
    drag_done: usize,
    pvd: Vec<(f64, String, String)>,
    /// Network VTUs written (time, file) and the rebuild count they reach.
    #[serde(default)]
    networks: Vec<(f64, String)>,
    #[serde(default)]
    networks_written: usize,
    t_output_s: f64,
    t_settle_s: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct LayerRow {
    t: f64,
    layer: usize,
    z_lo: f64,
    z_hi: f64,
    /// Fines whose centre is in the layer now.
    fines: usize,
    /// Fines that started in this layer and are not eroded.
    fines_from_layer: usize,
    /// Mean particle-particle contacts of the particles in the layer.
    coordination: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct DragRow {
    t: f64,
    id: u64,
    diameter: f64,
    drag: f64,
}

const CHECKPOINT_MAGIC: &[u8; 8] = b"SEEPRUN1";

impl CoupledScene {
    pub fn from_file(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
        Self::from_str(&text, &path.display().to_string(), base)
    }

    pub fn from_str(text: &str, name: &str, base: PathBuf) -> Result<Self> {
        let spec: CoupledSpec = toml::from_str(text).map_err(|e| Error::Scene {
            file: name.into(),
            message: e.to_string(),
        })?;
        let CoupledSpec {
            mesh,
            fluid,
            boundary,
            solver,
            ..
        } = toml::from_str(text).map_err(|e| Error::Scene {
            file: name.into(),
            message: e.to_string(),
        })?;
        // The coupler replaces every tensor at its first re-solve, before any
        // solve: the Darcy scene only needs some valid tensor to be built.
        let placeholder = TensorSpec {
            region: None,
            isotropic: Some(toml::Spanned::new(0..0, 1.0)),
            diagonal: None,
            full: None,
            principal: None,
            angle_deg: None,
            angles_deg: None,
        };
        let darcy = Scene {
            mesh,
            fluid,
            permeability: PermeabilitySpec {
                default: Some(placeholder),
                regions: Vec::new(),
                file: None,
                pnm: None,
            },
            boundary,
            source: Vec::new(),
            medium: MediumSpec::default(),
            solver,
            output: OutputSpec::default(),
        };
        Ok(CoupledScene {
            spec,
            darcy: LoadedScene::from_parts(darcy, text, name, base.clone()),
            name: name.into(),
            base,
        })
    }

    fn err<T>(&self, key: &str, msg: impl std::fmt::Display) -> Result<T> {
        Err(Error::Scene {
            file: self.name.clone(),
            message: format!("{key}: {msg}"),
        })
    }

    /// The coupling parameters for `mode` on the engine's time step.
    /// The coupling parameters for `mode` on the engine's time step, the
    /// pore network bounded by `walls` (the engine's, as they stand).
    fn coupling_params(&self, mode: Mode, dt: f64, walls: &[Wall]) -> Result<CouplingParams> {
        let c = &self.spec.coupling;
        if c.steps_per_interval == 0 {
            return self.err("coupling.steps_per_interval", "must be at least 1");
        }
        let mut p = CouplingParams {
            interval: c.steps_per_interval as f64 * dt,
            ..Default::default()
        };
        if let Some(d) = c.drag {
            p.drag = d;
        }
        if let Some(s) = c.slip {
            p.slip = s;
        }
        if let Some(v) = c.phi_cap {
            p.phi_cap = v;
        }
        if let Some(v) = c.porosity {
            p.porosity = v;
        }
        if let Some(v) = c.velocity {
            p.velocity = v;
        }
        if let Some(v) = c.solve_every {
            p.solve_every = v;
        }
        if let Some(v) = c.pnm_every {
            p.pnm_every = v;
        }
        if let Some(v) = c.pnm_rebuild {
            if v == RebuildPolicy::Drift && c.pnm_every.is_some() {
                return self.err(
                    "coupling.pnm_every",
                    "has no meaning with coupling.pnm_rebuild = \"drift\" (the drift decides); remove one",
                );
            }
            p.pnm_rebuild = v;
        }
        if let Some(v) = c.drift_fraction {
            p.drift_fraction = v;
        }
        if mode == Mode::Pnm {
            let spec = c.pnm.as_ref();
            let d = CouplingPnmSpec::default();
            let s = spec.unwrap_or(&d);
            let mut params = PnmParams {
                phi_cap: p.phi_cap,
                porosity: p.porosity,
                network_radius_min: s.network_radius_min,
                ..Default::default()
            };
            if let Some(v) = s.model {
                params.model = v;
            }
            if let Some(v) = s.magnitude {
                params.magnitude = v;
            }
            if let Some(v) = s.sphericity_min {
                params.network.sphericity_min = v;
            }
            if let Some(v) = s.wall_contact_gap {
                params.wall_contact_gap = v;
            }
            params.flow_margin = s.flow_margin;
            p.permeability = PermeabilityModel::PoreNetwork {
                params,
                walls: network_walls(walls),
            };
        }
        Ok(p)
    }

    fn session_options(&self) -> Result<SessionOptions> {
        let c = &self.spec.coupling;
        Ok(SessionOptions {
            params: self.darcy.solver_params()?,
            warm_start: c.warm_start.unwrap_or(false),
            reuse_preconditioner: c.reuse_preconditioner.unwrap_or(false),
            inexact: c.inexact,
        })
    }

    fn engine_config(&self, walls: Vec<Wall>, local_damping: f64) -> Result<EngineConfig> {
        let pp = self.spec.contact.params("contact")?;
        let pw = self
            .spec
            .wall_contact
            .unwrap_or(self.spec.contact)
            .params("wall_contact")?;
        let d = &self.spec.dem;
        if d.gravity.iter().any(|g| !g.is_finite()) {
            return self.err("dem.gravity", format!("{:?} is not finite", d.gravity));
        }
        let mut cfg = EngineConfig::new(ContactModel::new(pp, pw));
        cfg.walls = walls;
        cfg.gravity = d.gravity;
        cfg.dt = d.dt;
        if let Some(s) = d.dt_safety {
            cfg.dt_safety = s;
        }
        cfg.local_damping = local_damping;
        cfg.platen = d.platen;
        cfg.lateral = d.lateral;
        Ok(cfg)
    }

    /// The particles at the start of the coupling: the specimen, settled
    /// first when `[settle]` asks (then written to `<stem>_settled.csv`).
    /// The built-in engine settles; the coupled run then starts on `kind`.
    fn initial_engine(&self, kind: BackendKind, stem: &Path) -> Result<(SceneParticles, f64)> {
        let (particles, _) = self.spec.particles.build(&self.base)?;
        let walls = self.spec.walls.clone();
        let Some(settle) = &self.spec.settle else {
            let cfg = self.engine_config(walls, self.spec.dem.local_damping)?;
            return Ok((SceneParticles::new(kind, &particles, cfg)?, 0.0));
        };
        if !(settle.duration >= 0.0 && settle.duration.is_finite()) {
            return self.err(
                "settle.duration",
                "must be a non-negative number of seconds",
            );
        }
        // Refuse what the coupled run's back end cannot take before settling.
        let coupled_cfg = self.engine_config(walls.clone(), self.spec.dem.local_damping)?;
        SceneParticles::check(kind, &particles, &coupled_cfg)?;
        let t0 = Instant::now();
        let closed: Vec<Wall> = walls
            .iter()
            .map(|w| match *w {
                Wall::PerforatedPlate { z, .. } => Wall::Plane {
                    point: [0.0, 0.0, z],
                    normal: [0.0, 0.0, 1.0],
                    half_extent: None,
                },
                ref other => other.clone(),
            })
            .collect();
        let cfg = self.engine_config(closed, settle.local_damping.unwrap_or(0.7))?;
        let mut e = Engine::new(&particles, cfg)?;
        e.advance(settle.duration)?;
        let density: HashMap<u64, f64> = particles.iter().map(|p| (p.id, p.density)).collect();
        let settled: Vec<ParticleInit> = e
            .ids()
            .iter()
            .zip(e.positions())
            .zip(e.radii())
            .zip(e.materials())
            .map(|(((&id, &x), &r), &m)| ParticleInit {
                id,
                position: x,
                radius: r,
                density: density[&id],
                material: m,
                velocity: [0.0; 3],
            })
            .collect();

        // The coupled run starts at rest at t = 0 with the plate open and the
        // servo walls (platen, cylinder) where the settling left them.
        let walls: Vec<Wall> = walls
            .iter()
            .zip(e.walls())
            .map(|(spec, settled)| match spec {
                Wall::PerforatedPlate { .. } => spec.clone(),
                _ => settled.clone(),
            })
            .collect();
        let cfg = self.engine_config(walls, self.spec.dem.local_damping)?;
        let coupled = SceneParticles::new(kind, &settled, cfg)?;
        if root(&coupled) {
            crate::particles::specimen::write_csv(
                path_with(stem, "_settled.csv"),
                e.positions(),
                e.radii(),
                e.materials(),
            )?;
        }
        Ok((coupled, t0.elapsed().as_secs_f64()))
    }

    /// `steps` (given as `key`) must be whole coupling intervals.
    fn check_steps(&self, steps: u64, key: &str) -> Result<()> {
        let per = self.spec.coupling.steps_per_interval;
        if per == 0 {
            return self.err("coupling.steps_per_interval", "must be at least 1");
        }
        if !steps.is_multiple_of(per) {
            return self.err(
                key,
                format!(
                    "{steps} DEM steps is not a multiple of coupling.steps_per_interval = {per}"
                ),
            );
        }
        Ok(())
    }

    /// Checks what can be checked without running: the fluid mesh and its
    /// problem, the contact and coupling parameters, the run schedule.
    pub fn check(&self) -> Result<()> {
        let mesh = self.darcy.build_mesh()?;
        self.darcy.problem(&mesh)?;
        self.session_options()?;
        self.engine_config(self.spec.walls.clone(), self.spec.dem.local_damping)?;
        let dt = self.spec.dem.dt.unwrap_or(1.0);
        self.coupling_params(self.spec.coupling.mode, dt, &self.spec.walls)?;
        if let Some(steps) = self.spec.run.steps {
            self.check_steps(steps, "run.steps")?;
        }
        Ok(())
    }

    /// Runs (or resumes) the coupled scene and writes its outputs.
    pub fn run(&self, opts: &CoupleOptions) -> Result<CoupledSummary> {
        let wall0 = Instant::now();
        let run = &self.spec.run;
        let mode = opts.mode.unwrap_or(self.spec.coupling.mode);
        let steps = match opts.steps.or(run.steps) {
            Some(s) => s,
            None => return self.err("run.steps", "give the DEM steps here or with --steps"),
        };
        if self.spec.output.face_fluxes {
            return self.err(
                "output.face_fluxes",
                "`seepage couple` writes no face fluxes (only `seepage run` does)",
            );
        }
        let per = self.spec.coupling.steps_per_interval;
        self.check_steps(
            steps,
            if opts.steps.is_some() {
                "--steps"
            } else {
                "run.steps"
            },
        )?;
        if run.output_every == 0 || run.checkpoint_every == 0 || run.vtu_every == Some(0) {
            return self.err(
                "run",
                "output_every, checkpoint_every and vtu_every must be at least 1",
            );
        }
        let intervals = (steps / per) as usize;
        let dir = self.spec.output.directory(opts.out.as_deref())?;
        let stem = self.spec.output.stem(&dir, "coupled");
        let ckpt = stem.with_extension("ckpt");
        let mesh = self.darcy.build_mesh()?;
        let problem = self.darcy.problem(&mesh)?;
        let method = self.darcy.scene.solver.method();
        let options = self.session_options()?;

        let resuming = opts.resume && ckpt.exists();
        let kind = opts.backend.unwrap_or(self.spec.dem.backend);
        let (mut engine, t_settle) = if resuming {
            // The state comes from the checkpoint; the settled specimen is not
            // needed (the engine is rebuilt from the image).
            let (particles, _) = self.spec.particles.build(&self.base)?;
            let cfg = self.engine_config(self.spec.walls.clone(), self.spec.dem.local_damping)?;
            (SceneParticles::new(kind, &particles, cfg)?, 0.0)
        } else {
            self.initial_engine(kind, &stem)?
        };
        let params = self.coupling_params(mode, engine.dt(), engine.walls())?;
        let cells = self.darcy.fluid_cells(&mesh);
        let (mut coupler, mut rec, resumed_from) = if resuming {
            let bytes = std::fs::read(&ckpt).map_err(|e| Error::io(&ckpt, e))?;
            let (image, coupler_bytes) = split_checkpoint(&bytes)
                .map_err(|m| Error::Particles(format!("{}: {m}", ckpt.display())))?;
            if image.mode != mode {
                return self.err(
                    "--mode",
                    format!(
                        "the checkpoint {} is of mode {:?}, not {mode:?}",
                        ckpt.display(),
                        image.mode
                    ),
                );
            }
            let c = Coupler::restore(
                problem,
                method,
                options,
                cells,
                params,
                &mut *engine,
                coupler_bytes,
            )?;
            let t = engine.time();
            (c, image, Some(t))
        } else {
            let c = Coupler::new(problem, method, options, cells, params, &*engine)?;
            let rec = self.initial_record(mode, &engine, t_settle);
            (c, rec, None)
        };
        let done0 = coupler.intervals();
        if done0 > intervals {
            return self.err(
                "--steps",
                format!(
                    "the checkpoint is at {} steps, past the {steps} asked",
                    done0 as u64 * per
                ),
            );
        }
        let mut progress = Progress::new(opts.progress && root(&engine), intervals - done0);
        if !resuming {
            self.record(&mut rec, &coupler, &engine, &mesh, &stem, true)?;
        }
        let mut checkpointed = false;
        while coupler.intervals() < intervals {
            // The network's walls where the servo walls are now [N10].
            if mode == Mode::Pnm {
                coupler.set_network_walls(network_walls(engine.walls()));
            }
            coupler.advance(&mut *engine, 1)?;
            let k = coupler.intervals();
            let last = k == intervals;
            if k % run.output_every == 0 || last {
                let vtu = run.vtu_every.is_some_and(|v| k % v == 0) || last;
                self.record(&mut rec, &coupler, &engine, &mesh, &stem, vtu)?;
            }
            if k % run.checkpoint_every == 0 || last {
                let t = Instant::now();
                // A network rebuilt since the last VTUs is written now: the
                // checkpoint does not carry it.
                if root(&engine) && self.write_network(&mut rec, &coupler, &stem)? {
                    self.write_pvd(&rec, &stem)?;
                }
                // Every rank takes part in the checkpoint (LAMMPS writes its
                // restart collectively); rank 0 writes the file.
                let bytes = join_checkpoint(&rec, &coupler.checkpoint(&*engine)?)?;
                if root(&engine) {
                    write_atomic(&ckpt, &bytes)?;
                }
                rec.t_output_s += t.elapsed().as_secs_f64();
                checkpointed = true;
            }
            progress.tick(k - done0, || {
                format!(
                    "t = {:.4e} s  eroded {}",
                    engine.time(),
                    coupler.eroded().len()
                )
            });
        }
        progress.finish();
        if !checkpointed {
            // Nothing was advanced (`--steps 0`, or resumed at the end):
            // the state as it stands, so that a later `--resume` starts here.
            let bytes = join_checkpoint(&rec, &coupler.checkpoint(&*engine)?)?;
            if root(&engine) {
                write_atomic(&ckpt, &bytes)?;
            }
        }
        let row = rec.rows.last().cloned().expect("the first row is recorded");
        let costs = *coupler.costs();
        let s = coupler.state();
        let outflow = crate::postprocess::outflow_per_tag(&mesh, &s.face_flux);
        let (t_pnm, t_porosity_k) = match mode {
            Mode::Pnm => (costs.permeability_s, 0.0),
            Mode::Conventional => (0.0, costs.permeability_s),
        };
        let drift = *coupler.drift();
        let mut warnings = Vec::new();
        if drift.resolves_exceeded > 0 {
            warnings.push(format!(
                "at {} re-solves a network particle had moved more than {:.3e} m (coupling.drift_fraction of the smallest diameter) since the pore network was rebuilt, at worst {:.3e} m at t = {:.4e} s: rebuild more often (coupling.pnm_every), or on drift (coupling.pnm_rebuild = \"drift\")",
                drift.resolves_exceeded, drift.threshold, drift.worst, drift.worst_time
            ));
        }
        if drift.rank_deficient_cells_max > 0 {
            warnings.push(format!(
                "up to {} cells of a pore network had pipes along fewer than three directions and took the isotropic Kozeny-Carman value (theory.md [F5]): the cells are small for the network",
                drift.rank_deficient_cells_max
            ));
        }
        let summary = CoupledSummary {
            scene: self.name.clone(),
            mode,
            backend: kind,
            ranks: engine.rank().1,
            rank: engine.rank().0,
            row,
            dt: engine.dt(),
            cells: mesh.n_cells(),
            boundary_outflow: outflow,
            drift,
            warnings,
            resumed_from,
            t_wall_s: wall0.elapsed().as_secs_f64(),
            t_settle_s: rec.t_settle_s,
            t_dem_s: costs.dem_s,
            // Kozeny-Carman is a formula of the porosity: counted with it.
            t_porosity_s: costs.porosity_s + t_porosity_k,
            t_pnm_s: t_pnm,
            t_solve_s: costs.solve_s,
            t_forces_s: costs.forces_s,
            t_output_s: rec.t_output_s,
            series: path_with(&stem, "_series.csv").display().to_string(),
            eroded: path_with(&stem, "_eroded.csv").display().to_string(),
            pvd: stem.with_extension("pvd").display().to_string(),
            checkpoint: ckpt.display().to_string(),
        };
        let json =
            serde_json::to_string_pretty(&summary).map_err(|e| Error::problem(e.to_string()))?;
        if root(&engine) {
            write_atomic(stem.with_extension("json"), json.as_bytes())?;
        }
        Ok(summary)
    }

    fn initial_record(&self, mode: Mode, e: &SceneParticles, t_settle: f64) -> RunImage {
        let fines_max = self.spec.run.fines_diameter_max;
        // The presorted layers of the paper's Fig. 13 split the specimen as
        // it stands at the start.
        let z0 = (0..e.len())
            .map(|i| e.positions()[i][2] - e.radii()[i])
            .fold(f64::INFINITY, f64::min);
        let z1 = (0..e.len())
            .map(|i| e.positions()[i][2] + e.radii()[i])
            .fold(f64::NEG_INFINITY, f64::max);
        let layers = self.spec.run.layers.unwrap_or(0);
        let mut fines_mass0 = 0.0;
        let mut initial_layer = Vec::new();
        for i in 0..e.len() {
            if fines_max.is_some_and(|d| 2.0 * e.radii()[i] <= d) {
                fines_mass0 += e.masses()[i];
                if layers > 0 {
                    let l = layer_of(e.positions()[i][2], z0, z1, layers);
                    initial_layer.push((e.ids()[i], l));
                }
            }
        }
        RunImage {
            mode,
            start: e
                .ids()
                .iter()
                .copied()
                .zip(e.positions().iter().copied())
                .collect(),
            initial_layer,
            layer_range: (z0, z1),
            fines_mass0,
            rows: Vec::new(),
            layer_rows: Vec::new(),
            drag_rows: Vec::new(),
            drag_done: 0,
            pvd: Vec::new(),
            networks: Vec::new(),
            networks_written: 0,
            t_output_s: 0.0,
            t_settle_s: t_settle,
        }
    }

    /// A row of every output, written with the files they belong to.
    fn record(
        &self,
        rec: &mut RunImage,
        coupler: &Coupler,
        e: &SceneParticles,
        mesh: &Mesh,
        stem: &Path,
        vtu: bool,
    ) -> Result<()> {
        let t_start = Instant::now();
        let run = &self.spec.run;
        let s = coupler.state();
        let k = &coupler.session().problem().permeability();
        let n_cells = mesh.n_cells() as f64;
        let start: HashMap<u64, [f64; 3]> = rec.start.iter().copied().collect();
        let max_displacement = e
            .ids()
            .iter()
            .zip(e.positions())
            .map(|(id, x)| (Vec3::from(*x) - Vec3::from(start[id])).norm())
            .fold(0.0, f64::max);
        let is_fines = |r: f64| run.fines_diameter_max.is_some_and(|d| 2.0 * r <= d);
        let eroded = coupler.eroded();
        let fines_eroded = eroded
            .iter()
            .filter(|p| is_fines(p.radius))
            .fold(0.0, |a, p| a + p.mass);
        let (mut inflow, mut outflow) = (0.0, 0.0);
        let mut inlet_cells = Vec::new();
        for f in mesh.boundary_faces() {
            let q = s.face_flux[f];
            if q < 0.0 {
                inflow -= q;
                inlet_cells.push(mesh.face_cells(f)[0]);
            } else {
                outflow += q;
            }
        }
        inlet_cells.sort_unstable();
        inlet_cells.dedup();
        let eig: Vec<Vec<f64>> = k.iter().map(|k| k.eigenvalues()).collect();
        let mean = |v: &mut dyn Iterator<Item = f64>| v.sum::<f64>() / n_cells;
        let drag = coupler.drag();
        let row = Row {
            steps: e.steps(),
            t: e.time(),
            particles: e.len(),
            eroded_count: eroded.len(),
            eroded_mass: eroded.iter().map(|p| p.mass).fold(0.0, |a, m| a + m),
            eroded_fines_percent: if rec.fines_mass0 > 0.0 {
                100.0 * fines_eroded / rec.fines_mass0
            } else {
                0.0
            },
            max_displacement,
            max_velocity: s.flux.iter().map(|q| q.norm()).fold(0.0, f64::max),
            max_pressure: s.pressure.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            inflow,
            outflow,
            k_mean: mean(&mut k.iter().map(|k| k.matrix().trace() / 3.0)),
            k_min_mean: mean(
                &mut eig
                    .iter()
                    .map(|e| e.iter().copied().fold(f64::INFINITY, f64::min)),
            ),
            k_max_mean: mean(&mut eig.iter().map(|e| e.iter().copied().fold(0.0, f64::max))),
            porosity_mean: mean(&mut s.porosity.iter().copied()),
            porosity_min: s.porosity.iter().copied().fold(f64::INFINITY, f64::min),
            porosity_max: s.porosity.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            drag_mean: if drag.is_empty() {
                0.0
            } else {
                drag.iter().map(|d| d.1).sum::<f64>() / drag.len() as f64
            },
            inlet_pressure_mean: if inlet_cells.is_empty() {
                0.0
            } else {
                inlet_cells.iter().map(|&c| s.pressure[c]).sum::<f64>() / inlet_cells.len() as f64
            },
            platen_stress: e.platen_stress(),
            lateral_stress: e.lateral_stress(),
        };
        rec.rows.push(row);
        if !root(e) {
            // Under mpirun every rank runs the loop; rank 0 writes.
            return Ok(());
        }
        write_csv(path_with(stem, "_series.csv"), &rec.rows)?;
        let eroded_rows: Vec<ErodedRow> = eroded
            .iter()
            .map(|p| ErodedRow {
                id: p.id,
                time: p.time,
                mass: p.mass,
                diameter: 2.0 * p.radius,
                x: p.position[0],
                y: p.position[1],
                z: p.position[2],
            })
            .collect();
        write_csv(path_with(stem, "_eroded.csv"), &eroded_rows)?;
        if let Some(layers) = run.layers.filter(|&l| l > 0) {
            self.record_layers(rec, e, layers, stem)?;
        }
        if rec.drag_done < run.drag_times.len() && e.time() >= run.drag_times[rec.drag_done] {
            let radius: HashMap<u64, f64> = e
                .ids()
                .iter()
                .copied()
                .zip(e.radii().iter().copied())
                .collect();
            rec.drag_rows.extend(drag.iter().filter_map(|&(id, d)| {
                let r = *radius.get(&id)?;
                is_fines(r).then_some(DragRow {
                    t: e.time(),
                    id,
                    diameter: 2.0 * r,
                    drag: d,
                })
            }));
            while rec.drag_done < run.drag_times.len() && e.time() >= run.drag_times[rec.drag_done]
            {
                rec.drag_done += 1;
            }
            write_csv(path_with(stem, "_drag.csv"), &rec.drag_rows)?;
        }
        if vtu {
            self.write_vtus(rec, coupler, e, mesh, stem)?;
        }
        rec.t_output_s += t_start.elapsed().as_secs_f64();
        Ok(())
    }

    fn record_layers(
        &self,
        rec: &mut RunImage,
        e: &SceneParticles,
        layers: usize,
        stem: &Path,
    ) -> Result<()> {
        let (z0, z1) = rec.layer_range;
        let fines_max = self.spec.run.fines_diameter_max;
        let contacts = contacts_per_particle(&**e, &e.contacts());
        let present: std::collections::HashSet<u64> = e.ids().iter().copied().collect();
        let mut fines = vec![0usize; layers];
        let mut z_sum = vec![0usize; layers];
        let mut count = vec![0usize; layers];
        for i in 0..e.len() {
            let l = layer_of(e.positions()[i][2], z0, z1, layers);
            count[l] += 1;
            z_sum[l] += contacts[i];
            if fines_max.is_some_and(|d| 2.0 * e.radii()[i] <= d) {
                fines[l] += 1;
            }
        }
        let mut from = vec![0usize; layers];
        for (id, l) in &rec.initial_layer {
            if present.contains(id) {
                from[*l] += 1;
            }
        }
        let h = (z1 - z0) / layers as f64;
        for l in 0..layers {
            rec.layer_rows.push(LayerRow {
                t: e.time(),
                layer: l + 1,
                z_lo: z0 + h * l as f64,
                z_hi: z0 + h * (l + 1) as f64,
                fines: fines[l],
                fines_from_layer: from[l],
                coordination: if count[l] > 0 {
                    z_sum[l] as f64 / count[l] as f64
                } else {
                    0.0
                },
            });
        }
        write_csv(path_with(stem, "_layers.csv"), &rec.layer_rows)
    }

    fn write_vtus(
        &self,
        rec: &mut RunImage,
        coupler: &Coupler,
        e: &SceneParticles,
        mesh: &Mesh,
        stem: &Path,
    ) -> Result<()> {
        let s = coupler.state();
        let k = &coupler.session().problem().permeability();
        let i = rec.pvd.len();
        let base = stem
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let pname = format!("{base}_particles_{i:04}.vtu");
        let fname = format!("{base}_fluid_{i:04}.vtu");
        let dir = stem.parent().unwrap_or(Path::new("."));
        let drag: HashMap<u64, f64> = coupler.drag().iter().copied().collect();
        let start: HashMap<u64, [f64; 3]> = rec.start.iter().copied().collect();
        write_particles_vtu(
            dir.join(&pname),
            e.positions(),
            e.radii(),
            &[
                CellField {
                    name: "velocity".into(),
                    components: 3,
                    values: e.velocities().iter().flatten().copied().collect(),
                },
                CellField::scalar("id", e.ids().iter().map(|&i| i as f64).collect()),
                CellField::scalar(
                    "drag",
                    e.ids()
                        .iter()
                        .map(|id| drag.get(id).copied().unwrap_or(0.0))
                        .collect(),
                ),
                CellField::scalar(
                    "displacement",
                    e.ids()
                        .iter()
                        .zip(e.positions())
                        .map(|(id, x)| (Vec3::from(*x) - Vec3::from(start[id])).norm())
                        .collect(),
                ),
            ],
        )?;
        let eig: Vec<[f64; 3]> = k
            .iter()
            .map(|k| {
                let mut v = k.eigenvalues();
                v.sort_by(f64::total_cmp);
                [v[0], v[1], v[2]]
            })
            .collect();
        write_vtu(
            dir.join(&fname),
            mesh,
            &[
                CellField::scalar("pressure", s.pressure.clone()),
                CellField::vector("darcy_flux", &s.flux),
                CellField::scalar("porosity", s.porosity.clone()),
                CellField::tensor("permeability", k),
                CellField {
                    name: "permeability_eigenvalues".into(),
                    components: 3,
                    values: eig.iter().flatten().copied().collect(),
                },
            ],
        )?;
        rec.pvd.push((e.time(), pname, fname));
        self.write_network(rec, coupler, stem)?;
        self.write_pvd(rec, stem)
    }

    /// The pore network of the last rebuild as NAME_network_NNNN.vtu, when
    /// one was built since the last written (`write_network_vtu`); whether
    /// one was written.
    fn write_network(&self, rec: &mut RunImage, coupler: &Coupler, stem: &Path) -> Result<bool> {
        let rebuilds = coupler.drift().rebuilds;
        let wanted = self.spec.run.network_vtu;
        let Some((t, net)) = coupler
            .network()
            .filter(|_| wanted && rebuilds > rec.networks_written)
        else {
            return Ok(false);
        };
        let base = stem
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let name = format!("{base}_network_{:04}.vtu", rec.networks.len());
        let dir = stem.parent().unwrap_or(Path::new("."));
        crate::vtu::write_network_vtu(dir.join(&name), net)?;
        rec.networks.push((*t, name));
        rec.networks_written = rebuilds;
        Ok(true)
    }

    /// The ParaView collection: particles (part 0) and fluid cells (part 1)
    /// at every VTU step, the pore network (part 2) at its rebuilds.
    fn write_pvd(&self, rec: &RunImage, stem: &Path) -> Result<()> {
        let mut sets: Vec<(f64, usize, &str)> = Vec::new();
        for (t, p, f) in &rec.pvd {
            sets.push((*t, 0, p));
            sets.push((*t, 1, f));
        }
        for (t, n) in &rec.networks {
            sets.push((*t, 2, n));
        }
        write_pvd(stem.with_extension("pvd"), &sets)
    }
}

#[derive(Serialize)]
struct ErodedRow {
    id: u64,
    time: f64,
    mass: f64,
    diameter: f64,
    x: f64,
    y: f64,
    z: f64,
}

/// The walls of the pore network [N10] from the DEM walls: every plane
/// (a bounded piece stands for its whole plane, counted once), cylinder, and
/// a perforated plate as the plane it lies in.
fn network_walls(walls: &[Wall]) -> Vec<crate::pnm::Wall<3>> {
    use nalgebra::Vector3;
    let mut out: Vec<crate::pnm::Wall<3>> = Vec::new();
    let mut planes: Vec<([f64; 3], f64)> = Vec::new();
    let mut plane = |out: &mut Vec<crate::pnm::Wall<3>>, p: [f64; 3], n: [f64; 3]| {
        let offset = n[0] * p[0] + n[1] * p[1] + n[2] * p[2];
        if !planes
            .iter()
            .any(|(m, o)| *m == n && (o - offset).abs() <= 1e-12 * (1.0 + offset.abs()))
        {
            planes.push((n, offset));
            out.push(crate::pnm::Wall::Plane {
                point: Vector3::from(p),
                normal: Vector3::from(n),
            });
        }
    };
    for w in walls {
        match *w {
            Wall::Plane { point, normal, .. } => plane(&mut out, point, normal),
            Wall::PerforatedPlate { z, .. } => plane(&mut out, [0.0, 0.0, z], [0.0, 0.0, 1.0]),
            Wall::Cylinder {
                point,
                axis,
                radius,
                ..
            } => out.push(crate::pnm::Wall::Cylinder {
                point: Vector3::from(point),
                axis: Vector3::from(axis),
                radius,
            }),
        }
    }
    out
}

/// Whether this process writes the outputs: under mpirun every rank runs
/// the coupled loop and rank 0 writes.
fn root(e: &SceneParticles) -> bool {
    e.rank().0 == 0
}

/// The layer (0-based, of `n` equal ones over [z0, z1]) of height z,
/// clamped to the first and last.
fn layer_of(z: f64, z0: f64, z1: f64, n: usize) -> usize {
    let l = ((z - z0) / (z1 - z0) * n as f64).floor();
    (l.max(0.0) as usize).min(n - 1)
}

fn path_with(stem: &Path, suffix: &str) -> PathBuf {
    let mut s = stem.as_os_str().to_owned();
    s.push(suffix);
    PathBuf::from(s)
}

/// A CSV of serializable rows (header from the field names), atomically.
fn write_csv<T: Serialize>(path: PathBuf, rows: &[T]) -> Result<()> {
    let mut out = String::new();
    for (i, r) in rows.iter().enumerate() {
        let v = serde_json::to_value(r).map_err(|e| Error::problem(e.to_string()))?;
        let obj = v.as_object().expect("rows are structs");
        if i == 0 {
            out += &obj.keys().cloned().collect::<Vec<_>>().join(",");
            out.push('\n');
        }
        let cells: Vec<String> = obj.values().map(|x| x.to_string()).collect();
        out += &cells.join(",");
        out.push('\n');
    }
    write_atomic(path, out.as_bytes())
}

fn join_checkpoint(rec: &RunImage, coupler: &[u8]) -> Result<Vec<u8>> {
    let json = serde_json::to_vec(rec).map_err(|e| Error::problem(e.to_string()))?;
    let mut out = Vec::with_capacity(8 + 16 + json.len() + coupler.len());
    out.extend_from_slice(CHECKPOINT_MAGIC);
    for part in [&json[..], coupler] {
        out.extend_from_slice(&(part.len() as u64).to_le_bytes());
        out.extend_from_slice(part);
    }
    Ok(out)
}

fn split_checkpoint(bytes: &[u8]) -> std::result::Result<(RunImage, &[u8]), String> {
    let mut rest = bytes
        .strip_prefix(CHECKPOINT_MAGIC.as_slice())
        .ok_or("not a coupled-run checkpoint (wrong magic)")?;
    let mut parts = Vec::new();
    for _ in 0..2 {
        let (len, tail) = rest
            .split_first_chunk::<8>()
            .ok_or("truncated checkpoint")?;
        let len = u64::from_le_bytes(*len) as usize;
        if tail.len() < len {
            return Err("truncated checkpoint".into());
        }
        parts.push(&tail[..len]);
        rest = &tail[len..];
    }
    let image: RunImage = serde_json::from_slice(parts[0]).map_err(|e| e.to_string())?;
    Ok((image, parts[1]))
}
