//! The `ParticleBackend` contract as a reusable check: any implementation
//! (the built-in engine, an external engine behind the trait, a user's own)
//! can run `check_backend` in its tests. `make` must return the same fresh
//! backend on every call, with at least two particles that can move.

use super::vec3::V3;
use super::ParticleBackend;

fn bits(v: &[V3]) -> Vec<u64> {
    v.iter().flatten().map(|c| c.to_bits()).collect()
}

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
    check_removal(make, interval, &b)
}

/// The removal clauses; `reference` is a fresh backend advanced by `interval`.
fn check_removal<B: ParticleBackend>(
    make: &dyn Fn() -> B,
    interval: f64,
    reference: &B,
) -> Result<(), String> {
    let err = |e: crate::error::Error| e.to_string();
    let mut g = make();
    g.advance(interval).map_err(err)?;
    let n = g.len();
    let ids = g.ids().to_vec();
    // An empty list removes nothing.
    let none = g.remove(&[]).map_err(err)?;
    if !none.is_empty() || !same_state(&g, reference) {
        return Err("remove(&[]) changed the state or reported removals".into());
    }
    // An unknown or repeated id is refused, named, and nothing changes.
    let unknown = (0u64..).find(|i| !ids.contains(i)).unwrap_or(u64::MAX);
    for (list, named) in [
        (vec![unknown], unknown),
        (vec![ids[0], unknown], unknown),
        (vec![ids[0], ids[0]], ids[0]),
    ] {
        match g.remove(&list) {
            Ok(_) => return Err(format!("remove({list:?}) was accepted")),
            Err(e) if !e.to_string().contains(&named.to_string()) => {
                return Err(format!(
                    "remove({list:?}) failed without naming {named}: {e}"
                ))
            }
            Err(_) => {}
        }
        if g.len() != n || !same_state(&g, reference) {
            return Err(format!("the refused remove({list:?}) changed the state"));
        }
    }
    // Removing one particle: reported with its state, gone from the views,
    // the others unchanged and in their order.
    let k = n / 2;
    let victim = ids[k];
    let (x0, v0) = (g.positions().to_vec(), g.velocities().to_vec());
    let (r0, m0) = (g.radii().to_vec(), g.masses().to_vec());
    let rep = g.remove(&[victim]).map_err(err)?;
    let ok = rep.len() == 1
        && rep[0].id == victim
        && rep[0].mass.to_bits() == m0[k].to_bits()
        && rep[0].radius.to_bits() == r0[k].to_bits()
        && bits(&[rep[0].position]) == bits(&x0[k..=k])
        && bits(&[rep[0].velocity]) == bits(&v0[k..=k])
        && rep[0].time.to_bits() == g.time().to_bits();
    if !ok {
        return Err(format!(
            "remove([{victim}]) reported {rep:?}, not the particle's state"
        ));
    }
    let others = |v: &[V3]| -> Vec<u64> {
        let mut w = v.to_vec();
        w.remove(k);
        bits(&w)
    };
    let mut ids_left = ids.clone();
    ids_left.remove(k);
    let (mut r_left, mut m_left) = (r0.clone(), m0.clone());
    r_left.remove(k);
    m_left.remove(k);
    if g.ids() != ids_left
        || g.len() != n - 1
        || g.positions().len() != n - 1
        || g.velocities().len() != n - 1
        || g.radii() != r_left
        || g.masses() != m_left
        || bits(g.positions()) != others(&x0)
        || bits(g.velocities()) != others(&v0)
    {
        return Err(format!(
            "after remove([{victim}]) the other particles changed or moved in the views"
        ));
    }
    let cs = g.contacts();
    if cs.pairs.iter().any(|p| p.a == victim || p.b == victim)
        || cs.walls.iter().any(|w| w.particle == victim)
    {
        return Err(format!("contacts still name the removed particle {victim}"));
    }
    // A checkpoint after the removal continues bit-identically.
    let bytes = g.checkpoint().map_err(err)?;
    g.advance(interval).map_err(err)?;
    if g.ids().contains(&victim) {
        return Err(format!("the removed particle {victim} came back"));
    }
    let mut h = make();
    h.restore(&bytes).map_err(err)?;
    h.advance(interval).map_err(err)?;
    if !same_state(&g, &h) {
        return Err("restore after a removal + advance differs from the uninterrupted run".into());
    }
    // A removal after a restore follows the uninterrupted run.
    let mut p = make();
    p.advance(interval).map_err(err)?;
    let bytes = p.checkpoint().map_err(err)?;
    p.remove(&[victim]).map_err(err)?;
    p.advance(interval).map_err(err)?;
    let mut q = make();
    q.restore(&bytes).map_err(err)?;
    q.remove(&[victim]).map_err(err)?;
    q.advance(interval).map_err(err)?;
    if !same_state(&p, &q) {
        return Err("restore + remove + advance differs from the uninterrupted run".into());
    }
    Ok(())
}
