//! Scene files (TOML): mesh, permeability, fluid, boundary conditions, sources,
//! method and outputs. Unknown keys are rejected; errors name the key and the
//! line. See README.md and `scenes/` for examples.

use super::output::OutputSpec;
use super::pnm_job::{build_from_files, PnmInputs};
use crate::discretization::Method;
use crate::error::{Error, Result};
use crate::mesh::generate::{self, Distortion, Filling};
use crate::mesh::{gmsh, Mesh};
use crate::postprocess::{cell_velocities, interstitial_velocities};
use crate::problem::{Fluid, Problem};
use crate::solve::{solve, LinearSolver, SolveInfo, SolverParams};
use crate::tensor::{Permeability, TensorError};
use crate::textio::write_atomic;
use crate::vtu::{write_vtu, CellField};
use nalgebra::Matrix3;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use toml::Spanned;

/// The scene that `seepage run` solves when given no file: a 3D anisotropic box.
pub const DEFAULT_SCENE: &str = include_str!("../../scenes/default.toml");

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    pub mesh: MeshSpec,
    #[serde(default)]
    pub fluid: FluidSpec,
    pub permeability: PermeabilitySpec,
    #[serde(default)]
    pub boundary: Vec<BoundarySpec>,
    #[serde(default)]
    pub source: Vec<SourceSpec>,
    #[serde(default)]
    pub medium: MediumSpec,
    #[serde(default)]
    pub solver: SolverSpec,
    #[serde(default)]
    pub output: OutputSpec,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeshSpec {
    /// "box", "polygon" or "gmsh".
    pub generator: Spanned<String>,
    pub cells: Option<Vec<usize>>,
    pub lower: Option<Vec<f64>>,
    pub upper: Option<Vec<f64>>,
    /// "hex"/"quad" (boxes) or "tet"/"tri" (simplices), for "box".
    pub cell_kind: Option<Spanned<String>>,
    /// "none", "random", "smooth" or "kershaw", for "box".
    pub distortion: Option<Spanned<String>>,
    pub polygon: Option<Vec<[f64; 2]>>,
    pub max_area: Option<f64>,
    pub file: Option<Spanned<String>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FluidSpec {
    #[serde(default = "one")]
    pub viscosity: f64,
    #[serde(default)]
    pub density: f64,
    #[serde(default)]
    pub gravity: Option<Vec<f64>>,
}
fn one() -> f64 {
    1.0
}
impl Default for FluidSpec {
    fn default() -> Self {
        FluidSpec {
            viscosity: 1.0,
            density: 0.0,
            gravity: None,
        }
    }
}

/// One tensor, given in exactly one of the forms.
#[derive(Debug, Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub struct TensorSpec {
    pub isotropic: Option<f64>,
    pub diagonal: Option<Vec<f64>>,
    /// Row-major d x d entries.
    pub full: Option<Vec<f64>>,
    /// Principal values; with `angle_deg` (2D) or `angles_deg` = [z, y, x] (3D,
    /// axes = columns of Rz Ry Rx).
    pub principal: Option<Vec<f64>>,
    pub angle_deg: Option<f64>,
    pub angles_deg: Option<[f64; 3]>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RegionTensor {
    /// Region name (Gmsh physical name) or number.
    pub region: Spanned<String>,
    #[serde(flatten)]
    pub tensor: TensorSpec,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PermeabilitySpec {
    /// Tensor for every cell not covered by `regions` or `file`.
    pub default: Option<TensorSpec>,
    #[serde(default)]
    pub regions: Vec<RegionTensor>,
    /// CSV with a header: cell, kxx, kyy, kxy (2D) or cell, kxx, kyy, kzz, kxy, kxz, kyz (3D).
    pub file: Option<Spanned<String>>,
    /// Tensors from a particle packing through the pore-network model; applied
    /// after `default` and before `regions` and `file`.
    pub pnm: Option<PnmSpec>,
}

/// `[permeability.pnm]`: the pore-network tensor builder on the Darcy mesh.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PnmSpec {
    /// Particle file (x y z r, or x y r in 2D), relative to the scene.
    pub particles: Spanned<String>,
    /// Extra radius-0 network points (wall contacts), D coordinates a line.
    pub extra_points: Option<Spanned<String>>,
    pub sphericity_min: Option<f64>,
    pub network_radius_min: Option<f64>,
    /// "overlap" (default; needs an undistorted box mesh of hexes or quads) or "centroid".
    pub porosity: Option<crate::pnm::PorosityMethod>,
    /// "global" (default) or "cell".
    pub mean_radius: Option<crate::pnm::MeanRadius>,
    pub bacon_n: Option<f64>,
    pub bacon_beta_deg: Option<f64>,
    /// "eq22" (default, the paper) or "network": the tensor's shape [N12].
    pub model: Option<crate::pnm::TensorModel>,
    /// "kozeny-carman" (default, the paper) or "network": its magnitude.
    pub magnitude: Option<crate::pnm::Magnitude>,
    /// Boundary layer of the network-flow solves (default one mean diameter).
    pub flow_margin: Option<f64>,
    /// The faces of the mesh's bounding box are walls of the specimen.
    pub box_walls: Option<bool>,
    /// Plane walls `[px, py, pz, nx, ny, nz]` (2D `[px, py, nx, ny]`), normal into the fluid.
    pub wall_planes: Option<Vec<Vec<f64>>>,
    /// Cylinder walls `[px, py, pz, ax, ay, az, r]` (2D circles `[cx, cy, r]`), fluid inside.
    pub wall_cylinders: Option<Vec<Vec<f64>>>,
    /// Contact gap relative to the particle radius (default 0.05).
    pub wall_contact_gap: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoundarySpec {
    pub tag: Spanned<String>,
    /// Pressure [Pa].
    pub pressure: Option<f64>,
    /// Outward flux density [m/s] (negative: inflow).
    pub flux: Option<f64>,
    /// Hydraulic head h [m]: p(x) = rho (|g| h + g . x), i.e. rho |g| (h - z)
    /// for gravity along -z [E1]. Needs fluid.density and fluid.gravity.
    pub head: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SourceSpec {
    /// Region name or number; all cells if absent.
    pub region: Option<Spanned<String>>,
    /// Volumetric source density [1/s].
    pub rate: f64,
}

#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct MediumSpec {
    /// Porosity for the interstitial velocity output.
    pub porosity: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolverSpec {
    #[serde(default = "default_method")]
    pub method: Method,
    /// "auto" (default), "hybrid-cholesky", "hybrid-amg-cg" or "sparse-lu".
    #[serde(default = "default_solver")]
    pub solver: LinearSolver,
    #[serde(default = "default_tol")]
    pub max_relative_residual: f64,
}
fn default_method() -> Method {
    Method::Mvem
}
fn default_solver() -> LinearSolver {
    LinearSolver::Auto
}
fn default_tol() -> f64 {
    1e-9
}
impl Default for SolverSpec {
    fn default() -> Self {
        SolverSpec {
            method: default_method(),
            solver: default_solver(),
            max_relative_residual: default_tol(),
        }
    }
}

/// What a run wrote and measured (the JSON summary).
#[derive(Debug, serde::Serialize)]
pub struct RunSummary {
    pub scene: String,
    pub dim: usize,
    pub cells: usize,
    pub faces: usize,
    pub method: Method,
    pub solve: SolveInfo,
    pub pressure_min: f64,
    pub pressure_max: f64,
    pub velocity_max: f64,
    /// Net outward flux [m^3/s] through each boundary tag.
    pub boundary_outflow: BTreeMap<String, f64>,
    pub vtu: String,
    /// The pore-network report when the tensors came from `[permeability.pnm]`.
    pub pnm: Option<crate::pnm::PnmReport>,
}

/// A scene parsed with its source text (for line numbers) and directory (for relative paths).
pub struct LoadedScene {
    pub scene: Scene,
    pub name: String,
    text: String,
    base: PathBuf,
    /// PNM tensors and porosities, computed once per scene.
    pnm_cache: std::cell::OnceCell<(Vec<Permeability>, Vec<f64>, crate::pnm::PnmReport)>,
}

fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].matches('\n').count() + 1
}

impl LoadedScene {
    pub fn from_file(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
        Self::from_str(&text, &path.display().to_string(), base)
    }
    pub fn from_str(text: &str, name: &str, base: PathBuf) -> Result<Self> {
        let scene: Scene = toml::from_str(text).map_err(|e| Error::Scene {
            file: name.into(),
            message: e.to_string(),
        })?;
        Ok(LoadedScene {
            scene,
            name: name.into(),
            text: text.into(),
            base,
            pnm_cache: std::cell::OnceCell::new(),
        })
    }
    fn err<T>(
        &self,
        span: std::ops::Range<usize>,
        key: &str,
        msg: impl std::fmt::Display,
    ) -> Result<T> {
        Err(Error::Scene {
            file: self.name.clone(),
            message: format!("line {}: {key}: {msg}", line_of(&self.text, span.start)),
        })
    }
    fn plain_err<T>(&self, key: &str, msg: impl std::fmt::Display) -> Result<T> {
        Err(Error::Scene {
            file: self.name.clone(),
            message: format!("{key}: {msg}"),
        })
    }

    /// Builds the mesh the scene describes.
    pub fn build_mesh(&self) -> Result<Mesh> {
        let m = &self.scene.mesh;
        match m.generator.get_ref().as_str() {
            "box" => {
                let cells = match &m.cells {
                    Some(c) => c.clone(),
                    None => {
                        return self.plain_err("mesh.cells", "required for generator = \"box\"")
                    }
                };
                let dim = cells.len();
                let lower = m.lower.clone().unwrap_or(vec![0.0; dim]);
                let upper = m.upper.clone().unwrap_or(vec![1.0; dim]);
                if lower.len() != dim || upper.len() != dim {
                    return self.plain_err(
                        "mesh.lower/mesh.upper",
                        format!("need {dim} values like mesh.cells"),
                    );
                }
                let filling = match m
                    .cell_kind
                    .as_ref()
                    .map(|s| (s.get_ref().as_str(), s.span()))
                {
                    None => Filling::Boxes,
                    Some(("hex" | "quad", _)) => Filling::Boxes,
                    Some(("tet" | "tri", _)) => Filling::Simplices,
                    Some((other, span)) => {
                        return self.err(
                            span,
                            "mesh.cell_kind",
                            format!("'{other}' is not hex, quad, tet or tri"),
                        )
                    }
                };
                let distortion = match m
                    .distortion
                    .as_ref()
                    .map(|s| (s.get_ref().as_str(), s.span()))
                {
                    None | Some(("none", _)) => Distortion::None,
                    Some(("random", _)) => Distortion::Random {
                        alpha: 0.2,
                        seed: 1,
                    },
                    Some(("smooth", _)) => Distortion::Smooth { a: 0.1 },
                    Some(("kershaw", _)) => Distortion::Kershaw,
                    Some((other, span)) => {
                        return self.err(
                            span,
                            "mesh.distortion",
                            format!("'{other}' is not none, random, smooth or kershaw"),
                        )
                    }
                };
                generate::structured(&cells, &lower, &upper, filling, distortion)
            }
            "polygon" => {
                let (Some(poly), Some(a)) = (&m.polygon, m.max_area) else {
                    return self
                        .plain_err("mesh", "generator = \"polygon\" needs polygon and max_area");
                };
                generate::unstructured_polygon(poly, a)
            }
            "gmsh" => match &m.file {
                Some(f) => gmsh::read(self.base.join(f.get_ref())),
                None => self.plain_err("mesh.file", "required for generator = \"gmsh\""),
            },
            other => self.err(
                m.generator.span(),
                "mesh.generator",
                format!("'{other}' is not box, polygon or gmsh"),
            ),
        }
    }

    fn tensor(&self, dim: usize, t: &TensorSpec, key: &str) -> Result<Permeability> {
        let forms = [
            t.isotropic.is_some(),
            t.diagonal.is_some(),
            t.full.is_some(),
            t.principal.is_some(),
        ];
        if forms.iter().filter(|&&b| b).count() != 1 {
            return self.plain_err(
                key,
                "give exactly one of isotropic, diagonal, full, principal",
            );
        }
        let r: std::result::Result<Permeability, TensorError> = if let Some(k) = t.isotropic {
            Permeability::isotropic(dim, k)
        } else if let Some(d) = &t.diagonal {
            if d.len() != dim {
                return self.plain_err(key, format!("diagonal needs {dim} values"));
            }
            Permeability::diagonal(d)
        } else if let Some(f) = &t.full {
            if f.len() != dim * dim {
                return self.plain_err(key, format!("full needs {} values (row-major)", dim * dim));
            }
            Permeability::from_row_major(dim, f)
        } else {
            let p = t.principal.as_ref().expect("checked above");
            if p.len() != dim {
                return self.plain_err(key, format!("principal needs {dim} values"));
            }
            if dim == 2 {
                Permeability::principal_2d(p[0], p[1], t.angle_deg.unwrap_or(0.0).to_radians())
            } else {
                Permeability::principal_3d_angles(
                    [p[0], p[1], p[2]],
                    t.angles_deg.unwrap_or([0.0; 3]),
                )
            }
        };
        r.or_else(|e| self.plain_err(key, e))
    }

    fn region_cells(&self, mesh: &Mesh, region: &Spanned<String>, key: &str) -> Result<Vec<usize>> {
        let Some(id) = mesh.region_by_name(region.get_ref()) else {
            return self.err(
                region.span(),
                key,
                format!("no region '{}' in the mesh", region.get_ref()),
            );
        };
        let cells: Vec<usize> = (0..mesh.n_cells())
            .filter(|&c| mesh.cell_region(c) == id)
            .collect();
        if cells.is_empty() {
            return self.err(
                region.span(),
                key,
                format!("region '{}' has no cells", region.get_ref()),
            );
        }
        Ok(cells)
    }

    /// Per-cell permeability: file, then regions, then default; every cell must be covered.
    pub fn permeability_field(&self, mesh: &Mesh) -> Result<Vec<Permeability>> {
        let dim = mesh.dim();
        let spec = &self.scene.permeability;
        let mut k: Vec<Option<Permeability>> = vec![None; mesh.n_cells()];
        if let Some(t) = &spec.default {
            let kd = self.tensor(dim, t, "permeability.default")?;
            k.iter_mut().for_each(|x| *x = Some(kd));
        }
        if let Some((kp, _, _)) = self.pnm(mesh)? {
            for (c, t) in kp.iter().enumerate() {
                k[c] = Some(*t);
            }
        }
        for (i, r) in spec.regions.iter().enumerate() {
            let key = format!("permeability.regions[{i}]");
            let kr = self.tensor(dim, &r.tensor, &key)?;
            for c in self.region_cells(mesh, &r.region, &key)? {
                k[c] = Some(kr);
            }
        }
        if let Some(f) = &spec.file {
            let path = self.base.join(f.get_ref());
            for (c, t) in read_tensor_csv(&path, dim, mesh.n_cells())? {
                k[c] = Some(t);
            }
        }
        k.into_iter()
            .enumerate()
            .map(|(c, t)| {
                t.ok_or(()).or_else(|_| {
                    self.plain_err(
                        "permeability",
                        format!("cell {c} has no tensor (add permeability.default)"),
                    )
                })
            })
            .collect()
    }

    /// The PNM tensors and porosities of `[permeability.pnm]`, if given.
    /// An undistorted box mesh of hexes or quads is used as a Cartesian grid
    /// (exact overlap porosity); any other mesh through point location.
    #[allow(clippy::type_complexity)]
    pub fn pnm(
        &self,
        mesh: &Mesh,
    ) -> Result<Option<&(Vec<Permeability>, Vec<f64>, crate::pnm::PnmReport)>> {
        let Some(spec) = &self.scene.permeability.pnm else {
            return Ok(None);
        };
        if let Some(v) = self.pnm_cache.get() {
            return Ok(Some(v));
        }
        use crate::pnm::{FluidCells, PnmParams};
        let key = "permeability.pnm";
        let mut params = PnmParams::default();
        if let Some(v) = spec.sphericity_min {
            params.network.sphericity_min = v;
        }
        if let Some(v) = spec.bacon_n {
            params.network.bacon.n = v;
        }
        if let Some(v) = spec.bacon_beta_deg {
            params.network.bacon.beta = v.to_radians();
        }
        params.network_radius_min = spec.network_radius_min;
        if let Some(v) = spec.porosity {
            params.porosity = v;
        }
        if let Some(v) = spec.mean_radius {
            params.mean_radius = v;
        }
        if let Some(v) = spec.model {
            params.model = v;
        }
        if let Some(v) = spec.magnitude {
            params.magnitude = v;
        }
        if let Some(v) = spec.wall_contact_gap {
            params.wall_contact_gap = v;
        }
        params.flow_margin = spec.flow_margin;
        let m = &self.scene.mesh;
        let is_grid = m.generator.get_ref() == "box"
            && m.cell_kind
                .as_ref()
                .is_none_or(|k| matches!(k.get_ref().as_str(), "hex" | "quad"))
            && m.distortion.as_ref().is_none_or(|d| d.get_ref() == "none");
        let dim = mesh.dim();
        let fluid = if is_grid {
            let cells = m.cells.clone().unwrap_or_default();
            let (lo, hi) = mesh.bounding_box();
            let mut n = [1usize; 3];
            n[..dim].copy_from_slice(&cells[..dim]);
            let mut l = [0.0; 3];
            let mut h = [0.0; 3];
            for k in 0..dim {
                l[k] = lo[k];
                h[k] = hi[k];
            }
            FluidCells::Grid { lo: l, hi: h, n }
        } else {
            FluidCells::Mesh(mesh)
        };
        let inputs = PnmInputs {
            particles: self.base.join(spec.particles.get_ref()),
            extra_points: spec
                .extra_points
                .as_ref()
                .map(|p| self.base.join(p.get_ref())),
            box_walls: spec.box_walls.unwrap_or(false),
            wall_planes: spec.wall_planes.clone().unwrap_or_default(),
            wall_cylinders: spec.wall_cylinders.clone().unwrap_or_default(),
        };
        let wrap = |e: Error| -> Error {
            Error::Scene {
                file: self.name.clone(),
                message: format!(
                    "line {}: {key}: {e}",
                    line_of(&self.text, spec.particles.span().start)
                ),
            }
        };
        let built = if dim == 3 {
            build_from_files::<3>(&inputs, &fluid, &params)
                .and_then(|r| Ok((r.permeabilities()?, r.porosities(), r.report)))
        } else {
            build_from_files::<2>(&inputs, &fluid, &params)
                .and_then(|r| Ok((r.permeabilities()?, r.porosities(), r.report)))
        };
        // Bad tensors name their cell as they are; other errors get the key and line.
        let (k, phi, report) = built.map_err(|e| match e {
            e @ Error::Permeability { .. } => e,
            e => wrap(e),
        })?;
        let _ = self.pnm_cache.set((k, phi, report));
        Ok(self.pnm_cache.get())
    }

    /// Builds the problem on `mesh`.
    pub fn problem<'m>(&self, mesh: &'m Mesh) -> Result<Problem<'m>> {
        let s = &self.scene;
        let mut g = [0.0; 3];
        if let Some(v) = &s.fluid.gravity {
            if v.len() != mesh.dim() {
                return self.plain_err("fluid.gravity", format!("needs {} components", mesh.dim()));
            }
            g[..v.len()].copy_from_slice(v);
        }
        let fluid = Fluid {
            viscosity: s.fluid.viscosity,
            density: s.fluid.density,
            gravity: g,
        };
        let mut pb = Problem::new(mesh, self.permeability_field(mesh)?, fluid)
            .or_else(|e| self.plain_err("fluid", e))?;
        for (i, b) in s.boundary.iter().enumerate() {
            let key = format!("boundary[{i}]");
            if mesh.faces_with_tag(b.tag.get_ref()).is_empty() {
                return self.err(
                    b.tag.span(),
                    &format!("{key}.tag"),
                    format!(
                        "no boundary faces tagged '{}' (tags: {:?})",
                        b.tag.get_ref(),
                        mesh.tag_names()
                    ),
                );
            }
            let rho = pb.fluid.density;
            let g = crate::tensor::Vec3::from(pb.fluid.gravity);
            let r = match (b.pressure, b.flux, b.head) {
                (Some(p), None, None) => pb.set_pressure(b.tag.get_ref(), |_| p),
                (None, Some(q), None) => pb.set_flux(b.tag.get_ref(), q),
                (None, None, Some(h)) => {
                    if !(rho > 0.0 && g.norm() > 0.0) {
                        return self.err(
                            b.tag.span(),
                            &key,
                            "a head needs fluid.density > 0 and fluid.gravity",
                        );
                    }
                    pb.set_pressure(b.tag.get_ref(), |x| rho * (g.norm() * h + g.dot(x)))
                }
                _ => {
                    return self.err(
                        b.tag.span(),
                        &key,
                        "give exactly one of pressure, flux, head",
                    )
                }
            };
            r.or_else(|e| self.err(b.tag.span(), &key, e))?;
        }
        for (i, src) in s.source.iter().enumerate() {
            let key = format!("source[{i}]");
            if !src.rate.is_finite() {
                return self.plain_err(&key, "rate is not finite");
            }
            let cells = match &src.region {
                Some(r) => self.region_cells(mesh, r, &key)?,
                None => (0..mesh.n_cells()).collect(),
            };
            for c in cells {
                pb.cell_source[c] += src.rate * mesh.cell_volume(c);
            }
        }
        Ok(pb)
    }

    /// Solves the scene, writes `<dir>/<name>.vtu` and `<dir>/<name>.json`.
    pub fn run(&self, out_dir: Option<&Path>) -> Result<RunSummary> {
        let mesh = self.build_mesh()?;
        let pb = self.problem(&mesh)?;
        let params = SolverParams {
            solver: self.scene.solver.solver,
            max_relative_residual: self.scene.solver.max_relative_residual,
            ..Default::default()
        };
        let sol = solve(&pb, self.scene.solver.method, &params)?;
        let vel = cell_velocities(&mesh, &sol.flux);
        let dir = self.scene.output.directory(out_dir)?;
        let stem = self.scene.output.stem(&dir, "solution");
        let mut fields = vec![
            CellField::scalar("pressure", sol.pressure.clone()),
            CellField::vector("velocity", &vel),
            CellField::tensor("permeability", &pb.permeability),
        ];
        if let Some((_, phi, _)) = self.pnm(&mesh)? {
            // The pore-network porosity per cell, unless medium.porosity overrides it.
            let phi = match self.scene.medium.porosity {
                Some(p) => vec![p; mesh.n_cells()],
                None => phi.clone(),
            };
            let iv = interstitial_velocities(&vel, &phi)
                .or_else(|e| self.plain_err("medium.porosity", e))?;
            fields.push(CellField::scalar("porosity", phi));
            fields.push(CellField::vector("interstitial_velocity", &iv));
        } else if let Some(phi) = self.scene.medium.porosity {
            let iv = interstitial_velocities(&vel, &vec![phi; mesh.n_cells()])
                .or_else(|e| self.plain_err("medium.porosity", e))?;
            fields.push(CellField::vector("interstitial_velocity", &iv));
        }
        let vtu = stem.with_extension("vtu");
        write_vtu(&vtu, &mesh, &fields)?;
        let mut outflow = BTreeMap::new();
        for f in mesh.boundary_faces() {
            let tag = mesh.face_tag(f).unwrap_or("untagged").to_string();
            *outflow.entry(tag).or_insert(0.0) += sol.flux[f];
        }
        let summary = RunSummary {
            scene: self.name.clone(),
            dim: mesh.dim(),
            cells: mesh.n_cells(),
            faces: mesh.n_faces(),
            method: self.scene.solver.method,
            pressure_min: sol.pressure.iter().copied().fold(f64::INFINITY, f64::min),
            pressure_max: sol
                .pressure
                .iter()
                .copied()
                .fold(f64::NEG_INFINITY, f64::max),
            velocity_max: vel.iter().map(|u| u.norm()).fold(0.0, f64::max),
            boundary_outflow: outflow,
            vtu: vtu.display().to_string(),
            solve: sol.info,
            pnm: self.pnm(&mesh)?.map(|(_, _, r)| r.clone()),
        };
        let json =
            serde_json::to_string_pretty(&summary).map_err(|e| Error::problem(e.to_string()))?;
        write_atomic(stem.with_extension("json"), json.as_bytes())?;
        Ok(summary)
    }
}

/// Reads per-cell tensors from CSV (header line, then one cell per line).
pub fn read_tensor_csv(
    path: &Path,
    dim: usize,
    n_cells: usize,
) -> Result<Vec<(usize, Permeability)>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let file = path.display().to_string();
    let ncol = if dim == 2 { 4 } else { 7 };
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate().skip(1) {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let perr = |m: String| Error::Parse {
            file: file.clone(),
            line: Some(i + 1),
            message: m,
        };
        let v: Vec<f64> = line
            .split(',')
            .map(|s| s.trim().parse::<f64>())
            .collect::<std::result::Result<_, _>>()
            .map_err(|e| perr(format!("not a number: {e}")))?;
        if v.len() != ncol {
            return Err(perr(format!("expected {ncol} columns, found {}", v.len())));
        }
        let c = v[0] as usize;
        if v[0] < 0.0 || v[0].fract() != 0.0 || c >= n_cells {
            return Err(perr(format!("cell id {} is not in 0..{n_cells}", v[0])));
        }
        let m = if dim == 2 {
            Matrix3::new(v[1], v[3], 0.0, v[3], v[2], 0.0, 0.0, 0.0, 0.0)
        } else {
            Matrix3::new(v[1], v[4], v[5], v[4], v[2], v[6], v[5], v[6], v[3])
        };
        let k = Permeability::new(dim, m).map_err(|e| Error::Permeability {
            cell: c,
            reason: format!("{e} ({file}:{})", i + 1),
        })?;
        out.push((c, k));
    }
    Ok(out)
}
