//! `terraplan upload|download|clear` and `plan --upload` (MAVLink work, issue 5).

use clap::Args;

use crate::error::CmdResult;
use crate::mission::Mission;

/// `terraplan upload`
#[derive(Debug, Args)]
pub struct UploadArgs {
    /// Mission file (.plan, .waypoints) or a `plan --out` directory.
    pub mission: std::path::PathBuf,
    /// Connection, e.g. `udpin:127.0.0.1:14550`, `udpout:HOST:PORT`, `tcpout:HOST:5760`.
    #[arg(long)]
    pub url: String,
}

/// `terraplan download`
#[derive(Debug, Args)]
pub struct DownloadArgs {
    /// Connection URL.
    #[arg(long)]
    pub url: String,
    /// Output file (format by extension).
    #[arg(long)]
    pub out: std::path::PathBuf,
}

/// `terraplan clear`
#[derive(Debug, Args)]
pub struct ClearArgs {
    /// Connection URL.
    #[arg(long)]
    pub url: String,
}

/// Upload options of `plan`.
#[derive(Debug, Args, Clone, Default)]
pub struct UploadOpts {
    /// Upload the planned mission to this connection after planning, and verify it.
    #[arg(long = "upload", value_name = "URL")]
    pub upload: Option<String>,
}

/// Run `upload`.
pub fn run_upload(_args: UploadArgs) -> CmdResult {
    Err(super::not_built("upload"))
}
/// Run `download`.
pub fn run_download(_args: DownloadArgs) -> CmdResult {
    Err(super::not_built("download"))
}
/// Run `clear`.
pub fn run_clear(_args: ClearArgs) -> CmdResult {
    Err(super::not_built("clear"))
}

/// Upload `mission` after `plan` when `--upload` was given.
pub fn upload_after_plan(_mission: &Mission, _opts: &UploadOpts) -> CmdResult {
    Err(super::not_built("plan --upload"))
}
