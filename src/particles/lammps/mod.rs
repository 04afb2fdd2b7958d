//! LAMMPS as a particle back end (cargo feature `lammps`): LAMMPS's granular
//! package drives the particles through its C library, behind
//! [`ParticleBackend`](super::ParticleBackend), under `mpirun` with MPI
//! domain decomposition. The mapping of our contact law to LAMMPS's
//! (`mapping`) is part of every build.

pub mod mapping;

#[cfg(feature = "lammps")]
mod backend;
#[cfg(feature = "lammps")]
mod ffi;

#[cfg(feature = "lammps")]
pub use backend::LammpsBackend;
#[cfg(feature = "lammps")]
pub use ffi::finalize_mpi;
