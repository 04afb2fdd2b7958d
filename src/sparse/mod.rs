//! Sparse linear algebra shared by the Darcy solvers and the pore-network
//! flow: the `Csr` matrix and its kernels, sparse Cholesky with
//! fill-reducing orderings, smoothed-aggregation AMG and preconditioned CG.
//! It knows nothing of meshes or physics.

pub mod amg;
pub mod cg;
pub mod cholesky;
pub mod csr;
pub mod ordering;

pub use cg::{pcg, pcg_from, CgInfo, Preconditioner};
pub use csr::{Col, Csr};
