//! `seepage`: Darcy flow in porous media with full permeability tensors.
//!
//! Layers, each depending only on those above it in this list:
//! `tensor` (geometry and K) -> `mesh` -> `quadrature` -> `discretization`
//! (RT0, MVEM, TPFA local matrices) -> `problem` -> `assembly` -> `solve` ->
//! `postprocess` (velocities, errors) ; `cases` (exact solutions), `vtu`
//! (output) and `app` (scenes, jobs, benchmarks) sit on top; the CLI in
//! `main.rs` only parses arguments. `sparse` (matrices, Cholesky, AMG, CG)
//! sits below `solve` and `pnm`; `pnm` and `particles` never import each other.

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
