//! Scene files (TOML): mesh, permeability, fluid, boundary conditions, sources,
//! method and outputs. Unknown keys are rejected; errors name the key and the
//! line. See README.md and `scenes/` for examples.

use super::memory;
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

/// Viscosity of water at 20 C [Pa s]: what a scene without
/// `fluid.viscosity` uses (the run's JSON says so in `viscosity_source`).
pub const WATER_VISCOSITY: f64 = 1.0e-3;

/// A Darcy scene: the tables of the TOML file (README.md lists the keys).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// `[mesh]`.
    pub mesh: MeshSpec,
    /// `[fluid]`; without it, water (`WATER_VISCOSITY`), no gravity.
    #[serde(default)]
    pub fluid: FluidSpec,
    /// `[permeability]`.
    pub permeability: PermeabilitySpec,
    /// `[[boundary]]`, one per tag; faces without a condition are no-flow.
    #[serde(default)]
    pub boundary: Vec<BoundarySpec>,
    /// `[[source]]`.
    #[serde(default)]
    pub source: Vec<SourceSpec>,
    /// `[medium]`.
    #[serde(default)]
    pub medium: MediumSpec,
    /// `[solver]`.
    #[serde(default)]
    pub solver: SolverSpec,
    /// `[output]`.
    #[serde(default)]
    pub output: OutputSpec,
}

/// `[mesh]`: how the mesh is made.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeshSpec {
    /// "box", "polygon" or "gmsh".
    pub generator: Spanned<String>,
    /// Cells per axis of a box (2 or 3 positive counts: the dimension).
    pub cells: Option<Spanned<Vec<usize>>>,
    /// Lower corner of a box (default the origin).
    pub lower: Option<Spanned<Vec<f64>>>,
    /// Upper corner of a box (default all ones).
    pub upper: Option<Spanned<Vec<f64>>>,
    /// "hex"/"quad" (boxes) or "tet"/"tri" (simplices), for "box".
    pub cell_kind: Option<Spanned<String>>,
    /// "none", "random", "smooth" or "kershaw", for "box".
    pub distortion: Option<Spanned<String>>,
    /// Polygon vertices, for "polygon".
    pub polygon: Option<Vec<[f64; 2]>>,
    /// Largest triangle area, for "polygon".
    pub max_area: Option<Spanned<f64>>,
    /// MSH 4.1 file relative to the scene, for "gmsh".
    pub file: Option<Spanned<String>>,
    /// For "cylinder" (tetrahedra, tags bottom / top / side; see
    /// `generate::cylinder`): radius, height, rings of the cross-section,
    /// layers along z, and the (x, y) of the axis (default the origin).
    pub radius: Option<Spanned<f64>>,
    pub height: Option<Spanned<f64>>,
    pub rings: Option<Spanned<usize>>,
    pub layers: Option<Spanned<usize>>,
    pub axis: Option<[f64; 2]>,
}

/// `[fluid]`.
#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct FluidSpec {
    /// Dynamic viscosity [Pa s]; default `WATER_VISCOSITY`.
    pub viscosity: Option<Spanned<f64>>,
    /// Density [kg/m^3] (for gravity and heads); default 0.
    pub density: Option<Spanned<f64>>,
    /// Gravity vector [m/s^2], one component per dimension; default none.
    pub gravity: Option<Spanned<Vec<f64>>>,
}

/// One tensor, given in exactly one of the forms; in `[[permeability.regions]]`
/// with the region it applies to.
#[derive(Debug, Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub struct TensorSpec {
    /// Region name (Gmsh physical name) or number: in `[[permeability.regions]]`
    /// only, where it is required.
    pub region: Option<Spanned<String>>,
    /// k I.
    pub isotropic: Option<Spanned<f64>>,
    /// The diagonal entries.
    pub diagonal: Option<Spanned<Vec<f64>>>,
    /// Row-major d x d entries.
    pub full: Option<Spanned<Vec<f64>>>,
    /// Principal values; with `angle_deg` (2D) or `angles_deg` = [z, y, x] (3D,
    /// axes = columns of Rz Ry Rx).
    pub principal: Option<Spanned<Vec<f64>>>,
    /// 2D: angle of the first principal axis \[degrees].
    pub angle_deg: Option<Spanned<f64>>,
    /// 3D: the angles of Rz Ry Rx \[degrees].
    pub angles_deg: Option<Spanned<[f64; 3]>>,
}

/// `[permeability]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PermeabilitySpec {
    /// Tensor for every cell not covered by `regions` or `file`.
    pub default: Option<TensorSpec>,
    /// Per-region tensors, each with its `region`.
    #[serde(default)]
    pub regions: Vec<TensorSpec>,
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
    /// "eq22" (default, the paper) or "network": the tensor's shape \[N12].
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

/// `[[boundary]]`: one condition on the faces of one tag.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoundarySpec {
    /// Boundary tag (box sides xmin ... zmax, or a Gmsh physical name); each
    /// tag at most once.
    pub tag: Spanned<String>,
    /// Pressure \[Pa].
    pub pressure: Option<f64>,
    /// Outward flux density [m/s] (negative: inflow).
    pub flux: Option<f64>,
    /// Hydraulic head h \[m]: p(x) = rho (|g| h + g . x), i.e. rho |g| (h - z)
    /// for gravity along -z \[E1]. Needs fluid.density and fluid.gravity.
    pub head: Option<f64>,
    /// `[[lower], [upper]]`: only the faces of the tag whose centroid lies
    /// in this box get the condition (e.g. an outlet hole); the others stay
    /// no-flow.
    pub within: Option<Spanned<Vec<Vec<f64>>>>,
}

/// `[[source]]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SourceSpec {
    /// Region name or number; all cells if absent.
    pub region: Option<Spanned<String>>,
    /// Volumetric source density [1/s].
    pub rate: Spanned<f64>,
}

/// `[medium]`.
#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct MediumSpec {
    /// Porosity in (0, 1] for the interstitial velocity output.
    pub porosity: Option<Spanned<f64>>,
}

/// `[solver]`.
#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct SolverSpec {
    /// "rt0", "mvem" (default) or "tpfa".
    pub method: Option<Method>,
    /// "auto" (default), "hybrid-cholesky", "amg-cg" or "sparse-lu".
    pub solver: Option<LinearSolver>,
    /// Relative residual above which the solve is refused, in (0, 1);
    /// default `SolverParams::default()`'s 1e-9.
    pub max_relative_residual: Option<Spanned<f64>>,
}

impl SolverSpec {
    /// The discretization (default MVEM).
    pub fn method(&self) -> Method {
        self.method.unwrap_or(Method::Mvem)
    }
}

/// What a run wrote and measured (the JSON summary).
#[derive(Debug, serde::Serialize)]
pub struct RunSummary {
    /// The scene file's name.
    pub scene: String,
    /// Mesh dimension, cells and faces.
    pub dim: usize,
    /// Number of cells.
    pub cells: usize,
    /// Number of faces.
    pub faces: usize,
    /// The discretization.
    pub method: Method,
    /// The fluid the problem was solved with.
    pub fluid: Fluid,
    /// Where the viscosity came from: "fluid.viscosity", or the default
    /// (water, `WATER_VISCOSITY`) when the scene does not give it.
    pub viscosity_source: String,
    /// The solver's report (residual, balance, warnings, times).
    pub solve: SolveInfo,
    /// Warnings for people: what `solve.warnings` counts, in words.
    pub warnings: Vec<String>,
    /// Smallest and largest cell pressure \[Pa].
    pub pressure_min: f64,
    /// Largest cell pressure \[Pa].
    pub pressure_max: f64,
    /// Largest cell velocity magnitude [m/s].
    pub velocity_max: f64,
    /// Net outward flux [m^3/s] through each boundary tag.
    pub boundary_outflow: BTreeMap<String, f64>,
    /// The VTU file written.
    pub vtu: String,
    /// The faces' VTU with their fluxes, when `output.face_fluxes` asked for it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub faces_vtu: Option<String>,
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
    /// A scene parsed elsewhere from `text` (a coupled scene's Darcy tables):
    /// the spans of `scene` point into `text`, so errors keep their lines.
    pub(crate) fn from_parts(scene: Scene, text: &str, name: &str, base: PathBuf) -> Self {
        LoadedScene {
            scene,
            name: name.into(),
            text: text.into(),
            base,
            pnm_cache: std::cell::OnceCell::new(),
        }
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

    /// The cell counts, lower and upper corners of a box mesh, checked: 2 or
    /// 3 positive counts, as many finite bounds, each upper above its lower.
    /// Errors name the key and its line.
    pub fn box_extents(&self) -> Result<(Vec<usize>, Vec<f64>, Vec<f64>)> {
        let m = &self.scene.mesh;
        let Some(cells) = &m.cells else {
            return self.plain_err("mesh.cells", "required for generator = \"box\"");
        };
        let (counts, span) = (cells.get_ref(), cells.span());
        let dim = counts.len();
        if !(dim == 2 || dim == 3) {
            return self.err(
                span,
                "mesh.cells",
                format!("needs 2 or 3 counts (the dimension), got {dim}"),
            );
        }
        if let Some(k) = counts.iter().position(|&n| n == 0) {
            return self.err(
                span,
                "mesh.cells",
                format!("counts must be positive, got {counts:?} (axis {k})"),
            );
        }
        let corner = |c: &Option<Spanned<Vec<f64>>>, key: &str, default: f64| -> Result<Vec<f64>> {
            let Some(c) = c else {
                return Ok(vec![default; dim]);
            };
            let v = c.get_ref();
            if v.len() != dim {
                return self.err(
                    c.span(),
                    key,
                    format!("needs {dim} values like mesh.cells, got {}", v.len()),
                );
            }
            if let Some(k) = v.iter().position(|x| !x.is_finite()) {
                return self.err(c.span(), key, format!("value {k} ({}) is not finite", v[k]));
            }
            Ok(v.clone())
        };
        let lower = corner(&m.lower, "mesh.lower", 0.0)?;
        let upper = corner(&m.upper, "mesh.upper", 1.0)?;
        if let Some(k) = (0..dim).find(|&k| !(upper[k] > lower[k])) {
            let (key, span) = match (&m.upper, &m.lower) {
                (Some(u), _) => ("mesh.upper", u.span()),
                (None, Some(l)) => ("mesh.lower", l.span()),
                (None, None) => ("mesh.cells", span),
            };
            return self.err(
                span,
                key,
                format!(
                    "upper[{k}] = {} is not above lower[{k}] = {}: the box is empty",
                    upper[k], lower[k]
                ),
            );
        }
        Ok((counts.clone(), lower, upper))
    }

    /// Builds the mesh the scene describes.
    pub fn build_mesh(&self) -> Result<Mesh> {
        let m = &self.scene.mesh;
        match m.generator.get_ref().as_str() {
            "box" => {
                let (cells, lower, upper) = self.box_extents()?;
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
                // Refused before anything is allocated if it cannot fit.
                let (n, shape) = memory::box_cells(&cells, matches!(filling, Filling::Simplices));
                memory::check(&memory::darcy(n, shape, self.solver_params()?.solver))?;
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
                let (Some(poly), Some(a)) = (&m.polygon, &m.max_area) else {
                    return self
                        .plain_err("mesh", "generator = \"polygon\" needs polygon and max_area");
                };
                if !(*a.get_ref() > 0.0 && a.get_ref().is_finite()) {
                    return self.err(
                        a.span(),
                        "mesh.max_area",
                        format!("must be a positive number, got {}", a.get_ref()),
                    );
                }
                // At least area / max_area triangles, refused before meshing
                // if they cannot fit.
                let area = 0.5
                    * (0..poly.len())
                        .map(|i| {
                            let (p, q) = (poly[i], poly[(i + 1) % poly.len()]);
                            p[0] * q[1] - q[0] * p[1]
                        })
                        .sum::<f64>()
                        .abs();
                let triangles = area / *a.get_ref();
                let solver = self.solver_params()?.solver;
                memory::check(&memory::darcy(triangles, memory::Shape::Triangle, solver))?;
                generate::unstructured_polygon(poly, *a.get_ref())
            }
            "cylinder" => {
                let (Some(r), Some(h), Some(rings), Some(layers)) =
                    (&m.radius, &m.height, &m.rings, &m.layers)
                else {
                    return self.plain_err(
                        "mesh",
                        "generator = \"cylinder\" needs radius, height, rings and layers",
                    );
                };
                // 18 rings^2 layers tetrahedra, refused before meshing if
                // they cannot fit.
                let tets = 18.0 * (*rings.get_ref() as f64).powi(2) * *layers.get_ref() as f64;
                let solver = self.solver_params()?.solver;
                memory::check(&memory::darcy(tets, memory::Shape::Tet, solver))?;
                generate::cylinder(
                    m.axis.unwrap_or([0.0, 0.0]),
                    *r.get_ref(),
                    *h.get_ref(),
                    *rings.get_ref(),
                    *layers.get_ref(),
                )
                .or_else(|e| self.err(m.generator.span(), "mesh", e))
            }
            "gmsh" => match &m.file {
                Some(f) => gmsh::read(self.base.join(f.get_ref())),
                None => self.plain_err("mesh.file", "required for generator = \"gmsh\""),
            },
            other => self.err(
                m.generator.span(),
                "mesh.generator",
                format!("'{other}' is not box, polygon, cylinder or gmsh"),
            ),
        }
    }

    fn tensor(&self, dim: usize, t: &TensorSpec, key: &str) -> Result<Permeability> {
        // The span of the form given (for the line of a bad value).
        let forms = [
            t.isotropic.as_ref().map(|v| v.span()),
            t.diagonal.as_ref().map(|v| v.span()),
            t.full.as_ref().map(|v| v.span()),
            t.principal.as_ref().map(|v| v.span()),
        ];
        let given: Vec<_> = forms.iter().flatten().cloned().collect();
        if given.len() != 1 {
            let msg = "give exactly one of isotropic, diagonal, full, principal";
            return match given.first() {
                Some(span) => self.err(span.clone(), key, msg),
                None => match &t.region {
                    Some(r) => self.err(r.span(), key, msg),
                    None => self.plain_err(key, msg),
                },
            };
        }
        let span = given[0].clone();
        let count = |v: &Vec<f64>, form: &str, n: usize| -> Result<()> {
            if v.len() != n {
                return self.err(
                    span.clone(),
                    key,
                    format!("{form} needs {n} values, got {}", v.len()),
                );
            }
            Ok(())
        };
        let r: std::result::Result<Permeability, TensorError> = if let Some(k) = &t.isotropic {
            Permeability::isotropic(dim, *k.get_ref())
        } else if let Some(d) = &t.diagonal {
            count(d.get_ref(), "diagonal", dim)?;
            Permeability::diagonal(d.get_ref())
        } else if let Some(f) = &t.full {
            count(f.get_ref(), "full (row-major)", dim * dim)?;
            Permeability::from_row_major(dim, f.get_ref())
        } else {
            let p = t.principal.as_ref().expect("checked above").get_ref();
            count(p, "principal", dim)?;
            if dim == 2 {
                if let Some(a) = &t.angles_deg {
                    return self.err(a.span(), key, "angles_deg is for 3D; use angle_deg in 2D");
                }
                let angle = t.angle_deg.as_ref().map_or(0.0, |a| *a.get_ref());
                Permeability::principal_2d(p[0], p[1], angle.to_radians())
            } else {
                if let Some(a) = &t.angle_deg {
                    return self.err(a.span(), key, "angle_deg is for 2D; use angles_deg in 3D");
                }
                let angles = t.angles_deg.as_ref().map_or([0.0; 3], |a| *a.get_ref());
                Permeability::principal_3d_angles([p[0], p[1], p[2]], angles)
            }
        };
        r.or_else(|e| self.err(span, key, e))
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
            if let Some(r) = &t.region {
                return self.err(
                    r.span(),
                    "permeability.default.region",
                    "the default tensor has no region (use [[permeability.regions]])",
                );
            }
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
            let Some(region) = &r.region else {
                return self.plain_err(&key, "needs its region");
            };
            let kr = self.tensor(dim, r, &key)?;
            for c in self.region_cells(mesh, region, &key)? {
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

    /// The cells particles are counted in: an undistorted box mesh of hexes
    /// or quads as its Cartesian grid (exact overlap porosity), any other
    /// mesh through point location.
    pub(crate) fn fluid_cells<'m>(&self, mesh: &'m Mesh) -> crate::pnm::FluidCells<'m> {
        use crate::pnm::FluidCells;
        let m = &self.scene.mesh;
        let is_grid = m.generator.get_ref() == "box"
            && m.cell_kind
                .as_ref()
                .is_none_or(|k| matches!(k.get_ref().as_str(), "hex" | "quad"))
            && m.distortion.as_ref().is_none_or(|d| d.get_ref() == "none");
        if !is_grid {
            return FluidCells::Mesh(mesh);
        }
        let dim = mesh.dim();
        let cells = m
            .cells
            .as_ref()
            .map(|c| c.get_ref().clone())
            .unwrap_or_default();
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
        use crate::pnm::PnmParams;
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
        let dim = mesh.dim();
        let fluid = self.fluid_cells(mesh);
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

    /// The fluid of the scene, checked (errors name the key and its line),
    /// and where its viscosity came from.
    pub fn fluid(&self, dim: usize) -> Result<(Fluid, String)> {
        let f = &self.scene.fluid;
        let (viscosity, source) = match &f.viscosity {
            Some(v) => {
                if !(*v.get_ref() > 0.0 && v.get_ref().is_finite()) {
                    return self.err(
                        v.span(),
                        "fluid.viscosity",
                        format!("must be a positive number [Pa s], got {}", v.get_ref()),
                    );
                }
                (*v.get_ref(), "fluid.viscosity".to_string())
            }
            None => (
                WATER_VISCOSITY,
                format!("default: water, {WATER_VISCOSITY:e} Pa s (fluid.viscosity not given)"),
            ),
        };
        let density = match &f.density {
            Some(d) if !(*d.get_ref() >= 0.0 && d.get_ref().is_finite()) => {
                return self.err(
                    d.span(),
                    "fluid.density",
                    format!(
                        "must be a non-negative number [kg/m^3], got {}",
                        d.get_ref()
                    ),
                );
            }
            Some(d) => *d.get_ref(),
            None => 0.0,
        };
        let mut gravity = [0.0; 3];
        if let Some(g) = &f.gravity {
            let v = g.get_ref();
            if v.len() != dim {
                return self.err(
                    g.span(),
                    "fluid.gravity",
                    format!("needs {dim} components, got {}", v.len()),
                );
            }
            if v.iter().any(|x| !x.is_finite()) {
                return self.err(g.span(), "fluid.gravity", format!("{v:?} is not finite"));
            }
            gravity[..dim].copy_from_slice(v);
        }
        Ok((
            Fluid {
                viscosity,
                density,
                gravity,
            },
            source,
        ))
    }

    /// The solver parameters of `[solver]`, checked (a tolerance must lie in (0, 1)).
    pub fn solver_params(&self) -> Result<SolverParams> {
        let s = &self.scene.solver;
        let mut params = SolverParams::default();
        if let Some(solver) = s.solver {
            params.solver = solver;
        }
        if let Some(t) = &s.max_relative_residual {
            let v = *t.get_ref();
            if !(v > 0.0 && v < 1.0) {
                let what = if v < 0.0 {
                    "is negative"
                } else if v == 0.0 {
                    "is zero (no solve is exact)"
                } else {
                    "is not a relative residual in (0, 1)"
                };
                return self.err(
                    t.span(),
                    "solver.max_relative_residual",
                    format!("{v} {what}"),
                );
            }
            params.max_relative_residual = v;
        }
        Ok(params)
    }

    /// Builds the problem on `mesh`.
    pub fn problem<'m>(&self, mesh: &'m Mesh) -> Result<Problem<'m>> {
        let s = &self.scene;
        let (fluid, _) = self.fluid(mesh.dim())?;
        let mut pb = Problem::new(mesh, self.permeability_field(mesh)?, fluid)
            .or_else(|e| self.plain_err("fluid", e))?;
        let mut seen: BTreeMap<&str, usize> = BTreeMap::new();
        for (i, b) in s.boundary.iter().enumerate() {
            let key = format!("boundary[{i}]");
            if let Some(&j) = seen.get(b.tag.get_ref().as_str()) {
                let first = line_of(&self.text, s.boundary[j].tag.span().start);
                return self.err(
                    b.tag.span(),
                    &format!("{key}.tag"),
                    format!(
                        "tag '{}' is given twice: first in boundary[{j}] at line {first}; one condition per tag",
                        b.tag.get_ref()
                    ),
                );
            }
            seen.insert(b.tag.get_ref(), i);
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
            let rho = pb.fluid().density;
            let g = crate::tensor::Vec3::from(pb.fluid().gravity);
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
            if let Some(w) = &b.within {
                self.restrict_within(&mut pb, b.tag.get_ref(), w, &format!("{key}.within"))?;
            }
        }
        for (i, src) in s.source.iter().enumerate() {
            let key = format!("source[{i}]");
            let rate = *src.rate.get_ref();
            if !rate.is_finite() {
                return self.err(
                    src.rate.span(),
                    &format!("{key}.rate"),
                    format!("{rate} is not finite"),
                );
            }
            let cells = match &src.region {
                Some(r) => self.region_cells(mesh, r, &key)?,
                None => (0..mesh.n_cells()).collect(),
            };
            for c in cells {
                let total = pb.cell_sources()[c] + rate * mesh.cell_volume(c);
                pb.set_cell_source(c, total)
                    .or_else(|e| self.err(src.rate.span(), &format!("{key}.rate"), e))?;
            }
        }
        Ok(pb)
    }

    /// Back to no-flow: the faces of `tag` whose centroid is outside `within`.
    fn restrict_within(
        &self,
        pb: &mut Problem,
        tag: &str,
        within: &Spanned<Vec<Vec<f64>>>,
        key: &str,
    ) -> Result<()> {
        let dim = pb.mesh().dim();
        let corners = within.get_ref();
        if corners.len() != 2 || corners.iter().any(|c| c.len() != dim) {
            return self.err(
                within.span(),
                key,
                format!("needs two corners [[lower], [upper]] of {dim} coordinates"),
            );
        }
        let (lo, hi) = (&corners[0], &corners[1]);
        if let Some(k) = (0..dim).find(|&k| !(lo[k] <= hi[k])) {
            return self.err(
                within.span(),
                key,
                format!("lower[{k}] = {} is not below upper[{k}] = {}", lo[k], hi[k]),
            );
        }
        let mut inside = 0;
        for f in pb.mesh().faces_with_tag(tag) {
            let c = pb.mesh().face_centroid(f);
            if (0..dim).all(|k| lo[k] <= c[k] && c[k] <= hi[k]) {
                inside += 1;
            } else {
                pb.set_face_condition(f, None)?;
            }
        }
        if inside == 0 {
            return self.err(
                within.span(),
                key,
                format!("no face of tag '{tag}' has its centroid in this box"),
            );
        }
        Ok(())
    }

    /// `medium.porosity`, checked to lie in (0, 1].
    fn medium_porosity(&self) -> Result<Option<f64>> {
        match &self.scene.medium.porosity {
            Some(p) if !(*p.get_ref() > 0.0 && *p.get_ref() <= 1.0) => self.err(
                p.span(),
                "medium.porosity",
                format!("must lie in (0, 1], got {}", p.get_ref()),
            ),
            Some(p) => Ok(Some(*p.get_ref())),
            None => Ok(None),
        }
    }

    /// Solves the scene, writes `<dir>/<name>.vtu` and `<dir>/<name>.json`.
    pub fn run(&self, out_dir: Option<&Path>) -> Result<RunSummary> {
        let params = self.solver_params()?;
        let porosity = self.medium_porosity()?;
        let method = self.scene.solver.method();
        let mesh = self.build_mesh()?;
        memory::check(&memory::darcy_on(&mesh, params.solver))?;
        let pb = self.problem(&mesh)?;
        let (_, viscosity_source) = self.fluid(mesh.dim())?;
        let sol = solve(&pb, method, &params)?;
        let vel = cell_velocities(&mesh, &sol.flux);
        let dir = self.scene.output.directory(out_dir)?;
        let stem = self.scene.output.stem(&dir, "solution");
        let mut fields = vec![
            CellField::scalar("pressure", sol.pressure.clone()),
            CellField::vector("velocity", &vel),
            CellField::tensor("permeability", pb.permeability()),
        ];
        if let Some((_, phi, _)) = self.pnm(&mesh)? {
            // The pore-network porosity per cell, unless medium.porosity overrides it.
            let phi = match porosity {
                Some(p) => vec![p; mesh.n_cells()],
                None => phi.clone(),
            };
            let iv = interstitial_velocities(&vel, &phi)
                .or_else(|e| self.plain_err("medium.porosity", e))?;
            fields.push(CellField::scalar("porosity", phi));
            fields.push(CellField::vector("interstitial_velocity", &iv));
        } else if let Some(phi) = porosity {
            let iv = interstitial_velocities(&vel, &vec![phi; mesh.n_cells()])
                .or_else(|e| self.plain_err("medium.porosity", e))?;
            fields.push(CellField::vector("interstitial_velocity", &iv));
        }
        let vtu = stem.with_extension("vtu");
        write_vtu(&vtu, &mesh, &fields)?;
        let faces_vtu = if self.scene.output.face_fluxes {
            let path = dir.join(format!(
                "{}_faces.vtu",
                stem.file_name()
                    .and_then(|n| n.to_str())
                    .unwrap_or("solution")
            ));
            crate::vtu::write_face_vtu(&path, &mesh, &sol.flux)?;
            Some(path.display().to_string())
        } else {
            None
        };
        let outflow = crate::postprocess::outflow_per_tag(&mesh, &sol.flux);
        let summary = RunSummary {
            scene: self.name.clone(),
            dim: mesh.dim(),
            cells: mesh.n_cells(),
            faces: mesh.n_faces(),
            method,
            fluid: *pb.fluid(),
            viscosity_source,
            warnings: sol.info.warnings.messages(),
            pressure_min: sol.pressure.iter().copied().fold(f64::INFINITY, f64::min),
            pressure_max: sol
                .pressure
                .iter()
                .copied()
                .fold(f64::NEG_INFINITY, f64::max),
            velocity_max: vel.iter().map(|u| u.norm()).fold(0.0, f64::max),
            boundary_outflow: outflow,
            vtu: vtu.display().to_string(),
            faces_vtu,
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
