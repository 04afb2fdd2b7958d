//! A minimal deterministic `ParticleBackend` for coupling tests: particles
//! without contacts that move under the fluid force plus gravity, explicit
//! Euler with a fixed step (x += v dt, then v += (F / m + g) dt). It
//! implements the whole trait, checkpoints and removal by id included, so a
//! coupler can be tested against motion it can predict by hand.

use seepage::particles::vec3::V3;
use seepage::particles::{AdvanceReport, Contacts, ParticleBackend, Removed};
use seepage::{Error, Result};

const MAGIC: &[u8; 8] = b"MOCKDEM1";

/// Free particles under gravity and a fluid force, integrated by explicit Euler.
#[derive(Debug, Clone)]
pub struct MockBackend {
    /// Fixed time step [s].
    pub dt: f64,
    /// Gravitational acceleration [m/s^2].
    pub gravity: V3,
    time: f64,
    id: Vec<u64>,
    x: Vec<V3>,
    v: Vec<V3>,
    r: Vec<f64>,
    m: Vec<f64>,
    force: Vec<V3>,
}

impl MockBackend {
    /// Particles (id, position, velocity, radius, mass) at t = 0, no fluid force.
    pub fn new(particles: &[(u64, V3, V3, f64, f64)], dt: f64, gravity: V3) -> Result<Self> {
        let bad = |s: String| Err(Error::Particles(s));
        if !(dt.is_finite() && dt > 0.0) {
            return bad(format!("mock: time step {dt} must be positive"));
        }
        let mut seen = std::collections::HashSet::new();
        for p in particles {
            if !seen.insert(p.0) {
                return bad(format!("mock: particle id {} appears twice", p.0));
            }
            if !(p.3 > 0.0 && p.4 > 0.0) {
                return bad(format!("mock: particle {} needs radius, mass > 0", p.0));
            }
        }
        Ok(MockBackend {
            dt,
            gravity,
            time: 0.0,
            id: particles.iter().map(|p| p.0).collect(),
            x: particles.iter().map(|p| p.1).collect(),
            v: particles.iter().map(|p| p.2).collect(),
            r: particles.iter().map(|p| p.3).collect(),
            m: particles.iter().map(|p| p.4).collect(),
            force: vec![[0.0; 3]; particles.len()],
        })
    }

    fn step(&mut self) {
        for i in 0..self.x.len() {
            for k in 0..3 {
                self.x[i][k] += self.v[i][k] * self.dt;
                self.v[i][k] += (self.force[i][k] / self.m[i] + self.gravity[k]) * self.dt;
            }
        }
        self.time += self.dt;
    }
}

impl ParticleBackend for MockBackend {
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
        seepage::particles::check_fluid_forces(&self.id, forces, torques)?;
        self.force = forces.to_vec();
        Ok(())
    }

    fn advance(&mut self, duration: f64) -> Result<AdvanceReport> {
        if !(duration.is_finite() && duration >= 0.0) {
            return Err(Error::Particles(format!(
                "mock: advance duration {duration} must be >= 0"
            )));
        }
        let steps = (duration / self.dt - 1e-9).ceil().max(0.0) as u64;
        for _ in 0..steps {
            self.step();
        }
        Ok(AdvanceReport {
            steps,
            time: self.time,
            ..Default::default()
        })
    }

    fn remove(&mut self, ids: &[u64]) -> Result<Vec<Removed>> {
        let mut out: Vec<usize> = Vec::with_capacity(ids.len());
        for &id in ids {
            let Some(i) = self.id.iter().position(|&j| j == id) else {
                return Err(Error::Particles(format!("mock: no particle {id}")));
            };
            if out.contains(&i) {
                return Err(Error::Particles(format!("mock: particle {id} named twice")));
            }
            out.push(i);
        }
        let removed = out
            .iter()
            .map(|&i| Removed {
                id: self.id[i],
                mass: self.m[i],
                radius: self.r[i],
                position: self.x[i],
                velocity: self.v[i],
                time: self.time,
            })
            .collect();
        fn keep_only<T: Copy>(v: &mut Vec<T>, out: &[usize]) {
            *v = (0..v.len())
                .filter(|i| !out.contains(i))
                .map(|i| v[i])
                .collect();
        }
        keep_only(&mut self.id, &out);
        keep_only(&mut self.x, &out);
        keep_only(&mut self.v, &out);
        keep_only(&mut self.r, &out);
        keep_only(&mut self.m, &out);
        keep_only(&mut self.force, &out);
        Ok(removed)
    }

    fn contacts(&self) -> Contacts {
        Contacts::default()
    }

    /// Magic, dt, gravity, time, n, then per particle the id and 11 numbers
    /// (position, velocity, fluid force, radius, mass), little endian.
    fn checkpoint(&self) -> Result<Vec<u8>> {
        let mut b = MAGIC.to_vec();
        let mut f = |v: f64| b.extend_from_slice(&v.to_le_bytes());
        f(self.dt);
        self.gravity.iter().for_each(|&g| f(g));
        f(self.time);
        b.extend_from_slice(&(self.id.len() as u64).to_le_bytes());
        for i in 0..self.id.len() {
            b.extend_from_slice(&self.id[i].to_le_bytes());
            let nums = self.x[i]
                .iter()
                .chain(&self.v[i])
                .chain(&self.force[i])
                .chain([&self.r[i], &self.m[i]]);
            for v in nums {
                b.extend_from_slice(&v.to_le_bytes());
            }
        }
        Ok(b)
    }

    fn restore(&mut self, bytes: &[u8]) -> Result<()> {
        let bad = || Error::Particles("mock: not a complete mock checkpoint".into());
        if bytes.len() < 8 + 6 * 8 || &bytes[..8] != MAGIC {
            return Err(bad());
        }
        let word = |k: usize| -> [u8; 8] { bytes[8 + 8 * k..16 + 8 * k].try_into().unwrap() };
        let num = |k: usize| f64::from_le_bytes(word(k));
        let n = u64::from_le_bytes(word(5)) as usize;
        if bytes.len() != 8 + 8 * (6 + 12 * n) {
            return Err(bad());
        }
        let mut m = MockBackend::new(&[], num(0), [num(1), num(2), num(3)])?;
        m.time = num(4);
        for i in 0..n {
            let at = 6 + 12 * i;
            let v3 = |o: usize| [num(at + o), num(at + o + 1), num(at + o + 2)];
            m.id.push(u64::from_le_bytes(word(at)));
            m.x.push(v3(1));
            m.v.push(v3(4));
            m.force.push(v3(7));
            m.r.push(num(at + 10));
            m.m.push(num(at + 11));
        }
        *self = m;
        Ok(())
    }
}
