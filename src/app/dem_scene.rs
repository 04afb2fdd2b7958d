//! Specimen scenes (TOML): generate a packing (lattice, gap-graded mixture or
//! file), settle it under gravity with the built-in DEM engine, and write the
//! particles (VTU with radius, velocity, coordination; CSV), a JSON summary and
//! a checkpoint after every chunk, so that a killed run resumes (`--resume`).
//! See `scenes/specimen_gap_graded.toml`.

use super::output::OutputSpec;
use super::progress::Progress;
use crate::error::{Error, Result};
use crate::particles::specimen::{self, Container, Mixture};
use crate::particles::{
    contacts_per_particle, coordination, ContactModel, ContactParams, Damping, Engine,
    EngineConfig, ParticleBackend, ParticleInit, Stiffness, Wall,
};
use crate::textio::write_atomic;
use crate::vtu::{write_particles_vtu, write_pvd, CellField};
use serde::Deserialize;
use std::path::Path;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpecimenScene {
    pub specimen: SpecimenSpec,
    pub contact: ContactSpec,
    /// Particle-wall contacts; defaults to `contact`.
    pub wall_contact: Option<ContactSpec>,
    #[serde(default)]
    pub run: RunSpec,
    #[serde(default)]
    pub output: OutputSpec,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "snake_case", tag = "kind")]
pub enum SpecimenSpec {
    /// Simple cubic lattice in a box that fits it.
    Lattice {
        n: [usize; 3],
        spacing: f64,
        radius: f64,
        density: f64,
    },
    /// Gap-graded mixture poured into a container.
    GapGraded {
        container: Container,
        coarse_diameter: [f64; 2],
        fines_diameter: [f64; 2],
        fines_content: f64,
        density: f64,
        #[serde(default = "solid_fraction")]
        solid_fraction: f64,
        #[serde(default = "loosen")]
        loosen: f64,
        #[serde(default)]
        seed: u64,
    },
    /// A packing file (x y z r \[material]) in a box container.
    File {
        path: String,
        density: f64,
        container: Container,
    },
}
fn solid_fraction() -> f64 {
    0.3
}
fn loosen() -> f64 {
    3.0
}

#[derive(Debug, Deserialize, Clone, Copy)]
#[serde(deny_unknown_fields)]
pub struct ContactSpec {
    pub kn: Option<f64>,
    pub ks: Option<f64>,
    /// Deformability method: effective modulus and k_n/k_s.
    pub emod: Option<f64>,
    pub kratio: Option<f64>,
    #[serde(default = "damping")]
    pub damping_normal: f64,
    #[serde(default = "damping")]
    pub damping_shear: f64,
    #[serde(default)]
    pub friction: f64,
    #[serde(default)]
    pub rolling: f64,
}
fn damping() -> f64 {
    0.3
}

impl ContactSpec {
    pub(crate) fn params(&self, key: &str) -> Result<ContactParams> {
        let stiffness = match (self.kn, self.ks, self.emod, self.kratio) {
            (Some(kn), Some(ks), None, None) => Stiffness::Direct { kn, ks },
            (None, None, Some(emod), Some(kratio)) => Stiffness::Deformability { emod, kratio },
            _ => {
                return Err(Error::Particles(format!(
                    "{key}: give either kn and ks, or emod and kratio"
                )))
            }
        };
        let p = ContactParams {
            stiffness,
            damping: Damping::Ratio {
                normal: self.damping_normal,
                shear: self.damping_shear,
            },
            friction: self.friction,
            rolling: self.rolling,
        };
        p.validate()
            .map_err(|e| Error::Particles(format!("{key}: {e}")))?;
        Ok(p)
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSpec {
    /// Simulated time to settle \[s].
    #[serde(default = "duration")]
    pub duration: f64,
    /// Outputs and checkpoint every `chunk` seconds.
    #[serde(default = "chunk")]
    pub chunk: f64,
    pub dt: Option<f64>,
    #[serde(default)]
    pub local_damping: f64,
    #[serde(default = "gravity")]
    pub gravity: [f64; 3],
    /// Layer thickness for the coordination profile.
    pub layer: Option<f64>,
}
fn duration() -> f64 {
    1.0
}
fn chunk() -> f64 {
    0.1
}
fn gravity() -> [f64; 3] {
    [0.0, 0.0, -9.81]
}
impl Default for RunSpec {
    fn default() -> Self {
        RunSpec {
            duration: duration(),
            chunk: chunk(),
            dt: None,
            local_damping: 0.0,
            gravity: gravity(),
            layer: None,
        }
    }
}

/// What a settle run measured (written as NAME.json).
#[derive(Debug, serde::Serialize)]
pub struct SettleSummary {
    pub particles: usize,
    pub time: f64,
    pub steps: u64,
    pub dt: f64,
    pub kinetic_energy: f64,
    pub coordination_number: f64,
    /// (layer centre z, Z, particles) per layer.
    pub coordination_layers: Vec<(f64, f64, usize)>,
    pub max_overlap_ratio: f64,
    pub resumed_from: Option<f64>,
    pub vtu: String,
    /// The ParaView collection of the chunks' particle VTUs.
    pub pvd: String,
    /// Cost of the last chunk (the most settled state): CPU and wall
    /// microseconds per particle-step, and the threads used.
    pub us_per_particle_step_cpu: f64,
    pub us_per_particle_step_wall: f64,
    pub threads: usize,
}

fn walls_for(c: &Container, height: f64) -> Vec<Wall> {
    match *c {
        Container::Box { size } => Wall::boxed([0.0; 3], [size[0], size[1], height], true),
        Container::Cylinder { radius, .. } => vec![
            Wall::Plane {
                point: [0.0; 3],
                normal: [0.0, 0.0, 1.0],
                half_extent: None,
            },
            Wall::Cylinder {
                point: [radius, radius, 0.0],
                axis: [0.0, 0.0, 1.0],
                radius,
                z_range: [0.0, height],
            },
        ],
    }
}

impl SpecimenSpec {
    /// Particles and walls of the specimen.
    /// A specimen without particles is refused (a settle of nothing would
    /// never advance: the critical time step of no particles is infinite).
    pub(crate) fn build(&self, base: &Path) -> Result<(Vec<ParticleInit>, Vec<Wall>)> {
        let built = self.build_unchecked(base)?;
        if built.0.is_empty() {
            return Err(Error::Particles(
                "[specimen] holds no particles: nothing to settle".into(),
            ));
        }
        Ok(built)
    }

    fn build_unchecked(&self, base: &Path) -> Result<(Vec<ParticleInit>, Vec<Wall>)> {
        let positive = |key: &str, v: f64| {
            if v > 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err(Error::Particles(format!(
                    "[specimen] {key} = {v}: must be positive and finite"
                )))
            }
        };
        match self {
            SpecimenSpec::Lattice {
                n,
                spacing,
                radius,
                density,
            } => {
                if n.contains(&0) {
                    return Err(Error::Particles(format!(
                        "[specimen] n = {n:?}: every count must be at least 1"
                    )));
                }
                positive("spacing", *spacing)?;
                positive("radius", *radius)?;
                positive("density", *density)?;
            }
            SpecimenSpec::GapGraded { container, .. } | SpecimenSpec::File { container, .. } => {
                match container {
                    Container::Box { size } => {
                        for (k, v) in size.iter().enumerate() {
                            positive(&format!("container size[{k}]"), *v)?;
                        }
                    }
                    Container::Cylinder { radius, height } => {
                        positive("container radius", *radius)?;
                        positive("container height", *height)?;
                    }
                }
            }
        }
        Ok(match self {
            SpecimenSpec::Lattice {
                n,
                spacing,
                radius,
                density,
            } => {
                let ps =
                    specimen::simple_cubic(*n, *spacing, *radius, [0.5 * spacing; 3], *density);
                let size = [
                    n[0] as f64 * spacing,
                    n[1] as f64 * spacing,
                    n[2] as f64 * spacing,
                ];
                (
                    ps,
                    Wall::boxed([0.0; 3], [size[0], size[1], 2.0 * size[2]], true),
                )
            }
            SpecimenSpec::GapGraded {
                container,
                coarse_diameter,
                fines_diameter,
                fines_content,
                density,
                solid_fraction,
                loosen,
                seed,
            } => {
                let mix = Mixture {
                    coarse_diameter: *coarse_diameter,
                    fines_diameter: *fines_diameter,
                    fines_content: *fines_content,
                    density: *density,
                    solid_fraction: *solid_fraction,
                    seed: *seed,
                };
                let ps = specimen::gap_graded(&mix, container, *loosen)?;
                let h = match container {
                    Container::Box { size } => size[2],
                    Container::Cylinder { height, .. } => *height,
                };
                (ps, walls_for(container, h * (loosen + 0.5)))
            }
            SpecimenSpec::File {
                path,
                density,
                container,
            } => {
                let ps = specimen::read_csv(base.join(path), *density)?;
                let top = ps
                    .iter()
                    .map(|p| p.position[2] + p.radius)
                    .fold(0.0, f64::max);
                (ps, walls_for(container, 2.0 * top))
            }
        })
    }
}

impl SpecimenScene {
    pub fn from_file(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let scene: Self = toml::from_str(&text).map_err(|e| Error::Scene {
            file: path.display().to_string(),
            message: e.to_string(),
        })?;
        scene
            .output
            .no_face_fluxes(&path.display().to_string(), "settle")?;
        Ok(scene)
    }

    /// Runs (or resumes) the settling and writes the outputs: after every
    /// chunk the checkpoint, the particles as `NAME_NNNN.vtu` (chunk NNNN,
    /// 0000 the start) and the ParaView collection `NAME.pvd`; at the end
    /// `NAME.vtu`, `NAME.csv` and `NAME.json`. `progress`: a bar with ETA
    /// on a terminal.
    pub fn run(
        &self,
        base: &Path,
        out: Option<&Path>,
        resume: bool,
        progress: bool,
    ) -> Result<SettleSummary> {
        let dir = self.output.directory(out)?;
        let stem = self.output.stem(&dir, "specimen");
        let ckpt = stem.with_extension("ckpt");
        let (particles, walls) = self.specimen.build(base)?;
        let pp = self.contact.params("contact")?;
        let pw = self
            .wall_contact
            .unwrap_or(self.contact)
            .params("wall_contact")?;
        let mut cfg = EngineConfig::new(ContactModel::new(pp, pw));
        cfg.walls = walls;
        cfg.gravity = self.run.gravity;
        cfg.dt = self.run.dt;
        cfg.local_damping = self.run.local_damping;
        let mut engine = Engine::new(&particles, cfg)?;
        let mut resumed_from = None;
        if resume && ckpt.exists() {
            let bytes = std::fs::read(&ckpt).map_err(|e| Error::io(&ckpt, e))?;
            engine.restore(&bytes)?;
            resumed_from = Some(engine.time());
        }
        if !(self.run.chunk > 0.0 && self.run.duration >= 0.0) {
            return Err(Error::Particles(
                "run.chunk must be > 0 and run.duration >= 0".into(),
            ));
        }
        let (mut cpu, mut wall) = (f64::NAN, f64::NAN);
        // The chunks done (a resumed run has its earlier files already) and
        // the collection's data sets, at their chunks' nominal times.
        let chunks = (self.run.duration / self.run.chunk).ceil() as usize;
        let mut done = (engine.time() / self.run.chunk * (1.0 + 1e-9)).floor() as usize;
        let name = stem
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or("specimen")
            .to_string();
        let chunk_file = |k: usize| format!("{name}_{k:04}.vtu");
        let chunk_time = |k: usize| (k as f64 * self.run.chunk).min(self.run.duration);
        if resumed_from.is_none() {
            self.write_particles(&engine, &dir.join(chunk_file(0)))?;
        }
        let mut bar = Progress::new(progress, chunks.saturating_sub(done));
        let done0 = done;
        while engine.time() < self.run.duration * (1.0 - 1e-12) {
            let step = self.run.chunk.min(self.run.duration - engine.time());
            let (c0, w0) = (
                crate::cputime::process_cpu_seconds(),
                std::time::Instant::now(),
            );
            let rep = engine.advance(step)?;
            let ps = (rep.steps as f64 * engine.len() as f64).max(1.0);
            cpu = (crate::cputime::process_cpu_seconds() - c0) / ps * 1e6;
            wall = w0.elapsed().as_secs_f64() / ps * 1e6;
            done += 1;
            self.write_particles(&engine, &dir.join(chunk_file(done)))?;
            let files: Vec<String> = (0..=done).map(chunk_file).collect();
            let sets: Vec<(f64, usize, &str)> = files
                .iter()
                .enumerate()
                .map(|(k, f)| (chunk_time(k), 0, f.as_str()))
                .collect();
            write_pvd(stem.with_extension("pvd"), &sets)?;
            write_atomic(&ckpt, &engine.checkpoint()?)?;
            bar.tick(done - done0, || {
                format!(
                    "t = {:.3} s  kinetic energy {:.2e} J",
                    engine.time(),
                    engine.kinetic_energy()
                )
            });
        }
        bar.finish();
        let vtu = stem.with_extension("vtu");
        self.write_particles(&engine, &vtu)?;
        specimen::write_csv(
            stem.with_extension("csv"),
            engine.positions(),
            engine.radii(),
            engine.materials(),
        )?;
        let (zn, layers) = coordination(&engine, self.run.layer);
        let summary = SettleSummary {
            particles: engine.len(),
            time: engine.time(),
            steps: engine.steps(),
            dt: engine.dt(),
            kinetic_energy: engine.kinetic_energy(),
            coordination_number: zn,
            coordination_layers: layers,
            max_overlap_ratio: engine.max_overlap_ratio().0,
            resumed_from,
            vtu: vtu.display().to_string(),
            pvd: stem.with_extension("pvd").display().to_string(),
            us_per_particle_step_cpu: cpu,
            us_per_particle_step_wall: wall,
            threads: rayon::current_num_threads(),
        };
        let json =
            serde_json::to_string_pretty(&summary).map_err(|e| Error::problem(e.to_string()))?;
        write_atomic(stem.with_extension("json"), json.as_bytes())?;
        Ok(summary)
    }

    /// The particles as VTU: velocity, coordination (particle contacts), id
    /// and material per particle.
    fn write_particles(&self, engine: &Engine, path: &Path) -> Result<()> {
        let contacts = engine.contacts();
        let z: Vec<f64> = contacts_per_particle(engine, &contacts)
            .into_iter()
            .map(|k| k as f64)
            .collect();
        let vel: Vec<f64> = engine.velocities().iter().flatten().copied().collect();
        let ids: Vec<f64> = engine.ids().iter().map(|&i| i as f64).collect();
        let mat: Vec<f64> = engine.materials().iter().map(|&m| m as f64).collect();
        write_particles_vtu(
            path,
            engine.positions(),
            engine.radii(),
            &[
                CellField {
                    name: "velocity".into(),
                    components: 3,
                    values: vel,
                },
                CellField::scalar("coordination", z),
                CellField::scalar("id", ids),
                CellField::scalar("material", mat),
            ],
        )
    }
}
