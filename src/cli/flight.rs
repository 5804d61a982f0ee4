//! Flight options shared by `plan` (home, vehicle, altitude frame) and the step that turns a
//! planned route into mission files and pictures (flyable-mission work, issue 4).

use std::path::Path;

use clap::Args;

use crate::error::Failure;
use crate::mission::{Mission, PlannedRoute};

/// Options for the flyable mission written by `plan`.
#[derive(Debug, Args, Clone, Default)]
pub struct FlightOpts {}

/// Discretise the planned route into a safe mission and write the mission files and pictures
/// into `out`. Returns the mission (for `--upload`).
pub fn after_plan(
    _route: &PlannedRoute,
    _opts: &FlightOpts,
    _out: &Path,
) -> Result<Option<Mission>, Failure> {
    Ok(None)
}
