//! `terraplan plan` (planner work, issue 3).

use clap::Args;

use crate::error::CmdResult;

/// `terraplan plan`
#[derive(Debug, Args)]
pub struct PlanArgs {
    /// Options for turning the planned path into a flyable mission.
    #[command(flatten)]
    pub flight: super::flight::FlightOpts,
    /// Options for uploading the mission after planning.
    #[command(flatten)]
    pub upload: super::link::UploadOpts,
}

/// Run `plan`.
pub fn run(_args: PlanArgs) -> CmdResult {
    Err(super::not_built("plan"))
}
