//! Command-line interface: clap-derive arguments per command. Each command's module turns its
//! flags into a validated configuration of the application layer ([`crate::app`]) and prints
//! the outcome. Nothing below `cli` knows about clap.

pub mod check;
pub mod checkpoints;
pub mod convert;
pub mod dem;
pub mod experiment;
pub mod flight;
pub mod link;
pub mod plan;

use clap::{Parser, Subcommand};

use crate::error::{CmdResult, Exit, Failure, WithExit};

/// terraplan: plan terrain-safe UAV survey missions from real DEM tiles, check and convert
/// mission files, and upload them over MAVLink with verification.
#[derive(Debug, Parser)]
#[command(name = "terraplan", version, about, long_about = None)]
pub struct Cli {
    /// The command to run.
    #[command(subcommand)]
    pub command: Command,
}

/// Top-level commands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Inspect and sample DEM tiles (SRTM .hgt, GeoTIFF, USGS ASCII DEM).
    Dem(dem::DemCmd),
    /// Generate checkpoint sets.
    Checkpoints(checkpoints::CheckpointsCmd),
    /// Plan a closed survey path through checkpoints and write mission files.
    Plan(Box<plan::PlanArgs>),
    /// Check any .plan/.waypoints mission against a DEM, leg by leg.
    Check(check::CheckArgs),
    /// Convert between mission formats (.plan, .waypoints/.txt, .geojson, .kml) by extension.
    Convert(convert::ConvertArgs),
    /// Upload a mission over MAVLink and verify it by downloading it back.
    Upload(link::UploadArgs),
    /// Download the mission a vehicle holds.
    Download(link::DownloadArgs),
    /// Clear the mission on a vehicle.
    Clear(link::ClearArgs),
    /// Reproduce the paper's experiment (GA_1..GA_5 convergence study).
    Experiment(experiment::ExperimentArgs),
}

/// Run a parsed command line.
pub fn run(cli: Cli) -> CmdResult {
    match cli.command {
        Command::Dem(c) => dem::run(c),
        Command::Checkpoints(c) => checkpoints::run(c),
        Command::Plan(a) => plan::run(*a),
        Command::Check(a) => check::run(a),
        Command::Convert(a) => convert::run(a),
        Command::Upload(a) => link::run_upload(a),
        Command::Download(a) => link::run_download(a),
        Command::Clear(a) => link::run_clear(a),
        Command::Experiment(a) => experiment::run(a),
    }
}

/// Print one line of a command's result on stdout. A closed stdout (`terraplan ... | head`)
/// comes back as a [`Failure`] whose root cause is `BrokenPipe`, which `main` ends with exit 0
/// and nothing on stderr; any other write error is exit [`Exit::Output`] naming stdout.
pub(crate) fn say_line(line: std::fmt::Arguments<'_>) -> Result<(), Failure> {
    use std::io::Write as _;
    let mut out = std::io::stdout().lock();
    out.write_fmt(line)
        .and_then(|()| out.write_all(b"\n"))
        .and_then(|()| out.flush())
        .map_err(anyhow::Error::from)
        .map_err(|e| e.context("writing to stdout"))
        .exit(Exit::Output)
}

/// `println!` that returns a [`Failure`] instead of panicking: `say!("...", x)?`.
macro_rules! say {
    ($($arg:tt)*) => {
        $crate::cli::say_line(format_args!($($arg)*))
    };
}
pub(crate) use say;
