//! The coupled loop of Cao et al. 2024 (section 3, Fig. 8) over any
//! `ParticleBackend`: particles -> cell porosity [N8] -> cell permeability
//! (Kozeny-Carman [N7], or the pore-network tensor [N9]-[N12]) -> steady
//! Darcy re-solve through a `solve::Session` -> cell fluxes and pressure
//! gradients -> fluid forces [F1]-[F4] -> DEM steps. Forces are refreshed
//! every coupling interval; the Darcy problem is re-solved every
//! `solve_every` intervals and the pore network rebuilt every `pnm_every`.

use super::forces::{darcy_drag, di_felice_drag, fluid_force, pressure_gradient, RelativeVelocity};
use crate::discretization::Method;
use crate::error::{Error, Result};
use crate::particles::{ParticleBackend, Removed};
use crate::pnm::cells::{cell_porosity, kozeny_carman, locate, MeshLocator};
use crate::pnm::{FluidCells, PnmParams, PorosityMethod, Wall};
use crate::postprocess::cell_velocities;
use crate::problem::Problem;
use crate::solve::{Session, SessionOptions, SolveInfo};
use crate::tensor::{InversePermeability, Permeability, Vec3};
use nalgebra::SVector;

/// Where the cell permeability comes from.
#[derive(Debug, Clone)]
pub enum PermeabilityModel {
    /// Isotropic Kozeny-Carman per cell [N7], phi capped at `phi_cap` (as
    /// PFC and FiPy couplings do), with the mean radius of all particles.
    Conventional,
    /// The pore-network tensor per cell [N9]-[N12], built on the particles
    /// with radius >= `params.network_radius_min` and bounded by `walls`.
    PoreNetwork {
        params: PnmParams,
        walls: Vec<Wall<3>>,
    },
}

/// The drag law [F1], [F3].
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DragLaw {
    DiFelice,
    DarcyConsistent,
}

/// Parameters of the coupled loop.
#[derive(Debug, Clone)]
pub struct CouplingParams {
    pub permeability: PermeabilityModel,
    pub drag: DragLaw,
    pub slip: RelativeVelocity,
    /// Kozeny-Carman porosity cap (paper: 0.7).
    pub phi_cap: f64,
    pub porosity: PorosityMethod,
    /// Coupling interval [s]: the fluid forces are refreshed after each.
    pub interval: f64,
    /// Re-solve the Darcy problem every this many intervals.
    pub solve_every: usize,
    /// Rebuild the pore network every this many re-solves (pore-network model).
    pub pnm_every: usize,
}

impl Default for CouplingParams {
    fn default() -> Self {
        CouplingParams {
            permeability: PermeabilityModel::Conventional,
            drag: DragLaw::DiFelice,
            slip: RelativeVelocity::Superficial,
            phi_cap: 0.7,
            porosity: PorosityMethod::Overlap,
            interval: 1e-3,
            solve_every: 1,
            pnm_every: 1,
        }
    }
}

/// The fluid fields per cell at the last re-solve (the tensors are the
/// session's: `Coupler::session().problem().permeability`).
#[derive(Debug, Clone)]
pub struct FluidState {
    pub porosity: Vec<f64>,
    /// Darcy flux (superficial velocity) per cell.
    pub flux: Vec<Vec3>,
    /// Total pressure gradient per cell (hydrostatic part included).
    pub pressure_gradient: Vec<Vec3>,
    pub pressure: Vec<f64>,
    /// Face fluxes of the last solve (along face normals).
    pub face_flux: Vec<f64>,
    pub solve: SolveInfo,
}

/// The coupled stepper: a Darcy session on a fixed mesh and the cells the
/// particles are counted in.
pub struct Coupler<'m> {
    session: Session<'m>,
    cells: FluidCells<'m>,
    locator: Option<MeshLocator>,
    params: CouplingParams,
    /// `None` only inside `new`, before the first re-solve.
    state: Option<FluidState>,
    /// K^-1 of each cell, for the forces (updated with the tensors).
    inverse: Vec<InversePermeability>,
    /// Coupling intervals done, and re-solves done.
    intervals: usize,
    solves: usize,
    /// Particles eroded: removed by the back end (its own domain) or by the
    /// coupler (their centre left every fluid cell: an outlet, a hole of a
    /// perforated plate), in the order of removal.
    eroded: Vec<Removed>,
}

impl<'m> Coupler<'m> {
    /// A coupler for `problem` (its tensors are replaced at the first
    /// re-solve), counting particles in `cells` (a grid matching the mesh's
    /// cells one to one, or the mesh itself), and the first re-solve for the
    /// particles of `backend`.
    pub fn new(
        problem: Problem<'m>,
        method: Method,
        options: SessionOptions,
        cells: FluidCells<'m>,
        params: CouplingParams,
        backend: &dyn ParticleBackend,
    ) -> Result<Self> {
        let mesh = problem.mesh;
        if mesh.dim() != 3 {
            return Err(Error::NotImplemented(
                "the coupled loop in 2D (the particle back ends are 3D)".into(),
            ));
        }
        if cells.n_cells(3) != mesh.n_cells() {
            return Err(Error::problem(format!(
                "the particle cells ({}) do not match the mesh's {} cells",
                cells.n_cells(3),
                mesh.n_cells()
            )));
        }
        if !(params.interval > 0.0 && params.interval.is_finite())
            || params.solve_every == 0
            || params.pnm_every == 0
            || !(params.phi_cap > 0.0 && params.phi_cap < 1.0)
        {
            return Err(Error::problem(format!(
                "coupling: interval {} must be positive, solve_every {} and pnm_every {} at least 1, phi_cap {} in (0, 1)",
                params.interval, params.solve_every, params.pnm_every, params.phi_cap
            )));
        }
        let locator = match &cells {
            FluidCells::Mesh(m) => Some(MeshLocator::new(m)),
            FluidCells::Grid { .. } => None,
        };
        let session = Session::new(problem, method, options)?;
        let mut coupler = Coupler {
            session,
            cells,
            locator,
            params,
            state: None,
            inverse: Vec::new(),
            intervals: 0,
            solves: 0,
            eroded: Vec::new(),
        };
        coupler.resolve(backend)?;
        Ok(coupler)
    }

    pub fn state(&self) -> &FluidState {
        self.state.as_ref().expect("solved in new")
    }

    pub fn session(&self) -> &Session<'m> {
        &self.session
    }

    /// Porosity and permeability from the particles, then the Darcy
    /// re-solve and the per-cell fields.
    pub fn resolve(&mut self, backend: &dyn ParticleBackend) -> Result<()> {
        let x: Vec<SVector<f64, 3>> = backend
            .positions()
            .iter()
            .map(|p| SVector::<f64, 3>::from(*p))
            .collect();
        let r = backend.radii();
        let (porosity, _) = cell_porosity::<3>(&self.cells, &x, r, self.params.porosity)?;
        let permeability: Option<Vec<Permeability>> = match &self.params.permeability {
            PermeabilityModel::Conventional => {
                // [N7] with the mean radius of all particles (a cell without
                // particles takes the capped value).
                let r_mean = if r.is_empty() {
                    return Err(Error::Particles("the coupled loop has no particles".into()));
                } else {
                    r.iter().sum::<f64>() / r.len() as f64
                };
                porosity
                    .iter()
                    .enumerate()
                    .map(|(c, &phi)| {
                        Permeability::isotropic(3, kozeny_carman(phi, r_mean, self.params.phi_cap))
                            .map_err(|e| Error::Permeability {
                                cell: c,
                                reason: format!("Kozeny-Carman at phi = {phi}: {e}"),
                            })
                    })
                    .collect::<Result<Vec<_>>>()
                    .map(Some)?
            }
            PermeabilityModel::PoreNetwork { params, walls } => {
                // Rebuilt every `pnm_every` re-solves; in between the session
                // keeps the last network's tensors.
                if !self.solves.is_multiple_of(self.params.pnm_every) {
                    None
                } else {
                    let packing = crate::pnm::Packing {
                        centers: x.clone(),
                        radii: r.to_vec(),
                    };
                    let built = crate::pnm::build(&packing, &[], walls, &self.cells, params)?;
                    Some(built.permeabilities()?)
                }
            }
        };
        if let Some(k) = permeability {
            self.inverse = k.iter().map(|k| k.inverse()).collect();
            self.session.set_permeability(k)?;
        }
        let sol = self.session.solve()?;
        let mesh = self.session.problem().mesh;
        let fluid = self.session.problem().fluid;
        let flux = cell_velocities(mesh, &sol.flux);
        let pressure_gradient = flux
            .iter()
            .zip(&self.inverse)
            .map(|(q, ki)| pressure_gradient(q, ki, &fluid))
            .collect();
        self.state = Some(FluidState {
            porosity,
            flux,
            pressure_gradient,
            pressure: sol.pressure,
            face_flux: sol.flux,
            solve: sol.info,
        });
        self.solves += 1;
        Ok(())
    }

    /// The fluid force on every particle of `backend` (in its order) from
    /// the current fields [F4]; particles outside the cells feel none.
    pub fn forces(&self, backend: &dyn ParticleBackend) -> Vec<[f64; 3]> {
        let fluid = self.session.problem().fluid;
        let s = self.state();
        backend
            .positions()
            .iter()
            .zip(backend.radii())
            .zip(backend.velocities())
            .map(|((x, &r), v)| {
                let at = locate(&self.cells, self.locator.as_ref(), 3, x);
                if at.n == 0 {
                    return [0.0; 3];
                }
                // On a shared face, the mean of the forces each cell gives.
                let v = Vec3::from(*v);
                let mut f = Vec3::zeros();
                for (c, w) in at.iter() {
                    let (q, n) = (&s.flux[c], s.porosity[c]);
                    let drag = match self.params.drag {
                        DragLaw::DiFelice => {
                            di_felice_drag(r, &self.params.slip.of(q, n, &v), n, &fluid)
                        }
                        DragLaw::DarcyConsistent => {
                            // The porosity the cell's K was computed with
                            // (capped): a nearly empty cell would otherwise
                            // load its whole exchange onto its few particles
                            // (n^2 / (1 - n) -> infinity).
                            let nk = n.min(self.params.phi_cap);
                            darcy_drag(r, &(q / nk - v), nk, &self.inverse[c], &fluid)
                        }
                    };
                    f += fluid_force(&drag, r, &s.pressure_gradient[c]) * w;
                }
                f.into()
            })
            .collect()
    }

    /// `intervals` coupling intervals: forces set, the back end advanced by
    /// one interval, the particles that left the fluid cells removed through
    /// the trait (erosion), the Darcy problem re-solved every `solve_every`.
    pub fn advance(&mut self, backend: &mut dyn ParticleBackend, intervals: usize) -> Result<()> {
        for _ in 0..intervals {
            let f = self.forces(backend);
            backend.set_fluid_forces(&f, None)?;
            let report = backend.advance(self.params.interval)?;
            self.eroded.extend(report.removed);
            let gone: Vec<u64> = backend
                .positions()
                .iter()
                .zip(backend.ids())
                .filter(|(x, _)| locate(&self.cells, self.locator.as_ref(), 3, *x).n == 0)
                .map(|(_, &id)| id)
                .collect();
            if !gone.is_empty() {
                self.eroded.extend(backend.remove(&gone)?);
            }
            self.intervals += 1;
            if self.intervals.is_multiple_of(self.params.solve_every) {
                self.resolve(backend)?;
            }
        }
        Ok(())
    }

    /// Coupling intervals done.
    pub fn intervals(&self) -> usize {
        self.intervals
    }

    /// The particles eroded so far (see `advance`).
    pub fn eroded(&self) -> &[Removed] {
        &self.eroded
    }
}
