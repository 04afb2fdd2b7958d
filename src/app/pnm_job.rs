//! The pore-network job: particles (and extra points) read from files, walls
//! from numbers, the tensor builder run on a fluid grid or mesh, and for
//! `seepage pnm` the outputs (tensors.csv, cells.vtu, network.vtu, the JSON
//! report with the optional network-flow tensor). Scenes with
//! `[permeability.pnm]` and the CLI both come through here.

use super::memory;
use crate::error::{Error, Result};
use crate::mesh::generate::{structured, Distortion, Filling};
use crate::pnm::{build, files, walls, FluidCells, Packing, PnmParams, PnmResult};
use crate::textio::write_atomic;
use crate::vtu::{write_network_vtu, write_vtu, CellField};
use nalgebra::SVector;
use std::path::PathBuf;

/// Where the particles come from and which walls bound them.
#[derive(Debug, Clone, Default)]
pub struct PnmInputs {
    /// Particle file: x y z r per line (2D: x y r).
    pub particles: PathBuf,
    /// Extra radius-0 network points, D coordinates a line.
    pub extra_points: Option<PathBuf>,
    /// The faces of the fluid box are walls.
    pub box_walls: bool,
    /// Plane walls: point then normal (2D: 4 numbers, 3D: 6).
    pub wall_planes: Vec<Vec<f64>>,
    /// Cylinder walls: point, axis, radius (2D circles: centre, radius).
    pub wall_cylinders: Vec<Vec<f64>>,
}

/// Reads the inputs and runs the builder on `fluid`: the one path from
/// particle files to validated cell tensors.
pub fn build_from_files<const D: usize>(
    inputs: &PnmInputs,
    fluid: &FluidCells,
    params: &PnmParams,
) -> Result<PnmResult<D>> {
    let (packing, extra) = read_inputs::<D>(inputs)?;
    build_on(inputs, &packing, &extra, fluid, params)
}

/// The packing and the extra points of `inputs`.
fn read_inputs<const D: usize>(inputs: &PnmInputs) -> Result<(Packing<D>, Vec<SVector<f64, D>>)> {
    let packing = files::read_packing::<D>(&inputs.particles)?;
    let extra = match &inputs.extra_points {
        Some(p) => files::read_points::<D>(p)?,
        None => Vec::new(),
    };
    Ok((packing, extra))
}

/// The builder on a packing read from `inputs`, with the walls of `inputs`.
fn build_on<const D: usize>(
    inputs: &PnmInputs,
    packing: &Packing<D>,
    extra: &[SVector<f64, D>],
    fluid: &FluidCells,
    params: &PnmParams,
) -> Result<PnmResult<D>> {
    let (lo, hi) = match fluid {
        FluidCells::Grid { lo, hi, .. } => (*lo, *hi),
        FluidCells::Mesh(m) => {
            let (l, h) = m.bounding_box();
            (std::array::from_fn(|k| l[k]), std::array::from_fn(|k| h[k]))
        }
    };
    let walls = walls::from_numbers::<D>(
        inputs.box_walls,
        &lo,
        &hi,
        &inputs.wall_planes,
        &inputs.wall_cylinders,
    )?;
    build(packing, extra, &walls, fluid, params)
}

/// `seepage pnm`: the builder on a Cartesian cell grid, with its outputs.
#[derive(Debug, Clone)]
pub struct PnmJob {
    pub inputs: PnmInputs,
    /// X0,Y0,Z0,X1,Y1,Z1 (2D: X0,Y0,X1,Y1).
    pub bbox: Vec<f64>,
    /// Cells per axis; their number (2 or 3) sets the dimension.
    pub cells: Vec<usize>,
    pub params: PnmParams,
    pub out: PathBuf,
    pub network_vtu: bool,
    pub network_flow: bool,
}

impl PnmJob {
    /// Runs the job and returns its JSON report (the builder's report, the
    /// network-flow tensor if asked for, timings, peak memory).
    pub fn run(&self) -> Result<serde_json::Value> {
        let dim = self.cells.len();
        if !(dim == 2 || dim == 3) || self.bbox.len() != 2 * dim {
            return Err(Error::problem(format!(
                "--cells needs 2 or 3 counts and --box twice as many bounds (got {} and {})",
                self.cells.len(),
                self.bbox.len()
            )));
        }
        let (mut lo, mut hi, mut n) = ([0.0; 3], [0.0; 3], [1usize; 3]);
        for k in 0..dim {
            lo[k] = self.bbox[k];
            hi[k] = self.bbox[dim + k];
            if self.cells[k] == 0 {
                return Err(Error::problem("--cells: counts must be positive"));
            }
            n[k] = self.cells[k];
        }
        let cells: f64 = n.iter().map(|&k| k as f64).product();
        memory::check(&memory::pnm(cells, 0.0, self.network_flow))?;
        let grid = FluidCells::Grid { lo, hi, n };
        if dim == 3 {
            self.run_in::<3>(&grid)
        } else {
            self.run_in::<2>(&grid)
        }
    }

    fn run_in<const D: usize>(&self, grid: &FluidCells) -> Result<serde_json::Value> {
        let t0 = std::time::Instant::now();
        let (packing, extra) = read_inputs::<D>(&self.inputs)?;
        let t_read = t0.elapsed().as_secs_f64();
        let cells: f64 = self.cells.iter().map(|&k| k as f64).product();
        let points = (packing.centers.len() + extra.len()) as f64;
        memory::check(&memory::pnm(cells, points, self.network_flow))?;
        let res = build_on(&self.inputs, &packing, &extra, grid, &self.params)?;
        // The tensors written are the ones a Darcy problem would accept.
        res.permeabilities()?;
        let t_write = std::time::Instant::now();
        let out = &self.out;
        std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
        write_atomic(
            out.join("tensors.csv"),
            files::tensors_csv(D, &res.cells).as_bytes(),
        )?;
        if self.network_vtu {
            write_network_vtu(out.join("network.vtu"), &res.network)?;
        }
        let FluidCells::Grid { lo, hi, n } = grid else {
            unreachable!("the job builds a grid")
        };
        let mesh = structured(
            &n[..D],
            &lo[..D],
            &hi[..D],
            Filling::Boxes,
            Distortion::None,
        )?;
        let k: Vec<nalgebra::Matrix3<f64>> = res.cells.iter().map(|c| c.k).collect();
        let scalar = |name: &str, f: fn(&crate::pnm::CellTensor) -> f64| {
            CellField::scalar(name, res.cells.iter().map(f).collect())
        };
        write_vtu(
            out.join("cells.vtu"),
            &mesh,
            &[
                CellField::matrices("permeability", &k),
                scalar("porosity", |c| c.phi),
                scalar("kbar", |c| c.kbar),
                scalar("pipes", |c| c.pipes),
                scalar("pipe_volume_ratio", |c| c.pipe_volume_ratio),
            ],
        )?;
        let json = |e: serde_json::Error| Error::problem(e.to_string());
        let mut v = serde_json::to_value(&res.report).map_err(json)?;
        if self.network_flow {
            let lo = SVector::<f64, D>::from_fn(|k, _| lo[k]);
            let hi = SVector::<f64, D>::from_fn(|k, _| hi[k]);
            let margin = self.params.flow_margin_for(res.report.network_radius_mean);
            let flow = crate::pnm::flow::permeability(&res.network, &lo, &hi, margin)?;
            v["network_flow"] = serde_json::to_value(&flow).map_err(json)?;
        }
        v["t_read_s"] = t_read.into();
        v["t_write_s"] = t_write.elapsed().as_secs_f64().into();
        v["t_job_s"] = t0.elapsed().as_secs_f64().into();
        v["peak_rss_mib"] = peak_rss_mib().into();
        Ok(v)
    }
}

/// Peak resident memory of this process (Linux), MiB; NaN elsewhere.
pub fn peak_rss_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|v| v.parse::<f64>().ok())
        })
        .map(|kb| kb / 1024.0)
        .unwrap_or(f64::NAN)
}
