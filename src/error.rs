//! One error type for the library. Every variant names the offending item
//! (cell id, face id, node id, file line, scene key) so that a user can find it.

use std::fmt;

/// Errors raised by `seepage`.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The mesh is invalid; the message names the cell, face or node.
    #[error("invalid mesh: {0}")]
    Mesh(String),
    /// A permeability tensor is invalid; names the cell and the eigenvalues.
    #[error("invalid permeability in cell {cell}: {reason}")]
    Permeability { cell: usize, reason: String },
    /// A problem definition (boundary conditions, sources, fluid) is invalid.
    #[error("invalid problem: {0}")]
    Problem(String),
    /// The linear solver failed or produced an unacceptable result.
    #[error("solver failed: {0}")]
    Solver(String),
    /// An iterative solver stopped at its iteration limit above its tolerance
    /// (a direct solver may still succeed).
    #[error("solver failed: {0}")]
    NotConverged(String),
    /// A file could not be parsed; names the file and, where known, the line.
    #[error("{file}{}: {message}", line.map(|l| format!(":{l}")).unwrap_or_default())]
    Parse {
        file: String,
        line: Option<usize>,
        message: String,
    },
    /// A scene file is invalid; names the key and, where known, the line.
    #[error("scene {file}: {message}")]
    Scene { file: String, message: String },
    /// Particle or pore-network input is invalid; names the particle, point or pore.
    #[error("pore network: {0}")]
    Pnm(String),
    /// Particle engine input or state is invalid; names the particle or wall.
    #[error("particles: {0}")]
    Particles(String),
    /// A permeability tensor was rejected where there is no cell to name: a
    /// `tensor::TensorError` passed on with `?`, kept as the source (downcast
    /// it for the reason). Boxed so that this module does not depend on
    /// `tensor`; the `From` impl is in lib.rs.
    #[error("invalid permeability tensor: {0}")]
    Tensor(#[source] Box<dyn std::error::Error + Send + Sync>),
    /// A run would need more memory than the machine has (the estimate
    /// and the memory available are in the message); refused before
    /// allocating.
    #[error("too large for this machine: {0}")]
    TooLarge(String),
    /// A requested feature is not implemented yet.
    #[error("not implemented: {0}")]
    NotImplemented(String),
    /// Input/output failure, with the path.
    #[error("I/O error on {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
}

impl Error {
    pub fn mesh(msg: impl fmt::Display) -> Self {
        Error::Mesh(msg.to_string())
    }
    pub fn problem(msg: impl fmt::Display) -> Self {
        Error::Problem(msg.to_string())
    }
    pub fn io(path: impl AsRef<std::path::Path>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.as_ref().display().to_string(),
            source,
        }
    }
}

/// Result alias used throughout the crate.
pub type Result<T> = std::result::Result<T, Error>;
