//! Where the pore network, the particles and the Darcy solver meet: the
//! coupled PNM-CFD-DEM loop of Cao et al. 2024 (section 3, Fig. 8). So far
//! the fluid-particle force laws (`forces`); the stepper that drives a
//! `ParticleBackend` through porosity -> tensors -> re-solve -> forces is
//! not implemented yet.

pub mod forces;
