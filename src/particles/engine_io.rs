//! Engine checkpoints: a versioned binary image of the full state (little
//! endian), so that a restored engine continues bit-identically.
//! Layout: magic, config as JSON, scalars, then every array with its length.
//!
//! This module knows the byte format only: the engine hands it a borrowed
//! [`Parts`] view and rebuilds itself from the [`Image`] read back, so the
//! dependency goes one way (engine -> engine_io).

use super::contact::History;
use super::vec3::V3;
use crate::error::{Error, Result};

/// A contact list with its histories: (body a, body b) index pairs.
pub(super) type ContactList = (Vec<(u32, u32)>, Vec<History>);

/// The state to checkpoint, borrowed from the engine.
pub(super) struct Parts<'a> {
    /// The engine configuration as JSON.
    pub cfg_json: Vec<u8>,
    /// dt, skin, time, platen travel.
    pub scalars: [f64; 4],
    pub steps: u64,
    pub id: &'a [u64],
    pub mat: &'a [u16],
    /// x, v, w, f_ext, t_ext, f, t, x_build.
    pub vecs: [&'a [V3]; 8],
    /// r, m, inv_i.
    pub scal: [&'a [f64]; 3],
    pub pairs: &'a [(u32, u32)],
    pub pair_h: &'a [History],
    pub walls_l: &'a [(u32, u32)],
    pub wall_h: &'a [History],
}

/// A checkpoint read back: the same fields as [`Parts`], owned.
pub(super) struct Image {
    pub cfg_json: Vec<u8>,
    pub scalars: [f64; 4],
    pub steps: u64,
    pub id: Vec<u64>,
    pub mat: Vec<u16>,
    pub vecs: [Vec<V3>; 8],
    pub scal: [Vec<f64>; 3],
    pub pairs: ContactList,
    pub walls: ContactList,
}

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

/// The checkpoint bytes of `p`.
pub(super) fn write(p: &Parts) -> Vec<u8> {
    let mut w = W(MAGIC.to_vec());
    w.bytes(&p.cfg_json);
    p.scalars.iter().for_each(|&s| w.f64(s));
    w.u64(p.steps);
    w.u64(p.id.len() as u64);
    p.id.iter().for_each(|&i| w.u64(i));
    p.mat.iter().for_each(|&m| w.u64(m as u64));
    for v in p.vecs {
        w.v3s(v);
    }
    for s in p.scal {
        w.f64s(s);
    }
    w.pairs(p.pairs, p.pair_h);
    w.pairs(p.walls_l, p.wall_h);
    w.0
}

/// Parses checkpoint bytes; errors on a foreign, truncated or padded image
/// (the configuration JSON is parsed by the engine).
pub(super) fn read(bytes: &[u8]) -> Result<Image> {
    let mut r = R(bytes, 0);
    if r.take(8)? != MAGIC {
        return Err(Error::Particles(
            "not a seepage DEM checkpoint (bad magic)".into(),
        ));
    }
    let l = r.len(None)?;
    let cfg_json = r.take(l)?.to_vec();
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
    Ok(Image {
        cfg_json,
        scalars,
        steps,
        id,
        mat,
        vecs,
        scal,
        pairs: (pairs, ph),
        walls: (walls, wh),
    })
}
