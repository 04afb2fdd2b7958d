//! The FVCA5 / FVCA6 benchmarks on their official meshes: one test, one mesh
//! family, one method, every level, and the benchmark's own output table
//! (Herbin & Hubert 2008, section 3 "Expected results"; Eymard et al. 2011).
//! Definitions of the quantities: docs/fvca.md, theory \[C21].
//!
//! What each quantity is here (the call leaves some choices to the scheme):
//! - `nunkw`, `nnmat`: unknowns and nonzeros of the linear system the solver
//!   factorizes (for the hybridized methods, the face pressures; cells and
//!   fluxes are eliminated locally).
//! - `erl2`: u at the cell barycentre against the cell pressure, weighted by
//!   the cell measures, relative.
//! - `ergrad`: the discrete gradient is grad_h u = -K^-1 q_h (viscosity 1).
//!   For RT0 on simplices q_h is the affine RT0 field; for MVEM and TPFA,
//!   whose flux fields are not defined pointwise, it is the cell mean
//!   reconstructed from the face fluxes (exact for constant fields, \[P1]).
//!   The L2 norm over each cell uses the degree-4 rule of `quadrature`.
//! - boundary fluxes: outward, summed over the boundary faces of each side,
//!   a face's side being the axis of the largest component of its outward
//!   normal (the sides of mesh8's parallelogram included); `sumflux` is their
//!   sum minus the sum of the cell sources the problem used.
//! - `erflm`: max over all faces of |exact mean normal flux density - the
//!   discrete one|, along the face normals.
//! - `ener1` = sum_K int_K grad_h u . K grad_h u, `ener2` = sum over
//!   boundary faces of (K grad u . n) u = -q_f times the face's boundary
//!   pressure (Dirichlet tests without sources only, where the two agree
//!   for the exact solution), `eren` = |ener1 - ener2| / max.
//! - Test 9's two fixed-pressure cells are solved by superposition (exact):
//!   a pure Neumann solve with a unit source in the cell fixed at the higher
//!   value and a unit sink in the other, then u = u_1 + (u_2 - u_1) (v - v_1)
//!   / (v_2 - v_1). With no flow through the boundary, the two fixed cells'
//!   sources must cancel, so this is the solution of the benchmark's system
//!   (conservation rows of the two cells replaced by u_K = value).

use crate::app::bench::mesh_size;
use crate::discretization::Method;
use crate::error::{Error, Result};
use crate::fvca::{Boundary, FvcaTest, Source, NONCONFORMING_FAMILIES};
use crate::mesh::{fvca as reader, CellKind, Mesh};
use crate::postprocess::{cell_velocities, rt0_in_simplex};
use crate::problem::{FaceCondition, Fluid, Problem};
use crate::quadrature;
use crate::solve::{solve, Solution, SolverParams};
use crate::tensor::{Permeability, Vec3};
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Side names in the benchmark's order: x = 0, x = 1, y = 0, y = 1, z = 0, z = 1.
pub const SIDES: [&str; 6] = ["x0", "x1", "y0", "y1", "z0", "z1"];

/// One level of a benchmark table. Quantities that need an exact solution
/// (or a nonzero exact flux) are `None` where the test has none.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Level {
    /// 1-based level in the family.
    pub level: usize,
    /// The mesh file's name.
    pub mesh: String,
    pub cells: usize,
    /// Max cell diameter.
    pub h: f64,
    pub nunkw: usize,
    pub nnmat: usize,
    pub sumflux: f64,
    pub umin: f64,
    pub umax: f64,
    pub erl2: Option<f64>,
    pub ergrad: Option<f64>,
    /// Rates against the previous level (`None` on the first).
    pub ratiol2: Option<f64>,
    pub ratiograd: Option<f64>,
    /// Outward boundary fluxes per side (x0, x1, y0, y1[, z0, z1]).
    pub fluxes: Vec<f64>,
    /// Relative errors of those fluxes, where the exact flux is nonzero.
    pub flux_errors: Vec<Option<f64>>,
    pub erflm: Option<f64>,
    pub ener1: f64,
    pub ener2: Option<f64>,
    pub eren: Option<f64>,
    /// umin < lower or umax > upper bound of the test's maximum principle.
    pub dmp_violated: Option<bool>,
    /// Problem set-up and solve, seconds.
    pub t_s: f64,
    pub solver: String,
}

/// A test's table on one family with one method.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Table {
    pub test: String,
    pub family: String,
    pub method: String,
    pub levels: Vec<Level>,
    /// The test's maximum-principle bounds, where it has them.
    pub bounds: Option<(f64, f64)>,
    /// The fine reference level the benchmark asks for (test 4: mesh5_ref),
    /// when it was run.
    pub reference: Option<Level>,
}

/// The level files of `family` under `dir` (the layout of `data/fvca`:
/// `FVCA5/meshN/<family>_<level>.typ1|typ2[.bz2]`, `FVCA6/<family>...msh[.bz2]`),
/// coarsest first. Nonconforming families use their `.typ2` files.
pub fn family_files(dir: &Path, test: FvcaTest, family: &str) -> Result<Vec<PathBuf>> {
    let (folder, ext) = if test.dim() == 2 {
        let folder = family.split('_').next().unwrap_or(family);
        let ext = if NONCONFORMING_FAMILIES.contains(&folder) {
            ".typ2"
        } else {
            ".typ1"
        };
        (dir.join("FVCA5").join(folder), ext)
    } else {
        (dir.join("FVCA6"), ".msh")
    };
    let entries = std::fs::read_dir(&folder).map_err(|e| {
        Error::problem(format!(
            "mesh folder {} cannot be read ({e}); give the folder that holds FVCA5/ and FVCA6/ with --mesh-dir",
            folder.display()
        ))
    })?;
    let mut levels: Vec<((u64, i64), PathBuf)> = Vec::new();
    let mut single = None;
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        let stem = match name.strip_suffix(".bz2").unwrap_or(&name).strip_suffix(ext) {
            Some(s) => s.to_string(),
            None => continue,
        };
        if stem == family {
            single = Some(entry.path());
            continue;
        }
        let Some(rest) = stem.strip_prefix(family) else {
            continue;
        };
        // The level number: the first run of digits after the family name
        // (mesh1_3, tet.00 < tet.0 < tet.1, hexa_8x8x8, dkershaw16, bls_20).
        let rest = rest.trim_start_matches(['_', '.']);
        let digits: String = rest.chars().take_while(|c| c.is_ascii_digit()).collect();
        if digits.is_empty() || (test.dim() == 2 && digits.len() != rest.len()) {
            continue;
        }
        let value: u64 = digits.parse().unwrap_or(u64::MAX);
        levels.push(((value, -(digits.len() as i64)), entry.path()));
    }
    levels.sort();
    // `x.typ1` beside `x.typ1.bz2` (what `bunzip2 -k` leaves) is one level.
    levels.dedup_by(|a, b| a.0 == b.0);
    let mut files: Vec<PathBuf> = levels.into_iter().map(|(_, p)| p).collect();
    if files.is_empty() {
        files.extend(single);
    }
    if files.is_empty() {
        return Err(Error::problem(format!(
            "no {ext} files of family '{family}' in {}",
            folder.display()
        )));
    }
    Ok(files)
}

/// Which side of the box an outward boundary normal faces (index into `SIDES`).
fn side_of(n: &Vec3, dim: usize) -> usize {
    let axis = (0..dim)
        .max_by(|&a, &b| n[a].abs().total_cmp(&n[b].abs()))
        .unwrap_or(0);
    2 * axis + usize::from(n[axis] > 0.0)
}

/// The file's 1-based cell number as our cell index.
fn cell_index(mesh: &Mesh, number: usize, test: FvcaTest) -> Result<usize> {
    if number == 0 || number > mesh.n_cells() {
        return Err(Error::problem(format!(
            "{}: cell {number} of the benchmark is not in this mesh of {} cells",
            test.name(),
            mesh.n_cells()
        )));
    }
    Ok(number - 1)
}

/// The discrete problem of `test` on `mesh`: K at the cell barycentres,
/// sources, boundary data (face means of u for Dirichlet, face integrals of
/// -K grad u . n for Neumann). For test 9 the problem of its superposition
/// solve (module docs) with the two fixed cells as unit source and sink.
pub fn problem<'m>(test: FvcaTest, mesh: &'m Mesh) -> Result<Problem<'m>> {
    if mesh.dim() != test.dim() {
        return Err(Error::problem(format!(
            "{} is a {}D test and the mesh is {}D",
            test.name(),
            test.dim(),
            mesh.dim()
        )));
    }
    let dim = test.dim();
    let k: Vec<Permeability> = (0..mesh.n_cells())
        .map(|c| {
            Permeability::new(dim, test.permeability(&mesh.cell_centroid(c))).map_err(|e| {
                Error::Permeability {
                    cell: c,
                    reason: e.to_string(),
                }
            })
        })
        .collect::<Result<_>>()?;
    let mut pb = Problem::new(mesh, k, Fluid::default())?;
    match test.source_kind() {
        Source::Density => pb.set_source(|x| test.source(x))?,
        Source::CellTotal { cell, total } => {
            pb.set_cell_source(cell_index(mesh, cell, test)?, total)?
        }
    }
    match test.boundary() {
        Boundary::Dirichlet => {
            pb.set_pressure_everywhere(|x| test.dirichlet(x).unwrap_or(f64::NAN))?
        }
        Boundary::PureNeumann => {
            let faces: Vec<usize> = mesh.boundary_faces().collect();
            for f in faces {
                let q = quadrature::face_flux(mesh, f, |x| exact_velocity(test, x));
                pb.set_face_condition(f, Some(FaceCondition::OutwardFlux(q)))?;
            }
        }
        Boundary::NoFlowWithFixedCells { cells } => {
            let [(low, _), (high, _)] = fixed_pair(cells)?;
            pb.set_cell_source(cell_index(mesh, low, test)?, -1.0)?;
            pb.set_cell_source(cell_index(mesh, high, test)?, 1.0)?;
        }
    }
    Ok(pb)
}

/// The two fixed cells of test 9, the lower value first.
fn fixed_pair(cells: &[(usize, f64)]) -> Result<[(usize, f64); 2]> {
    match cells {
        [a, b] if a.1 < b.1 => Ok([*a, *b]),
        [a, b] if b.1 < a.1 => Ok([*b, *a]),
        _ => Err(Error::problem(
            "fixed-pressure cells: the superposition solve needs exactly two cells with different values",
        )),
    }
}

/// The exact Darcy velocity -K grad u (viscosity 1).
fn exact_velocity(test: FvcaTest, x: &Vec3) -> Vec3 {
    -(test.permeability(x) * exact_gradient(test, x))
}

fn exact_gradient(test: FvcaTest, x: &Vec3) -> Vec3 {
    test.exact_gradient(x)
        .unwrap_or_else(|| Vec3::repeat(f64::NAN))
}

/// Solves `test` on `mesh` with `method`: the face fluxes and cell pressures
/// of the benchmark's discrete problem (test 9 by superposition).
pub fn solve_test<'m>(
    test: FvcaTest,
    mesh: &'m Mesh,
    method: Method,
    params: &SolverParams,
) -> Result<(Problem<'m>, Solution)> {
    let pb = problem(test, mesh)?;
    let mut sol = solve(&pb, method, params)?;
    if let Boundary::NoFlowWithFixedCells { cells } = test.boundary() {
        let [(low, u_low), (high, u_high)] = fixed_pair(cells)?;
        let (l, h) = (cell_index(mesh, low, test)?, cell_index(mesh, high, test)?);
        let (v_low, v_high) = (sol.pressure[l], sol.pressure[h]);
        let scale = (u_high - u_low) / (v_high - v_low);
        if !scale.is_finite() {
            return Err(Error::Solver(format!(
                "{}: the unit source and sink gave the same pressure in cells {low} and {high}",
                test.name()
            )));
        }
        sol.pressure
            .iter_mut()
            .for_each(|p| *p = u_low + scale * (*p - v_low));
        sol.flux.iter_mut().for_each(|q| *q *= scale);
    }
    Ok((pb, sol))
}

/// The benchmark's outputs of one solved level (rates are filled in by `table`).
pub fn outputs(test: FvcaTest, pb: &Problem, sol: &Solution, method: Method) -> Result<Level> {
    let mesh = pb.mesh();
    let dim = mesh.dim();
    let (nc, nf) = (mesh.n_cells(), mesh.n_faces());
    let k = pb.permeability();
    let pointwise = method == Method::Rt0
        && (0..nc).all(|c| matches!(mesh.cell_kind(c), CellKind::Triangle | CellKind::Tet));
    let means = cell_velocities(mesh, &sol.flux);
    let inverse: Vec<_> = k.iter().map(|t| t.inverse()).collect();
    // grad_h u at a point of cell c (viscosity 1).
    let grad_h = |c: usize, x: &Vec3| -> Vec3 {
        let q = if pointwise {
            rt0_in_simplex(mesh, &sol.flux, c, x)
        } else {
            means[c]
        };
        -inverse[c].apply(&q)
    };
    let exact = test.reference().is_some();

    let mut fluxes = vec![0.0; 2 * dim];
    for f in mesh.boundary_faces() {
        fluxes[side_of(&mesh.face_normal(f), dim)] += sol.flux[f];
    }
    let sumf: f64 = pb.cell_sources().iter().sum();
    let sumflux = fluxes.iter().sum::<f64>() - sumf;
    let (umin, umax) = sol
        .pressure
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &p| {
            (a.min(p), b.max(p))
        });

    let per_cell: Vec<[f64; 5]> = (0..nc)
        .into_par_iter()
        .map(|c| {
            let vol = mesh.cell_volume(c);
            let kc = *k[c].matrix();
            let energy = quadrature::integrate_cell(mesh, c, |x| {
                let g = grad_h(c, x);
                g.dot(&(kc * g))
            });
            if !exact {
                return [0.0, 0.0, 0.0, 0.0, energy];
            }
            let ue = test.exact(&mesh.cell_centroid(c)).unwrap_or(f64::NAN);
            let g_err = quadrature::integrate_cell(mesh, c, |x| {
                (exact_gradient(test, x) - grad_h(c, x)).norm_squared()
            });
            let g_norm =
                quadrature::integrate_cell(mesh, c, |x| exact_gradient(test, x).norm_squared());
            [
                vol * (ue - sol.pressure[c]).powi(2),
                vol * ue * ue,
                g_err,
                g_norm,
                energy,
            ]
        })
        .collect();
    let sum = |i: usize| per_cell.iter().map(|r| r[i]).sum::<f64>();
    let ener1 = sum(4);
    let (erl2, ergrad) = if exact {
        (
            Some((sum(0) / sum(1)).sqrt()),
            Some((sum(2) / sum(3)).sqrt()),
        )
    } else {
        (None, None)
    };
    let erflm = if exact {
        let worst = (0..nf)
            .into_par_iter()
            .map(|f| {
                let a = mesh.face_area(f);
                (quadrature::face_flux(mesh, f, |x| exact_velocity(test, x)) - sol.flux[f]).abs()
                    / a
            })
            .reduce(|| 0.0, f64::max);
        Some(worst)
    } else {
        None
    };
    let flux_errors = match test.reference() {
        Some(r) => r
            .boundary_fluxes
            .iter()
            .zip(&fluxes)
            .map(|(&e, &h)| (e != 0.0).then(|| ((h - e) / e).abs()))
            .collect(),
        None => vec![None; 2 * dim],
    };
    // ener1 = ener2 holds for the exact solution only without sources
    // (int K grad u . grad u = int_dOmega u K grad u . n + int f u), so the
    // benchmark asks for them in tests 3 and 4; given for every Dirichlet
    // test with f = 0.
    let sourceless = pb.cell_sources().iter().all(|&s| s == 0.0);
    let ener2 = match test.boundary() {
        Boundary::Dirichlet if sourceless => Some(
            mesh.boundary_faces()
                .map(|f| match pb.face_conditions()[f] {
                    Some(FaceCondition::Pressure(p)) => -sol.flux[f] * p,
                    _ => 0.0,
                })
                .sum::<f64>(),
        ),
        _ => None,
    };
    let eren = ener2.map(|e2| (ener1 - e2).abs() / ener1.max(e2));
    let dmp_violated = test
        .expected_bounds()
        .map(|(lo, hi)| umin < lo || umax > hi);
    Ok(Level {
        level: 0,
        mesh: String::new(),
        cells: nc,
        h: mesh_size(mesh),
        nunkw: sol.info.unknowns,
        nnmat: sol.info.nonzeros,
        sumflux,
        umin,
        umax,
        erl2,
        ergrad,
        ratiol2: None,
        ratiograd: None,
        fluxes,
        flux_errors,
        erflm,
        ener1,
        ener2,
        eren,
        dmp_violated,
        t_s: 0.0,
        solver: sol.info.solver.name().to_string(),
    })
}

/// Reads, solves and measures one mesh file.
pub fn run_level(
    test: FvcaTest,
    file: &Path,
    method: Method,
    params: &SolverParams,
) -> Result<Level> {
    let mesh = reader::read(file)?;
    let t = Instant::now();
    let (pb, sol) = solve_test(test, &mesh, method, params)?;
    let t_s = t.elapsed().as_secs_f64();
    let mut level = outputs(test, &pb, &sol, method)?;
    level.t_s = t_s;
    level.mesh = file
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    Ok(level)
}

/// The rate -d ln(e_i / e_{i-1}) / ln(n_i / n_{i-1}) (n = nunkw ~ h^-d).
fn rate(dim: usize, e: (f64, f64), n: (usize, usize)) -> f64 {
    -(dim as f64) * (e.1 / e.0).ln() / (n.1 as f64 / n.0 as f64).ln()
}

/// The table of `test` on `family`: levels `first..=last` (1-based, clipped
/// to the files there are), plus the test's fine reference mesh if
/// `with_reference`.
pub fn table(
    test: FvcaTest,
    family: &str,
    method: Method,
    dir: &Path,
    levels: Option<(usize, usize)>,
    with_reference: bool,
    params: &SolverParams,
) -> Result<Table> {
    if !test.families().contains(&family) {
        return Err(Error::problem(format!(
            "the benchmark runs {} on {:?}, not on '{family}'",
            test.name(),
            test.families()
        )));
    }
    let files = family_files(dir, test, family)?;
    let (first, last) = levels.unwrap_or((1, files.len()));
    if first == 0 || first > last || first > files.len() {
        return Err(Error::problem(format!(
            "levels {first}..{last}: the family '{family}' has levels 1..{} in {}",
            files.len(),
            dir.display()
        )));
    }
    let mut rows: Vec<Level> = Vec::new();
    for (i, file) in files
        .iter()
        .enumerate()
        .take(last.min(files.len()))
        .skip(first - 1)
    {
        let mut row = run_level(test, file, method, params)?;
        row.level = i + 1;
        if let Some(prev) = rows.last() {
            let n = (prev.nunkw, row.nunkw);
            row.ratiol2 = prev.erl2.zip(row.erl2).map(|e| rate(test.dim(), e, n));
            row.ratiograd = prev.ergrad.zip(row.ergrad).map(|e| rate(test.dim(), e, n));
        }
        rows.push(row);
    }
    let reference = match test.reference_mesh() {
        Some(name) if with_reference => {
            let file = family_files(dir, test, name)?.pop();
            match file {
                Some(f) => Some(run_level(test, &f, method, params)?),
                None => None,
            }
        }
        _ => None,
    };
    Ok(Table {
        test: test.name().to_string(),
        family: family.to_string(),
        method: method.name().to_string(),
        levels: rows,
        bounds: test.expected_bounds(),
        reference,
    })
}

fn e92(v: Option<f64>) -> String {
    v.map_or_else(|| "-".to_string(), |x| format!("{x:.2E}"))
}

impl Table {
    /// Column names and the rows as text, in the benchmark's E9.2 style.
    fn columns(&self) -> (Vec<String>, Vec<Vec<String>>) {
        let dim = self.levels.first().map_or(2, |l| l.fluxes.len() / 2);
        let mut head: Vec<String> = [
            "level",
            "mesh",
            "cells",
            "h",
            "nunkw",
            "nnmat",
            "sumflux",
            "umin",
            "umax",
            "erl2",
            "ergrad",
            "ratiol2",
            "ratiograd",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        for s in &SIDES[..2 * dim] {
            head.push(format!("flux_{s}"));
        }
        for s in &SIDES[..2 * dim] {
            head.push(format!("erfl_{s}"));
        }
        head.extend(
            ["erflm", "ener1", "ener2", "eren", "t_s"]
                .iter()
                .map(|s| s.to_string()),
        );
        let row = |l: &Level, label: String| -> Vec<String> {
            let mut r = vec![
                label,
                l.mesh.clone(),
                l.cells.to_string(),
                e92(Some(l.h)),
                l.nunkw.to_string(),
                l.nnmat.to_string(),
                e92(Some(l.sumflux)),
                e92(Some(l.umin)),
                e92(Some(l.umax)),
                e92(l.erl2),
                e92(l.ergrad),
                l.ratiol2.map_or("-".into(), |r| format!("{r:.2}")),
                l.ratiograd.map_or("-".into(), |r| format!("{r:.2}")),
            ];
            r.extend(l.fluxes.iter().map(|&f| e92(Some(f))));
            r.extend(l.flux_errors.iter().map(|&e| e92(e)));
            r.extend([
                e92(l.erflm),
                e92(Some(l.ener1)),
                e92(l.ener2),
                e92(l.eren),
                format!("{:.3}", l.t_s),
            ]);
            r
        };
        let mut rows: Vec<Vec<String>> = self
            .levels
            .iter()
            .map(|l| row(l, l.level.to_string()))
            .collect();
        if let Some(r) = &self.reference {
            rows.push(row(r, "ref".to_string()));
        }
        (head, rows)
    }

    /// The table as CSV (one line per level, the reference last as "ref").
    pub fn csv(&self) -> String {
        let (head, rows) = self.columns();
        let mut s = head.join(",") + "\n";
        for r in rows {
            s += &(r.join(",") + "\n");
        }
        s
    }

    /// The table as markdown, with a line on the maximum principle where the
    /// test has one.
    pub fn markdown(&self) -> String {
        let (head, rows) = self.columns();
        let mut s = format!(
            "#### {} on {} with {}\n\n| {} |\n|{}\n",
            self.test,
            self.family,
            self.method.to_uppercase(),
            head.join(" | "),
            "---|".repeat(head.len())
        );
        for r in rows {
            s += &format!("| {} |\n", r.join(" | "));
        }
        if let Some((lo, hi)) = self.bounds {
            let bad: Vec<String> = self
                .levels
                .iter()
                .chain(&self.reference)
                .filter(|l| l.dmp_violated == Some(true))
                .map(|l| format!("{} (umin {:.2E}, umax {:.2E})", l.mesh, l.umin, l.umax))
                .collect();
            s += &if bad.is_empty() {
                format!("\nDiscrete maximum principle [{lo}, {hi}]: respected on every level.\n")
            } else {
                format!(
                    "\nDiscrete maximum principle [{lo}, {hi}]: **violated** on {}.\n",
                    bad.join(", ")
                )
            };
        }
        s
    }
}

/// `seepage bench fvca`: the arguments as given on the command line.
pub struct Job<'a> {
    pub test: &'a str,
    /// The test's first family when `None`.
    pub family: Option<&'a str>,
    pub method: Method,
    pub mesh_dir: &'a Path,
    /// "3" or "1-4".
    pub levels: Option<&'a str>,
    pub reference: bool,
    /// Where to write the CSV table.
    pub csv: Option<&'a Path>,
}

impl Job<'_> {
    /// Runs the table and writes the CSV if asked (atomically).
    pub fn run(&self) -> Result<Table> {
        let test = FvcaTest::from_name(self.test).ok_or_else(|| {
            let names: Vec<&str> = FvcaTest::all().iter().map(|t| t.name()).collect();
            Error::problem(format!(
                "--test: unknown test '{}' (known: {})",
                self.test,
                names.join(", ")
            ))
        })?;
        let family = self.family.unwrap_or(test.families()[0]);
        let levels = self.levels.map(parse_levels).transpose()?;
        let table = table(
            test,
            family,
            self.method,
            self.mesh_dir,
            levels,
            self.reference,
            &SolverParams::default(),
        )?;
        if let Some(path) = self.csv {
            crate::textio::write_atomic(path, table.csv().as_bytes())?;
        }
        Ok(table)
    }
}

/// "3" -> (3, 3), "1-4" -> (1, 4).
fn parse_levels(s: &str) -> Result<(usize, usize)> {
    let bad = || Error::problem(format!("--levels: expected N or N-M (1-based), got '{s}'"));
    let num = |t: &str| t.trim().parse::<usize>().map_err(|_| bad());
    match s.split_once('-') {
        Some((a, b)) => Ok((num(a)?, num(b)?)),
        None => num(s).map(|n| (n, n)),
    }
}
