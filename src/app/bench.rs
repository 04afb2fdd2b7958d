//! One benchmark run of a catalogue case: mesh, solve, errors, timings.

use super::memory;
use crate::cases::Case;
use crate::discretization::Method;
use crate::error::Result;
use crate::mesh::{generate, gmsh, Mesh};
use crate::postprocess::{cell_velocities, errors, Errors};
use crate::solve::{solve, SolveInfo, SolverParams};
use std::time::Instant;

/// Result of `darcy_case`, printed as JSON by `seepage bench darcy`.
#[derive(Debug, Clone, serde::Serialize)]
pub struct DarcyBench {
    pub case: String,
    /// Anisotropy ratio or coefficient jump, for the cases that have one.
    pub contrast: Option<f64>,
    pub method: String,
    pub solver: String,
    pub mesh: String,
    pub n: usize,
    pub cells: usize,
    pub faces: usize,
    pub dofs: usize,
    pub h: f64,
    pub err_p: f64,
    pub err_flux: f64,
    pub err_vel: f64,
    pub t_mesh_s: f64,
    pub t_assemble_s: f64,
    pub t_solve_s: f64,
    pub t_problem_s: f64,
    pub t_velocities_s: f64,
    pub t_errors_s: f64,
    /// Mesh to velocities: everything a user's run does (all but the errors).
    pub t_end_to_end_s: f64,
    /// Including the error norms.
    pub t_total_s: f64,
    pub residual: f64,
    pub mass_balance_max: f64,
    /// `info.warnings` in words (e.g. TPFA on faces that are not K-orthogonal).
    pub warnings: Vec<String>,
    pub info: SolveInfo,
}

/// Mesh size: max cell diameter.
pub fn mesh_size(mesh: &Mesh) -> f64 {
    (0..mesh.n_cells())
        .map(|c| mesh.cell_diameter(c))
        .fold(0.0, f64::max)
}

/// Timings of `run_on_mesh` beyond the solver's own.
#[derive(Debug, Clone, Copy)]
pub struct RunTimes {
    /// K, boundary data and source quadrature.
    pub t_problem_s: f64,
    /// Cell velocities from the face fluxes.
    pub t_velocities_s: f64,
    /// Error norms against the exact solution (not part of a user's run).
    pub t_errors_s: f64,
}

/// Solves `case` on the mesh and returns the errors and the solve info (with timings).
pub fn run_on_mesh(
    case: Case,
    mesh: &Mesh,
    method: Method,
    params: &SolverParams,
) -> Result<(Errors, SolveInfo, RunTimes)> {
    let t = Instant::now();
    let pb = case.problem(mesh)?;
    let t_problem_s = t.elapsed().as_secs_f64();
    let sol = solve(&pb, method, params)?;
    let t = Instant::now();
    let velocities = cell_velocities(mesh, &sol.flux);
    let t_velocities_s = t.elapsed().as_secs_f64();
    drop(velocities);
    let t = Instant::now();
    let e = errors(
        mesh,
        &sol.flux,
        &sol.pressure,
        |x| case.pressure(x),
        |x| case.velocity(x),
    );
    let times = RunTimes {
        t_problem_s,
        t_velocities_s,
        t_errors_s: t.elapsed().as_secs_f64(),
    };
    Ok((e, sol.info, times))
}

/// Runs `case` on the named mesh family at resolution `n`, or on a Gmsh file.
pub fn darcy_case(
    case_name: &str,
    mesh_kind: &str,
    n: usize,
    method: Method,
    mesh_file: Option<&str>,
    contrast: Option<f64>,
    params: &SolverParams,
) -> Result<DarcyBench> {
    let mut case = Case::from_name(case_name)?;
    if let Some(c) = contrast {
        case = case.with_contrast(c)?;
    }
    if mesh_file.is_none() {
        if let Some((cells, shape)) = memory::named_mesh_cells(mesh_kind, case.dim(), n) {
            memory::check(&memory::darcy(cells, shape, params.solver))?;
        }
    }
    let t0 = Instant::now();
    let mesh = match mesh_file {
        Some(f) => gmsh::read(f)?,
        None => generate::named(mesh_kind, case.dim(), n)?,
    };
    let t_mesh_s = t0.elapsed().as_secs_f64();
    if mesh_file.is_some() {
        memory::check(&memory::darcy_on(&mesh, params.solver))?;
    }
    let (e, info, times) = run_on_mesh(case, &mesh, method, params)?;
    let t_total_s = t0.elapsed().as_secs_f64();
    Ok(DarcyBench {
        case: case.name().into(),
        contrast,
        method: method.name().into(),
        solver: info.solver.name().into(),
        mesh: mesh_file
            .map(|s| s.to_string())
            .unwrap_or_else(|| mesh_kind.into()),
        n,
        cells: mesh.n_cells(),
        faces: mesh.n_faces(),
        dofs: mesh.n_cells() + mesh.n_faces(),
        h: mesh_size(&mesh),
        err_p: e.pressure,
        err_flux: e.flux,
        err_vel: e.velocity,
        t_mesh_s,
        t_assemble_s: info.t_assemble_s,
        t_solve_s: info.t_solve_s,
        t_problem_s: times.t_problem_s,
        t_velocities_s: times.t_velocities_s,
        t_errors_s: times.t_errors_s,
        t_end_to_end_s: t_total_s - times.t_errors_s,
        t_total_s,
        residual: info.relative_residual,
        mass_balance_max: info.mass_balance_max,
        warnings: info.warnings.messages(),
        info,
    })
}

pub use crate::cputime::process_cpu_seconds;

/// Result of `seepage bench delaunay`.
#[derive(Debug, Clone, serde::Serialize)]
pub struct DelaunayBench {
    pub points: usize,
    pub lattice: bool,
    pub tetrahedra: usize,
    /// Tetrahedra of exactly zero volume.
    pub flat: usize,
    pub t_cpu_s: f64,
    pub t_wall_s: f64,
}

/// Points for the Delaunay benchmark: `n` uniform random points in the unit
/// cube (fixed seed), or the simple cubic lattice with round(n^(1/3)) points a
/// side at integer coordinates, or, with `spacing`, at spacing (i + 1/2)
/// (the paper's 0.005 gives coordinates that are not binary fractions).
pub fn delaunay_points(n: usize, lattice: bool, spacing: Option<f64>) -> Vec<[f64; 3]> {
    if let (true, Some(h)) = (lattice, spacing) {
        return delaunay_points(n, true, None)
            .into_iter()
            .map(|p| p.map(|c| h * (c + 0.5)))
            .collect();
    }
    if lattice {
        let m = (n as f64).cbrt().round() as usize;
        let mut p = Vec::with_capacity(m * m * m);
        for k in 0..m {
            for j in 0..m {
                for i in 0..m {
                    p.push([i as f64, j as f64, k as f64]);
                }
            }
        }
        p
    } else {
        let mut rng = crate::rng::Rng::new(0x853c_49e6_748f_ea9b);
        (0..n)
            .map(|_| [rng.uniform(), rng.uniform(), rng.uniform()])
            .collect()
    }
}

/// Times `delaunay::tetrahedralize` on `delaunay_points(n, lattice, spacing)`.
pub fn delaunay_bench(n: usize, lattice: bool, spacing: Option<f64>) -> Result<DelaunayBench> {
    memory::check(&memory::delaunay(n as f64))?;
    let pts = delaunay_points(n, lattice, spacing);
    let (c0, w0) = (process_cpu_seconds(), Instant::now());
    let t = crate::delaunay::tetrahedralize(&pts)?;
    let (t_cpu_s, t_wall_s) = (process_cpu_seconds() - c0, w0.elapsed().as_secs_f64());
    Ok(DelaunayBench {
        points: pts.len(),
        lattice,
        tetrahedra: t.tets.len(),
        flat: t.flat,
        t_cpu_s,
        t_wall_s,
    })
}

/// Result of `seepage bench dem`.
#[derive(Debug, Clone, serde::Serialize)]
pub struct DemBench {
    pub particles: usize,
    pub steps: u64,
    pub threads: usize,
    pub dt: f64,
    /// (particle-particle + particle-wall contacts) / particles at the end.
    pub contacts_per_particle: f64,
    /// Z = 2 N_c / N_p, particle-particle contacts only.
    pub coordination_number: f64,
    pub us_per_particle_step_cpu: f64,
    pub us_per_particle_step_wall: f64,
    pub particle_steps_per_s_wall: f64,
    pub t_cpu_s: f64,
    pub t_wall_s: f64,
    pub kinetic_energy_end: f64,
}

/// The reference model of `shared/data/dem-bed-10k-settled.xyzr` (its README):
/// linear spring-dashpot with tangential history, kn = 2e4 N/m, kt = 2/7 kn,
/// gamma_n = 2391 1/s (force m_eff gamma_n v_n), gamma_t = gamma_n / 2,
/// friction 0.5, density 2500, walls x = 0, 0.23, y = 0, 0.23, floor z = 0,
/// open top, gravity, dt = 2e-5 s.
pub fn reference_bed_config() -> crate::particles::EngineConfig {
    use crate::particles::{ContactModel, ContactParams, Damping, EngineConfig, Stiffness, Wall};
    let p = ContactParams {
        stiffness: Stiffness::Direct {
            kn: 2e4,
            ks: 2.0 / 7.0 * 2e4,
        },
        damping: Damping::Rate {
            normal: 2391.0,
            shear: 2391.0 / 2.0,
        },
        friction: 0.5,
        rolling: 0.0,
    };
    let mut cfg = EngineConfig::new(ContactModel::uniform(p));
    cfg.walls = Wall::boxed([0.0; 3], [0.23, 0.23, 1.0], true);
    cfg.dt = Some(2e-5);
    cfg
}

/// Runs `steps` steps of the reference model on the bed in `path`
/// (x y z r per line) with `threads` worker threads.
pub fn dem_bench(path: &std::path::Path, steps: u64, threads: usize) -> Result<DemBench> {
    use crate::particles::{specimen, Engine, ParticleBackend};
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| crate::Error::Particles(format!("thread pool: {e}")))?;
    pool.install(|| {
        let ps = specimen::read_csv(path, 2500.0)?;
        let mut e = Engine::new(&ps, reference_bed_config())?;
        let (c0, w0) = (process_cpu_seconds(), Instant::now());
        for _ in 0..steps {
            e.step()?;
        }
        let (t_cpu_s, t_wall_s) = (process_cpu_seconds() - c0, w0.elapsed().as_secs_f64());
        let c = e.contacts();
        let n = e.len();
        let ps_count = (n as u64 * steps) as f64;
        Ok(DemBench {
            particles: n,
            steps,
            threads,
            dt: e.dt(),
            contacts_per_particle: (c.pairs.len() + c.walls.len()) as f64 / n as f64,
            coordination_number: 2.0 * c.pairs.len() as f64 / n as f64,
            us_per_particle_step_cpu: t_cpu_s / ps_count * 1e6,
            us_per_particle_step_wall: t_wall_s / ps_count * 1e6,
            particle_steps_per_s_wall: ps_count / t_wall_s,
            t_cpu_s,
            t_wall_s,
            kinetic_energy_end: e.kinetic_energy(),
        })
    })
}
