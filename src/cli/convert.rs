//! `terraplan convert IN OUT` (mission-files work, issue 4).
//!
//! Reads `.plan` or `.waypoints`/`.txt`, writes `.plan`, `.waypoints`/`.txt`, `.geojson` or
//! `.kml`, each chosen by extension. Never overwrites the input; the output is written via a
//! temporary file and a rename. Exit codes: 0 done, 2 unknown output extension or OUT is IN,
//! 3 the input is missing, unreadable or malformed (or holds what OUT's format cannot), 5 the
//! output could not be written.

use clap::Args;

use crate::app::{self, convert::ConvertConfig};
use crate::cli::say;
use crate::error::{CmdResult, Exit};

/// `terraplan convert`
#[derive(Debug, Args)]
pub struct ConvertArgs {
    /// Input mission file (.plan, .waypoints or .txt).
    pub input: std::path::PathBuf,
    /// Output mission file (format by extension: .plan, .waypoints, .txt, .geojson, .kml).
    pub output: std::path::PathBuf,
}

/// Run `convert`.
pub fn run(args: ConvertArgs) -> CmdResult {
    let done = app::convert::convert_mission(&ConvertConfig {
        input: args.input.clone(),
        output: args.output.clone(),
    })?;
    for n in &done.notes {
        eprintln!("terraplan: note: {}: {n}", args.input.display());
    }
    let mission = &done.mission;
    say!(
        "{} -> {} ({}): {} mission items, {} geofence items, {} rally points{}",
        args.input.display(),
        args.output.display(),
        done.format.name(),
        mission.items.len(),
        mission.fence.len(),
        mission.rally.len(),
        if mission.home.is_some() {
            ", home"
        } else {
            ", no home"
        }
    )?;
    Ok(Exit::Ok)
}
