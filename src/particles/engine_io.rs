//! Engine checkpoints: a versioned binary image of the full state (little
//! endian), so that a restored engine continues bit-identically.
//! Layout: magic, config as JSON, scalars, then every array with its length.

use super::contact::History;
use super::engine::{ContactList, Engine, EngineConfig};
use super::vec3::V3;
use crate::error::{Error, Result};

const MAGIC: &[u8; 8] = b"SEEPDEM2";

struct W(Vec<u8>);
impl W {
    fn u64(&mut self, v: u64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f64(&mut self, v: f64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn bytes(&mut self, b: &[u8]) {
        self.u64(b.len() as u64);
        self.0.extend_from_slice(b);
    }
    fn v3s(&mut self, v: &[V3]) {
        self.u64(v.len() as u64);
        for p in v {
            p.iter().for_each(|&c| self.f64(c));
        }
    }
    fn f64s(&mut self, v: &[f64]) {
        self.u64(v.len() as u64);
        v.iter().for_each(|&c| self.f64(c));
    }
    fn pairs(&mut self, p: &[(u32, u32)], h: &[History]) {
        self.u64(p.len() as u64);
        for (q, hh) in p.iter().zip(h) {
            self.u64(q.0 as u64);
            self.u64(q.1 as u64);
            hh.shear.iter().chain(&hh.roll).for_each(|&c| self.f64(c));
        }
    }
}

struct R<'a>(&'a [u8], usize);
impl R<'_> {
    fn take(&mut self, n: usize) -> Result<&[u8]> {
        if self.1 + n > self.0.len() {
            return Err(Error::Particles(format!(
                "checkpoint truncated at byte {} (needs {n} more)",
                self.1
            )));
        }
        let s = &self.0[self.1..self.1 + n];
        self.1 += n;
        Ok(s)
    }
    fn u64(&mut self) -> Result<u64> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().unwrap()))
    }
    fn f64(&mut self) -> Result<f64> {
        Ok(f64::from_le_bytes(self.take(8)?.try_into().unwrap()))
    }
    fn len(&mut self, n: Option<usize>) -> Result<usize> {
        let l = self.u64()? as usize;
        if n.is_some_and(|n| n != l) || l > self.0.len() {
            return Err(Error::Particles(format!(
                "checkpoint corrupt: array length {l}"
            )));
        }
        Ok(l)
    }
    fn v3s(&mut self, n: usize) -> Result<Vec<V3>> {
        self.len(Some(n))?;
        (0..n)
            .map(|_| Ok([self.f64()?, self.f64()?, self.f64()?]))
            .collect()
    }
    fn f64s(&mut self, n: usize) -> Result<Vec<f64>> {
        self.len(Some(n))?;
        (0..n).map(|_| self.f64()).collect()
    }
    fn pairs(&mut self) -> Result<ContactList> {
        let l = self.len(None)?;
        let mut p = Vec::with_capacity(l);
        let mut h = Vec::with_capacity(l);
        for _ in 0..l {
            p.push((self.u64()? as u32, self.u64()? as u32));
            let mut c = [0.0; 6];
            for v in &mut c {
                *v = self.f64()?;
            }
            h.push(History {
                shear: [c[0], c[1], c[2]],
                roll: [c[3], c[4], c[5]],
            });
        }
        Ok((p, h))
    }
}

pub(super) fn write(e: &Engine) -> Result<Vec<u8>> {
    let p = e.parts();
    let mut w = W(MAGIC.to_vec());
    let cfg =
        serde_json::to_vec(p.cfg).map_err(|e| Error::Particles(format!("checkpoint: {e}")))?;
    w.bytes(&cfg);
    p.scalars.iter().for_each(|&s| w.f64(s));
    w.u64(p.steps);
    w.u64(p.id.len() as u64);
    p.id.iter().for_each(|&i| w.u64(i));
    p.mat.iter().for_each(|&m| w.u64(m as u64));
    for v in p.vecs {
        w.v3s(v);
    }
    w.v3s(e.x_build());
    for s in p.scal {
        w.f64s(s);
    }
    w.pairs(p.pairs, p.pair_h);
    w.pairs(p.walls_l, p.wall_h);
    Ok(w.0)
}

pub(super) fn read(bytes: &[u8]) -> Result<Engine> {
    let mut r = R(bytes, 0);
    if r.take(8)? != MAGIC {
        return Err(Error::Particles(
            "not a seepage DEM checkpoint (bad magic)".into(),
        ));
    }
    let l = r.len(None)?;
    let cfg: EngineConfig = serde_json::from_slice(r.take(l)?)
        .map_err(|e| Error::Particles(format!("checkpoint config: {e}")))?;
    let scalars = [r.f64()?, r.f64()?, r.f64()?, r.f64()?];
    let steps = r.u64()?;
    let n = r.len(None)?;
    let id = (0..n).map(|_| r.u64()).collect::<Result<Vec<_>>>()?;
    let mat = (0..n)
        .map(|_| Ok(r.u64()? as u16))
        .collect::<Result<Vec<_>>>()?;
    let mut vecs: [Vec<V3>; 8] = Default::default();
    for v in &mut vecs {
        *v = r.v3s(n)?;
    }
    let mut scal: [Vec<f64>; 3] = Default::default();
    for s in &mut scal {
        *s = r.f64s(n)?;
    }
    let (pairs, ph) = r.pairs()?;
    let (walls, wh) = r.pairs()?;
    if r.1 != bytes.len() {
        return Err(Error::Particles(format!(
            "checkpoint has {} trailing bytes",
            bytes.len() - r.1
        )));
    }
    Engine::from_parts(
        cfg,
        scalars,
        steps,
        id,
        mat,
        vecs,
        scal,
        (pairs, ph),
        (walls, wh),
    )
}
