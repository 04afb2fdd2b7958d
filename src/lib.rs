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
//!
//! # Quick start
//!
//! A box of tetrahedra with a diagonal tensor, pressure 1 Pa on x = 0 and 0
//! on x = 1, no flow elsewhere: RT0 gives the uniform Darcy flux
//! K_xx / mu x 1 Pa/m through x = 1 to round-off.
//!
//! ```
//! use seepage::discretization::Method;
//! use seepage::mesh::generate::{structured, Distortion, Filling};
//! use seepage::problem::{Fluid, Problem};
//! use seepage::solve::{solve, SolverParams};
//! use seepage::tensor::Permeability;
//!
//! let mesh = structured(&[6, 6, 6], &[0.0; 3], &[1.0; 3], Filling::Simplices, Distortion::None)?;
//! let k = Permeability::diagonal(&[2e-12, 1e-12, 5e-13])?;
//! let water = Fluid { viscosity: 1e-3, density: 0.0, gravity: [0.0; 3] };
//! let mut problem = Problem::new(&mesh, vec![k; mesh.n_cells()], water)?;
//! problem.set_pressure("xmin", |_| 1.0)?;
//! problem.set_pressure("xmax", |_| 0.0)?;
//! let sol = solve(&problem, Method::Rt0, &SolverParams::default())?;
//! let outflow: f64 = mesh.faces_with_tag("xmax").iter().map(|&f| sol.flux[f]).sum();
//! assert!((outflow - 2e-9).abs() < 1e-9 * 2e-9);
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

/// `?` on a `TensorError` in a function returning `seepage::Result` gives
/// `Error::Tensor`. The impl sits here, above both modules, so that `error`
/// and `tensor` stay independent leaves of the layer order.
impl From<tensor::TensorError> for Error {
    fn from(e: tensor::TensorError) -> Self {
        Error::Tensor(Box::new(e))
    }
}
