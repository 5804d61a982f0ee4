//! `convert IN OUT`: between mission formats, by extension.

use std::path::{Path, PathBuf};

use anyhow::anyhow;

use super::AppError;
use crate::error::Exit;
use crate::mission::io::{self, Format, MissionFileError};
use crate::mission::Mission;

/// What to convert.
#[derive(Debug, Clone)]
pub struct ConvertConfig {
    /// Input mission file (.plan, .waypoints or .txt).
    pub input: PathBuf,
    /// Output mission file (format by extension).
    pub output: PathBuf,
}

/// A finished conversion.
#[derive(Debug)]
pub struct Converted {
    /// The mission read (and written).
    pub mission: Mission,
    /// The output format.
    pub format: Format,
    /// Notes about the input (what a format could not hold, ...).
    pub notes: Vec<String>,
}

fn same_file(a: &Path, b: &Path) -> bool {
    match (std::fs::canonicalize(a), std::fs::canonicalize(b)) {
        (Ok(x), Ok(y)) => x == y,
        _ => false,
    }
}

/// Convert. Exit codes: 2 unknown output extension or OUT is IN, 3 the input is missing,
/// unreadable or malformed (or holds what OUT's format cannot), 5 the output could not be
/// written. The output is written through a temporary file and a rename; the input is never
/// overwritten.
pub fn convert_mission(cfg: &ConvertConfig) -> Result<Converted, AppError> {
    let format = Format::from_path(&cfg.output).ok_or_else(|| {
        AppError::new(
            Exit::Usage,
            anyhow!(
                "{}: unknown output extension (use .plan, .waypoints, .txt, .geojson or .kml)",
                cfg.output.display()
            ),
        )
    })?;
    if same_file(&cfg.input, &cfg.output) {
        return Err(AppError::new(
            Exit::Usage,
            anyhow!(
                "{}: output is the input file; convert never overwrites its input",
                cfg.output.display()
            ),
        ));
    }
    // The errors' Display already includes their I/O cause; print it once (not as a chain).
    let (mission, notes) = io::read_mission_with_notes(&cfg.input)
        .map_err(|e| AppError::new(Exit::BadInput, anyhow!(e.to_string())))?;
    io::write_mission(&cfg.output, &mission).map_err(|e| {
        let exit = match e {
            MissionFileError::Io { .. } => Exit::Output,
            _ => Exit::BadInput,
        };
        AppError::new(exit, anyhow!(e.to_string()))
    })?;
    Ok(Converted {
        mission,
        format,
        notes,
    })
}
