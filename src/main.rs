//! `seepage` command line: a thin layer over the library.

use clap::{Parser, Subcommand};
use seepage::bench::darcy_case;
use seepage::discretization::Method;
use seepage::scene::{LoadedScene, DEFAULT_SCENE};
use seepage::solve::{LinearSolver, SolverParams};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "seepage",
    version,
    about = "Darcy flow with full permeability tensors (RT0, MVEM, TPFA)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Solve a scene (TOML); without a file, the embedded default 3D anisotropic scene.
    Run {
        scene: Option<PathBuf>,
        /// Output directory (overrides output.dir of the scene).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Benchmarks.
    Bench {
        #[command(subcommand)]
        which: Bench,
    },
    /// Print the embedded default scene.
    DefaultScene,
}

#[derive(Subcommand)]
enum Bench {
    /// Solve a catalogue case with an exact solution and report errors and times.
    Darcy {
        /// fvca5-1, fvca6-1, aniso-rot, aniso-rot-3d, layered
        #[arg(long)]
        case: String,
        /// quad, tri, hex, tet, with -perturbed, -distorted or -kershaw; tri-unstructured
        #[arg(long, default_value = "tet")]
        mesh: String,
        #[arg(long, default_value_t = 8)]
        n: usize,
        /// rt0, mvem or tpfa
        #[arg(long, default_value = "rt0")]
        method: String,
        /// auto (default), hybrid-cholesky, amg-cg or sparse-lu (the saddle-point system)
        #[arg(long, default_value = "auto")]
        solver: String,
        /// Run the case on a Gmsh MSH 4.1 mesh instead of a generated one.
        #[arg(long)]
        mesh_file: Option<String>,
        /// Anisotropy ratio (aniso-rot, aniso-rot-3d) or coefficient jump (layered).
        #[arg(long)]
        contrast: Option<f64>,
        /// Print one JSON object (default: a one-line summary).
        #[arg(long)]
        json: bool,
    },
    /// Time the 3D Delaunay tetrahedralization of random or lattice points.
    Delaunay {
        #[arg(long)]
        points: usize,
        /// A simple cubic lattice of round(points^(1/3)) points a side instead.
        #[arg(long)]
        lattice: bool,
        /// Print one JSON object (the only output format).
        #[arg(long)]
        json: bool,
    },
}

fn print_json(v: &impl serde::Serialize) -> seepage::Result<()> {
    let s = serde_json::to_string(v).map_err(|e| seepage::Error::problem(e.to_string()))?;
    println!("{s}");
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result: seepage::Result<()> = (|| match cli.command {
        Command::Run { scene, out } => {
            let loaded = match &scene {
                Some(p) => LoadedScene::from_file(p)?,
                None => LoadedScene::from_str(DEFAULT_SCENE, "<default scene>", PathBuf::new())?,
            };
            let s = loaded.run(out.as_deref())?;
            println!(
                "{}: {} cells, {} faces, {} in {:.3} s (assembly {:.3} s), residual {:.1e}, mass balance {:.1e}",
                s.scene,
                s.cells,
                s.faces,
                s.method.name(),
                s.solve.t_assemble_s + s.solve.t_solve_s,
                s.solve.t_assemble_s,
                s.solve.relative_residual,
                s.solve.mass_balance_max
            );
            println!(
                "pressure in [{:.4e}, {:.4e}], max |u| = {:.4e} m/s",
                s.pressure_min, s.pressure_max, s.velocity_max
            );
            for (tag, q) in &s.boundary_outflow {
                println!("  outflow through {tag}: {q:.6e} m^3/s");
            }
            println!("wrote {}", s.vtu);
            Ok(())
        }
        Command::Bench {
            which:
                Bench::Darcy {
                    case,
                    mesh,
                    n,
                    method,
                    solver,
                    mesh_file,
                    contrast,
                    json,
                },
        } => {
            let m: Method = method.parse()?;
            let params = SolverParams {
                solver: solver.parse::<LinearSolver>()?,
                ..Default::default()
            };
            let r = darcy_case(&case, &mesh, n, m, mesh_file.as_deref(), contrast, &params)?;
            if json {
                println!(
                    "{}",
                    serde_json::to_string(&r)
                        .map_err(|e| seepage::Error::problem(e.to_string()))?
                );
            } else {
                println!(
                    "{} {} {} n={} cells={} dofs={} err_p={:.3e} err_flux={:.3e} err_vel={:.3e} residual={:.1e} mass_balance={:.1e} t={:.3}s",
                    r.case, r.mesh, r.method, r.n, r.cells, r.dofs, r.err_p, r.err_flux, r.err_vel, r.residual, r.mass_balance_max, r.t_total_s
                );
            }
            Ok(())
        }
        Command::Bench {
            which: Bench::Delaunay {
                points, lattice, ..
            },
        } => print_json(&seepage::bench::delaunay_bench(points, lattice)?),
        Command::DefaultScene => {
            print!("{DEFAULT_SCENE}");
            Ok(())
        }
    })();
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
