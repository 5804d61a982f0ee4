//! Mission files by extension: `.plan`, `.waypoints`/`.txt`, `.geojson`, `.kml` (issue 4).
//!
//! STATUS: interface skeleton; the mission-files work fills it in.

use std::path::{Path, PathBuf};

use super::Mission;

/// Errors reading or writing mission files; each names the file (and line where it applies).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MissionFileError {
    /// I/O on the file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file's contents are invalid.
    #[error("{path}: {reason}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong (with the line number where known).
        reason: String,
    },
}

/// Read a mission file; the format is chosen by extension (and content where ambiguous).
pub fn read_mission(_path: &Path) -> Result<Mission, MissionFileError> {
    todo!("mission files work")
}

/// Write a mission file atomically (temporary file + rename); the format is chosen by extension.
pub fn write_mission(_path: &Path, _mission: &Mission) -> Result<(), MissionFileError> {
    todo!("mission files work")
}
