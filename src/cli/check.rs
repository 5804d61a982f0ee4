//! `terraplan check`: any `.plan`/`.waypoints` mission against a DEM, leg by leg.

use std::io::Write;
use std::path::PathBuf;

use clap::Args;

use crate::app::{self, check::CheckConfig, limits};
use crate::error::{CmdResult, Exit, Failure, WithExit};
use crate::mission::check::{self, CheckReport};

/// `terraplan check`
#[derive(Debug, Args)]
pub struct CheckArgs {
    /// Mission file (.plan or .waypoints/.txt).
    pub mission: PathBuf,
    /// DEM tile file(s) or directories (SRTM .hgt, GeoTIFF, USGS DEM).
    #[arg(long, required = true, num_args = 1..)]
    pub dem: Vec<PathBuf>,
    /// Required clearance above terrain along every leg, metres.
    #[arg(long)]
    pub clearance: f64,
    /// Checkpoints the path must pass within --radius (CSV `lat,lon[,name]` with a header, or GeoJSON).
    #[arg(long, requires = "radius")]
    pub checkpoints: Option<PathBuf>,
    /// Camera radius for the checkpoints, metres.
    #[arg(long)]
    pub radius: Option<f64>,
    /// Print a machine-readable JSON report instead of text.
    #[arg(long)]
    pub json: bool,
}

/// The JSON report: the inputs plus the check result.
#[derive(serde::Serialize)]
struct JsonReport<'a> {
    mission: String,
    dem: Vec<String>,
    ok: bool,
    #[serde(flatten)]
    report: &'a CheckReport,
}

/// Turn the flags into a validated [`CheckConfig`].
pub fn construct_config(args: &CheckArgs) -> Result<CheckConfig, Failure> {
    limits::CLEARANCE.check(args.clearance)?;
    limits::CHECK_RADIUS.check_opt(args.radius)?;
    Ok(CheckConfig {
        mission: args.mission.clone(),
        dem: args.dem.clone(),
        clearance: args.clearance,
        checkpoints: args.checkpoints.clone(),
        radius: args.radius,
    })
}

/// Run `check`. Exit 0 when safe and covered, 1 otherwise, 2 on bad flags, 3 on bad input.
pub fn run(args: CheckArgs) -> CmdResult {
    let report = app::check::check_mission(&construct_config(&args)?)?;
    let name = args.mission.display().to_string();
    let out = if args.json {
        let j = JsonReport {
            mission: name,
            dem: args.dem.iter().map(|p| p.display().to_string()).collect(),
            ok: report.ok(),
            report: &report,
        };
        let mut s = serde_json::to_string_pretty(&j).exit(Exit::Internal)?;
        s.push('\n');
        s
    } else {
        check::render_text(&report, &name)
    };
    let mut stdout = std::io::stdout().lock();
    stdout
        .write_all(out.as_bytes())
        .and_then(|_| stdout.flush())
        .exit(Exit::Output)?;
    Ok(if report.ok() {
        Exit::Ok
    } else {
        Exit::Findings
    })
}
