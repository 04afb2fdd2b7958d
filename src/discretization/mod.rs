//! Local (per-cell) flux mass matrices. All three methods share the unknowns
//! (one flux per face, one pressure per cell) and the divergence (signed
//! cell-face incidence); they differ only in the local matrix M_K that
//! approximates  int_K mu K^-1 u . v  for local outward face fluxes, ordered as
//! `Mesh::cell_faces(c)`:
//! - `rt0`: exact integral of the Raviart-Thomas basis (simplices only) \[D1];
//! - `mvem`: lowest-order mixed virtual element / mimetic matrix \[D2];
//! - `tpfa`: diagonal matrix of inverse half transmissibilities \[D3], which
//!   turns the mixed system into the two-point flux finite volume scheme.

pub mod mvem;
pub mod rt0;
pub mod tpfa;

use crate::error::{Error, Result};
use crate::mesh::Mesh;
use crate::tensor::Permeability;
use nalgebra::DMatrix;

/// A discretization of the flux mass matrix.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    Rt0,
    Mvem,
    Tpfa,
}

impl Method {
    pub fn name(self) -> &'static str {
        match self {
            Method::Rt0 => "rt0",
            Method::Mvem => "mvem",
            Method::Tpfa => "tpfa",
        }
    }
}

impl std::str::FromStr for Method {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "rt0" => Ok(Method::Rt0),
            "mvem" => Ok(Method::Mvem),
            "tpfa" => Ok(Method::Tpfa),
            other => Err(Error::problem(format!(
                "unknown method '{other}' (rt0, mvem, tpfa)"
            ))),
        }
    }
}

/// Diagnostics gathered while building local matrices.
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
pub struct LocalWarnings {
    /// TPFA half transmissibilities that were not positive (K-orthogonality badly
    /// violated); their absolute value is used, as in MRST.
    pub tpfa_nonpositive_half_transmissibilities: usize,
    /// TPFA only: faces that are not K-orthogonal, where on either side K n
    /// and the line between the cell centres (to the face centroid on the
    /// boundary) are more than `tpfa::K_ORTHOGONALITY_WARN_DEG` apart \[D3]:
    /// TPFA is inconsistent there (its flux error does not vanish under
    /// refinement).
    pub tpfa_non_k_orthogonal_faces: usize,
    /// TPFA only: the largest of those angles \[degrees] over all faces ...
    pub tpfa_max_k_angle_deg: f64,
    /// ... and its face.
    pub tpfa_worst_k_angle_face: usize,
    /// Largest 1-norm condition estimate ||M_K||_1 ||M_K^-1||_1 of a local mass
    /// matrix (hybridized solvers only; 0 when not computed) ...
    pub max_local_condition: f64,
    /// ... and its cell.
    pub worst_condition_cell: usize,
    /// Cells whose local condition exceeds `CONDITION_WARN` (slivers, extreme
    /// anisotropy): the solve goes on, with fewer correct digits.
    pub ill_conditioned_cells: usize,
}

impl LocalWarnings {
    /// The warnings in words, one line each (empty when there is nothing to say).
    pub fn messages(&self) -> Vec<String> {
        let mut out = Vec::new();
        if self.tpfa_non_k_orthogonal_faces > 0 {
            out.push(format!(
                "TPFA: {} faces are not K-orthogonal (K n more than {} degree from the line between the cell centres); worst face {}: {:.1} degrees. TPFA is inconsistent there and its fluxes are off by O(1) however fine the mesh: use mvem or rt0",
                self.tpfa_non_k_orthogonal_faces,
                tpfa::K_ORTHOGONALITY_WARN_DEG,
                self.tpfa_worst_k_angle_face,
                self.tpfa_max_k_angle_deg
            ));
        }
        if self.tpfa_nonpositive_half_transmissibilities > 0 {
            out.push(format!(
                "TPFA: {} half transmissibilities were not positive; their absolute values were used",
                self.tpfa_nonpositive_half_transmissibilities
            ));
        }
        if self.ill_conditioned_cells > 0 {
            out.push(format!(
                "{} cells have a local mass matrix condition above {CONDITION_WARN:.0e} (worst cell {}: {:.1e}); their fluxes carry fewer correct digits",
                self.ill_conditioned_cells, self.worst_condition_cell, self.max_local_condition
            ));
        }
        out
    }
}

/// Local condition above which a cell is counted as ill-conditioned.
pub const CONDITION_WARN: f64 = 1e8;
/// Local condition above which a solve is refused: the cell's fluxes would
/// carry fewer than ~3 correct digits in double precision.
pub const CONDITION_REFUSE: f64 = 1e13;

/// The local mass matrix of cell `c` for `method`, with viscosity `mu`.
pub fn local_mass(
    mesh: &Mesh,
    c: usize,
    k: &Permeability,
    mu: f64,
    method: Method,
    warnings: &mut LocalWarnings,
) -> Result<DMatrix<f64>> {
    let n = mesh.cell_faces(c).len();
    let mut out = vec![0.0; n * n];
    local_mass_into(mesh, c, k, mu, method, warnings, &mut out)?;
    Ok(DMatrix::from_row_slice(n, n, &out))
}

/// `local_mass` written row-major into `out` (length n_f^2 for the cell's n_f
/// faces), without allocating: the hybridized solver calls it once per cell
/// and solve.
pub fn local_mass_into(
    mesh: &Mesh,
    c: usize,
    k: &Permeability,
    mu: f64,
    method: Method,
    warnings: &mut LocalWarnings,
    out: &mut [f64],
) -> Result<()> {
    match method {
        Method::Rt0 => rt0::mass_matrix_into(mesh, c, &k.inverse().scaled(mu), out),
        Method::Mvem => {
            mvem::mass_matrix_into(mesh, c, &k.inverse().scaled(mu), out);
            Ok(())
        }
        Method::Tpfa => {
            tpfa::mass_matrix_into(mesh, c, k, mu, warnings, out);
            Ok(())
        }
    }
}

/// Scratch of `n` values: on the stack for the usual cell sizes, on the heap
/// for large polyhedra.
pub(crate) fn with_scratch<R>(n: usize, f: impl FnOnce(&mut [f64]) -> R) -> R {
    const STACK: usize = 256;
    if n <= STACK {
        let mut buf = [0.0f64; STACK];
        f(&mut buf[..n])
    } else {
        f(&mut vec![0.0; n])
    }
}
