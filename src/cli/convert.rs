//! `terraplan convert IN OUT` (mission-files work, issue 4).
//!
//! Reads `.plan` or `.waypoints`/`.txt`, writes `.plan`, `.waypoints`/`.txt`, `.geojson` or
//! `.kml`, each chosen by extension. Never overwrites the input; the output is written via a
//! temporary file and a rename. Exit codes: 0 done, 2 unknown output extension or OUT is IN,
//! 3 the input is missing, unreadable or malformed (or holds what OUT's format cannot), 5 the
//! output could not be written.

use std::path::Path;

use anyhow::anyhow;
use clap::Args;

use crate::error::{CmdResult, Exit, Failure};
use crate::mission::io::{self, Format, MissionFileError};

/// `terraplan convert`
#[derive(Debug, Args)]
pub struct ConvertArgs {
    /// Input mission file (.plan, .waypoints or .txt).
    pub input: std::path::PathBuf,
    /// Output mission file (format by extension: .plan, .waypoints, .txt, .geojson, .kml).
    pub output: std::path::PathBuf,
}

fn same_file(a: &Path, b: &Path) -> bool {
    match (std::fs::canonicalize(a), std::fs::canonicalize(b)) {
        (Ok(x), Ok(y)) => x == y,
        _ => false,
    }
}

/// Run `convert`.
pub fn run(args: ConvertArgs) -> CmdResult {
    let out_format = Format::from_path(&args.output).ok_or_else(|| {
        Failure::new(
            Exit::Usage,
            anyhow!(
                "{}: unknown output extension (use .plan, .waypoints, .txt, .geojson or .kml)",
                args.output.display()
            ),
        )
    })?;
    if same_file(&args.input, &args.output) {
        return Err(Failure::new(
            Exit::Usage,
            anyhow!(
                "{}: output is the input file; convert never overwrites its input",
                args.output.display()
            ),
        ));
    }
    // The errors' Display already includes their I/O cause; print it once (not as a chain).
    let (mission, notes) = io::read_mission_with_notes(&args.input)
        .map_err(|e| Failure::new(Exit::BadInput, anyhow!(e.to_string())))?;
    for n in &notes {
        eprintln!("terraplan: note: {}: {n}", args.input.display());
    }
    io::write_mission(&args.output, &mission).map_err(|e| {
        let exit = match e {
            MissionFileError::Io { .. } => Exit::Output,
            _ => Exit::BadInput,
        };
        Failure::new(exit, anyhow!(e.to_string()))
    })?;
    println!(
        "{} -> {} ({}): {} mission items, {} geofence items, {} rally points{}",
        args.input.display(),
        args.output.display(),
        out_format.name(),
        mission.items.len(),
        mission.fence.len(),
        mission.rally.len(),
        if mission.home.is_some() {
            ", home"
        } else {
            ", no home"
        }
    );
    Ok(Exit::Ok)
}
