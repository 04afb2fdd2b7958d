//! Where the pore network, the particles and the Darcy solver meet: the
//! coupled PNM-CFD-DEM loop of Cao et al. 2024 (section 3, Fig. 8): the
//! fluid-particle force laws (`forces`) and the stepper that drives any
//! `ParticleBackend` through porosity -> tensors -> re-solve -> forces
//! (`stepper`). Scenes, outputs and `seepage couple` are in `app::couple`.

pub mod forces;
pub mod stepper;

pub use stepper::{
    Costs, Coupler, CouplingParams, DragLaw, Drift, FluidState, PermeabilityModel, RebuildPolicy,
    VelocityAt,
};
