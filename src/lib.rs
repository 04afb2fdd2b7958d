//! `seepage`: Darcy flow in porous media with full permeability tensors.
//!
//! Layers, each depending only on those above it in this list:
//! `tensor` (geometry and K) -> `mesh` -> `quadrature` -> `discretization`
//! (RT0, MVEM, TPFA local matrices) -> `problem` -> `assembly` -> `solve` ->
//! `postprocess` (velocities, errors) ; `cases` (exact solutions), `vtu`
//! (output), `coupling` (the fluid-particle loop, where `pnm` and
//! `particles` meet) and `app` (scenes, jobs, benchmarks) sit on top; the CLI
//! in `main.rs` only parses arguments. `sparse` (matrices, Cholesky, AMG, CG)
//! sits below `solve` and `pnm`; `pnm` and `particles` never import each other.
//! `fvca` (the FVCA5 / FVCA6 benchmark tests as data) uses only `tensor`.
//!
//! # Quick start
//!
//! The types the API takes (nalgebra's, at the version this crate uses) are
//! re-exported at the crate root: `seepage::Vector3`, `seepage::Matrix3`,
//! `seepage::SVector`, ... and the whole crate as `seepage::nalgebra`.
//!
//! ## Darcy flow with a rotated tensor
//!
//! A box of tetrahedra, one anisotropic tensor with its principal axes turned
//! by R_z(30 deg) R_x(15 deg), and the linear pressure p(x) = p0 + G . x on the
//! whole boundary. A uniform flux q = -K G / mu is in the RT0 space
//! (docs/theory.md \[E1], \[E2]), so the solve reproduces it to round-off:
//! each cell pressure is p at the cell centroid, the outflow through x = 1 is
//! q_x times the unit face, and inflow and outflow balance.
//!
//! ```
//! use seepage::discretization::Method;
//! use seepage::mesh::generate::{structured, Distortion, Filling};
//! use seepage::postprocess::{outflow_per_tag, outflow_through_tag};
//! use seepage::problem::{Fluid, Problem};
//! use seepage::solve::{solve, SolverParams};
//! use seepage::tensor::Permeability;
//! use seepage::Vector3;
//!
//! let mesh = structured(&[6, 6, 6], &[0.0; 3], &[1.0; 3], Filling::Simplices, Distortion::None)?;
//! let k = Permeability::principal_3d_angles([1e-11, 2e-12, 5e-13], [30.0, 0.0, 15.0])?;
//! let water = Fluid { viscosity: 1e-3, density: 0.0, gravity: [0.0; 3] };
//! let mut problem = Problem::new(&mesh, vec![k; mesh.n_cells()], water)?;
//! let g = Vector3::new(-2e4, 5e3, 1e3); // pressure gradient [Pa/m]
//! let p = |x: &Vector3<f64>| 1e4 + g.dot(x);
//! problem.set_pressure_everywhere(p)?;
//! let sol = solve(&problem, Method::Rt0, &SolverParams::default())?;
//! for c in 0..mesh.n_cells() {
//!     assert!((sol.pressure[c] - p(&mesh.cell_centroid(c))).abs() < 1e-12 * 1e4);
//! }
//! let q = -k.apply(&g) / 1e-3; // Darcy flux [m/s]
//! let out = outflow_through_tag(&mesh, &sol.flux, "xmax")?;
//! assert!((out - q.x).abs() < 1e-12 * q.norm());
//! let net: f64 = outflow_per_tag(&mesh, &sol.flux).values().sum();
//! assert!(net.abs() < 1e-12 * q.norm());
//! # Ok::<(), seepage::Error>(())
//! ```
//!
//! ## A pore-network tensor from a packing
//!
//! 80 balls at random in the unit cube, one fluid cell that holds them all:
//! the cell tensor is symmetric positive definite with trace 3 kbar exactly,
//! and the exact overlap porosity is 1 - (ball volume) / (cell volume)
//! (docs/theory.md \[N8], \[N9]).
//!
//! ```
//! use seepage::pnm::{build, FluidCells, Packing, PnmParams};
//! use seepage::rng::Rng;
//! use seepage::Vector3;
//!
//! let mut rng = Rng::new(7);
//! let centers = (0..80)
//!     .map(|_| Vector3::new(rng.uniform(), rng.uniform(), rng.uniform()))
//!     .collect();
//! let radii: Vec<f64> = (0..80).map(|_| rng.range(0.02, 0.05)).collect();
//! let packing = Packing { centers, radii };
//! let cell = FluidCells::Grid { lo: [-0.5; 3], hi: [1.5; 3], n: [1, 1, 1] };
//! let res = build(&packing, &[], &[], &cell, &PnmParams::default())?;
//! let t = &res.cells[0];
//! assert!(t.pipes > 0.0 && !t.fallback);
//! assert!((t.k - t.k.transpose()).abs().max() <= 1e-15 * t.kbar);
//! assert!(t.k.symmetric_eigen().eigenvalues.min() > 0.0);
//! assert!((t.k.trace() - 3.0 * t.kbar).abs() <= 1e-12 * t.kbar);
//! let solid: f64 = packing.radii.iter().map(|r| 4.0 / 3.0 * std::f64::consts::PI * r.powi(3)).sum();
//! assert!((t.phi - (1.0 - solid / 8.0)).abs() < 1e-12);
//! assert_eq!(res.permeabilities()?.len(), 1); // checked SPD, as a Darcy problem takes them
//! # Ok::<(), seepage::Error>(())
//! ```
//!
//! ## A DEM step through the particle trait
//!
//! One sphere above a floor, driven through `ParticleBackend` as a fluid
//! coupler drives any engine. Before it reaches the floor, velocity Verlet
//! (docs/theory.md \[M5]) is exact for the constant weight: v = g t and
//! z = z0 - g t^2 / 2 to round-off; a fluid force equal to the weight then
//! holds the velocity.
//!
//! ```
//! use seepage::particles::{ContactModel, ContactParams, Damping, Engine, EngineConfig};
//! use seepage::particles::{ParticleBackend, ParticleInit, Stiffness, Wall};
//!
//! let contact = ContactParams {
//!     stiffness: Stiffness::Direct { kn: 1e5, ks: 1e5 },
//!     damping: Damping::Ratio { normal: 0.2, shear: 0.2 },
//!     friction: 0.5,
//!     rolling: 0.0,
//! };
//! let mut cfg = EngineConfig::new(ContactModel::uniform(contact)); // gravity -9.81 z
//! cfg.walls = vec![Wall::Plane { point: [0.0; 3], normal: [0.0, 0.0, 1.0], half_extent: None }];
//! let ball = ParticleInit {
//!     id: 1, position: [0.0, 0.0, 1.0], radius: 0.01, density: 2650.0, material: 0, velocity: [0.0; 3],
//! };
//! let mut engine = Engine::new(&[ball], cfg)?;
//! let dem: &mut dyn ParticleBackend = &mut engine;
//! dem.advance(0.2)?;
//! let t = dem.time();
//! assert!((dem.velocities()[0][2] + 9.81 * t).abs() < 1e-12);
//! assert!((dem.positions()[0][2] - (1.0 - 0.5 * 9.81 * t * t)).abs() < 1e-12);
//! let v = dem.velocities()[0];
//! dem.set_fluid_forces(&[[0.0, 0.0, 9.81 * dem.masses()[0]]], None)?;
//! dem.advance(0.1)?;
//! assert!((dem.velocities()[0][2] - v[2]).abs() < 1e-12);
//! # Ok::<(), seepage::Error>(())
//! ```
//!
//! Scenes (TOML) drive the same through `app`: `seepage run`, `seepage pnm`,
//! `seepage settle` and `seepage couple` (README.md).

// `!(x > 0.0)` is used on purpose: it is true for NaN, which must be rejected.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
// Index loops over faces/cells that address several parallel arrays read better.
#![allow(clippy::needless_range_loop)]

pub mod app;
pub mod assembly;
pub mod cases;
pub mod coupling;
pub mod cputime;
pub mod delaunay;
pub mod discretization;
pub mod error;
pub mod fvca;
pub mod mesh;
pub mod parallel;
pub mod particles;
pub mod pnm;
pub mod postprocess;
pub mod problem;
pub mod quadrature;
pub mod rng;
pub mod solve;
pub mod sparse;
pub mod tensor;
pub mod textio;
pub mod vtu;

pub use error::{Error, Result};

/// nalgebra, at the version the API is built on, so that a user's vectors
/// and matrices are the types the API takes (`tensor::Vec3` is
/// `Vector3<f64>`; the pore network takes `SVector<f64, D>`).
pub use nalgebra;
pub use nalgebra::{DMatrix, Matrix3, SVector, Vector2, Vector3};

/// `?` on a `TensorError` in a function returning `seepage::Result` gives
/// `Error::Tensor`. The impl sits here, above both modules, so that `error`
/// and `tensor` stay independent leaves of the layer order.
impl From<tensor::TensorError> for Error {
    fn from(e: tensor::TensorError) -> Self {
        Error::Tensor(Box::new(e))
    }
}
