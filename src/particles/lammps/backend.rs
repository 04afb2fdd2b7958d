//! `LammpsBackend`: LAMMPS's granular package behind `ParticleBackend`.
//!
//! Each rank holds the full particle view, gathered from LAMMPS after every
//! change (creation, `advance`, removal) and kept in id order; each rank sets
//! fix external's force on its own atoms from that view. Contacts are read
//! geometrically from the view (overlapping spheres, walls by
//! [`Wall::gap`]), so they do not depend on the rank count.
//!
//! A checkpoint is a LAMMPS restart file (atoms, pair coefficients, the
//! contact histories of the pair style and of the wall fixes) with our own
//! state in front: the configuration, time, step count and fluid forces.

use super::ffi::Lammps;
use super::mapping::GranularModel;
use crate::error::{Error, Result};
use crate::particles::engine::{check_inputs, critical_time_step, time_step};
use crate::particles::vec3::*;
use crate::particles::walls::plane_axes;
use crate::particles::{
    check_fluid_forces, AdvanceReport, ContactParams, Contacts, EngineConfig, PairContact,
    ParticleBackend, ParticleInit, Removed, Wall, WallContact,
};
use std::path::{Path, PathBuf};

/// The most atom types (materials, split by mass for ratio-damped walls):
/// LAMMPS allows 32 groups, and we use `all`, `seepage_gone` and at most
/// one per atom type for the wall fixes.
const MAX_TYPES: usize = 30;
const MAGIC: &[u8] = b"SEEPAGE-LAMMPS-CHECKPOINT-1\n";
/// The fix that carries the fluid forces.
const FLUID_FIX: &str = "seepage_fluid";
/// The fix whose callback applies the perforated plates.
const PLATE_FIX: &str = "seepage_plates";

/// LAMMPS as a particle back end; see the module documentation.
pub struct LammpsBackend {
    lmp: Lammps,
    state: State,
    id: Vec<u64>,
    x: Vec<V3>,
    v: Vec<V3>,
    r: Vec<f64>,
    m: Vec<f64>,
    mat: Vec<u16>,
    /// The fluid force of each particle, in view order.
    fluid: Vec<V3>,
}

/// What LAMMPS does not keep and a checkpoint must.
#[derive(Clone, serde::Serialize, serde::Deserialize)]
struct State {
    cfg: EngineConfig,
    /// Material of LAMMPS atom type k + 1, and its particles' mass where
    /// their wall dashpot depends on it (`GranularModel::for_wall`).
    types: Vec<(u16, Option<f64>)>,
    dt: f64,
    skin: f64,
    time: f64,
    steps: u64,
}

enum Atoms<'a> {
    Create(&'a [ParticleInit], (V3, V3)),
    Restart(&'a Path),
}

impl LammpsBackend {
    /// Whether LAMMPS can take these particles and this configuration, as
    /// [`new`](Self::new) checks before it starts LAMMPS (which aborts on a
    /// command it refuses); errors name the particle, wall or parameter.
    pub fn check(particles: &[ParticleInit], cfg: &EngineConfig) -> Result<()> {
        let refuse = |what: String| Error::Particles(format!("lammps back end: {what}"));
        if cfg.platen.is_some() || cfg.lateral.is_some() {
            return Err(refuse(
                "servo walls (platen, lateral) are not implemented".into(),
            ));
        }
        if cfg.local_damping != 0.0 {
            return Err(refuse(format!(
                "local damping {} is PFC's, LAMMPS has none (set it to 0)",
                cfg.local_damping
            )));
        }
        // The engine's checks of the particles, walls and contact model.
        check_inputs(particles, cfg)?;
        if particles.is_empty() {
            return Err(refuse("there are no particles".into()));
        }
        if let Some(skin) = cfg.skin.filter(|s| !(*s > 0.0 && s.is_finite())) {
            return Err(refuse(format!("skin {skin} must be a positive number")));
        }
        let mut materials: Vec<u16> = particles.iter().map(|p| p.material).collect();
        materials.sort_unstable();
        materials.dedup();
        for &a in &materials {
            for &b in &materials {
                GranularModel::from_params(cfg.model.pp(a, b))
                    .map_err(|e| refuse(format!("contact between materials {a} and {b}: {e}")))?;
            }
            // Whether it maps does not depend on the mass, which only
            // scales a ratio's dashpot.
            GranularModel::for_wall(cfg.model.pw(a), 1.0)
                .map_err(|e| refuse(format!("wall contact of material {a}: {e}")))?;
        }
        let types = atom_types(cfg, particles);
        if types.len() > MAX_TYPES {
            return Err(refuse(format!(
                "{} atom types ({} materials, split by particle mass where a wall's damping is a ratio: one wall fix per mass), more than the {MAX_TYPES} LAMMPS's 32 groups allow; give the wall damping as a rate (c = m gamma), which needs one type per material",
                types.len(),
                materials.len()
            )));
        }
        if let Some(p) = particles.iter().find(|p| p.id >= i32::MAX as u64) {
            return Err(refuse(format!(
                "particle id {} exceeds LAMMPS's 32-bit atom ids",
                p.id
            )));
        }
        for (k, w) in cfg.walls.iter().enumerate() {
            lammps_wall(k, w).map_err(|e| refuse(format!("wall {k}: {e}")))?;
        }
        Ok(())
    }

    /// Builds the back end from our particles and configuration; errors name
    /// the particle, wall or parameter that LAMMPS cannot take ([`check`](Self::check)).
    pub fn new(particles: &[ParticleInit], cfg: EngineConfig) -> Result<LammpsBackend> {
        Self::check(particles, &cfg)?;
        let mut materials: Vec<u16> = particles.iter().map(|p| p.material).collect();
        materials.sort_unstable();
        materials.dedup();
        let types = atom_types(&cfg, particles);
        // The engine's time step for the same particles [M6].
        let radii: Vec<f64> = particles.iter().map(|p| p.radius).collect();
        let masses: Vec<f64> = particles.iter().map(ParticleInit::mass).collect();
        let dt = time_step(
            &cfg,
            critical_time_step(&cfg.model, &radii, &masses, &materials),
        )?;
        let rmin = particles
            .iter()
            .map(|p| p.radius)
            .fold(f64::INFINITY, f64::min);
        let rmax = particles.iter().map(|p| p.radius).fold(0.0, f64::max);
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for p in particles {
            for k in 0..3 {
                lo[k] = lo[k].min(p.position[k] - 2.0 * rmax);
                hi[k] = hi[k].max(p.position[k] + 2.0 * rmax);
            }
        }
        if let Some((dlo, dhi)) = cfg.domain {
            for k in 0..3 {
                lo[k] = lo[k].min(dlo[k]);
                hi[k] = hi[k].max(dhi[k]);
            }
        }
        let state = State {
            skin: cfg.skin.unwrap_or(0.2 * rmin),
            cfg,
            types,
            dt,
            time: 0.0,
            steps: 0,
        };
        let lmp = open(&state, Atoms::Create(particles, (lo, hi)))?;
        let mut b = LammpsBackend {
            lmp,
            state,
            id: Vec::new(),
            x: Vec::new(),
            v: Vec::new(),
            r: Vec::new(),
            m: Vec::new(),
            mat: Vec::new(),
            fluid: Vec::new(),
        };
        b.refresh();
        b.fluid = vec![[0.0; 3]; b.id.len()];
        Ok(b)
    }

    /// This process's MPI rank and the number of ranks.
    pub fn rank(&self) -> (usize, usize) {
        (
            self.lmp.setting("world_rank").max(0) as usize,
            self.lmp.setting("world_size").max(1) as usize,
        )
    }

    /// Time step \[s].
    pub fn dt(&self) -> f64 {
        self.state.dt
    }

    /// Time steps taken.
    pub fn steps(&self) -> u64 {
        self.state.steps
    }

    /// The walls.
    pub fn walls(&self) -> &[Wall] {
        &self.state.cfg.walls
    }

    /// Materials, in view order.
    pub fn materials(&self) -> &[u16] {
        &self.mat
    }

    /// Whether this LAMMPS reports a refused command as an error (built with
    /// exceptions); otherwise it aborts, so every input is checked first.
    pub fn reports_errors() -> bool {
        Lammps::has_exceptions()
    }

    /// LAMMPS's version date (20210929 for the Debian 12 package).
    pub fn lammps_version(&self) -> i32 {
        self.lmp.version()
    }

    /// Reads the full particle view from LAMMPS, in id order.
    fn refresh(&mut self) {
        let ids = self.lmp.gather_i32("id", 1);
        let types = self.lmp.gather_i32("type", 1);
        let x = self.lmp.gather_f64("x", 3);
        let v = self.lmp.gather_f64("v", 3);
        let r = self.lmp.gather_f64("radius", 1);
        let m = self.lmp.gather_f64("rmass", 1);
        let mut order: Vec<usize> = (0..ids.len()).collect();
        order.sort_unstable_by_key(|&i| ids[i]);
        let v3 = |a: &[f64], i: usize| [a[3 * i], a[3 * i + 1], a[3 * i + 2]];
        self.id = order.iter().map(|&i| ids[i] as u64 - 1).collect();
        self.mat = order
            .iter()
            .map(|&i| self.state.types[types[i] as usize - 1].0)
            .collect();
        self.x = order.iter().map(|&i| v3(&x, i)).collect();
        self.v = order.iter().map(|&i| v3(&v, i)).collect();
        self.r = order.iter().map(|&i| r[i]).collect();
        self.m = order.iter().map(|&i| m[i]).collect();
    }

    /// The view index of a LAMMPS atom id.
    fn index_of_tag(&self, tag: i32) -> Option<usize> {
        self.id.binary_search(&(tag as u64 - 1)).ok()
    }

    /// Gives fix external the fluid forces of this rank's own atoms.
    fn push_forces(&self) -> Result<()> {
        let tags = self.lmp.local_ids();
        self.lmp.set_external_forces(FLUID_FIX, |i| {
            self.index_of_tag(tags[i])
                .map_or([0.0; 3], |k| self.fluid[k])
        })
    }

    fn removal_record(&self, i: usize) -> Removed {
        Removed {
            id: self.id[i],
            mass: self.m[i],
            radius: self.r[i],
            position: self.x[i],
            velocity: self.v[i],
            time: self.state.time,
        }
    }

    /// Deletes the particles at view indices `out` from LAMMPS and the views.
    fn delete(&mut self, out: &[usize]) -> Result<Vec<Removed>> {
        let removed: Vec<Removed> = out.iter().map(|&i| self.removal_record(i)).collect();
        for chunk in out.chunks(256) {
            let tags: Vec<String> = chunk
                .iter()
                .map(|&i| (self.id[i] + 1).to_string())
                .collect();
            self.lmp
                .command(&format!("group seepage_gone id {}", tags.join(" ")))?;
        }
        self.lmp
            .command("delete_atoms group seepage_gone compress no")?;
        self.lmp.command("group seepage_gone delete")?;
        let gone: std::collections::HashSet<u64> = removed.iter().map(|p| p.id).collect();
        let fluid: Vec<(u64, V3)> = self
            .id
            .iter()
            .copied()
            .zip(self.fluid.iter().copied())
            .filter(|(id, _)| !gone.contains(id))
            .collect();
        self.refresh();
        if !self.id.iter().eq(fluid.iter().map(|f| &f.0)) {
            return Err(Error::Particles(format!(
                "lammps back end: {} particles left after removing {}, not the {} expected (the ranks disagree on the removal list)",
                self.id.len(),
                removed.len(),
                fluid.len()
            )));
        }
        self.fluid = fluid.into_iter().map(|(_, f)| f).collect();
        Ok(removed)
    }

    /// Particles whose centre left the domain.
    fn remove_escaped(&mut self) -> Result<Vec<Removed>> {
        let Some((lo, hi)) = self.state.cfg.domain else {
            return Ok(Vec::new());
        };
        let out: Vec<usize> = (0..self.x.len())
            .filter(|&i| (0..3).any(|k| self.x[i][k] < lo[k] || self.x[i][k] > hi[k]))
            .collect();
        if out.is_empty() {
            return Ok(Vec::new());
        }
        self.delete(&out)
    }
}

/// A LAMMPS instance with the particles and every setting of `state`.
fn open(state: &State, atoms: Atoms) -> Result<Lammps> {
    let mut lmp = Lammps::open()?;
    let cfg = &state.cfg;
    let nt = state.types.len();
    match atoms {
        Atoms::Create(particles, (lo, hi)) => {
            for c in [
                "units si".to_string(),
                "dimension 3".into(),
                "atom_style sphere".into(),
                "atom_modify map array".into(),
                "boundary m m m".into(),
                "newton off".into(),
                format!(
                    "region seepage_box block {:e} {:e} {:e} {:e} {:e} {:e} units box",
                    lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]
                ),
                format!("create_box {nt} seepage_box"),
            ] {
                lmp.command(&c)?;
            }
            let tags: Vec<i32> = particles.iter().map(|p| p.id as i32 + 1).collect();
            let kinds: Vec<i32> = particles
                .iter()
                .map(|p| type_of(&state.types, &state.cfg, p) as i32 + 1)
                .collect();
            let x: Vec<f64> = particles.iter().flat_map(|p| p.position).collect();
            let v: Vec<f64> = particles.iter().flat_map(|p| p.velocity).collect();
            lmp.create_atoms(&tags, &kinds, &x, &v)?;
            if lmp.natoms() != particles.len() as u64 {
                return Err(Error::Particles(format!(
                    "lammps back end: LAMMPS holds {} of the {} particles",
                    lmp.natoms(),
                    particles.len()
                )));
            }
            let by_tag: std::collections::HashMap<i32, &ParticleInit> =
                tags.iter().copied().zip(particles).collect();
            let local = lmp.local_ids();
            let p = |i: usize| by_tag[&local[i]];
            lmp.set_local_f64("radius", |i| p(i).radius);
            lmp.set_local_f64("rmass", |i| p(i).mass());
        }
        Atoms::Restart(path) => {
            lmp.command(&format!("read_restart {}", path.display()))?;
        }
    }
    // Not kept by a restart file (its history flags are not either: LAMMPS
    // needs the pair style again after read_restart).
    lmp.command("pair_style granular")?;
    for (i, &(a, _)) in state.types.iter().enumerate() {
        for (j, &(b, _)) in state.types.iter().enumerate().skip(i) {
            let g = GranularModel::from_params(cfg.model.pp(a, b)).map_err(Error::Particles)?;
            lmp.command(&format!("pair_coeff {} {} {}", i + 1, j + 1, g.keywords()))?;
        }
    }
    for c in [
        "comm_modify vel yes".to_string(),
        format!("neighbor {:e} bin", state.skin),
        "neigh_modify delay 0 every 1 check yes".into(),
        format!("timestep {:e}", state.dt),
        "fix seepage_nve all nve/sphere".into(),
        format!("fix {FLUID_FIX} all external pf/array 1"),
    ] {
        lmp.command(&c)?;
    }
    let g = norm(cfg.gravity);
    if g > 0.0 {
        let d = scale(cfg.gravity, 1.0 / g);
        lmp.command(&format!(
            "fix seepage_gravity all gravity {g:e} vector {:e} {:e} {:e}",
            d[0], d[1], d[2]
        ))?;
    }
    // One wall fix per wall, or per wall and atom type where types meet
    // walls with different parameters.
    let wall_model = |&(a, mass): &(u16, Option<f64>)| match mass {
        Some(m) => GranularModel::for_wall(cfg.model.pw(a), m),
        None => GranularModel::from_params(cfg.model.pw(a)),
    };
    let models: Vec<GranularModel> = state
        .types
        .iter()
        .map(wall_model)
        .collect::<std::result::Result<_, _>>()
        .map_err(Error::Particles)?;
    // One group per distinct wall model (LAMMPS allows 32 groups).
    let mut distinct: Vec<(GranularModel, Vec<usize>)> = Vec::new();
    for (k, m) in models.iter().enumerate() {
        match distinct.iter_mut().find(|d| d.0 == *m) {
            Some(d) => d.1.push(k + 1),
            None => distinct.push((*m, vec![k + 1])),
        }
    }
    let groups: Vec<(String, GranularModel)> = if distinct.len() <= 1 {
        distinct.iter().map(|d| ("all".to_string(), d.0)).collect()
    } else {
        let mut g = Vec::new();
        for (k, (m, types)) in distinct.iter().enumerate() {
            let name = format!("seepage_wallgroup{}", k + 1);
            let list: Vec<String> = types.iter().map(|t| t.to_string()).collect();
            lmp.command(&format!("group {name} type {}", list.join(" ")))?;
            g.push((name, *m));
        }
        g
    };
    let plates: Vec<(Wall, Vec<ContactParams>)> = cfg
        .walls
        .iter()
        .filter(|w| matches!(w, Wall::PerforatedPlate { .. }))
        .map(|w| {
            (
                w.clone(),
                state.types.iter().map(|t| *cfg.model.pw(t.0)).collect(),
            )
        })
        .collect();
    if !plates.is_empty() {
        lmp.command(&format!("fix {PLATE_FIX} all external pf/callback 1 1"))?;
        lmp.set_step_force(
            PLATE_FIX,
            Box::new(move |a, f| {
                for i in 0..f.len() {
                    let ty = a.types[i] as usize - 1;
                    f[i] = plate_force(&plates, ty, a.x[i], a.v[i], a.radius[i], a.rmass[i]);
                }
            }),
        )?;
    }
    for (w, wall) in cfg.walls.iter().enumerate() {
        let Some(lw) =
            lammps_wall(w, wall).map_err(|e| Error::Particles(format!("wall {w}: {e}")))?
        else {
            continue;
        };
        for c in &lw.regions {
            lmp.command(c)?;
        }
        for (group, model) in &groups {
            lmp.command(&format!(
                "fix seepage_wall{w}_{group} {group} {} granular {} {}",
                lw.style,
                model.keywords(),
                lw.args
            ))?;
        }
    }
    Ok(lmp)
}

/// Wall `k` in LAMMPS: the regions it needs (defined once) and the fix
/// style and wall arguments of its `fix` (one per group).
struct LammpsWall {
    regions: Vec<String>,
    style: &'static str,
    args: String,
}

/// Axis-aligned unbounded planes as `wall/gran` planes, other walls as
/// regions with `wall/gran/region`; None for a perforated plate, which acts
/// through fix external (`plate_force`). Errors name what has no LAMMPS wall.
fn lammps_wall(k: usize, wall: &Wall) -> std::result::Result<Option<LammpsWall>, String> {
    let region = |regions: Vec<String>, name: String| LammpsWall {
        regions,
        style: "wall/gran/region",
        args: format!("region {name}"),
    };
    let name = format!("seepage_region{k}");
    let axis = |n: V3| -> Option<(usize, f64)> {
        (0..3)
            .find(|&j| (n[j].abs() - 1.0).abs() < 1e-12)
            .map(|j| (j, n[j].signum()))
    };
    let xyz = ["x", "y", "z"];
    match wall {
        Wall::Plane {
            point,
            normal,
            half_extent: None,
        } => Ok(Some(match axis(*normal) {
            Some((j, s)) => {
                let (lo, hi) = if s > 0.0 {
                    (format!("{:e}", point[j]), "NULL".to_string())
                } else {
                    ("NULL".to_string(), format!("{:e}", point[j]))
                };
                LammpsWall {
                    regions: Vec::new(),
                    style: "wall/gran",
                    args: format!("{}plane {lo} {hi}", xyz[j]),
                }
            }
            None => region(
                vec![format!(
                    "region {name} plane {:e} {:e} {:e} {:e} {:e} {:e} side in units box",
                    point[0], point[1], point[2], normal[0], normal[1], normal[2]
                )],
                name,
            ),
        })),
        Wall::Plane {
            point,
            normal,
            half_extent: Some(h),
        } => {
            // A bounded plane is the face of a slab behind it: particles meet
            // its face, and its edges where they pass the rectangle's rim.
            let Some((j, s)) = axis(*normal) else {
                return Err("a bounded plane must face along x, y or z for LAMMPS".into());
            };
            let (e1, e2) = plane_axes(*normal);
            let mut lo = [0.0; 3];
            let mut hi = [0.0; 3];
            for q in 0..3 {
                let ext = h[0] * e1[q].abs() + h[1] * e2[q].abs();
                lo[q] = point[q] - ext;
                hi[q] = point[q] + ext;
            }
            // The slab's thickness: as thick as it is wide, behind the face.
            let t = 2.0 * h[0].max(h[1]);
            if s > 0.0 {
                lo[j] = point[j] - t;
                hi[j] = point[j];
            } else {
                lo[j] = point[j];
                hi[j] = point[j] + t;
            }
            Ok(Some(region(
                vec![format!(
                    "region {name} block {:e} {:e} {:e} {:e} {:e} {:e} side out units box",
                    lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]
                )],
                name,
            )))
        }
        Wall::Cylinder {
            point,
            axis: a,
            radius,
            z_range,
        } => {
            let Some((j, s)) = axis(*a) else {
                return Err("a cylinder's axis must be along x, y or z for LAMMPS".into());
            };
            let (c1, c2) = match j {
                0 => (point[1], point[2]),
                1 => (point[0], point[2]),
                _ => (point[0], point[1]),
            };
            let ends = [point[j] + s * z_range[0], point[j] + s * z_range[1]];
            let (lo, hi) = (ends[0].min(ends[1]), ends[0].max(ends[1]));
            Ok(Some(region(
                vec![format!(
                    "region {name} cylinder {} {c1:e} {c2:e} {radius:e} {lo:e} {hi:e} side in open 1 open 2 units box",
                    xyz[j]
                )],
                name,
            )))
        }
        Wall::PerforatedPlate { .. } => Ok(None),
    }
}

/// The normal force of the perforated plates on one particle \[M1], \[M9]:
/// k_n delta - c_n v_n along the plate's normal at the particle, with our
/// geometry (`Wall::gap`: a fine over a hole passes, a coarse one meets the
/// rim). Frictionless: fix external sets forces, not torques, and keeps no
/// contact history.
fn plate_force(
    plates: &[(Wall, Vec<ContactParams>)],
    ty: usize,
    x: V3,
    v: V3,
    r: f64,
    m: f64,
) -> V3 {
    let mut f = [0.0; 3];
    for (wall, per_type) in plates {
        if let Some((gap, n)) = wall.gap(x, r) {
            let overlap = r - gap;
            if overlap > 0.0 {
                let c = per_type[ty].coefficients(r, None, m, None);
                f = add(f, scale(n, c.kn * overlap - c.cn * dot(v, n)));
            }
        }
    }
    f
}

/// The atom types: one per material, split by particle mass where the
/// material's wall dashpot depends on the mass (`GranularModel::for_wall`).
fn atom_types(cfg: &EngineConfig, particles: &[ParticleInit]) -> Vec<(u16, Option<f64>)> {
    let mut t: Vec<(u16, Option<f64>)> = particles
        .iter()
        .map(|p| (p.material, class_mass(cfg, p)))
        .collect();
    t.sort_unstable_by(|a, b| {
        a.0.cmp(&b.0)
            .then(a.1.map(f64::to_bits).cmp(&b.1.map(f64::to_bits)))
    });
    t.dedup();
    t
}

fn class_mass(cfg: &EngineConfig, p: &ParticleInit) -> Option<f64> {
    GranularModel::wall_needs_mass(cfg.model.pw(p.material)).then(|| p.mass())
}

fn type_of(types: &[(u16, Option<f64>)], cfg: &EngineConfig, p: &ParticleInit) -> usize {
    let key = (p.material, class_mass(cfg, p));
    types
        .iter()
        .position(|t| t.0 == key.0 && t.1.map(f64::to_bits) == key.1.map(f64::to_bits))
        .unwrap_or(0)
}

impl ParticleBackend for LammpsBackend {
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
        self.state.time
    }

    fn set_fluid_forces(&mut self, forces: &[V3], torques: Option<&[V3]>) -> Result<()> {
        check_fluid_forces(&self.id, forces, torques)?;
        if let Some(i) = torques.and_then(|t| t.iter().position(|t| *t != [0.0; 3])) {
            return Err(Error::Particles(format!(
                "lammps back end: fix external sets forces only, not the fluid torque on particle {}",
                self.id[i]
            )));
        }
        self.fluid = forces.to_vec();
        Ok(())
    }

    fn advance(&mut self, duration: f64) -> Result<AdvanceReport> {
        if !(duration >= 0.0) || !duration.is_finite() {
            return Err(Error::Particles(format!(
                "advance duration {duration} must be >= 0"
            )));
        }
        let mut rep = AdvanceReport::default();
        let n = (duration / self.state.dt - 1e-9).ceil().max(0.0) as u64;
        if self.id.is_empty() {
            self.state.time += duration;
        } else if n > 0 {
            self.push_forces()?;
            // LAMMPS's `run` takes at most 2^31 - 1 steps.
            let mut left = n;
            while left > 0 {
                let chunk = left.min(i32::MAX as u64);
                self.lmp.command(&format!("run {chunk} pre yes post no"))?;
                left -= chunk;
            }
            self.state.steps += n;
            self.state.time += n as f64 * self.state.dt;
            rep.steps = n;
            self.refresh();
            rep.removed = self.remove_escaped()?;
        }
        rep.time = self.state.time;
        Ok(rep)
    }

    fn remove(&mut self, ids: &[u64]) -> Result<Vec<Removed>> {
        if ids.is_empty() {
            return Ok(Vec::new());
        }
        let mut out = Vec::with_capacity(ids.len());
        let mut named = std::collections::HashSet::new();
        for &id in ids {
            let Ok(i) = self.id.binary_search(&id) else {
                return Err(Error::Particles(format!(
                    "cannot remove particle {id}: there is no particle with that id (nothing removed)"
                )));
            };
            if !named.insert(id) {
                return Err(Error::Particles(format!(
                    "cannot remove particle {id}: it is named twice (nothing removed)"
                )));
            }
            out.push(i);
        }
        self.delete(&out)
    }

    fn contacts(&self) -> Contacts {
        let model = &self.state.cfg.model;
        let mut c = Contacts::default();
        for (a, b) in crate::particles::neighbors::candidate_pairs(&self.x, &self.r, 0.0) {
            let (a, b) = (a as usize, b as usize);
            let d = sub(self.x[b], self.x[a]);
            let dist = norm(d);
            let overlap = self.r[a] + self.r[b] - dist;
            if dist > 0.0 && overlap > 0.0 {
                c.pairs.push(PairContact {
                    a: self.id[a],
                    b: self.id[b],
                    point: add(self.x[a], scale(d, (self.r[a] - 0.5 * overlap) / dist)),
                    normal_force: model
                        .pp(self.mat[a], self.mat[b])
                        .coefficients(self.r[a], Some(self.r[b]), self.m[a], Some(self.m[b]))
                        .kn
                        * overlap,
                });
            }
        }
        for (w, wall) in self.state.cfg.walls.iter().enumerate() {
            for i in 0..self.x.len() {
                if let Some((gap, nw)) = wall.gap(self.x[i], self.r[i]) {
                    if gap < self.r[i] {
                        c.walls.push(WallContact {
                            particle: self.id[i],
                            wall: w,
                            point: sub(self.x[i], scale(nw, gap)),
                            normal_force: model
                                .pw(self.mat[i])
                                .coefficients(self.r[i], None, self.m[i], None)
                                .kn
                                * (self.r[i] - gap),
                        });
                    }
                }
            }
        }
        c
    }

    /// LAMMPS writes (and reads) a restart file on rank 0 only, so rank
    /// 0's checkpoint holds it and the other ranks' hold our header alone.
    fn checkpoint(&self) -> Result<Vec<u8>> {
        let file = scratch_file("restart")?;
        self.lmp
            .command(&format!("write_restart {}", file.display()))?;
        let payload = if self.rank().0 == 0 {
            let p = std::fs::read(&file).map_err(|e| Error::io(&file, e))?;
            let _ = std::fs::remove_file(&file);
            p
        } else {
            Vec::new()
        };
        let header = serde_json::to_vec(&(&self.state, &self.id, &self.fluid))
            .map_err(|e| Error::Particles(format!("lammps checkpoint: {e}")))?;
        let mut out = MAGIC.to_vec();
        for part in [&header, &payload] {
            out.extend_from_slice(&(part.len() as u64).to_le_bytes());
            out.extend_from_slice(part);
        }
        let h = fnv(&out);
        out.extend_from_slice(&h.to_le_bytes());
        Ok(out)
    }

    fn restore(&mut self, bytes: &[u8]) -> Result<()> {
        let bad = |why: &str| {
            Err(Error::Particles(format!(
                "not a lammps back-end checkpoint: {why}"
            )))
        };
        if bytes.len() < MAGIC.len() + 24 || !bytes.starts_with(MAGIC) {
            return bad("wrong header");
        }
        let (body, tail) = bytes.split_at(bytes.len() - 8);
        if fnv(body).to_le_bytes() != tail {
            return bad("truncated or corrupt (checksum)");
        }
        let mut at = MAGIC.len();
        let mut part = || -> Option<&[u8]> {
            let len = u64::from_le_bytes(body.get(at..at + 8)?.try_into().ok()?) as usize;
            let p = body.get(at + 8..at + 8 + len)?;
            at += 8 + len;
            Some(p)
        };
        let (Some(header), Some(payload)) = (part(), part()) else {
            return bad("truncated");
        };
        let (state, ids, fluid): (State, Vec<u64>, Vec<V3>) = serde_json::from_slice(header)
            .map_err(|e| Error::Particles(format!("lammps checkpoint header: {e}")))?;
        if payload.is_empty() && self.rank().0 == 0 {
            return bad("it holds no LAMMPS restart data");
        }
        let file = scratch_file("restore")?;
        // LAMMPS reads a restart file on rank 0 only.
        if self.rank().0 == 0 {
            std::fs::write(&file, payload).map_err(|e| Error::io(&file, e))?;
        }
        let lmp = open(&state, Atoms::Restart(&file));
        let _ = std::fs::remove_file(&file);
        self.lmp = lmp?;
        self.state = state;
        self.refresh();
        if self.id != ids {
            return Err(Error::Particles(
                "lammps checkpoint: the restart's atoms are not the checkpoint's".into(),
            ));
        }
        self.fluid = fluid;
        Ok(())
    }
}

/// FNV-1a, to refuse a truncated or altered checkpoint before LAMMPS reads it.
fn fnv(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf29ce484222325u64, |h, &b| {
        (h ^ b as u64).wrapping_mul(0x100000001b3)
    })
}

/// A file name of this process in the temporary directory.
/// LAMMPS splits its commands at white space and quotes, so such a
/// directory (TMPDIR) is refused.
fn scratch_file(what: &str) -> Result<PathBuf> {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let p = std::env::temp_dir().join(format!("seepage-lammps-{}-{n}.{what}", std::process::id()));
    let text = p.to_string_lossy();
    if text
        .chars()
        .any(|c| c.is_whitespace() || "'\"#$&".contains(c))
    {
        return Err(Error::Particles(format!(
            "lammps back end: the temporary directory {} holds white space or quotes, which LAMMPS commands cannot carry: set TMPDIR to another directory",
            std::env::temp_dir().display()
        )));
    }
    Ok(p)
}
