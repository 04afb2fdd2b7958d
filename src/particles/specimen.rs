//! Specimens: regular lattices, gap-graded mixtures (by particle size
//! distribution and fines content by mass) placed as a loose non-overlapping
//! cloud in a box or cylinder and then settled under gravity, and packing
//! files (CSV: x, y, z, r, material).

use super::engine::ParticleInit;
use super::vec3::V3;
use crate::error::{Error, Result};
use crate::rng::Rng;
use std::path::Path;

/// Simple cubic lattice: `n[0] x n[1] x n[2]` spheres of radius `r`, spacing
/// `h`, the first centre at `origin` (the paper's validation packing).
pub fn simple_cubic(n: [usize; 3], h: f64, r: f64, origin: V3, density: f64) -> Vec<ParticleInit> {
    let mut out = Vec::with_capacity(n[0] * n[1] * n[2]);
    for k in 0..n[2] {
        for j in 0..n[1] {
            for i in 0..n[0] {
                out.push(ParticleInit {
                    id: out.len() as u64,
                    position: [
                        origin[0] + h * i as f64,
                        origin[1] + h * j as f64,
                        origin[2] + h * k as f64,
                    ],
                    radius: r,
                    density,
                    material: 0,
                    velocity: [0.0; 3],
                });
            }
        }
    }
    out
}

/// Container of a specimen.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Container {
    /// Box `[0, size[0]] x [0, size[1]] x [0, size[2]]`.
    Box { size: V3 },
    /// Cylinder of `radius` around the z axis through (radius, radius), height `height`.
    Cylinder { radius: f64, height: f64 },
}

/// A gap-graded mixture: coarse and fine diameters uniform in their ranges,
/// `fines_content` the fines' share of the solid mass.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Mixture {
    pub coarse_diameter: [f64; 2],
    pub fines_diameter: [f64; 2],
    pub fines_content: f64,
    pub density: f64,
    /// Solid volume to generate, as a fraction of the container volume
    /// (about 0.6 x the filled fraction once settled).
    pub solid_fraction: f64,
    pub seed: u64,
}

/// Places the mixture as a loose cloud without overlaps in the container
/// stretched upwards by `loosen` (e.g. 3: the cloud occupies three container
/// heights), coarse particles first (material 0), then fines (material 1).
/// Errors when the cloud cannot be placed (too dense).
pub fn gap_graded(mix: &Mixture, container: &Container, loosen: f64) -> Result<Vec<ParticleInit>> {
    let bad = |m: String| Err(Error::Particles(m));
    for (name, [lo, hi]) in [
        ("coarse_diameter", mix.coarse_diameter),
        ("fines_diameter", mix.fines_diameter),
    ] {
        if !(lo > 0.0 && hi >= lo && hi.is_finite()) {
            return bad(format!(
                "{name} = [{lo}, {hi}]: needs 0 < smallest <= largest (finite)"
            ));
        }
    }
    if !(0.0..1.0).contains(&mix.fines_content) {
        return bad(format!(
            "fines_content = {}: the fines' mass fraction must lie in [0, 1)",
            mix.fines_content
        ));
    }
    if !(mix.solid_fraction > 0.0 && mix.solid_fraction < 0.7) {
        return bad(format!(
            "solid_fraction = {}: must lie in (0, 0.7) (a loose cloud to settle)",
            mix.solid_fraction
        ));
    }
    if !(mix.density > 0.0 && mix.density.is_finite()) {
        return bad(format!(
            "density = {}: must be a positive number [kg/m^3]",
            mix.density
        ));
    }
    if !(loosen >= 1.0 && loosen.is_finite()) {
        return bad(format!(
            "loosen = {loosen}: the cloud's height over the container's must be >= 1"
        ));
    }
    let (lo, hi, vol) = match *container {
        Container::Box { size } => (
            [0.0; 3],
            [size[0], size[1], size[2] * loosen],
            size[0] * size[1] * size[2],
        ),
        Container::Cylinder { radius, height } => (
            [0.0; 3],
            [2.0 * radius, 2.0 * radius, height * loosen],
            std::f64::consts::PI * radius * radius * height,
        ),
    };
    let inside = |x: V3, r: f64| -> bool {
        let in_box = (0..3).all(|k| x[k] - r >= lo[k] && x[k] + r <= hi[k]);
        match *container {
            Container::Box { .. } => in_box,
            Container::Cylinder { radius, .. } => {
                let (dx, dy) = (x[0] - radius, x[1] - radius);
                in_box && (dx * dx + dy * dy).sqrt() + r <= radius
            }
        }
    };
    let sphere = |d: f64| std::f64::consts::PI * d * d * d / 6.0;
    let target = mix.solid_fraction * vol;
    let mut rng = Rng::new(mix.seed);
    let mut diam: Vec<(f64, u16)> = Vec::new();
    let (mut vc, mut vf) = (0.0, 0.0);
    while vc < (1.0 - mix.fines_content) * target {
        let d = rng.range(mix.coarse_diameter[0], mix.coarse_diameter[1]);
        vc += sphere(d);
        diam.push((d, 0));
    }
    while vf < mix.fines_content * target {
        let d = rng.range(mix.fines_diameter[0], mix.fines_diameter[1]);
        vf += sphere(d);
        diam.push((d, 1));
    }
    // Random sequential addition on a grid of cells one coarse diameter wide.
    let h = mix.coarse_diameter[1];
    let dims: [usize; 3] = std::array::from_fn(|k| ((hi[k] - lo[k]) / h).ceil() as usize + 1);
    let mut grid: Vec<Vec<u32>> = vec![Vec::new(); dims[0] * dims[1] * dims[2]];
    let cell = |x: V3| -> [usize; 3] {
        std::array::from_fn(|k| (((x[k] - lo[k]) / h) as usize).min(dims[k] - 1))
    };
    let mut out: Vec<ParticleInit> = Vec::with_capacity(diam.len());
    for (idx, &(d, material)) in diam.iter().enumerate() {
        let r = 0.5 * d;
        let mut placed = false;
        for _attempt in 0..2000 {
            let x = [
                lo[0] + r + (hi[0] - lo[0] - d) * rng.uniform(),
                lo[1] + r + (hi[1] - lo[1] - d) * rng.uniform(),
                lo[2] + r + (hi[2] - lo[2] - d) * rng.uniform(),
            ];
            if !inside(x, r) {
                continue;
            }
            let c = cell(x);
            let mut free = true;
            'scan: for dz in -1i64..=1 {
                for dy in -1i64..=1 {
                    for dx in -1i64..=1 {
                        let q = [c[0] as i64 + dx, c[1] as i64 + dy, c[2] as i64 + dz];
                        if (0..3).any(|k| q[k] < 0 || q[k] >= dims[k] as i64) {
                            continue;
                        }
                        let g = q[0] as usize + dims[0] * (q[1] as usize + dims[1] * q[2] as usize);
                        for &j in &grid[g] {
                            let p = &out[j as usize];
                            let dd: f64 = (0..3).map(|k| (p.position[k] - x[k]).powi(2)).sum();
                            if dd < (p.radius + r).powi(2) {
                                free = false;
                                break 'scan;
                            }
                        }
                    }
                }
            }
            if free {
                let g = c[0] + dims[0] * (c[1] + dims[1] * c[2]);
                grid[g].push(out.len() as u32);
                out.push(ParticleInit {
                    id: out.len() as u64,
                    position: x,
                    radius: r,
                    density: mix.density,
                    material,
                    velocity: [0.0; 3],
                });
                placed = true;
                break;
            }
        }
        if !placed {
            return Err(Error::Particles(format!(
                "could not place particle {idx} (diameter {d:e}) after 2000 tries: increase the loosening or lower solid_fraction"
            )));
        }
    }
    Ok(out)
}

/// Writes a packing as CSV `x,y,z,r,material` (atomically).
pub fn write_csv(path: impl AsRef<Path>, x: &[V3], r: &[f64], material: &[u16]) -> Result<()> {
    let mut s = String::from("x,y,z,r,material\n");
    for i in 0..x.len() {
        s.push_str(&format!(
            "{:e},{:e},{:e},{:e},{}\n",
            x[i][0], x[i][1], x[i][2], r[i], material[i]
        ));
    }
    crate::textio::write_atomic(path, s.as_bytes())
}

/// Reads a packing: `x y z r [material]` per line, whitespace or commas; a
/// header line is skipped; errors give file:line.
pub fn read_csv(path: impl AsRef<Path>, density: f64) -> Result<Vec<ParticleInit>> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let mut out = Vec::new();
    for rec in crate::textio::records(&text) {
        let bad = |m: String| Error::Parse {
            file: path.display().to_string(),
            line: Some(rec.line),
            message: m,
        };
        let Some(v) = rec.finite().filter(|v| v.len() == 4 || v.len() == 5) else {
            return Err(bad(format!(
                "expected x y z r [material] as finite numbers, got '{}'",
                rec.text
            )));
        };
        if !(v[3] > 0.0) {
            return Err(bad(format!("radius {} is not positive", v[3])));
        }
        let material = match v.get(4) {
            None => 0,
            Some(&m) if m >= 0.0 && m <= u16::MAX as f64 && m.fract() == 0.0 => m as u16,
            Some(&m) => {
                return Err(bad(format!(
                    "material {m} is not a whole number in 0..={}",
                    u16::MAX
                )))
            }
        };
        out.push(ParticleInit {
            id: out.len() as u64,
            position: [v[0], v[1], v[2]],
            radius: v[3],
            density,
            material,
            velocity: [0.0; 3],
        });
    }
    Ok(out)
}
