//! A steady Darcy problem on a mesh [E1]:
//!   q = -(K/mu)(grad p - rho g),  div q = f,
//!   p = p_D on Gamma_D,  q . n = g_N on Gamma_N.
//! Boundary faces without a condition are no-flow (g_N = 0).

use crate::error::{Error, Result};
use crate::mesh::Mesh;
use crate::quadrature;
use crate::tensor::{Permeability, Vec3};
use rayon::prelude::*;

/// Fluid properties. Defaults: viscosity 1, density 0, no gravity (the
/// dimensionless setting of the benchmark cases).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Fluid {
    /// Dynamic viscosity mu [Pa s].
    pub viscosity: f64,
    /// Density rho [kg/m^3].
    pub density: f64,
    /// Gravity vector g [m/s^2].
    pub gravity: [f64; 3],
}

impl Default for Fluid {
    fn default() -> Self {
        Fluid {
            viscosity: 1.0,
            density: 0.0,
            gravity: [0.0; 3],
        }
    }
}

/// Condition on one boundary face, in integrated form.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FaceCondition {
    /// Mean pressure on the face [Pa].
    Pressure(f64),
    /// Outward volumetric flux through the face [m^3/s] (flux density times area).
    OutwardFlux(f64),
}

/// A problem ready to be discretized.
#[derive(Debug, Clone)]
pub struct Problem<'m> {
    pub mesh: &'m Mesh,
    pub permeability: Vec<Permeability>,
    pub fluid: Fluid,
    /// Per face; `None` on interior faces and no-flow boundary faces.
    pub face_condition: Vec<Option<FaceCondition>>,
    /// Integrated source per cell, int_K f [m^3/s].
    pub cell_source: Vec<f64>,
}

impl<'m> Problem<'m> {
    /// Checks that the tensor field matches the mesh and the fluid is physical.
    pub fn new(mesh: &'m Mesh, permeability: Vec<Permeability>, fluid: Fluid) -> Result<Self> {
        let problem = Problem {
            mesh,
            permeability,
            fluid,
            face_condition: vec![None; mesh.n_faces()],
            cell_source: vec![0.0; mesh.n_cells()],
        };
        problem.validate()?;
        Ok(problem)
    }

    /// Checks the sizes against the mesh, the tensors' dimension, the fluid,
    /// and that every boundary value and source is finite.
    pub fn validate(&self) -> Result<()> {
        let (mesh, permeability, fluid) = (self.mesh, &self.permeability, &self.fluid);
        if permeability.len() != mesh.n_cells() {
            return Err(Error::problem(format!(
                "{} permeability tensors for {} cells",
                permeability.len(),
                mesh.n_cells()
            )));
        }
        if let Some(c) = permeability.iter().position(|k| k.dim() != mesh.dim()) {
            return Err(Error::Permeability {
                cell: c,
                reason: format!(
                    "{}D tensor in a {}D mesh",
                    permeability[c].dim(),
                    mesh.dim()
                ),
            });
        }
        if !(fluid.viscosity > 0.0 && fluid.viscosity.is_finite()) {
            return Err(Error::problem(format!(
                "viscosity must be positive, got {}",
                fluid.viscosity
            )));
        }
        if !fluid.density.is_finite() || fluid.gravity.iter().any(|g| !g.is_finite()) {
            return Err(Error::problem("density and gravity must be finite"));
        }
        if mesh.dim() == 2 && fluid.gravity[2] != 0.0 {
            return Err(Error::problem(
                "a 2D problem cannot have a z component of gravity",
            ));
        }
        if self.face_condition.len() != mesh.n_faces() || self.cell_source.len() != mesh.n_cells() {
            return Err(Error::problem(format!(
                "{} face conditions and {} sources for {} faces and {} cells",
                self.face_condition.len(),
                self.cell_source.len(),
                mesh.n_faces(),
                mesh.n_cells()
            )));
        }
        for (f, c) in self.face_condition.iter().enumerate() {
            match c {
                Some(FaceCondition::Pressure(v)) | Some(FaceCondition::OutwardFlux(v))
                    if !v.is_finite() =>
                {
                    return Err(Error::problem(format!(
                        "boundary value {v} on face {f} is not finite"
                    )));
                }
                Some(_) if !mesh.is_boundary_face(f) => {
                    return Err(Error::problem(format!(
                        "face {f} carries a boundary condition but is interior"
                    )));
                }
                _ => {}
            }
        }
        if let Some(c) = self.cell_source.iter().position(|s| !s.is_finite()) {
            return Err(Error::problem(format!("source in cell {c} is not finite")));
        }
        Ok(())
    }

    /// The gravity term of face `f` seen from cell `c` (local outward basis),
    /// rho g . (x_f - x_c) [E2]: exact for hydrostatic states on every method.
    pub fn gravity_load(&self, c: usize, f: usize) -> f64 {
        let rho_g = Vec3::from(self.fluid.gravity) * self.fluid.density;
        rho_g.dot(&(self.mesh.face_centroid(f) - self.mesh.cell_centroid(c)))
    }

    /// Fails unless some face carries a pressure: otherwise the pressure is
    /// determined only up to a constant.
    pub fn require_pressure_condition(&self) -> Result<()> {
        if self
            .face_condition
            .iter()
            .any(|c| matches!(c, Some(FaceCondition::Pressure(_))))
        {
            Ok(())
        } else {
            Err(Error::problem(
                "no pressure boundary condition: the pressure would be determined only up to a constant",
            ))
        }
    }

    fn tagged_boundary(&self, tag: &str) -> Result<Vec<usize>> {
        let faces = self.mesh.faces_with_tag(tag);
        if faces.is_empty() {
            return Err(Error::problem(format!(
                "boundary tag '{tag}' has no faces (tags: {:?})",
                self.mesh.tag_names()
            )));
        }
        if let Some(&f) = faces.iter().find(|&&f| !self.mesh.is_boundary_face(f)) {
            return Err(Error::problem(format!(
                "tag '{tag}' includes interior face {f}"
            )));
        }
        Ok(faces)
    }

    /// Pressure p_D(x) on the faces tagged `tag` (face means by quadrature).
    pub fn set_pressure(&mut self, tag: &str, p: impl Fn(&Vec3) -> f64) -> Result<()> {
        for f in self.tagged_boundary(tag)? {
            let v = quadrature::face_mean(self.mesh, f, &p);
            if !v.is_finite() {
                return Err(Error::problem(format!(
                    "pressure on face {f} (tag '{tag}') is not finite"
                )));
            }
            self.face_condition[f] = Some(FaceCondition::Pressure(v));
        }
        Ok(())
    }
    /// Pressure p_D(x) on every boundary face.
    pub fn set_pressure_everywhere(&mut self, p: impl Fn(&Vec3) -> f64) -> Result<()> {
        for f in self.mesh.boundary_faces().collect::<Vec<_>>() {
            let v = quadrature::face_mean(self.mesh, f, &p);
            if !v.is_finite() {
                return Err(Error::problem(format!(
                    "pressure on face {f} is not finite"
                )));
            }
            self.face_condition[f] = Some(FaceCondition::Pressure(v));
        }
        Ok(())
    }
    /// Outward flux density g_N [m/s] on the faces tagged `tag`.
    pub fn set_flux(&mut self, tag: &str, g: f64) -> Result<()> {
        if !g.is_finite() {
            return Err(Error::problem(format!("flux on tag '{tag}' is not finite")));
        }
        for f in self.tagged_boundary(tag)? {
            self.face_condition[f] = Some(FaceCondition::OutwardFlux(g * self.mesh.face_area(f)));
        }
        Ok(())
    }
    /// Volumetric source density f(x) [1/s], integrated per cell.
    pub fn set_source(&mut self, f: impl Fn(&Vec3) -> f64 + Sync) -> Result<()> {
        let mesh = self.mesh;
        let v: Vec<f64> = (0..mesh.n_cells())
            .into_par_iter()
            .map(|c| quadrature::integrate_cell(mesh, c, &f))
            .collect();
        if let Some(c) = v.iter().position(|x| !x.is_finite()) {
            return Err(Error::problem(format!("source in cell {c} is not finite")));
        }
        self.cell_source = v;
        Ok(())
    }
}
