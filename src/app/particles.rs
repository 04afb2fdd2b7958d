//! The particle back end a coupled scene runs on (`[dem] backend`, or
//! `seepage couple --backend`): the built-in engine, or LAMMPS when seepage
//! is built with the `lammps` feature. Everything the coupler needs goes
//! through `ParticleBackend` (this type dereferences to it); the few
//! engine-only readings (servo walls) are `None` for LAMMPS.

use crate::error::Result;
use crate::particles::{Engine, EngineConfig, ParticleBackend, ParticleInit, Wall};
use serde::{Deserialize, Serialize};

/// Which particle back end.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum BackendKind {
    /// The built-in engine (src/particles/engine.rs).
    #[default]
    Builtin,
    /// LAMMPS through its C library (feature `lammps`; runs under mpirun).
    Lammps,
}

/// A built back end.
pub enum SceneParticles {
    Engine(Box<Engine>),
    #[cfg(feature = "lammps")]
    Lammps(Box<crate::particles::lammps::LammpsBackend>),
}

impl SceneParticles {
    /// Builds `kind` from our particles and configuration.
    pub fn new(kind: BackendKind, particles: &[ParticleInit], cfg: EngineConfig) -> Result<Self> {
        match kind {
            BackendKind::Builtin => {
                refuse_under_mpirun()?;
                Ok(SceneParticles::Engine(Box::new(Engine::new(
                    particles, cfg,
                )?)))
            }
            #[cfg(feature = "lammps")]
            BackendKind::Lammps => Ok(SceneParticles::Lammps(Box::new(
                crate::particles::lammps::LammpsBackend::new(particles, cfg)?,
            ))),
            #[cfg(not(feature = "lammps"))]
            BackendKind::Lammps => Err(not_built()),
        }
    }

    /// Whether `kind` can run these particles and this configuration, as
    /// [`new`](Self::new) would find, without building it: for a check
    /// before work that comes first (a `[settle]` stage), so that a refusal
    /// does not wait for that work.
    pub fn check(kind: BackendKind, particles: &[ParticleInit], cfg: &EngineConfig) -> Result<()> {
        match kind {
            BackendKind::Builtin => {
                refuse_under_mpirun()?;
                crate::particles::engine::check_inputs(particles, cfg)
            }
            #[cfg(feature = "lammps")]
            BackendKind::Lammps => crate::particles::lammps::LammpsBackend::check(particles, cfg),
            #[cfg(not(feature = "lammps"))]
            BackendKind::Lammps => Err(not_built()),
        }
    }

    /// Time step \[s].
    pub fn dt(&self) -> f64 {
        match self {
            SceneParticles::Engine(e) => e.dt(),
            #[cfg(feature = "lammps")]
            SceneParticles::Lammps(l) => l.dt(),
        }
    }

    /// Time steps taken.
    pub fn steps(&self) -> u64 {
        match self {
            SceneParticles::Engine(e) => e.steps(),
            #[cfg(feature = "lammps")]
            SceneParticles::Lammps(l) => l.steps(),
        }
    }

    /// The walls where they are now (servo walls move).
    pub fn walls(&self) -> &[Wall] {
        match self {
            SceneParticles::Engine(e) => e.walls(),
            #[cfg(feature = "lammps")]
            SceneParticles::Lammps(l) => l.walls(),
        }
    }

    /// Materials, in the back end's order.
    pub fn materials(&self) -> &[u16] {
        match self {
            SceneParticles::Engine(e) => e.materials(),
            #[cfg(feature = "lammps")]
            SceneParticles::Lammps(l) => l.materials(),
        }
    }

    /// The servo platen's stress (built-in engine only).
    pub fn platen_stress(&self) -> Option<f64> {
        match self {
            SceneParticles::Engine(e) => e.platen_stress(),
            #[cfg(feature = "lammps")]
            SceneParticles::Lammps(_) => None,
        }
    }

    /// The lateral servo's stress (built-in engine only).
    pub fn lateral_stress(&self) -> Option<f64> {
        match self {
            SceneParticles::Engine(e) => e.lateral_stress(),
            #[cfg(feature = "lammps")]
            SceneParticles::Lammps(_) => None,
        }
    }

    /// (MPI rank, ranks): (0, 1) for the built-in engine.
    pub fn rank(&self) -> (usize, usize) {
        match self {
            SceneParticles::Engine(_) => (0, 1),
            #[cfg(feature = "lammps")]
            SceneParticles::Lammps(l) => l.rank(),
        }
    }
}

impl std::ops::Deref for SceneParticles {
    type Target = dyn ParticleBackend;
    fn deref(&self) -> &Self::Target {
        match self {
            SceneParticles::Engine(e) => &**e,
            #[cfg(feature = "lammps")]
            SceneParticles::Lammps(l) => &**l,
        }
    }
}

impl std::ops::DerefMut for SceneParticles {
    fn deref_mut(&mut self) -> &mut Self::Target {
        match self {
            SceneParticles::Engine(e) => &mut **e,
            #[cfg(feature = "lammps")]
            SceneParticles::Lammps(l) => &mut **l,
        }
    }
}

/// Ends MPI after the last LAMMPS instance of the process is gone (a no-op
/// without the `lammps` feature or when MPI never started).
pub fn finish() {
    #[cfg(feature = "lammps")]
    crate::particles::lammps::finalize_mpi();
}

/// The built-in engine runs in one process: under mpirun every rank would
/// run the same job.
fn refuse_under_mpirun() -> Result<()> {
    match mpi_ranks() {
        1 => Ok(()),
        n => Err(crate::error::Error::Particles(format!(
            "the built-in engine runs in one process, but this is one of {n} MPI ranks: run without mpirun, or with --backend lammps"
        ))),
    }
}

#[cfg(not(feature = "lammps"))]
fn not_built() -> crate::error::Error {
    crate::error::Error::Particles(
        "this seepage was built without the LAMMPS back end: build it with `cargo build --release --features lammps` (needs Debian's liblammps-dev)".into(),
    )
}

/// The number of MPI ranks this process was started with (OpenMPI's
/// OMPI_COMM_WORLD_SIZE, MPICH's PMI_SIZE), 1 without mpirun.
fn mpi_ranks() -> usize {
    count_from_env(&["OMPI_COMM_WORLD_SIZE", "PMI_SIZE"])
}

/// The first of these environment variables that holds a count, 1 if none.
fn count_from_env(keys: &[&str]) -> usize {
    keys.iter()
        .find_map(|k| std::env::var(k).ok()?.parse::<usize>().ok())
        .unwrap_or(1)
}

/// Under `mpirun` the ranks on one machine share its cores: unless
/// RAYON_NUM_THREADS says otherwise, each rank's thread pool gets its share
/// (cores / ranks on this node, from OpenMPI's OMPI_COMM_WORLD_LOCAL_SIZE or
/// MPICH's MPI_LOCALNRANKS). Measured on pfc_box, 2 ranks on 2 cores: the
/// DEM part takes 6.1 s per 2,000 steps with one thread per rank and 8.7 s
/// with two. Call before any parallel work; later calls change nothing.
pub fn share_cores_between_ranks() {
    if std::env::var_os("RAYON_NUM_THREADS").is_some() {
        return;
    }
    let local = count_from_env(&["OMPI_COMM_WORLD_LOCAL_SIZE", "MPI_LOCALNRANKS"]);
    if local > 1 {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        // Fails only if the pool already exists; it then keeps its size.
        let _ = rayon::ThreadPoolBuilder::new()
            .num_threads((cores / local).max(1))
            .build_global();
    }
}
