//! Where a run writes: the `[output]` table of every scene, and the
//! directory and file stems derived from it. Files are written through
//! `textio::write_atomic` (a temporary file renamed into place), so an
//! interrupted run never leaves a truncated output.

use crate::error::{Error, Result};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// `[output]`: the directory (default `seepage-out`) and the stem of the
/// files (default: the scene kind's, e.g. `solution` or `specimen`).
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputSpec {
    pub dir: Option<String>,
    pub name: Option<String>,
    /// Also write the mesh faces with their fluxes, `NAME_faces.vtu`
    /// (`vtu::write_face_vtu`; `seepage run` only).
    #[serde(default)]
    pub face_fluxes: bool,
}

impl OutputSpec {
    /// The output directory: `overridden` (the CLI's `--out`), else `dir`,
    /// else `seepage-out`; created if missing.
    pub fn directory(&self, overridden: Option<&Path>) -> Result<PathBuf> {
        let dir = overridden
            .map(Path::to_path_buf)
            .unwrap_or_else(|| PathBuf::from(self.dir.as_deref().unwrap_or("seepage-out")));
        std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
        Ok(dir)
    }

    /// Fails naming `output.face_fluxes` in `file` when it is set for a job
    /// that writes no face fluxes.
    pub fn no_face_fluxes(&self, file: &str, job: &str) -> Result<()> {
        if self.face_fluxes {
            return Err(Error::Scene {
                file: file.into(),
                message: format!(
                    "output.face_fluxes: `seepage {job}` writes no face fluxes (only `seepage run` does)"
                ),
            });
        }
        Ok(())
    }

    /// `dir/name` without extension, `name` defaulting to `default_name`.
    pub fn stem(&self, dir: &Path, default_name: &str) -> PathBuf {
        dir.join(self.name.as_deref().unwrap_or(default_name))
    }
}
