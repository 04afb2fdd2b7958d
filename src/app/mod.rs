//! The application layer: what a user runs. Darcy scenes (`scene`),
//! specimen scenes (`dem_scene`), coupled scenes (`couple`), the pore-network job (`pnm_job`) and the
//! benchmark runners (`bench`), with one output specification (`output`)
//! the memory estimates that refuse sizes beyond the machine (`memory`) and
//! the progress bar of long jobs (`progress`).
//! Everything here composes the library below it; the CLI (`main.rs`) only
//! parses arguments and calls into this layer.

pub mod bench;
pub mod couple;
pub mod dem_scene;
pub mod fvca;
pub mod memory;
pub mod output;
pub mod particles;
pub mod pnm_job;
pub mod progress;
pub mod scene;
