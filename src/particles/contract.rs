//! The `ParticleBackend` contract as a reusable check: any implementation
//! (the built-in engine, an external engine behind the trait, a user's own)
//! can run `check_backend` in its tests. `make` must return the same fresh
//! backend on every call, with at least two particles that can move.

use super::ParticleBackend;

fn same_state(a: &dyn ParticleBackend, b: &dyn ParticleBackend) -> bool {
    a.ids() == b.ids()
        && a.time().to_bits() == b.time().to_bits()
        && a.positions().iter().flatten().map(|v| v.to_bits()).eq(b
            .positions()
            .iter()
            .flatten()
            .map(|v| v.to_bits()))
        && a.velocities().iter().flatten().map(|v| v.to_bits()).eq(b
            .velocities()
            .iter()
            .flatten()
            .map(|v| v.to_bits()))
}

/// Runs the contract; the error says which clause failed.
pub fn check_backend<B: ParticleBackend>(
    make: &dyn Fn() -> B,
    interval: f64,
) -> Result<(), String> {
    let mut a = make();
    let n = a.len();
    if n < 2 {
        return Err("the contract needs a backend with at least two particles".into());
    }
    // Views: consistent lengths, unique ids, positive radii and masses.
    if a.positions().len() != n
        || a.radii().len() != n
        || a.velocities().len() != n
        || a.masses().len() != n
    {
        return Err("views have different lengths".into());
    }
    let mut ids = a.ids().to_vec();
    ids.sort_unstable();
    ids.dedup();
    if ids.len() != n {
        return Err("ids are not unique".into());
    }
    if a.radii().iter().chain(a.masses()).any(|v| !(*v > 0.0)) {
        return Err("radii and masses must be positive".into());
    }
    // Bad force arrays are refused.
    if a.set_fluid_forces(&vec![[0.0; 3]; n + 1], None).is_ok() {
        return Err("set_fluid_forces accepted a wrong length".into());
    }
    if a.set_fluid_forces(&vec![[f64::NAN; 3]; n], None).is_ok() {
        return Err("set_fluid_forces accepted NaN".into());
    }
    // advance(0) does nothing; advance(d) reaches t + d.
    let t0 = a.time();
    let r0 = a.advance(0.0).map_err(|e| e.to_string())?;
    if r0.steps != 0 || a.time() != t0 {
        return Err("advance(0) changed the state".into());
    }
    let r = a.advance(interval).map_err(|e| e.to_string())?;
    if r.steps == 0 || a.time() < t0 + interval * (1.0 - 1e-9) || (r.time - a.time()).abs() > 0.0 {
        return Err(format!(
            "advance({interval}) reached {} from {t0} in {} steps",
            a.time(),
            r.steps
        ));
    }
    // Determinism: the same inputs give the same state.
    let mut b = make();
    b.advance(interval).map_err(|e| e.to_string())?;
    if !same_state(&a, &b) {
        return Err("two identical runs differ".into());
    }
    // A fluid force moves the particle it acts on along the force.
    let mut c = make();
    let mut d = make();
    let mut f = vec![[0.0; 3]; n];
    // An acceleration of 1000 m/s^2 along +x on the first particle.
    f[0] = [1e3 * c.masses()[0], 0.0, 0.0];
    c.set_fluid_forces(&f, None).map_err(|e| e.to_string())?;
    c.advance(interval).map_err(|e| e.to_string())?;
    d.advance(interval).map_err(|e| e.to_string())?;
    let i0 = c
        .ids()
        .iter()
        .position(|&id| id == d.ids()[0])
        .ok_or("particle 0 vanished")?;
    if !(c.positions()[i0][0] > d.positions()[0][0]) {
        return Err("a fluid force along +x did not move the particle along +x".into());
    }
    // Checkpoint and restore continue bit-identically.
    let bytes = a.checkpoint().map_err(|e| e.to_string())?;
    a.advance(interval).map_err(|e| e.to_string())?;
    let mut e = make();
    e.restore(&bytes).map_err(|e| e.to_string())?;
    e.advance(interval).map_err(|e| e.to_string())?;
    if !same_state(&a, &e) {
        return Err("restore + advance differs from the uninterrupted run".into());
    }
    // Garbage is refused with an error, not a panic.
    if e.restore(&bytes[..bytes.len() / 2]).is_ok() || e.restore(b"not a checkpoint").is_ok() {
        return Err("restore accepted a truncated or foreign checkpoint".into());
    }
    // Contacts name existing, distinct particles.
    let cs = a.contacts();
    for p in &cs.pairs {
        if p.a == p.b || !a.ids().contains(&p.a) || !a.ids().contains(&p.b) {
            return Err(format!("contact {p:?} names unknown or equal particles"));
        }
    }
    for w in &cs.walls {
        if !a.ids().contains(&w.particle) {
            return Err(format!("wall contact {w:?} names an unknown particle"));
        }
    }
    Ok(())
}
