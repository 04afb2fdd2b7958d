//! A steady Darcy problem on a mesh \[E1]:
//!   q = -(K/mu)(grad p - rho g),  div q = f,
//!   p = p_D on Gamma_D,  q . n = g_N on Gamma_N.
//! Boundary faces without a condition are no-flow (g_N = 0). Without any
//! pressure condition (pure Neumann) the data must balance and the pressure
//! is the one of zero mean \[E3].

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
    /// Mean pressure on the face \[Pa].
    Pressure(f64),
    /// Outward volumetric flux through the face [m^3/s] (flux density times area).
    OutwardFlux(f64),
}

/// How the level of the pressure is fixed \[E3].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PressureLevel {
    /// Some boundary face carries a pressure condition.
    Boundary,
    /// No face does (pure Neumann); the sources balance the boundary
    /// outflow, and the solution is the one whose cell pressures have zero
    /// volume-weighted mean.
    ZeroMean,
}

/// A pure Neumann problem is refused when its sources and boundary outflow
/// differ by more than this fraction of their summed magnitudes \[E3]
/// (round-off in the sums is ~1e-16 per term).
pub const NEUMANN_IMBALANCE_TOL: f64 = 1e-10;

/// A problem ready to be discretized.
///
/// The fields are private: every way to change a problem goes through a
/// setter that validates its input before it changes anything, so a
/// `Problem` is always consistent with its mesh (one tensor of the mesh's
/// dimension per cell, finite sources, conditions only on boundary faces,
/// a physical fluid) and a failed setter leaves it as it was.
#[derive(Debug, Clone)]
pub struct Problem<'m> {
    mesh: &'m Mesh,
    permeability: Vec<Permeability>,
    fluid: Fluid,
    /// Per face; `None` on interior faces and no-flow boundary faces.
    face_condition: Vec<Option<FaceCondition>>,
    /// Integrated source per cell, int_K f [m^3/s].
    cell_source: Vec<f64>,
}

impl<'m> Problem<'m> {
    /// A problem without sources and with no-flow boundaries; checks that
    /// the tensor field matches the mesh and the fluid is physical.
    pub fn new(mesh: &'m Mesh, permeability: Vec<Permeability>, fluid: Fluid) -> Result<Self> {
        check_permeability(mesh, &permeability)?;
        check_fluid(mesh, &fluid)?;
        Ok(Problem {
            mesh,
            permeability,
            fluid,
            face_condition: vec![None; mesh.n_faces()],
            cell_source: vec![0.0; mesh.n_cells()],
        })
    }

    /// The mesh.
    pub fn mesh(&self) -> &'m Mesh {
        self.mesh
    }
    /// One permeability tensor per cell.
    pub fn permeability(&self) -> &[Permeability] {
        &self.permeability
    }
    /// The fluid.
    pub fn fluid(&self) -> &Fluid {
        &self.fluid
    }
    /// The condition of each face (`None` on interior and no-flow faces).
    pub fn face_conditions(&self) -> &[Option<FaceCondition>] {
        &self.face_condition
    }
    /// The integrated source of each cell, int_K f [m^3/s].
    pub fn cell_sources(&self) -> &[f64] {
        &self.cell_source
    }

    /// Replaces the tensor field (one per cell, of the mesh's dimension);
    /// on an error the problem is unchanged.
    pub fn set_permeability(&mut self, permeability: Vec<Permeability>) -> Result<()> {
        check_permeability(self.mesh, &permeability)?;
        self.permeability = permeability;
        Ok(())
    }
    /// Replaces the fluid; on an error the problem is unchanged.
    pub fn set_fluid(&mut self, fluid: Fluid) -> Result<()> {
        check_fluid(self.mesh, &fluid)?;
        self.fluid = fluid;
        Ok(())
    }
    /// Sets (or with `None` removes) the condition of boundary face `f`.
    /// Refused, leaving the problem unchanged, for a face that does not
    /// exist or is interior, and for a value that is not finite.
    pub fn set_face_condition(&mut self, f: usize, condition: Option<FaceCondition>) -> Result<()> {
        if f >= self.mesh.n_faces() {
            return Err(Error::problem(format!(
                "face {f} does not exist (the mesh has {} faces)",
                self.mesh.n_faces()
            )));
        }
        match condition {
            Some(FaceCondition::Pressure(v)) | Some(FaceCondition::OutwardFlux(v))
                if !v.is_finite() =>
            {
                return Err(Error::problem(format!(
                    "boundary value {v} on face {f} is not finite"
                )));
            }
            Some(_) if !self.mesh.is_boundary_face(f) => {
                return Err(Error::problem(format!(
                    "face {f} is interior and cannot carry a boundary condition"
                )));
            }
            _ => {}
        }
        self.face_condition[f] = condition;
        Ok(())
    }
    /// Sets the integrated source of cell `c`, int_K f [m^3/s]; refused
    /// (problem unchanged) for a cell that does not exist or a value that is
    /// not finite.
    pub fn set_cell_source(&mut self, c: usize, total: f64) -> Result<()> {
        if c >= self.mesh.n_cells() {
            return Err(Error::problem(format!(
                "cell {c} does not exist (the mesh has {} cells)",
                self.mesh.n_cells()
            )));
        }
        if !total.is_finite() {
            return Err(Error::problem(format!(
                "source in cell {c} is not finite ({total})"
            )));
        }
        self.cell_source[c] = total;
        Ok(())
    }
    /// Replaces all integrated cell sources (one per cell, all finite); on
    /// an error the problem is unchanged.
    pub fn set_cell_sources(&mut self, totals: Vec<f64>) -> Result<()> {
        if totals.len() != self.mesh.n_cells() {
            return Err(Error::problem(format!(
                "{} sources for {} cells",
                totals.len(),
                self.mesh.n_cells()
            )));
        }
        if let Some(c) = totals.iter().position(|s| !s.is_finite()) {
            return Err(Error::problem(format!(
                "source in cell {c} is not finite ({}; no source was changed)",
                totals[c]
            )));
        }
        self.cell_source = totals;
        Ok(())
    }

    /// The gravity term of face `f` seen from cell `c` (local outward basis),
    /// rho g . (x_f - x_c) \[E2]: exact for hydrostatic states on every method.
    pub fn gravity_load(&self, c: usize, f: usize) -> f64 {
        let rho_g = Vec3::from(self.fluid.gravity) * self.fluid.density;
        rho_g.dot(&(self.mesh.face_centroid(f) - self.mesh.cell_centroid(c)))
    }

    /// How the pressure level is fixed: by pressure faces, or, for a pure
    /// Neumann problem, by a zero mean \[E3]. A pure Neumann problem is
    /// refused if its data are incompatible (`neumann_compatibility`) or its
    /// mesh falls apart into pieces not joined by faces (each would have a
    /// free pressure level).
    pub fn pressure_level(&self) -> Result<PressureLevel> {
        if self
            .face_condition
            .iter()
            .any(|c| matches!(c, Some(FaceCondition::Pressure(_))))
        {
            return Ok(PressureLevel::Boundary);
        }
        self.neumann_compatibility()?;
        let parts = self.mesh_parts();
        if parts > 1 {
            return Err(Error::problem(format!(
                "no pressure condition and a mesh of {parts} pieces not joined by faces: the pressure level of each piece is free; give each a pressure condition"
            )));
        }
        Ok(PressureLevel::ZeroMean)
    }

    /// The sources summed, int_Omega f [m^3/s], and the prescribed outward
    /// boundary fluxes summed [m^3/s].
    pub fn source_and_outflow(&self) -> (f64, f64) {
        let sources: f64 = self.cell_source.iter().sum();
        let outflow: f64 = self
            .face_condition
            .iter()
            .map(|c| match c {
                Some(FaceCondition::OutwardFlux(q)) => *q,
                _ => 0.0,
            })
            .sum();
        (sources, outflow)
    }

    /// Checks the compatibility condition of a pure Neumann problem \[E3]:
    /// the sources must equal the boundary outflow (to
    /// `NEUMANN_IMBALANCE_TOL` of their magnitudes), else no steady state
    /// exists; the error gives both sums and the imbalance.
    pub fn neumann_compatibility(&self) -> Result<()> {
        let (sources, outflow) = self.source_and_outflow();
        let scale: f64 = self.cell_source.iter().map(|s| s.abs()).sum::<f64>()
            + self
                .face_condition
                .iter()
                .map(|c| match c {
                    Some(FaceCondition::OutwardFlux(q)) => q.abs(),
                    _ => 0.0,
                })
                .sum::<f64>();
        let imbalance = sources - outflow;
        if imbalance.abs() > NEUMANN_IMBALANCE_TOL * scale {
            return Err(Error::problem(format!(
                "no pressure condition (pure Neumann) and incompatible data: the sources sum to {sources:.4e} m^3/s but the prescribed boundary outflow to {outflow:.4e} m^3/s, an imbalance of {imbalance:.4e} m^3/s ({:.1e} of their magnitudes, limit {NEUMANN_IMBALANCE_TOL:e}); no steady state exists: balance them or give some boundary a pressure",
                imbalance.abs() / scale
            )));
        }
        Ok(())
    }

    /// Number of pieces of the mesh: cells joined through interior faces.
    fn mesh_parts(&self) -> usize {
        let mesh = self.mesh;
        let nc = mesh.n_cells();
        let mut seen = vec![false; nc];
        let mut parts = 0;
        let mut stack = Vec::new();
        for start in 0..nc {
            if seen[start] {
                continue;
            }
            parts += 1;
            seen[start] = true;
            stack.push(start);
            while let Some(c) = stack.pop() {
                for &(f, _) in mesh.cell_faces(c) {
                    for d in mesh.face_cells(f) {
                        if d < nc && !seen[d] {
                            seen[d] = true;
                            stack.push(d);
                        }
                    }
                }
            }
        }
        parts
    }

    /// Shifts the pressures `p` (one per cell) to zero volume-weighted mean
    /// \[E3] and returns the shift subtracted.
    pub fn shift_to_zero_mean(&self, p: &mut [f64]) -> f64 {
        let mesh = self.mesh;
        let (sum, vol) = (0..mesh.n_cells()).fold((0.0, 0.0), |(s, v), c| {
            let w = mesh.cell_volume(c);
            (s + w * p[c], v + w)
        });
        let mean = sum / vol;
        p.iter_mut().for_each(|x| *x -= mean);
        mean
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

    /// The face means of p_D on `faces`, all finite, or the first face
    /// where it is not (`what` names the faces in the message).
    fn pressure_values(
        &self,
        faces: &[usize],
        p: impl Fn(&Vec3) -> f64,
        what: &str,
    ) -> Result<Vec<(usize, FaceCondition)>> {
        faces
            .iter()
            .map(|&f| {
                let v = quadrature::face_mean(self.mesh, f, &p);
                if v.is_finite() {
                    Ok((f, FaceCondition::Pressure(v)))
                } else {
                    Err(Error::problem(format!(
                        "pressure {v} on face {f}{what} is not finite (no condition was changed)"
                    )))
                }
            })
            .collect()
    }

    /// Pressure p_D(x) on the faces tagged `tag` (face means by quadrature).
    /// All or nothing: on an error no face condition has changed.
    pub fn set_pressure(&mut self, tag: &str, p: impl Fn(&Vec3) -> f64) -> Result<()> {
        let faces = self.tagged_boundary(tag)?;
        let values = self.pressure_values(&faces, p, &format!(" (tag '{tag}')"))?;
        for (f, v) in values {
            self.face_condition[f] = Some(v);
        }
        Ok(())
    }
    /// Pressure p_D(x) on every boundary face; all or nothing.
    pub fn set_pressure_everywhere(&mut self, p: impl Fn(&Vec3) -> f64) -> Result<()> {
        let faces: Vec<usize> = self.mesh.boundary_faces().collect();
        let values = self.pressure_values(&faces, p, "")?;
        for (f, v) in values {
            self.face_condition[f] = Some(v);
        }
        Ok(())
    }
    /// Outward flux density g_N [m/s] on the faces tagged `tag`; all or nothing.
    pub fn set_flux(&mut self, tag: &str, g: f64) -> Result<()> {
        if !g.is_finite() {
            return Err(Error::problem(format!(
                "flux {g} on tag '{tag}' is not finite"
            )));
        }
        let faces = self.tagged_boundary(tag)?;
        if let Some(&f) = faces
            .iter()
            .find(|&&f| !(g * self.mesh.face_area(f)).is_finite())
        {
            return Err(Error::problem(format!(
                "flux {g} on tag '{tag}' overflows on face {f} (area {:e})",
                self.mesh.face_area(f)
            )));
        }
        for f in faces {
            self.face_condition[f] = Some(FaceCondition::OutwardFlux(g * self.mesh.face_area(f)));
        }
        Ok(())
    }
    /// Volumetric source density f(x) [1/s], integrated per cell; all or
    /// nothing (a non-finite integral is refused naming its cell).
    pub fn set_source(&mut self, f: impl Fn(&Vec3) -> f64 + Sync) -> Result<()> {
        let mesh = self.mesh;
        let v: Vec<f64> = (0..mesh.n_cells())
            .into_par_iter()
            .map(|c| quadrature::integrate_cell(mesh, c, &f))
            .collect();
        if let Some(c) = v.iter().position(|x| !x.is_finite()) {
            return Err(Error::problem(format!(
                "source in cell {c} is not finite ({}; no source was changed)",
                v[c]
            )));
        }
        self.cell_source = v;
        Ok(())
    }
}

/// One tensor per cell, each of the mesh's dimension.
fn check_permeability(mesh: &Mesh, permeability: &[Permeability]) -> Result<()> {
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
    Ok(())
}

/// A positive finite viscosity, finite density and gravity, no vertical
/// gravity in 2D.
fn check_fluid(mesh: &Mesh, fluid: &Fluid) -> Result<()> {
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
    Ok(())
}
