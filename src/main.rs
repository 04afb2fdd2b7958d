//! `seepage` command line: a thin layer over the library.

use clap::{Parser, Subcommand};
use seepage::app::bench::darcy_case;
use seepage::app::pnm_job::{PnmInputs, PnmJob};
use seepage::app::scene::{LoadedScene, DEFAULT_SCENE};
use seepage::discretization::Method;
use seepage::solve::{LinearSolver, SolverParams};
use std::path::PathBuf;
use std::process::ExitCode;

/// A comma-separated list of numbers (`--box`, `--wall-plane`, ...).
#[derive(Debug, Clone)]
struct Numbers(Vec<f64>);

fn numbers(s: &str) -> Result<Numbers, String> {
    s.split(',')
        .map(|v| {
            v.trim()
                .parse::<f64>()
                .map_err(|_| format!("'{v}' is not a number"))
        })
        .collect::<Result<_, _>>()
        .map(Numbers)
}

/// A comma-separated list of positive integers (`--cells`).
#[derive(Debug, Clone)]
struct Counts(Vec<usize>);

fn counts(s: &str) -> Result<Counts, String> {
    s.split(',')
        .map(|v| match v.trim().parse::<usize>() {
            Ok(n) if n > 0 => Ok(n),
            _ => Err(format!("'{v}' is not a positive integer")),
        })
        .collect::<Result<_, _>>()
        .map(Counts)
}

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
    /// Writes DIR/NAME.vtu and DIR/NAME.json; prints a summary, or the JSON
    /// summary with --json.
    #[command(allow_negative_numbers = true)]
    Run {
        /// Scene file (TOML; README.md lists the keys); default: the embedded scene.
        scene: Option<PathBuf>,
        /// Output directory (overrides output.dir of the scene).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Print the JSON summary (the content of NAME.json) on one line instead.
        #[arg(long)]
        json: bool,
    },
    /// Benchmarks.
    Bench {
        /// Which benchmark.
        #[command(subcommand)]
        which: Bench,
    },
    /// Per-cell permeability tensors from a particle packing (pore-network
    /// model, Cao et al. section 2). Writes DIR/tensors.csv, DIR/network.vtu
    /// and DIR/cells.vtu; prints one JSON report with --json.
    #[command(allow_negative_numbers = true)]
    Pnm {
        /// Particle file: x y z r per line (2D: x y r), whitespace or commas.
        #[arg(long)]
        particles: PathBuf,
        /// Cell grid box X0,Y0,Z0,X1,Y1,Z1 (2D: X0,Y0,X1,Y1).
        #[arg(long = "box", allow_hyphen_values = true, value_parser = numbers)]
        bbox: Numbers,
        /// Cell counts NX,NY,NZ (2D: NX,NY); their number sets the dimension.
        #[arg(long, allow_hyphen_values = true, value_parser = counts)]
        cells: Counts,
        /// The faces of the box are walls of the specimen: they bound the
        /// pores and give particle-wall contact points (docs/pnm.md).
        #[arg(long)]
        box_walls: bool,
        /// A plane wall PX,PY,PZ,NX,NY,NZ (2D: PX,PY,NX,NY), normal into the
        /// fluid; repeatable.
        #[arg(long, allow_hyphen_values = true, value_parser = numbers)]
        wall_plane: Vec<Numbers>,
        /// A cylinder wall with the fluid inside: PX,PY,PZ,AX,AY,AZ,R (point
        /// on the axis, axis direction, radius; 2D: a circle CX,CY,R);
        /// repeatable.
        #[arg(long, allow_hyphen_values = true, value_parser = numbers)]
        wall_cylinder: Vec<Numbers>,
        /// A particle within this fraction of its radius from a wall touches it.
        #[arg(long, default_value_t = 0.05)]
        wall_contact_gap: f64,
        /// Also compute the network-flow permeability of the box (Poiseuille
        /// conductances, pore pressures solved on the network).
        #[arg(long)]
        network_flow: bool,
        /// Boundary-layer width of the network-flow solve at faces where the
        /// network ends (default: one mean network-particle diameter).
        #[arg(long)]
        flow_margin: Option<f64>,
        /// Shape of the cell tensors: eq22 (the paper) or network (the
        /// network-flow tensor of each cell).
        #[arg(long, default_value = "eq22")]
        model: String,
        /// Magnitude of the cell tensors: kozeny-carman (the paper) or network.
        #[arg(long, default_value = "kozeny-carman")]
        magnitude: String,
        /// Output directory.
        #[arg(long, default_value = "seepage-out/pnm")]
        out: PathBuf,
        /// Print one JSON report (default: a one-line summary and the warnings).
        #[arg(long)]
        json: bool,
        /// Drop Delaunay simplices with sphericity below this (paper Eq. 1).
        #[arg(long, default_value_t = 0.1)]
        sphericity: f64,
        /// Build the network from particles of at least this radius only.
        #[arg(long)]
        network_radius_min: Option<f64>,
        /// Extra radius-0 network points (wall contacts): D coordinates a line.
        #[arg(long)]
        extra_points: Option<PathBuf>,
        /// overlap (exact sphere-cell volumes) or centroid.
        #[arg(long, default_value = "overlap")]
        porosity: String,
        /// global or cell: the mean radius in Kozeny-Carman.
        #[arg(long, default_value = "global")]
        mean_radius: String,
        /// BACON curvature exponent n for unequal pores.
        #[arg(long, default_value_t = 1.0)]
        bacon_n: f64,
        /// BACON angle beta in degrees.
        #[arg(long, default_value_t = 45.0)]
        bacon_beta_deg: f64,
        /// Skip DIR/network.vtu (large for millions of particles).
        #[arg(long)]
        no_network_vtu: bool,
    },
    /// Generate and settle a particle specimen (TOML scene), writing the
    /// particles as VTU and CSV, a JSON summary and a checkpoint.
    #[command(allow_negative_numbers = true)]
    Settle {
        /// Specimen scene file (TOML; see scenes/specimen_gap_graded.toml).
        scene: PathBuf,
        /// Output directory (overrides output.dir of the scene).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Continue from OUT/NAME.ckpt if it exists.
        #[arg(long)]
        resume: bool,
    },
    /// Run a coupled fluid-particle scene (TOML; see scenes/pfc_box.toml):
    /// the Darcy re-solves, fluid forces and DEM steps of the coupled loop,
    /// writing a time series, the eroded particles, a ParaView series and a
    /// checkpoint as it goes.
    #[command(allow_negative_numbers = true)]
    Couple {
        /// Coupled scene file (TOML).
        scene: PathBuf,
        /// DEM steps (overrides run.steps); 0 evaluates the state at t = 0.
        #[arg(long)]
        steps: Option<u64>,
        /// Permeability model (overrides coupling.mode).
        #[arg(long, value_enum)]
        mode: Option<seepage::app::couple::Mode>,
        /// Output directory (overrides output.dir of the scene).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Continue from OUT/NAME.ckpt if it exists.
        #[arg(long)]
        resume: bool,
        /// Print the summary as one JSON line (last line of stdout).
        #[arg(long)]
        json: bool,
        /// Particle back end (overrides dem.backend); lammps needs a build
        /// with `--features lammps` and runs under `mpirun -np N`.
        #[arg(long, value_enum)]
        backend: Option<seepage::app::particles::BackendKind>,
    },
    /// Print the embedded default scene.
    DefaultScene,
}

#[derive(Subcommand)]
enum Bench {
    /// Solve a catalogue case with an exact solution and report errors and times.
    #[command(allow_negative_numbers = true)]
    Darcy {
        /// fvca5-1, fvca6-1, aniso-rot, aniso-rot-3d, layered
        #[arg(long)]
        case: String,
        /// quad, tri, hex, tet, with -perturbed, -distorted or -kershaw; tri-unstructured
        #[arg(long, default_value = "tet")]
        mesh: String,
        /// Cells per side of the unit square or cube.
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
    /// One FVCA5 / FVCA6 benchmark test on an official mesh family: every
    /// level, the benchmark's output table (docs/fvca.md).
    Fvca {
        /// fvca5-1.1, fvca5-1.2, fvca5-2-1e5, fvca5-2-1e6, fvca5-3 .. fvca5-9,
        /// fvca6-1, fvca6-2, fvca6-3, fvca6-5
        #[arg(long)]
        test: String,
        /// Mesh family, e.g. mesh1, mesh4_1, mesh3 (read from .typ2), tet,
        /// hexa, dkershaw, bls, dbls (default: the test's first family).
        #[arg(long)]
        family: Option<String>,
        /// rt0 (simplices only), mvem or tpfa
        #[arg(long, default_value = "mvem")]
        method: String,
        /// Folder holding FVCA5/ and FVCA6/ (the small levels ship in meshes/fvca).
        #[arg(long, default_value = "meshes/fvca")]
        mesh_dir: PathBuf,
        /// Levels to run, e.g. 1-4 or 3 (default: all the folder has).
        #[arg(long)]
        levels: Option<String>,
        /// Also run the fine reference mesh the benchmark names (test 4: mesh5_ref).
        #[arg(long)]
        reference: bool,
        /// Write the table as CSV to this file.
        #[arg(long)]
        csv: Option<PathBuf>,
        /// Print one JSON object (default: the markdown table).
        #[arg(long)]
        json: bool,
    },
    /// Time the built-in DEM engine on a settled bed with the reference model
    /// of shared/data/README.md (kn = 2e4 N/m, dt = 2e-5 s, open box).
    #[command(allow_negative_numbers = true)]
    Dem {
        /// Bed file: x y z r per line.
        #[arg(long)]
        bed: PathBuf,
        /// Time steps to run.
        #[arg(long, default_value_t = 1000)]
        steps: u64,
        /// Worker threads.
        #[arg(long, default_value_t = 1)]
        threads: usize,
        /// Print one JSON object (the only output format).
        #[arg(long)]
        json: bool,
    },
    /// Time the 3D Delaunay tetrahedralization of random or lattice points.
    #[command(allow_negative_numbers = true)]
    Delaunay {
        /// Number of points (uniform random in the unit cube, fixed seed).
        #[arg(long)]
        points: usize,
        /// A simple cubic lattice of round(points^(1/3)) points a side instead.
        #[arg(long)]
        lattice: bool,
        /// Lattice spacing h: points at h (i + 1/2) instead of integers.
        #[arg(long)]
        spacing: Option<f64>,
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
        Command::Run { scene, out, json } => {
            let loaded = match &scene {
                Some(p) => LoadedScene::from_file(p)?,
                None => LoadedScene::from_str(DEFAULT_SCENE, "<default scene>", PathBuf::new())?,
            };
            let s = loaded.run(out.as_deref())?;
            if json {
                return print_json(&s);
            }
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
            println!(
                "viscosity {:e} Pa s ({})",
                s.fluid.viscosity, s.viscosity_source
            );
            for w in &s.warnings {
                println!("warning: {w}");
            }
            if let Some(r) = &s.pnm {
                println!(
                    "pore network: {} particles, {} pores, {} pipes A + {} B, {} cells ({} without pipes)",
                    r.particles, r.pores, r.pipes_a, r.pipes_b, r.cells, r.cells_fallback
                );
                for w in &r.warnings {
                    println!("  warning: {w}");
                }
            }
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
                for w in &r.warnings {
                    println!("warning: {w}");
                }
            }
            Ok(())
        }
        Command::Bench {
            which:
                Bench::Fvca {
                    test,
                    family,
                    method,
                    mesh_dir,
                    levels,
                    reference,
                    csv,
                    json,
                },
        } => {
            let job = seepage::app::fvca::Job {
                test: &test,
                family: family.as_deref(),
                method: method.parse()?,
                mesh_dir: &mesh_dir,
                levels: levels.as_deref(),
                reference,
                csv: csv.as_deref(),
            };
            let table = job.run()?;
            if json {
                return print_json(&table);
            }
            print!("{}", table.markdown());
            Ok(())
        }
        Command::Bench {
            which:
                Bench::Delaunay {
                    points,
                    lattice,
                    spacing,
                    ..
                },
        } => print_json(&seepage::app::bench::delaunay_bench(
            points, lattice, spacing,
        )?),
        Command::Pnm {
            particles,
            bbox,
            cells,
            out,
            json,
            sphericity,
            network_radius_min,
            extra_points,
            porosity,
            mean_radius,
            bacon_n,
            bacon_beta_deg,
            no_network_vtu,
            box_walls,
            wall_plane,
            wall_cylinder,
            wall_contact_gap,
            network_flow,
            flow_margin,
            model,
            magnitude,
        } => {
            let mut params = seepage::pnm::PnmParams::default();
            params.network.sphericity_min = sphericity;
            params.network.bacon.n = bacon_n;
            params.network.bacon.beta = bacon_beta_deg.to_radians();
            params.network_radius_min = network_radius_min;
            params.porosity = porosity.parse()?;
            params.mean_radius = mean_radius.parse()?;
            params.wall_contact_gap = wall_contact_gap;
            params.model = model.parse()?;
            params.magnitude = magnitude.parse()?;
            params.flow_margin = flow_margin;
            let job = PnmJob {
                inputs: PnmInputs {
                    particles,
                    extra_points,
                    box_walls,
                    wall_planes: wall_plane.into_iter().map(|w| w.0).collect(),
                    wall_cylinders: wall_cylinder.into_iter().map(|w| w.0).collect(),
                },
                bbox: bbox.0,
                cells: cells.0,
                params,
                out: out.clone(),
                network_vtu: !no_network_vtu,
                network_flow,
            };
            let report = job.run()?;
            if json {
                print_json(&report)
            } else {
                println!(
                    "{} particles -> {} simplices ({} flat removed), {} pores ({} merged), {} pipes A + {} B; {} cells ({} fallback) in {:.3} s",
                    report["particles"], report["tetrahedra"], report["flat_removed"], report["pores"],
                    report["merged_c"], report["pipes_a"], report["pipes_b"], report["cells"],
                    report["cells_fallback"], report["t_total_s"].as_f64().unwrap_or(f64::NAN)
                );
                for w in report["warnings"].as_array().into_iter().flatten() {
                    println!("warning: {}", w.as_str().unwrap_or_default());
                }
                println!("wrote {}", out.display());
                Ok(())
            }
        }
        Command::Bench {
            which:
                Bench::Dem {
                    bed,
                    steps,
                    threads,
                    ..
                },
        } => print_json(&seepage::app::bench::dem_bench(&bed, steps, threads)?),
        Command::Settle { scene, out, resume } => {
            let sc = seepage::app::dem_scene::SpecimenScene::from_file(&scene)?;
            let base = scene
                .parent()
                .map(std::path::Path::to_path_buf)
                .unwrap_or_default();
            let s = sc.run(&base, out.as_deref(), resume, true)?;
            println!(
                "{}: {} particles settled to t = {:.3} s ({} steps of {:.3e} s{}), kinetic energy {:.3e} J, coordination number {:.3}",
                scene.display(),
                s.particles,
                s.time,
                s.steps,
                s.dt,
                s.resumed_from.map(|t| format!(", resumed at {t:.3} s")).unwrap_or_default(),
                s.kinetic_energy,
                s.coordination_number
            );
            println!("wrote {} and the series {}", s.vtu, s.pvd);
            Ok(())
        }
        Command::Couple {
            scene,
            steps,
            mode,
            out,
            resume,
            json,
            backend,
        } => {
            seepage::app::particles::share_cores_between_ranks();
            let sc = seepage::app::couple::CoupledScene::from_file(&scene)?;
            let opts = seepage::app::couple::CoupleOptions {
                steps,
                mode,
                out,
                resume,
                progress: !json,
                backend,
            };
            // On an error the process exits without ending MPI: mpirun then
            // stops the other ranks (a barrier here could wait for ever).
            let s = sc.run(&opts)?;
            // MPI (LAMMPS) ends once its instances are gone.
            seepage::app::particles::finish();
            if s.rank != 0 {
                return Ok(());
            }
            if json {
                println!(
                    "{}",
                    serde_json::to_string(&s)
                        .map_err(|e| seepage::Error::problem(e.to_string()))?
                );
            } else {
                println!(
                    "{}: {:?} mode, {} steps to t = {:.4e} s: {} particles, {} eroded; max displacement {:.3e} m, max flux {:.3e} m/s, max pressure {:.4} Pa; {:.1} s",
                    scene.display(),
                    s.mode,
                    s.row.steps,
                    s.row.t,
                    s.row.particles,
                    s.row.eroded_count,
                    s.row.max_displacement,
                    s.row.max_velocity,
                    s.row.max_pressure,
                    s.t_wall_s
                );
                println!("wrote {}, {} and {}", s.series, s.pvd, s.checkpoint);
                for w in &s.warnings {
                    eprintln!("warning: {w}");
                }
            }
            Ok(())
        }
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

#[cfg(test)]
mod tests {
    use super::Cli;
    use clap::CommandFactory;

    /// The arguments of `cmd` and of all its subcommands that have no help
    /// text, as "command path: --name".
    fn undocumented(cmd: &clap::Command, path: &str, out: &mut Vec<String>) {
        for a in cmd.get_arguments() {
            let builtin = matches!(a.get_id().as_str(), "help" | "version");
            if !builtin && a.get_help().is_none_or(|h| h.to_string().trim().is_empty()) {
                out.push(format!("{path}: {}", a.get_id()));
            }
        }
        for sub in cmd.get_subcommands() {
            if sub.get_about().is_none() {
                out.push(format!("{path} {}: no about text", sub.get_name()));
            }
            undocumented(sub, &format!("{path} {}", sub.get_name()), out);
        }
    }

    #[test]
    fn every_argument_and_subcommand_has_help() {
        let cmd = Cli::command();
        cmd.clone().debug_assert();
        let mut missing = Vec::new();
        undocumented(&cmd, "seepage", &mut missing);
        assert!(missing.is_empty(), "without help text: {missing:?}");
        // The walk sees the arguments: e.g. `bench darcy --contrast`.
        let darcy = cmd
            .find_subcommand("bench")
            .and_then(|b| b.find_subcommand("darcy"))
            .expect("bench darcy");
        assert!(darcy.get_arguments().any(|a| a.get_id() == "contrast"));
    }
}
