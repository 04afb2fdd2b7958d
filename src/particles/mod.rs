//! Particle (DEM) back end: the `ParticleBackend` trait that a fluid coupler
//! drives, and the built-in soft-sphere engine (`engine::Engine`) with PFC's
//! rolling-resistance linear contact model \[M1]-\[M4], static walls, velocity
//! Verlet integration \[M5] and a size-ratio robust neighbour search.
//!
//! The coupler sees only the trait: read-only views of the particle arrays,
//! fluid forces held constant over an interval, `advance`, removal by id and
//! removal reports, contacts on request and checkpoints. `contract::check_backend` is the
//! trait's contract as a reusable test suite for any implementation.

pub mod contact;
pub mod contract;
pub mod engine;
mod engine_io;
pub mod lammps;
pub mod neighbors;
pub mod packing;
pub mod specimen;
pub mod vec3;
pub mod walls;

pub use contact::{ContactParams, Damping, Stiffness};
pub use engine::{ContactModel, Engine, EngineConfig, LateralServo, ParticleInit};
pub use walls::Wall;

use crate::error::Result;
use vec3::V3;

/// A particle taken out of the back end: it left the domain during
/// `advance`, or the coupler removed it with `ParticleBackend::remove`
/// (eroded). Its state is the one at the moment of removal.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Removed {
    /// The particle's id.
    pub id: u64,
    /// Mass \[kg].
    pub mass: f64,
    /// Radius \[m].
    pub radius: f64,
    /// Centre \[m].
    pub position: V3,
    /// Velocity [m/s].
    pub velocity: V3,
    /// Simulation time of the removal \[s].
    pub time: f64,
}

/// What `advance` did.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct AdvanceReport {
    /// Time steps taken.
    pub steps: u64,
    /// Simulation time reached.
    pub time: f64,
    /// Particles that left the domain, in the order they left.
    pub removed: Vec<Removed>,
    /// Non-fatal notes from the back end.
    pub warnings: Vec<String>,
}

/// A particle-particle contact, by particle id.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct PairContact {
    pub a: u64,
    pub b: u64,
    pub point: V3,
    /// Normal force magnitude (spring part).
    pub normal_force: f64,
}

/// A particle-wall contact.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct WallContact {
    pub particle: u64,
    pub wall: usize,
    pub point: V3,
    pub normal_force: f64,
}

/// Contacts at the current state.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct Contacts {
    pub pairs: Vec<PairContact>,
    pub walls: Vec<WallContact>,
}

/// The checks every back end's `set_fluid_forces` makes: one force (and
/// torque, if given) per particle, all finite. Errors name the particle.
pub fn check_fluid_forces(ids: &[u64], forces: &[V3], torques: Option<&[V3]>) -> Result<()> {
    let n = ids.len();
    if forces.len() != n || torques.is_some_and(|t| t.len() != n) {
        return Err(crate::error::Error::Particles(format!(
            "{} forces{} for {n} particles",
            forces.len(),
            torques
                .map(|t| format!(" and {} torques", t.len()))
                .unwrap_or_default()
        )));
    }
    let finite = |v: &V3| v.iter().all(|c| c.is_finite());
    if let Some(i) =
        (0..n).find(|&i| !finite(&forces[i]) || torques.is_some_and(|t| !finite(&t[i])))
    {
        return Err(crate::error::Error::Particles(format!(
            "fluid force on particle {} is not finite",
            ids[i]
        )));
    }
    Ok(())
}

/// What a fluid coupler needs from a particle engine, and nothing about
/// contact laws. Arrays are in the engine's current order; `ids` identifies
/// particles across removals.
pub trait ParticleBackend {
    /// Particle ids (unique, stable across removals).
    fn ids(&self) -> &[u64];
    /// Centres \[m].
    fn positions(&self) -> &[V3];
    /// Radii \[m].
    fn radii(&self) -> &[f64];
    /// Velocities [m/s].
    fn velocities(&self) -> &[V3];
    /// Masses \[kg].
    fn masses(&self) -> &[f64];
    /// Current simulation time \[s].
    fn time(&self) -> f64;
    /// Number of particles.
    fn len(&self) -> usize {
        self.ids().len()
    }
    /// No particles left.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Sets the fluid force (and optionally torque) on each particle, in the
    /// current order, held constant until the next call.
    fn set_fluid_forces(&mut self, forces: &[V3], torques: Option<&[V3]>) -> Result<()>;
    /// Advances by `duration` with the engine's own stable sub-steps.
    fn advance(&mut self, duration: f64) -> Result<AdvanceReport>;
    /// Removes the particles named by `ids` at the current time (e.g. those
    /// the fluid eroded) and reports them, in the order of `ids`, with the
    /// same record as removals during `advance`. An id that is not present or
    /// is named twice is an error naming it, and then nothing is removed.
    /// The other particles keep their order and state; `checkpoint` after a
    /// removal restores bit-identically. An empty list changes nothing.
    fn remove(&mut self, ids: &[u64]) -> Result<Vec<Removed>>;
    /// Particle-particle and particle-wall contacts at the current state.
    fn contacts(&self) -> Contacts;
    /// The complete state as bytes; `restore` continues bit-identically.
    fn checkpoint(&self) -> Result<Vec<u8>>;
    /// Replaces the whole state by a `checkpoint`; truncated or foreign bytes
    /// are an error.
    fn restore(&mut self, bytes: &[u8]) -> Result<()>;
}

/// Particle-particle contacts of each particle (in the backend's order).
pub fn contacts_per_particle(backend: &dyn ParticleBackend, contacts: &Contacts) -> Vec<usize> {
    let index: std::collections::HashMap<u64, usize> = backend
        .ids()
        .iter()
        .enumerate()
        .map(|(i, &id)| (id, i))
        .collect();
    let mut per = vec![0usize; backend.len()];
    for p in &contacts.pairs {
        per[index[&p.a]] += 1;
        per[index[&p.b]] += 1;
    }
    per
}

/// Coordination number Z = 2 N_c / N_p (Cao et al. Eq. 32), particle-particle
/// contacts only, overall and per horizontal layer of thickness `layer`
/// (layer k covers z in [z0 + k layer, z0 + (k+1) layer), z0 the lowest centre).
pub fn coordination(
    backend: &dyn ParticleBackend,
    layer: Option<f64>,
) -> (f64, Vec<(f64, f64, usize)>) {
    let c = backend.contacts();
    let n = backend.len();
    let z_all = if n > 0 {
        2.0 * c.pairs.len() as f64 / n as f64
    } else {
        0.0
    };
    let Some(h) = layer.filter(|h| *h > 0.0) else {
        return (z_all, Vec::new());
    };
    let per = contacts_per_particle(backend, &c);
    let x = backend.positions();
    let z0 = x.iter().map(|p| p[2]).fold(f64::INFINITY, f64::min);
    let mut layers: Vec<(usize, usize)> = Vec::new();
    for i in 0..n {
        let k = ((x[i][2] - z0) / h).floor() as usize;
        if layers.len() <= k {
            layers.resize(k + 1, (0, 0));
        }
        layers[k].0 += per[i];
        layers[k].1 += 1;
    }
    let rows = layers
        .iter()
        .enumerate()
        .map(|(k, &(s, m))| {
            (
                z0 + (k as f64 + 0.5) * h,
                if m > 0 { s as f64 / m as f64 } else { 0.0 },
                m,
            )
        })
        .collect();
    (z_all, rows)
}
