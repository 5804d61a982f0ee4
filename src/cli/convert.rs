//! `terraplan convert IN OUT` (mission-files work, issue 4).

use clap::Args;

use crate::error::CmdResult;

/// `terraplan convert`
#[derive(Debug, Args)]
pub struct ConvertArgs {
    /// Input mission file.
    pub input: std::path::PathBuf,
    /// Output mission file (format by extension).
    pub output: std::path::PathBuf,
}

/// Run `convert`.
pub fn run(_args: ConvertArgs) -> CmdResult {
    Err(super::not_built("convert"))
}
