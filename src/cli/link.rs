//! `terraplan upload|download|clear` and `plan --upload` (MAVLink work, issue 5).

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Duration;

use clap::Args;

use crate::cli::say;
use crate::error::{CmdResult, Exit, Failure, WithExit};
use crate::link::driver::{Link, LinkOptions};
use crate::link::proto::{Address, Config, MissionKind};
use crate::link::url::LinkUrl;
use crate::link::{self, LinkError, TransferOptions};
use crate::mission::Mission;

/// Connection and protocol flags shared by `upload`, `download`, `clear` and `plan --upload`.
#[derive(Debug, Args, Clone)]
pub struct LinkArgs {
    /// Target system id (default: the first autopilot whose HEARTBEAT is heard).
    #[arg(long, value_name = "ID")]
    pub target_system: Option<u8>,
    /// Target component id (default 1, MAV_COMP_ID_AUTOPILOT1, when --target-system is given).
    #[arg(long, value_name = "ID", requires = "target_system")]
    pub target_component: Option<u8>,
    /// MAVLink 2 signing key: 64 hex digits, or a passphrase (SHA-256 hashed, as MAVProxy does).
    #[arg(long, value_name = "KEY")]
    pub signing_key: Option<String>,
    /// Seconds to wait for the vehicle's heartbeat.
    #[arg(long, value_name = "S", default_value_t = 5.0)]
    pub heartbeat_timeout: f64,
    /// Protocol timeout in ms (count, request list, clear, final ack).
    #[arg(long, value_name = "MS", default_value_t = 1500)]
    pub link_timeout_ms: u64,
    /// Timeout between mission items in ms.
    #[arg(long, value_name = "MS", default_value_t = 250)]
    pub item_timeout_ms: u64,
    /// Retries per protocol step before giving up.
    #[arg(long, value_name = "N", default_value_t = 5)]
    pub link_retries: u32,
    /// Restarts when the vehicle gives up mid-way: upload restarts in place (MISSION_COUNT
    /// re-sent), whole-upload restarts, read-back restarts; each kind at most N times.
    #[arg(long, value_name = "N", default_value_t = link::DEFAULT_RESTARTS)]
    pub link_restarts: u32,
    /// No restart begins after this many seconds per list (plus 0.5 s per item).
    #[arg(long, value_name = "S", default_value_t = 120.0)]
    pub link_patience: f64,
}

impl Default for LinkArgs {
    /// The same defaults as on the command line.
    fn default() -> Self {
        LinkArgs {
            target_system: None,
            target_component: None,
            signing_key: None,
            heartbeat_timeout: 5.0,
            link_timeout_ms: 1500,
            item_timeout_ms: 250,
            link_retries: 5,
            link_restarts: link::DEFAULT_RESTARTS,
            link_patience: 120.0,
        }
    }
}

impl LinkArgs {
    fn config(&self) -> Config {
        Config {
            timeout: Duration::from_millis(self.link_timeout_ms),
            item_timeout: Duration::from_millis(self.item_timeout_ms),
            retries: self.link_retries,
            recounts: self.link_restarts,
            patience: Duration::try_from_secs_f64(self.link_patience)
                .unwrap_or(crate::link::proto::DEFAULT_PATIENCE),
            ..Config::default()
        }
    }

    /// Check every numeric flag (finite, positive, bounded): exit 2 with the flag named, never
    /// a panic later (`Duration::from_secs_f64(1e20)` would panic).
    pub fn validate(&self) -> Result<(), Failure> {
        let usage = |msg: String| Err(Failure::new(Exit::Usage, anyhow::anyhow!(msg)));
        let h = self.heartbeat_timeout;
        if !(h.is_finite() && h > 0.0 && h <= MAX_HEARTBEAT_TIMEOUT_S) {
            return usage(format!(
                "--heartbeat-timeout {h}: must be a number of seconds above 0 and at most \
                 {MAX_HEARTBEAT_TIMEOUT_S}"
            ));
        }
        let p = self.link_patience;
        if !(p.is_finite() && (0.0..=MAX_HEARTBEAT_TIMEOUT_S).contains(&p)) {
            return usage(format!(
                "--link-patience {p}: must be a number of seconds from 0 to \
                 {MAX_HEARTBEAT_TIMEOUT_S}"
            ));
        }
        for (flag, v) in [
            ("--link-timeout-ms", self.link_timeout_ms),
            ("--item-timeout-ms", self.item_timeout_ms),
        ] {
            if !(1..=MAX_TIMEOUT_MS).contains(&v) {
                return usage(format!(
                    "{flag} {v}: must be between 1 and {MAX_TIMEOUT_MS} milliseconds"
                ));
            }
        }
        for (flag, v) in [
            ("--link-retries", self.link_retries),
            ("--link-restarts", self.link_restarts),
        ] {
            if v > MAX_RETRIES {
                return usage(format!("{flag} {v}: must be at most {MAX_RETRIES}"));
            }
        }
        Ok(())
    }

    fn options(&self) -> Result<LinkOptions, Failure> {
        self.validate()?;
        let signing_key = match &self.signing_key {
            None => None,
            Some(k) => Some(parse_signing_key(k).exit(Exit::Usage)?),
        };
        Ok(LinkOptions {
            target: self.target_system.map(|system| Address {
                system,
                component: self.target_component.unwrap_or(1),
            }),
            heartbeat_timeout: Duration::from_secs_f64(self.heartbeat_timeout),
            signing_key,
            config: self.config(),
            ..LinkOptions::default()
        })
    }

    /// The link options of these flags (validated).
    pub fn link_options(&self) -> Result<LinkOptions, Failure> {
        self.options()
    }

    /// The transfer options of these flags.
    pub fn transfer_options(&self) -> TransferOptions {
        self.transfer()
    }

    fn transfer(&self) -> TransferOptions {
        TransferOptions {
            restarts: self.link_restarts,
            ..TransferOptions::default()
        }
    }
}

/// Largest `--heartbeat-timeout`, seconds (one hour).
pub const MAX_HEARTBEAT_TIMEOUT_S: f64 = 3600.0;
/// Largest `--link-timeout-ms` / `--item-timeout-ms` (ten minutes).
pub const MAX_TIMEOUT_MS: u64 = 600_000;
/// Largest `--link-retries` / `--link-restarts`.
pub const MAX_RETRIES: u32 = 100;

impl UploadOpts {
    /// Check the `--upload` address and the link flags before planning, so a bad flag costs
    /// nothing (exit 2) instead of failing after the files are written.
    pub fn validate(&self) -> Result<(), Failure> {
        if let Some(urls) = &self.upload {
            // Several vehicles: URL1,URL2,... (one sortie each).
            let list: Vec<&str> = urls.split(',').map(str::trim).collect();
            distinct_urls(&list, "--upload URL")?;
            self.link.validate()?;
            if let Some(k) = &self.link.signing_key {
                parse_signing_key(k).exit(Exit::Usage)?;
            }
        }
        Ok(())
    }
}

/// A signing key from 64 hex digits, or the SHA-256 of a passphrase.
pub fn parse_signing_key(s: &str) -> anyhow::Result<[u8; 32]> {
    if s.is_empty() {
        anyhow::bail!("--signing-key is empty");
    }
    if s.len() == 64 && s.bytes().all(|b| b.is_ascii_hexdigit()) {
        let mut k = [0u8; 32];
        for (i, byte) in k.iter_mut().enumerate() {
            *byte = u8::from_str_radix(&s[2 * i..2 * i + 2], 16)?;
        }
        return Ok(k);
    }
    use sha2::Digest;
    let d = sha2::Sha256::digest(s.as_bytes());
    let mut k = [0u8; 32];
    k.copy_from_slice(&d);
    Ok(k)
}

/// `terraplan upload`
#[derive(Debug, Args)]
pub struct UploadArgs {
    /// Mission file (.plan, .waypoints) or a `plan --out` directory.
    pub mission: std::path::PathBuf,
    /// Connection, e.g. `udpin:127.0.0.1:14550`, `udpout:HOST:PORT`, `tcpout:HOST:5760`,
    /// `serial:/dev/ttyUSB0:57600`. Repeat it to send the sorties of a `plan --out` directory
    /// to several vehicles at once (sortie K to the K-th --url).
    #[arg(long, required = true)]
    pub url: Vec<String>,
    /// Send sortie K of a `plan --out` directory (`sortie-0K/mission.plan`). Repeat it with
    /// as many --url, the K-th --sortie to the K-th --url. Without it, a directory of N
    /// sorties needs N --url (fewer: nothing is sent, exit 2).
    #[arg(long, value_name = "K")]
    pub sortie: Vec<usize>,
    /// Connection and protocol flags.
    #[command(flatten)]
    pub link: LinkArgs,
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
    /// Also download the geofence.
    #[arg(long)]
    pub fence: bool,
    /// Also download the rally points.
    #[arg(long)]
    pub rally: bool,
    /// Refuse missions with more items than this.
    #[arg(long, value_name = "N", default_value_t = crate::link::proto::DEFAULT_MAX_DOWNLOAD)]
    pub max_items: u16,
    /// Connection and protocol flags.
    #[command(flatten)]
    pub link: LinkArgs,
}

/// `terraplan clear`
#[derive(Debug, Args)]
pub struct ClearArgs {
    /// Connection URL.
    #[arg(long)]
    pub url: String,
    /// Also clear the geofence.
    #[arg(long)]
    pub fence: bool,
    /// Also clear the rally points.
    #[arg(long)]
    pub rally: bool,
    /// Connection and protocol flags.
    #[command(flatten)]
    pub link: LinkArgs,
}

/// Upload options of `plan`.
#[derive(Debug, Args, Clone, Default)]
pub struct UploadOpts {
    /// Upload the planned mission to this connection after planning, and verify it; a plan
    /// split into sorties needs one URL per sortie, comma separated (fewer: the plan is
    /// written, nothing is sent, exit 2, and the `terraplan upload` commands are printed).
    #[arg(long = "upload", value_name = "URL")]
    pub upload: Option<String>,
    /// Connection and protocol flags for --upload.
    #[command(flatten)]
    pub link: LinkArgs,
}

fn link_failure(e: LinkError) -> Failure {
    Failure::new(e.exit(), e)
}

fn runtime() -> Result<tokio::runtime::Runtime, Failure> {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| Failure::new(Exit::Internal, anyhow::anyhow!("tokio runtime: {e}")))
}

fn parse_url(url: &str) -> Result<LinkUrl, Failure> {
    LinkUrl::parse(url).map_err(|e| Failure::new(Exit::Usage, e))
}

/// Parse every vehicle URL and refuse the same connection twice (exit 2, before anything is
/// read or sent): one vehicle holds one mission, so two sorties sent to it at once would
/// overwrite each other.
pub fn distinct_urls(urls: &[&str], what: &str) -> Result<Vec<LinkUrl>, Failure> {
    let mut parsed: Vec<LinkUrl> = Vec::with_capacity(urls.len());
    for (i, u) in urls.iter().enumerate() {
        let url = parse_url(u)?;
        if let Some(j) = parsed.iter().position(|p| *p == url) {
            return Err(Failure::new(
                Exit::Usage,
                anyhow::anyhow!(
                    "{what} #{} ({u}) is the same connection as #{} ({}): one vehicle holds one \
                     mission, so each sortie needs its own vehicle (refused before anything is planned or sent)",
                    i + 1,
                    j + 1,
                    urls[j]
                ),
            ));
        }
        parsed.push(url);
    }
    Ok(parsed)
}

struct Bar(Option<indicatif::ProgressBar>);

impl Bar {
    fn new() -> Bar {
        if !std::io::stderr().is_terminal() {
            return Bar(None);
        }
        let pb = indicatif::ProgressBar::with_draw_target(
            Some(1),
            indicatif::ProgressDrawTarget::stderr(),
        );
        if let Ok(style) =
            indicatif::ProgressStyle::with_template("{msg:>16} [{bar:40}] {pos}/{len} {elapsed}")
        {
            pb.set_style(style.progress_chars("=> "));
        }
        Bar(Some(pb))
    }
    fn update(&self, phase: &str, done: usize, total: usize) {
        if let Some(pb) = &self.0 {
            if pb.message() != phase {
                pb.set_message(phase.to_string());
            }
            pb.set_length(total as u64);
            pb.set_position(done as u64);
        }
    }
    fn finish(&self) {
        if let Some(pb) = &self.0 {
            pb.finish_and_clear();
        }
    }
}

/// Upload `mission` to `url` and verify it; prints the final line on stdout.
pub fn upload_mission(mission: &Mission, url: &str, args: &LinkArgs) -> CmdResult {
    let url = parse_url(url)?;
    let opts = args.options()?;
    // Refuse a mission that cannot go on the wire before touching the network.
    for kind in link::lists_of(mission) {
        let probe = Address {
            system: 1,
            component: 1,
        };
        crate::link::proto::wire::mission_to_wire(
            mission,
            kind,
            crate::mission::Firmware::Generic,
            probe,
        )
        .map_err(|e| Failure::new(Exit::BadInput, anyhow::anyhow!("{} list: {e}", kind.name())))?;
    }
    let rt = runtime()?;
    let bar = Bar::new();
    let result = rt.block_on(async {
        let mut link = Link::connect(&url, &opts).await?;
        link::upload_and_verify(
            &mut link,
            mission,
            &args.transfer(),
            opts.config,
            &mut |p, d, t| bar.update(p, d, t),
        )
        .await
    });
    bar.finish();
    let report = result.map_err(link_failure)?;
    for w in &report.warnings {
        eprintln!("terraplan: warning: {w}");
    }
    say!("{}", report.summary())?;
    Ok(Exit::Ok)
}

/// The mission file of a `plan --out` directory, or the path itself.
pub fn mission_path(p: &Path) -> PathBuf {
    if p.is_dir() {
        p.join("mission.plan")
    } else {
        p.to_path_buf()
    }
}

/// Run `upload`.
pub fn run_upload(args: UploadArgs) -> CmdResult {
    // Check the address and the flags before reading the file, so a typo costs nothing.
    let urls: Vec<&str> = args.url.iter().map(String::as_str).collect();
    distinct_urls(&urls, "--url")?;
    args.link.validate()?;
    if !args.sortie.is_empty() && args.sortie.len() != args.url.len() {
        return Err(Failure::new(
            Exit::Usage,
            anyhow::anyhow!(
                "{} --sortie for {} --url: give one --sortie per --url (the K-th --sortie goes \
                 to the K-th --url), or no --sortie and one --url per sortie",
                args.sortie.len(),
                args.url.len()
            ),
        ));
    }
    let missions = super::plan::missions_chosen(&args.mission, &args.sortie)?;
    match (args.url.as_slice(), missions.as_slice()) {
        ([url], [(_, mission)]) => upload_mission(mission, url, &args.link),
        (urls, _) => super::plan::upload_fleet(
            &missions,
            urls,
            &args.link,
            &args.mission,
            super::plan::Stage::Upload,
        ),
    }
}

/// Run `download`.
pub fn run_download(args: DownloadArgs) -> CmdResult {
    let url = parse_url(&args.url)?;
    let mut opts = args.link.options()?;
    opts.config.max_download = args.max_items;
    let mut kinds = vec![MissionKind::Mission];
    if args.fence {
        kinds.push(MissionKind::Fence);
    }
    if args.rally {
        kinds.push(MissionKind::Rally);
    }
    let rt = runtime()?;
    let bar = Bar::new();
    let result = rt.block_on(async {
        let mut link = Link::connect(&url, &opts).await?;
        let m = link::download(
            &mut link,
            &kinds,
            opts.config,
            &args.link.transfer(),
            &mut |p, d, t| bar.update(p, d, t),
        )
        .await?;
        Ok::<_, LinkError>((m, link.vehicle()))
    });
    bar.finish();
    let (mission, vehicle) = result.map_err(link_failure)?;
    crate::mission::io::write_mission(&args.out, &mission).exit(Exit::Output)?;
    say!(
        "downloaded {} mission items{}{} from system {} ({}) to {}",
        mission.items.len(),
        if args.fence {
            format!(", {} fence items", mission.fence.len())
        } else {
            String::new()
        },
        if args.rally {
            format!(", {} rally items", mission.rally.len())
        } else {
            String::new()
        },
        vehicle.address.system,
        link::firmware_name(vehicle.firmware),
        args.out.display()
    )?;
    Ok(Exit::Ok)
}

/// Run `clear`.
pub fn run_clear(args: ClearArgs) -> CmdResult {
    let url = parse_url(&args.url)?;
    let opts = args.link.options()?;
    let mut kinds = vec![MissionKind::Mission];
    if args.fence {
        kinds.push(MissionKind::Fence);
    }
    if args.rally {
        kinds.push(MissionKind::Rally);
    }
    let rt = runtime()?;
    let vehicle = rt
        .block_on(async {
            let mut link = Link::connect(&url, &opts).await?;
            link::clear(&mut link, &kinds, opts.config).await?;
            Ok::<_, LinkError>(link.vehicle())
        })
        .map_err(link_failure)?;
    let names: Vec<&str> = kinds.iter().map(|k| k.name()).collect();
    say!(
        "cleared {} on system {} ({})",
        names.join(", "),
        vehicle.address.system,
        link::firmware_name(vehicle.firmware)
    )?;
    Ok(Exit::Ok)
}

/// Upload `mission` after `plan` when `--upload` was given.
pub fn upload_after_plan(mission: &Mission, opts: &UploadOpts) -> CmdResult {
    match &opts.upload {
        None => Ok(Exit::Ok),
        Some(url) => upload_mission(mission, url, &opts.link),
    }
}
