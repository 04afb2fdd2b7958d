//! The built-in soft-sphere DEM engine.
//!
//! Velocity Verlet \[M5] (half kick, drift, forces, half kick; Allen &
//! Tildesley 1987, sec. 3.2) for translation and rotation of spheres
//! (I = 2/5 m r^2), contact forces by \[M1]-\[M4] on a Verlet list rebuilt when
//! a particle has moved half the skin. Forces are computed per contact in
//! parallel and summed per particle in a fixed order, so results do not
//! depend on the number of threads. Time step: the critical estimate
//! dt_c = sqrt(m_min / k_max) \[M6] from the smallest mass and the stiffest
//! possible contact; a requested dt above it is refused, and a state with an
//! overlap above half a radius or a non-finite value stops the run.

use super::contact::{evaluate, Coefficients, ContactForce, ContactParams, History, Kinematics};
use super::engine_io::{self, Image, Parts};
use super::neighbors::candidate_pairs;
use super::vec3::*;
use super::walls::Wall;
use super::{
    check_fluid_forces, AdvanceReport, Contacts, PairContact, ParticleBackend, Removed, WallContact,
};
use crate::error::{Error, Result};
use rayon::prelude::*;

/// Contact parameters per material pair.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct ContactModel {
    pub particle_particle: ContactParams,
    pub particle_wall: ContactParams,
    /// Particle-particle parameters for specific material pairs (a <= b).
    #[serde(default)]
    pub pair_overrides: Vec<(u16, u16, ContactParams)>,
    /// Particle-wall parameters for specific particle materials.
    #[serde(default)]
    pub wall_overrides: Vec<(u16, ContactParams)>,
}

impl ContactModel {
    /// Particle-particle and particle-wall parameters, no overrides.
    pub fn new(particle_particle: ContactParams, particle_wall: ContactParams) -> Self {
        ContactModel {
            particle_particle,
            particle_wall,
            pair_overrides: Vec::new(),
            wall_overrides: Vec::new(),
        }
    }

    /// The same parameters for every contact, walls included.
    pub fn uniform(p: ContactParams) -> Self {
        Self::new(p, p)
    }

    /// The seed paper's Table 2 (Cao et al., after Cao et al. 2022), PFC3D
    /// rolling-resistance linear model: particles E* = 1.5e8 Pa, kappa* = 1,
    /// friction 0.5, damping ratios 0.2, rolling 0.1; walls E* = 1e9 Pa,
    /// kappa* = 1, friction 0.01, damping 0.2, rolling 0.1. (Density 2630
    /// kg/m^3 and the paper's time step 1e-7 s belong to the particles and the
    /// run.)
    pub fn cao_table2() -> Self {
        let p = |emod: f64, friction: f64| ContactParams {
            stiffness: super::Stiffness::Deformability { emod, kratio: 1.0 },
            damping: super::Damping::Ratio {
                normal: 0.2,
                shear: 0.2,
            },
            friction,
            rolling: 0.1,
        };
        ContactModel::new(p(1.5e8, 0.5), p(1.0e9, 0.01))
    }

    /// The parameters of a contact between materials a and b.
    pub fn pp(&self, a: u16, b: u16) -> &ContactParams {
        let (a, b) = (a.min(b), a.max(b));
        self.pair_overrides
            .iter()
            .find(|o| o.0 == a && o.1 == b)
            .map(|o| &o.2)
            .unwrap_or(&self.particle_particle)
    }
    /// The parameters of a contact between material a and a wall.
    pub fn pw(&self, a: u16) -> &ContactParams {
        self.wall_overrides
            .iter()
            .find(|o| o.0 == a)
            .map(|o| &o.1)
            .unwrap_or(&self.particle_wall)
    }
}

/// Engine settings.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct EngineConfig {
    pub model: ContactModel,
    pub walls: Vec<Wall>,
    pub gravity: V3,
    /// Time step; None: `dt_safety` times the critical estimate.
    pub dt: Option<f64>,
    pub dt_safety: f64,
    /// Particles whose centre leaves this box are removed (eroded).
    pub domain: Option<(V3, V3)>,
    /// Verlet skin; None: 0.2 times the smallest radius.
    pub skin: Option<f64>,
    /// A plane wall driven as a servo to hold a confining stress \[M8].
    #[serde(default)]
    pub platen: Option<Platen>,
    /// A cylinder wall whose radius is driven to hold a lateral stress \[M10].
    #[serde(default)]
    pub lateral: Option<LateralServo>,
    /// PFC's local (non-viscous) damping coefficient alpha \[M7]: each force
    /// and torque component is reduced by alpha |F| against the velocity.
    /// 0 (default) for dynamics; PFC uses 0.7 for quasi-static settling.
    #[serde(default)]
    pub local_damping: f64,
}

impl EngineConfig {
    pub fn new(model: ContactModel) -> Self {
        EngineConfig {
            model,
            walls: Vec::new(),
            gravity: [0.0, 0.0, -9.81],
            dt: None,
            dt_safety: 0.2,
            domain: None,
            skin: None,
            local_damping: 0.0,
            platen: None,
            lateral: None,
        }
    }
}

/// Servo-controlled platen \[M8] (PFC's wall servo): the plane wall
/// `walls[wall]` moves along its normal with speed
/// v = gain (stress - measured), |v| <= max_speed, where the measured stress
/// is the particles' force on it divided by `area`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Platen {
    pub wall: usize,
    /// Target compressive stress \[Pa].
    pub stress: f64,
    pub area: f64,
    /// [m/s per Pa].
    pub gain: f64,
    pub max_speed: f64,
    /// Current speed along the wall normal (state, saved in checkpoints).
    #[serde(default)]
    pub velocity: f64,
}

/// Servo-controlled cylinder \[M10] (PFC's lateral servo): the radius of the
/// cylinder wall `walls[wall]` (particles inside) changes with the inward
/// speed v = gain (stress - measured), |v| <= max_speed, within
/// `radius_range`; the measured stress is the particles' radial force on
/// the wall over 2 pi R h, h the axial extent of the particles touching it
/// (lowest to highest, each with its radius).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LateralServo {
    pub wall: usize,
    /// Target compressive stress \[Pa].
    pub stress: f64,
    /// [m/s per Pa].
    pub gain: f64,
    pub max_speed: f64,
    /// The radius stays within [min, max] \[m].
    pub radius_range: [f64; 2],
    /// Current inward speed (state, saved in checkpoints).
    #[serde(default)]
    pub velocity: f64,
}

/// One particle at the start.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParticleInit {
    pub id: u64,
    pub position: V3,
    pub radius: f64,
    pub density: f64,
    pub material: u16,
    pub velocity: V3,
}

impl ParticleInit {
    /// A solid sphere's mass, 4/3 pi r^3 rho \[kg].
    pub fn mass(&self) -> f64 {
        4.0 / 3.0 * std::f64::consts::PI * self.radius.powi(3) * self.density
    }
}

/// The engine state (structure of arrays).
pub struct Engine {
    cfg: EngineConfig,
    dt: f64,
    skin: f64,
    time: f64,
    steps: u64,
    id: Vec<u64>,
    x: Vec<V3>,
    v: Vec<V3>,
    w: Vec<V3>,
    r: Vec<f64>,
    m: Vec<f64>,
    inv_i: Vec<f64>,
    mat: Vec<u16>,
    f_ext: Vec<V3>,
    t_ext: Vec<V3>,
    f: Vec<V3>,
    t: Vec<V3>,
    x_build: Vec<V3>,
    pairs: Vec<(u32, u32)>,
    pair_c: Vec<Coefficients>,
    pair_h: Vec<History>,
    pair_out: Vec<ContactForce>,
    walls_l: Vec<(u32, u32)>,
    wall_c: Vec<Coefficients>,
    wall_h: Vec<History>,
    wall_out: Vec<ContactForce>,
    /// Per particle: contacts it takes part in, as 4 * index + kind
    /// (0: pair as a, 1: pair as b, 2: wall).
    inc_start: Vec<u32>,
    inc: Vec<u32>,
    max_overlap: (f64, usize),
    /// Platen travel since the last list build.
    platen_travel: f64,
}

const MAX_OVERLAP_RATIO: f64 = 0.5;

/// Indices of `particles` sorted by the Morton code of their positions on a
/// 2^21 grid over the bounding box (ties by index).
fn morton_order(particles: &[ParticleInit]) -> Vec<usize> {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in particles {
        for k in 0..3 {
            lo[k] = lo[k].min(p.position[k]);
            hi[k] = hi[k].max(p.position[k]);
        }
    }
    let ext = (0..3).map(|k| hi[k] - lo[k]).fold(0.0, f64::max);
    let scale = if ext > 0.0 {
        ((1u64 << 21) - 1) as f64 / ext
    } else {
        0.0
    };
    let spread = |v: u64| {
        // Spread 21 bits to every third bit.
        let mut x = v & 0x1f_ffff;
        x = (x | x << 32) & 0x1f_0000_0000_ffff;
        x = (x | x << 16) & 0x1f_0000_ff00_00ff;
        x = (x | x << 8) & 0x100f_00f0_0f00_f00f;
        x = (x | x << 4) & 0x10c3_0c30_c30c_30c3;
        (x | x << 2) & 0x1249_2492_4924_9249
    };
    let key = |p: &ParticleInit| {
        let c: [u64; 3] = std::array::from_fn(|k| ((p.position[k] - lo[k]) * scale) as u64);
        spread(c[0]) | spread(c[1]) << 1 | spread(c[2]) << 2
    };
    let mut order: Vec<usize> = (0..particles.len()).collect();
    order.sort_by_key(|&i| (key(&particles[i]), i));
    order
}

/// The checks of `Engine::new` on its inputs, for any back end built from
/// them: a valid contact model and walls, finite particles with positive
/// radius and density, unique ids. Errors name the particle or wall.
pub fn check_inputs(particles: &[ParticleInit], cfg: &EngineConfig) -> Result<()> {
    cfg.model
        .particle_particle
        .validate()
        .and_then(|_| cfg.model.particle_wall.validate())
        .map_err(|e| Error::Particles(format!("contact model: {e}")))?;
    for (k, w) in cfg.walls.iter().enumerate() {
        w.validate()
            .map_err(|e| Error::Particles(format!("wall {k}: {e}")))?;
    }
    let mut seen = std::collections::HashSet::new();
    for (i, p) in particles.iter().enumerate() {
        let ok = p.position.iter().chain(&p.velocity).all(|v| v.is_finite())
            && p.radius > 0.0
            && p.radius.is_finite()
            && p.density > 0.0
            && p.density.is_finite();
        if !ok {
            return Err(Error::Particles(format!(
                    "particle {} (index {i}): position, velocity, radius {} and density {} must be finite, radius and density positive",
                    p.id, p.radius, p.density
                )));
        }
        if !seen.insert(p.id) {
            return Err(Error::Particles(format!(
                "particle id {} appears twice",
                p.id
            )));
        }
    }
    Ok(())
}

/// Critical time step estimate \[M6]: sqrt(m_min / k_max) over the stiffest
/// particle-particle and particle-wall contacts the materials present allow
/// (infinite without particles).
pub fn critical_time_step(
    model: &ContactModel,
    radii: &[f64],
    masses: &[f64],
    materials: &[u16],
) -> f64 {
    if masses.is_empty() {
        return f64::INFINITY;
    }
    let rmax = radii.iter().copied().fold(0.0, f64::max);
    let mmin = masses.iter().copied().fold(f64::INFINITY, f64::min);
    let mut mats: Vec<u16> = materials.to_vec();
    mats.sort_unstable();
    mats.dedup();
    let mut kmax: f64 = 0.0;
    for &a in &mats {
        for &b in &mats {
            kmax = kmax.max(
                model
                    .pp(a, b)
                    .coefficients(rmax, Some(rmax), 1.0, Some(1.0))
                    .kn,
            );
        }
        kmax = kmax.max(model.pw(a).coefficients(rmax, None, 1.0, None).kn);
    }
    (mmin / kmax).sqrt()
}

/// The time step of `cfg` given the critical estimate `dtc`: `cfg.dt` when
/// it is positive and below `dtc`, else `cfg.dt_safety` times `dtc`.
pub fn time_step(cfg: &EngineConfig, dtc: f64) -> Result<f64> {
    match cfg.dt {
        Some(dt) if !(dt > 0.0) => Err(Error::Particles(format!(
            "time step {dt} must be positive"
        ))),
        Some(dt) if dt > dtc => Err(Error::Particles(format!(
            "time step {dt:e} s exceeds the critical estimate {dtc:e} s (sqrt(m_min / k_max)); use at most {:e}",
            dtc * cfg.dt_safety.min(1.0)
        ))),
        Some(dt) => Ok(dt),
        None => Ok(cfg.dt_safety * dtc),
    }
}

impl Engine {
    /// Builds the engine; errors name the offending particle or wall.
    pub fn new(particles: &[ParticleInit], cfg: EngineConfig) -> Result<Engine> {
        check_inputs(particles, &cfg)?;
        // Store particles in Morton (Z-curve) order of their initial
        // positions: neighbours then sit close in memory, which matters for
        // specimens generated in random order (ids keep their identity).
        let order = morton_order(particles);
        let sorted: Vec<ParticleInit> = order.iter().map(|&i| particles[i]).collect();
        let particles = &sorted[..];
        let n = particles.len();
        let m: Vec<f64> = particles.iter().map(ParticleInit::mass).collect();
        let rmin = particles
            .iter()
            .map(|p| p.radius)
            .fold(f64::INFINITY, f64::min);
        let mut e = Engine {
            dt: 0.0,
            skin: cfg.skin.unwrap_or(0.2 * rmin),
            time: 0.0,
            steps: 0,
            id: particles.iter().map(|p| p.id).collect(),
            x: particles.iter().map(|p| p.position).collect(),
            v: particles.iter().map(|p| p.velocity).collect(),
            w: vec![[0.0; 3]; n],
            r: particles.iter().map(|p| p.radius).collect(),
            inv_i: particles
                .iter()
                .zip(&m)
                .map(|(p, &mi)| 1.0 / (0.4 * mi * p.radius * p.radius))
                .collect(),
            m,
            mat: particles.iter().map(|p| p.material).collect(),
            f_ext: vec![[0.0; 3]; n],
            t_ext: vec![[0.0; 3]; n],
            f: vec![[0.0; 3]; n],
            t: vec![[0.0; 3]; n],
            x_build: Vec::new(),
            pairs: Vec::new(),
            pair_c: Vec::new(),
            pair_h: Vec::new(),
            pair_out: Vec::new(),
            walls_l: Vec::new(),
            wall_c: Vec::new(),
            wall_h: Vec::new(),
            wall_out: Vec::new(),
            inc_start: vec![0; n + 1],
            inc: Vec::new(),
            max_overlap: (0.0, 0),
            platen_travel: 0.0,
            cfg,
        };
        e.dt = time_step(&e.cfg, e.critical_dt())?;
        if let Some(p) = e.cfg.platen {
            let ok = matches!(e.cfg.walls.get(p.wall), Some(Wall::Plane { .. }))
                && p.stress >= 0.0
                && p.area > 0.0
                && p.gain > 0.0
                && p.max_speed > 0.0;
            if !ok {
                return Err(Error::Particles(format!(
                    "platen on wall {}: needs a plane wall, stress >= 0 and area, gain, max_speed > 0 (got stress {}, area {}, gain {}, max_speed {})",
                    p.wall, p.stress, p.area, p.gain, p.max_speed
                )));
            }
        }
        if let Some(l) = e.cfg.lateral {
            let radius = match e.cfg.walls.get(l.wall) {
                Some(Wall::Cylinder { radius, .. }) => Some(*radius),
                _ => None,
            };
            let [lo, hi] = l.radius_range;
            let ok = radius.is_some_and(|r| lo > 0.0 && lo <= r && r <= hi)
                && l.stress >= 0.0
                && l.gain > 0.0
                && l.max_speed > 0.0;
            if !ok {
                return Err(Error::Particles(format!(
                    "lateral servo on wall {}: needs a cylinder wall whose radius ({radius:?}) lies in radius_range [{lo}, {hi}] (lo > 0), stress >= 0, gain and max_speed > 0 (got stress {}, gain {}, max_speed {})",
                    l.wall, l.stress, l.gain, l.max_speed
                )));
            }
        }
        if !(0.0..1.0).contains(&e.cfg.local_damping) {
            return Err(Error::Particles(format!(
                "local damping {} must be in [0, 1)",
                e.cfg.local_damping
            )));
        }
        if !(e.skin > 0.0) {
            return Err(Error::Particles(format!(
                "skin {} must be positive",
                e.skin
            )));
        }
        e.rebuild();
        e.compute_forces();
        e.check_state()?;
        Ok(e)
    }

    /// Critical time step estimate \[M6] of this engine's particles
    /// ([`critical_time_step`]).
    pub fn critical_dt(&self) -> f64 {
        critical_time_step(&self.cfg.model, &self.r, &self.m, &self.mat)
    }

    pub fn dt(&self) -> f64 {
        self.dt
    }
    pub fn steps(&self) -> u64 {
        self.steps
    }
    pub fn angular_velocities(&self) -> &[V3] {
        &self.w
    }
    pub fn materials(&self) -> &[u16] {
        &self.mat
    }
    pub fn walls(&self) -> &[Wall] {
        &self.cfg.walls
    }
    /// Total force on each wall from the particles (sum of contact forces).
    pub fn wall_forces(&self) -> Vec<V3> {
        let mut out = vec![[0.0; 3]; self.cfg.walls.len()];
        for (k, &(_, wl)) in self.walls_l.iter().enumerate() {
            out[wl as usize] = add(out[wl as usize], self.wall_out[k].force);
        }
        out
    }
    /// Translational plus rotational kinetic energy.
    pub fn kinetic_energy(&self) -> f64 {
        (0..self.x.len())
            .map(|i| {
                0.5 * self.m[i] * dot(self.v[i], self.v[i])
                    + 0.5 / self.inv_i[i] * dot(self.w[i], self.w[i])
            })
            .sum()
    }
    /// Largest overlap divided by the smaller radius, and the contact's first particle id.
    pub fn max_overlap_ratio(&self) -> (f64, u64) {
        let (r, i) = self.max_overlap;
        (r, self.id.get(i).copied().unwrap_or(0))
    }

    fn wall_kinematics(&self, i: usize, wl: usize) -> Option<(f64, V3)> {
        self.cfg.walls[wl].gap(self.x[i], self.r[i])
    }

    /// Rebuilds the Verlet lists, carrying contact histories over.
    fn rebuild(&mut self) {
        let n = self.x.len();
        let new_pairs = candidate_pairs(&self.x, &self.r, self.skin);
        let mut hist = vec![History::default(); new_pairs.len()];
        let mut k = 0;
        for (q, p) in new_pairs.iter().enumerate() {
            while k < self.pairs.len() && self.pairs[k] < *p {
                k += 1;
            }
            if k < self.pairs.len() && self.pairs[k] == *p {
                hist[q] = self.pair_h[k];
            }
        }
        let model = &self.cfg.model;
        self.pair_c = new_pairs
            .iter()
            .map(|&(a, b)| {
                let (a, b) = (a as usize, b as usize);
                model.pp(self.mat[a], self.mat[b]).coefficients(
                    self.r[a],
                    Some(self.r[b]),
                    self.m[a],
                    Some(self.m[b]),
                )
            })
            .collect();
        self.pairs = new_pairs;
        self.pair_h = hist;
        self.pair_out = vec![ContactForce::default(); self.pairs.len()];
        // Wall candidates.
        let mut wl = Vec::new();
        for i in 0..n {
            for k in 0..self.cfg.walls.len() {
                if let Some((g, _)) = self.wall_kinematics(i, k) {
                    if g < self.r[i] + self.skin {
                        wl.push((i as u32, k as u32));
                    }
                }
            }
        }
        let mut whist = vec![History::default(); wl.len()];
        let mut k = 0;
        for (q, p) in wl.iter().enumerate() {
            while k < self.walls_l.len() && self.walls_l[k] < *p {
                k += 1;
            }
            if k < self.walls_l.len() && self.walls_l[k] == *p {
                whist[q] = self.wall_h[k];
            }
        }
        self.wall_c = wl
            .iter()
            .map(|&(i, _)| {
                let i = i as usize;
                model
                    .pw(self.mat[i])
                    .coefficients(self.r[i], None, self.m[i], None)
            })
            .collect();
        self.walls_l = wl;
        self.wall_h = whist;
        self.wall_out = vec![ContactForce::default(); self.walls_l.len()];
        self.build_incidence();
        self.x_build = self.x.clone();
        self.platen_travel = 0.0;
    }

    /// Per particle, the contacts it takes part in, in a fixed order.
    fn build_incidence(&mut self) {
        let n = self.x.len();
        let mut count = vec![0u32; n + 1];
        for &(a, b) in &self.pairs {
            count[a as usize + 1] += 1;
            count[b as usize + 1] += 1;
        }
        for &(i, _) in &self.walls_l {
            count[i as usize + 1] += 1;
        }
        for i in 0..n {
            count[i + 1] += count[i];
        }
        let mut fill = count.clone();
        let mut inc = vec![0u32; count[n] as usize];
        for (k, &(a, b)) in self.pairs.iter().enumerate() {
            inc[fill[a as usize] as usize] = 4 * k as u32;
            fill[a as usize] += 1;
            inc[fill[b as usize] as usize] = 4 * k as u32 + 1;
            fill[b as usize] += 1;
        }
        for (k, &(i, _)) in self.walls_l.iter().enumerate() {
            inc[fill[i as usize] as usize] = 4 * k as u32 + 2;
            fill[i as usize] += 1;
        }
        self.inc_start = count;
        self.inc = inc;
    }

    /// Contact forces [M1]-[M4], gravity and fluid forces into f and t.
    fn compute_forces(&mut self) {
        let dt = self.dt;
        let (x, v, w, r) = (&self.x, &self.v, &self.w, &self.r);
        let pair_max = self
            .pairs
            .par_iter()
            .zip(&self.pair_c)
            .zip(&mut self.pair_h)
            .zip(&mut self.pair_out)
            .map(|(((&(a, b), c), h), out)| {
                let (a, b) = (a as usize, b as usize);
                let d = sub(x[b], x[a]);
                let dist = norm(d);
                let overlap = r[a] + r[b] - dist;
                if !(overlap > 0.0) || dist == 0.0 {
                    *h = History::default();
                    *out = ContactForce::default();
                    return (0.0, a);
                }
                let k = Kinematics {
                    overlap,
                    n: scale(d, 1.0 / dist),
                    arm_a: r[a] - 0.5 * overlap,
                    arm_b: r[b] - 0.5 * overlap,
                    va: v[a],
                    vb: v[b],
                    wa: w[a],
                    wb: w[b],
                };
                *out = evaluate(&k, c, h, dt);
                (overlap / r[a].min(r[b]), a)
            })
            .reduce(|| (0.0, 0), |p, q| if q.0 > p.0 { q } else { p });
        let walls = &self.cfg.walls;
        let platen = self.cfg.platen;
        let lateral = self.cfg.lateral;
        // The velocity of a servo wall's surface at a contact with inward
        // normal nw.
        let wall_velocity = |wl: usize, nw: V3| -> V3 {
            match (platen, lateral, &walls[wl]) {
                (Some(p), _, Wall::Plane { normal, .. }) if p.wall == wl => {
                    scale(*normal, p.velocity)
                }
                (_, Some(l), Wall::Cylinder { .. }) if l.wall == wl => scale(nw, l.velocity),
                _ => [0.0; 3],
            }
        };
        let wall_max = self
            .walls_l
            .par_iter()
            .zip(&self.wall_c)
            .zip(&mut self.wall_h)
            .zip(&mut self.wall_out)
            .map(|(((&(i, wl), c), h), out)| {
                let i = i as usize;
                let Some((gap, nw)) = walls[wl as usize].gap(x[i], r[i]) else {
                    *h = History::default();
                    *out = ContactForce::default();
                    return (0.0, i);
                };
                let overlap = r[i] - gap;
                // Body a = particle, body b = wall; the normal from a to b is -nw.
                let k = Kinematics {
                    overlap,
                    n: scale(nw, -1.0),
                    arm_a: r[i] - overlap,
                    arm_b: 0.0,
                    va: v[i],
                    vb: wall_velocity(wl as usize, nw),
                    wa: w[i],
                    wb: [0.0; 3],
                };
                *out = evaluate(&k, c, h, dt);
                (if overlap > 0.0 { overlap / r[i] } else { 0.0 }, i)
            })
            .reduce(|| (0.0, 0), |p, q| if q.0 > p.0 { q } else { p });
        self.max_overlap = if wall_max.0 > pair_max.0 {
            wall_max
        } else {
            pair_max
        };
        let g = self.cfg.gravity;
        let (po, wo) = (&self.pair_out, &self.wall_out);
        let (inc_start, inc) = (&self.inc_start, &self.inc);
        let (m, fe, te) = (&self.m, &self.f_ext, &self.t_ext);
        let alpha = self.cfg.local_damping;
        self.f
            .par_iter_mut()
            .zip(&mut self.t)
            .enumerate()
            .for_each(|(i, (fi, ti))| {
                let mut f = add(scale(g, m[i]), fe[i]);
                let mut t = te[i];
                for &e in &inc[inc_start[i] as usize..inc_start[i + 1] as usize] {
                    let k = (e >> 2) as usize;
                    match e & 3 {
                        0 => {
                            f = sub(f, po[k].force);
                            t = add(t, po[k].torque_a);
                        }
                        1 => {
                            f = add(f, po[k].force);
                            t = add(t, po[k].torque_b);
                        }
                        _ => {
                            f = sub(f, wo[k].force);
                            t = add(t, wo[k].torque_a);
                        }
                    }
                }
                if alpha > 0.0 {
                    // [M7] F_k -= alpha |F_k| sign(v_k), the same for torques.
                    for k in 0..3 {
                        f[k] -=
                            alpha * f[k].abs() * v[i][k].signum() * (v[i][k] != 0.0) as u8 as f64;
                        t[k] -=
                            alpha * t[k].abs() * w[i][k].signum() * (w[i][k] != 0.0) as u8 as f64;
                    }
                }
                *fi = f;
                *ti = t;
            });
    }

    fn check_state(&self) -> Result<()> {
        let (ratio, i) = self.max_overlap;
        if ratio > MAX_OVERLAP_RATIO {
            return Err(Error::Particles(format!(
                "blow-up at t = {:.6e} s: overlap of particle {} reached {:.2} of its radius (limit {MAX_OVERLAP_RATIO}); reduce the time step or the loading",
                self.time, self.id[i], ratio
            )));
        }
        if let Some(i) = (0..self.x.len()).find(|&i| {
            !(self.x[i]
                .iter()
                .chain(&self.v[i])
                .chain(&self.w[i])
                .all(|c| c.is_finite()))
        }) {
            return Err(Error::Particles(format!(
                "blow-up at t = {:.6e} s: particle {} has a non-finite state",
                self.time, self.id[i]
            )));
        }
        Ok(())
    }

    /// One velocity Verlet step \[M5].
    pub fn step(&mut self) -> Result<()> {
        let dt = self.dt;
        let half = 0.5 * dt;
        let (m, inv_i) = (&self.m, &self.inv_i);
        let (f, t) = (&self.f, &self.t);
        let skin2 = 0.25 * self.skin * self.skin;
        let xb = &self.x_build;
        let r = &self.r;
        let (moved, jump) = self
            .x
            .par_iter_mut()
            .zip(&mut self.v)
            .zip(&mut self.w)
            .enumerate()
            .map(|(i, ((x, v), w))| {
                let a = 1.0 / m[i];
                *v = add(*v, scale(f[i], half * a));
                *w = add(*w, scale(t[i], half * inv_i[i]));
                let dx = scale(*v, dt);
                *x = add(*x, dx);
                let d = sub(*x, xb[i]);
                // A step longer than half a radius can tunnel through contacts.
                let jump = if dot(dx, dx) > 0.25 * r[i] * r[i] {
                    Some(i)
                } else {
                    None
                };
                (dot(d, d) > skin2, jump)
            })
            .reduce(
                || (false, None),
                |a, b| (a.0 || b.0, a.1.min(b.1).or(a.1).or(b.1)),
            );
        if let Some(i) = jump {
            return Err(Error::Particles(format!(
                "blow-up at t = {:.6e} s: particle {} moved {:.3e} m in one step (radius {:.3e} m, speed {:.3e} m/s); reduce the time step",
                self.time,
                self.id[i],
                norm(self.v[i]) * dt,
                self.r[i],
                norm(self.v[i])
            )));
        }
        let platen_moved = self.move_platen(dt);
        let lateral_moved = self.move_lateral(dt);
        if moved || platen_moved || lateral_moved {
            self.rebuild();
        }
        self.compute_forces();
        self.servo_platen();
        self.servo_lateral();
        let (m, inv_i) = (&self.m, &self.inv_i);
        let (f, t) = (&self.f, &self.t);
        self.v
            .par_iter_mut()
            .zip(&mut self.w)
            .enumerate()
            .for_each(|(i, (v, w))| {
                *v = add(*v, scale(f[i], half / m[i]));
                *w = add(*w, scale(t[i], half * inv_i[i]));
            });
        self.time += dt;
        self.steps += 1;
        self.check_state()
    }

    /// Moves the platen by its current speed [M8]; true when it has moved more
    /// than half the skin since the last list build.
    fn move_platen(&mut self, dt: f64) -> bool {
        let Some(p) = self.cfg.platen else {
            return false;
        };
        if let Wall::Plane { point, normal, .. } = &mut self.cfg.walls[p.wall] {
            *point = add(*point, scale(*normal, p.velocity * dt));
        }
        self.platen_travel += (p.velocity * dt).abs();
        self.platen_travel > 0.5 * self.skin
    }

    /// Servo law [M8]: speed from the stress error, capped.
    fn servo_platen(&mut self) {
        let Some(mut p) = self.cfg.platen else {
            return;
        };
        let Some(measured) = self.platen_stress() else {
            return;
        };
        p.velocity = (p.gain * (p.stress - measured)).clamp(-p.max_speed, p.max_speed);
        self.cfg.platen = Some(p);
    }

    /// Moves the lateral servo's cylinder by its inward speed [M10]; true
    /// when the walls have moved more than half the skin since the last list
    /// build.
    fn move_lateral(&mut self, dt: f64) -> bool {
        let Some(l) = self.cfg.lateral else {
            return false;
        };
        if let Wall::Cylinder { radius, .. } = &mut self.cfg.walls[l.wall] {
            let next = (*radius - l.velocity * dt).clamp(l.radius_range[0], l.radius_range[1]);
            self.platen_travel += (next - *radius).abs();
            *radius = next;
        }
        self.platen_travel > 0.5 * self.skin
    }

    /// Servo law [M10]: inward speed from the lateral stress error, capped.
    fn servo_lateral(&mut self) {
        let Some(mut l) = self.cfg.lateral else {
            return;
        };
        if let Some(measured) = self.lateral_stress() {
            l.velocity = (l.gain * (l.stress - measured)).clamp(-l.max_speed, l.max_speed);
        } else {
            // No particle touches the wall: close in at full speed.
            l.velocity = l.max_speed;
        }
        // At an end of its range the wall stands still (its speed enters the
        // contacts' relative velocity, so it must be the speed it moves at).
        if let Wall::Cylinder { radius, .. } = self.cfg.walls[l.wall] {
            let [lo, hi] = l.radius_range;
            if (radius <= lo && l.velocity > 0.0) || (radius >= hi && l.velocity < 0.0) {
                l.velocity = 0.0;
            }
        }
        self.cfg.lateral = Some(l);
    }

    /// Lateral stress on the servo cylinder \[Pa] from the last force
    /// evaluation \[M10]; None without a servo or without a contact on it.
    pub fn lateral_stress(&self) -> Option<f64> {
        let l = self.cfg.lateral?;
        let Wall::Cylinder {
            point,
            axis,
            radius,
            ..
        } = self.cfg.walls[l.wall]
        else {
            return None;
        };
        let (mut push, mut lo, mut hi) = (0.0, f64::INFINITY, f64::NEG_INFINITY);
        for (k, &(i, wl)) in self.walls_l.iter().enumerate() {
            // The spring part of the normal force, as for the platen [M8].
            let spring = self.wall_out[k].normal;
            if wl as usize != l.wall || !(spring > 0.0) {
                continue;
            }
            let i = i as usize;
            push += spring;
            let z = dot(sub(self.x[i], point), axis);
            lo = f64::min(lo, z - self.r[i]);
            hi = f64::max(hi, z + self.r[i]);
        }
        (hi > lo).then(|| push / (2.0 * std::f64::consts::PI * radius * (hi - lo)))
    }

    /// Stress on the platen \[Pa] from the last force evaluation \[M8]: the
    /// spring part of the normal contact forces over its area (the
    /// dashpot's part follows the platen's own speed and would feed the
    /// servo back on itself).
    pub fn platen_stress(&self) -> Option<f64> {
        let p = self.cfg.platen?;
        let push: f64 = self
            .walls_l
            .iter()
            .zip(&self.wall_out)
            .filter(|((_, wl), _)| *wl as usize == p.wall)
            .map(|(_, out)| out.normal)
            .sum();
        Some(push / p.area)
    }

    /// Removes particles whose centre left the domain; returns them.
    fn remove_escaped(&mut self) -> Vec<Removed> {
        let Some((lo, hi)) = self.cfg.domain else {
            return Vec::new();
        };
        let out: Vec<usize> = (0..self.x.len())
            .filter(|&i| (0..3).any(|k| self.x[i][k] < lo[k] || self.x[i][k] > hi[k]))
            .collect();
        if out.is_empty() {
            return Vec::new();
        }
        let removed = out.iter().map(|&i| self.removal_record(i)).collect();
        let mut keep = vec![true; self.x.len()];
        for &i in &out {
            keep[i] = false;
        }
        self.drop_particles(&keep);
        removed
    }

    /// The report of particle `i` leaving now.
    fn removal_record(&self, i: usize) -> Removed {
        Removed {
            id: self.id[i],
            mass: self.m[i],
            radius: self.r[i],
            position: self.x[i],
            velocity: self.v[i],
            time: self.time,
        }
    }

    /// Drops the particles with `keep[i] == false`. The others keep their
    /// order and their whole state, forces included; contacts with dropped
    /// particles leave the lists, the rest keep their histories and last
    /// forces. The Verlet lists stay valid (a subset of valid lists), so no
    /// rebuild and no force evaluation happens here: contact forces of the
    /// dropped particles still act in the next half kick, and the removal
    /// takes full effect at the next force evaluation. That keeps the path
    /// of a run restored from a checkpoint identical to the original one.
    fn drop_particles(&mut self, keep: &[bool]) {
        let n = self.x.len();
        let mut new_index = vec![u32::MAX; n];
        let mut k = 0u32;
        for i in 0..n {
            if keep[i] {
                new_index[i] = k;
                k += 1;
            }
        }
        fn compact<T: Copy>(v: &mut Vec<T>, keep: &[bool]) {
            let mut j = 0;
            for i in 0..v.len() {
                if keep[i] {
                    v[j] = v[i];
                    j += 1;
                }
            }
            v.truncate(j);
        }
        compact(&mut self.id, keep);
        compact(&mut self.x, keep);
        compact(&mut self.v, keep);
        compact(&mut self.w, keep);
        compact(&mut self.r, keep);
        compact(&mut self.m, keep);
        compact(&mut self.inv_i, keep);
        compact(&mut self.mat, keep);
        compact(&mut self.f_ext, keep);
        compact(&mut self.t_ext, keep);
        compact(&mut self.f, keep);
        compact(&mut self.t, keep);
        compact(&mut self.x_build, keep);
        // Renumber the lists; the order of the survivors is kept, so the
        // lists stay sorted as `rebuild` makes them.
        let keep_pair: Vec<bool> = self
            .pairs
            .iter()
            .map(|p| keep[p.0 as usize] && keep[p.1 as usize])
            .collect();
        compact(&mut self.pairs, &keep_pair);
        compact(&mut self.pair_c, &keep_pair);
        compact(&mut self.pair_h, &keep_pair);
        compact(&mut self.pair_out, &keep_pair);
        for p in &mut self.pairs {
            *p = (new_index[p.0 as usize], new_index[p.1 as usize]);
        }
        let keep_wall: Vec<bool> = self.walls_l.iter().map(|p| keep[p.0 as usize]).collect();
        compact(&mut self.walls_l, &keep_wall);
        compact(&mut self.wall_c, &keep_wall);
        compact(&mut self.wall_h, &keep_wall);
        compact(&mut self.wall_out, &keep_wall);
        for p in &mut self.walls_l {
            p.0 = new_index[p.0 as usize];
        }
        self.build_incidence();
        self.max_overlap = self.current_max_overlap();
    }

    /// Largest overlap ratio over the listed contacts at the current
    /// positions, as `compute_forces` measures it, with its particle index.
    fn current_max_overlap(&self) -> (f64, usize) {
        let (x, r) = (&self.x, &self.r);
        let mut best = (0.0, 0);
        for &(a, b) in &self.pairs {
            let (a, b) = (a as usize, b as usize);
            let dist = norm(sub(x[b], x[a]));
            let overlap = r[a] + r[b] - dist;
            if overlap > 0.0 && dist != 0.0 && overlap / r[a].min(r[b]) > best.0 {
                best = (overlap / r[a].min(r[b]), a);
            }
        }
        for &(i, wl) in &self.walls_l {
            let i = i as usize;
            if let Some((gap, _)) = self.wall_kinematics(i, wl as usize) {
                let overlap = r[i] - gap;
                if overlap > 0.0 && overlap / r[i] > best.0 {
                    best = (overlap / r[i], i);
                }
            }
        }
        best
    }

    /// Contact forces of the current state (for diagnostics and tests).
    fn collect_contacts(&self) -> Contacts {
        let mut c = Contacts::default();
        for (k, &(a, b)) in self.pairs.iter().enumerate() {
            let (a, b) = (a as usize, b as usize);
            let d = sub(self.x[b], self.x[a]);
            let dist = norm(d);
            if dist > 0.0 && dist < self.r[a] + self.r[b] {
                let overlap = self.r[a] + self.r[b] - dist;
                c.pairs.push(PairContact {
                    a: self.id[a],
                    b: self.id[b],
                    point: add(self.x[a], scale(d, (self.r[a] - 0.5 * overlap) / dist)),
                    normal_force: self.pair_out[k].normal,
                });
            }
        }
        for (k, &(i, wl)) in self.walls_l.iter().enumerate() {
            let i = i as usize;
            if let Some((gap, nw)) = self.wall_kinematics(i, wl as usize) {
                if gap < self.r[i] {
                    c.walls.push(WallContact {
                        particle: self.id[i],
                        wall: wl as usize,
                        point: sub(self.x[i], scale(nw, gap)),
                        normal_force: self.wall_out[k].normal,
                    });
                }
            }
        }
        c
    }
}

impl ParticleBackend for Engine {
    fn ids(&self) -> &[u64] {
        &self.id
    }
    fn positions(&self) -> &[V3] {
        &self.x
    }
    fn radii(&self) -> &[f64] {
        &self.r
    }
    fn velocities(&self) -> &[V3] {
        &self.v
    }
    fn masses(&self) -> &[f64] {
        &self.m
    }
    fn time(&self) -> f64 {
        self.time
    }

    fn set_fluid_forces(&mut self, forces: &[V3], torques: Option<&[V3]>) -> Result<()> {
        check_fluid_forces(&self.id, forces, torques)?;
        let n = self.x.len();
        // Remove the old external load from the current forces, add the new.
        for i in 0..n {
            self.f[i] = add(sub(self.f[i], self.f_ext[i]), forces[i]);
            self.f_ext[i] = forces[i];
            let tn = torques.map_or([0.0; 3], |t| t[i]);
            self.t[i] = add(sub(self.t[i], self.t_ext[i]), tn);
            self.t_ext[i] = tn;
        }
        Ok(())
    }

    fn advance(&mut self, duration: f64) -> Result<AdvanceReport> {
        if !(duration >= 0.0) || !duration.is_finite() {
            return Err(Error::Particles(format!(
                "advance duration {duration} must be >= 0"
            )));
        }
        let mut rep = AdvanceReport::default();
        if self.x.is_empty() {
            // Nothing to integrate (and no critical step to take: it is
            // infinite without particles), but the time still advances, as
            // the trait promises; a loop over `advance` then ends.
            self.time += duration;
            rep.time = self.time;
            return Ok(rep);
        }
        let n = (duration / self.dt - 1e-9).ceil().max(0.0) as u64;
        for _ in 0..n {
            self.step()?;
            rep.steps += 1;
            if self.cfg.domain.is_some() {
                rep.removed.extend(self.remove_escaped());
            }
        }
        rep.time = self.time;
        Ok(rep)
    }

    fn remove(&mut self, ids: &[u64]) -> Result<Vec<Removed>> {
        if ids.is_empty() {
            return Ok(Vec::new());
        }
        let index: std::collections::HashMap<u64, usize> =
            self.id.iter().enumerate().map(|(i, &id)| (id, i)).collect();
        let mut keep = vec![true; self.x.len()];
        let mut out = Vec::with_capacity(ids.len());
        // Check everything before changing anything.
        for &id in ids {
            let Some(&i) = index.get(&id) else {
                return Err(Error::Particles(format!(
                    "cannot remove particle {id}: there is no particle with that id (nothing removed)"
                )));
            };
            if !keep[i] {
                return Err(Error::Particles(format!(
                    "cannot remove particle {id}: it is named twice (nothing removed)"
                )));
            }
            keep[i] = false;
            out.push(i);
        }
        let removed = out.iter().map(|&i| self.removal_record(i)).collect();
        self.drop_particles(&keep);
        Ok(removed)
    }

    fn contacts(&self) -> Contacts {
        self.collect_contacts()
    }

    fn checkpoint(&self) -> Result<Vec<u8>> {
        Ok(engine_io::write(&self.parts()?))
    }

    fn restore(&mut self, bytes: &[u8]) -> Result<()> {
        *self = Engine::from_image(engine_io::read(bytes)?)?;
        Ok(())
    }
}

impl Engine {
    /// The state for the checkpoint writer.
    fn parts(&self) -> Result<Parts<'_>> {
        let cfg_json = serde_json::to_vec(&self.cfg)
            .map_err(|e| Error::Particles(format!("checkpoint: {e}")))?;
        Ok(Parts {
            cfg_json,
            scalars: [self.dt, self.skin, self.time, self.platen_travel],
            steps: self.steps,
            id: &self.id,
            mat: &self.mat,
            vecs: [
                &self.x,
                &self.v,
                &self.w,
                &self.f_ext,
                &self.t_ext,
                &self.f,
                &self.t,
                &self.x_build,
            ],
            scal: [&self.r, &self.m, &self.inv_i],
            pairs: &self.pairs,
            pair_h: &self.pair_h,
            walls_l: &self.walls_l,
            wall_h: &self.wall_h,
        })
    }

    /// Rebuilds an engine from a checkpoint image: lists and histories are
    /// taken as saved, so the continuation is bit-identical.
    fn from_image(image: Image) -> Result<Engine> {
        let Image {
            cfg_json,
            scalars,
            steps,
            id,
            mat,
            vecs,
            scal,
            pairs,
            walls,
        } = image;
        let cfg: EngineConfig = serde_json::from_slice(&cfg_json)
            .map_err(|e| Error::Particles(format!("checkpoint config: {e}")))?;
        let [x, v, w, f_ext, t_ext, f, t, x_build] = vecs;
        let [r, m, inv_i] = scal;
        let n = x.len();
        let mut e = Engine {
            cfg,
            dt: scalars[0],
            skin: scalars[1],
            time: scalars[2],
            steps,
            id,
            x,
            v,
            w,
            r,
            m,
            inv_i,
            mat,
            f_ext,
            t_ext,
            f,
            t,
            x_build: Vec::new(),
            pairs: pairs.0,
            pair_c: Vec::new(),
            pair_h: pairs.1,
            pair_out: Vec::new(),
            walls_l: walls.0,
            wall_c: Vec::new(),
            wall_h: walls.1,
            wall_out: Vec::new(),
            inc_start: vec![0; n + 1],
            inc: Vec::new(),
            max_overlap: (0.0, 0),
            platen_travel: 0.0,
        };
        // Recompute lists for the saved positions at the last build, then
        // restore the saved build positions so the next rebuild happens at the
        // same step as in the original run.
        let (saved_pairs, saved_walls) = (e.pairs.clone(), e.walls_l.clone());
        let x_now = std::mem::replace(&mut e.x, x_build.clone());
        e.rebuild();
        e.x = x_now;
        if e.pairs != saved_pairs || e.walls_l != saved_walls {
            return Err(Error::Particles(
                "checkpoint is inconsistent: contact lists differ".into(),
            ));
        }
        e.x_build = x_build;
        e.platen_travel = scalars[3];
        Ok(e)
    }
}
