//! MAVLink mission transfer (issue 5): a sans-IO protocol core ([`proto`]), a tokio driver
//! ([`driver`]), connection addresses ([`url`]) and read-back verification ([`verify`]).
//!
//! The operations here combine them: [`upload_and_verify`] (upload every list the mission has,
//! then download and compare; never reports success for a mission the vehicle does not hold),
//! [`download`] and [`clear`].

pub mod ardupilot;
pub mod driver;
pub mod proto;
pub mod url;
pub mod verify;

use std::time::Duration;

use driver::{Link, VehicleInfo};
use proto::clear::Clear;
use proto::download::Download;
use proto::upload::{Upload, UploadStats};
use proto::{wire, MissionKind, Step, TransferError};
use verify::Difference;

use crate::error::Exit;
use crate::mission::{Firmware, Mission};

/// Which operation failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Op {
    /// Upload.
    Upload,
    /// The download of the verification step.
    Verify,
    /// Download.
    Download,
    /// Clear.
    Clear,
}

impl std::fmt::Display for Op {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Op::Upload => "upload",
            Op::Verify => "read-back for verification",
            Op::Download => "download",
            Op::Clear => "clear",
        })
    }
}

/// Errors of the link operations; each names the connection and, for vehicle failures, what the
/// vehicle may now hold and how to recover.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LinkError {
    /// The connection address is malformed.
    #[error(transparent)]
    Url(#[from] url::UrlError),
    /// Opening the connection failed.
    #[error("{url}: cannot open connection: {error}{hint}")]
    Connect {
        /// The address.
        url: String,
        /// The I/O error (in the message, not a separate cause, so it is said once).
        error: std::io::Error,
        /// What to check (empty, or starting with "; ").
        hint: String,
    },
    /// No autopilot heartbeat arrived.
    #[error("{url}: no autopilot heartbeat from {waited_for} within {waited:?}{heard} ({hint})")]
    NoHeartbeat {
        /// The address.
        url: String,
        /// Which component we waited for (a fixed target, or any autopilot).
        waited_for: String,
        /// What was heard instead and ignored (empty, or starting with "; ").
        heard: String,
        /// How long we waited.
        waited: Duration,
        /// What to check, for this kind of address.
        hint: &'static str,
    },
    /// The connection closed (TCP peer went away).
    #[error("{url}: connection closed")]
    Closed {
        /// The address.
        url: String,
    },
    /// Sending failed.
    #[error("{url}: send failed: {reason}")]
    Send {
        /// The address.
        url: String,
        /// Why.
        reason: String,
    },
    /// A transfer failed.
    #[error("{op} of the {} list on system {system} failed: {error}. {holds}", kind.name())]
    Transfer {
        /// Which operation.
        op: Op,
        /// Which list.
        kind: MissionKind,
        /// The target system.
        system: u8,
        /// What went wrong.
        error: TransferError,
        /// What the vehicle may now hold and how to recover.
        holds: String,
    },
    /// The mission read back differs from the one sent.
    #[error("verification failed: the vehicle holds a different {} than sent ({} differences; first: {}). {holds}", diffs.first().map(|d| d.kind.name()).unwrap_or("mission"), diffs.len(), diffs.first().map(|d| d.to_string()).unwrap_or_default())]
    Verify {
        /// The differences.
        diffs: Vec<Difference>,
        /// What the vehicle may now hold and how to recover.
        holds: String,
    },
    /// A clear was acknowledged but the list read back is not empty.
    #[error("clear of the {} list on system {system} was acknowledged, but the vehicle still holds {held} item{} (read back): it was not cleared. Do not fly it: re-run `terraplan clear` and check with `terraplan download`.", kind.name(), if *held == 1 { "" } else { "s" })]
    NotCleared {
        /// Which list.
        kind: MissionKind,
        /// The target system.
        system: u8,
        /// Items still held (ArduPilot's home excluded).
        held: usize,
    },
    /// A downloaded item cannot be written to a mission file as it is.
    #[error("download: {reason}; nothing was written")]
    Unstorable {
        /// What cannot be stored.
        reason: String,
    },
    /// A bug.
    #[error("internal error: {reason}")]
    Internal {
        /// What broke.
        reason: String,
    },
}

impl LinkError {
    /// The documented exit code for this error.
    pub fn exit(&self) -> Exit {
        match self {
            LinkError::Url(_) => Exit::Usage,
            LinkError::Connect { .. }
            | LinkError::NoHeartbeat { .. }
            | LinkError::Closed { .. }
            | LinkError::Send { .. } => Exit::Timeout,
            LinkError::Transfer { error, .. } => match error {
                TransferError::Timeout { .. } => Exit::Timeout,
                TransferError::InvalidMission { .. } => Exit::BadInput,
                _ => Exit::VehicleRejected,
            },
            LinkError::Verify { .. } | LinkError::NotCleared { .. } => Exit::VerifyFailed,
            LinkError::Unstorable { .. } => Exit::VehicleRejected,
            LinkError::Internal { .. } => Exit::Internal,
        }
    }
}

/// Retry policy around the protocol machines.
#[derive(Debug, Clone, Copy)]
pub struct TransferOptions {
    /// Whole-transfer restarts after the vehicle gave up mid-way, per list and per read-back;
    /// also bounded by [`proto::Config::patience_for`]: none begins after it.
    pub restarts: u32,
    /// Retries of an upload refused with `MAV_MISSION_NO_SPACE` before any item was requested
    /// (ArduPilot refuses for ~2 s after boot).
    pub no_space_retries: u32,
    /// First back-off after `NO_SPACE`; doubled each time.
    pub no_space_backoff: Duration,
}

impl Default for TransferOptions {
    fn default() -> Self {
        TransferOptions {
            restarts: DEFAULT_RESTARTS,
            no_space_retries: 3,
            no_space_backoff: Duration::from_millis(500),
        }
    }
}

/// Default [`TransferOptions::restarts`] (the CLI's `--link-restarts`).
pub const DEFAULT_RESTARTS: u32 = 10;

/// What an upload achieved.
#[derive(Debug, Clone)]
pub struct UploadReport {
    /// The vehicle.
    pub vehicle: VehicleInfo,
    /// Lists uploaded and verified, with their item counts (home excluded).
    pub verified: Vec<(MissionKind, usize)>,
    /// Non-fatal oddities (restarts, lost acks, firmware mismatch).
    pub warnings: Vec<String>,
    /// Upload counters summed over lists and attempts.
    pub stats: UploadStats,
    /// Whole-transfer restarts made.
    pub restarts: u32,
}

impl UploadReport {
    /// One line saying what was verified.
    pub fn summary(&self) -> String {
        let lists: Vec<String> = self
            .verified
            .iter()
            .map(|(k, n)| format!("{n} {} item{}", k.name(), if *n == 1 { "" } else { "s" }))
            .collect();
        format!(
            "verified: {} on system {} ({}) read back and match what was sent",
            lists.join(", "),
            self.vehicle.address.system,
            firmware_name(self.vehicle.firmware)
        )
    }
}

/// A display name for a firmware.
pub fn firmware_name(f: Firmware) -> &'static str {
    match f {
        Firmware::ArduPilot => "ArduPilot",
        Firmware::Px4 => "PX4",
        Firmware::Generic => "generic MAVLink autopilot",
    }
}

/// Progress callback: (phase, done, total).
pub type Progress<'a> = &'a mut dyn FnMut(&str, usize, usize);

fn holds_after_upload_failure(firmware: Firmware, kind: MissionKind, items_sent: usize) -> String {
    let k = kind.name();
    let state = if items_sent == 0 {
        format!("No {k} item was transferred, so the vehicle should still hold its previous {k}.")
    } else {
        match firmware {
            Firmware::ArduPilot => format!(
                "ArduPilot writes items as they arrive, so the vehicle may now hold a mix of new \
                 and old {k} items."
            ),
            _ => format!(
                "PX4 and MAVSDK-based autopilots replace the {k} only when an upload completes, \
                 so the vehicle most likely still holds its previous {k}, but this is not verified."
            ),
        }
    };
    format!(
        "{state} Do not fly it: re-run the upload, or `terraplan clear` then upload, and check \
         with `terraplan download`."
    )
}

fn sum(a: &mut UploadStats, b: UploadStats) {
    a.items_sent += b.items_sent;
    a.resends += b.resends;
    a.counts_sent += b.counts_sent;
    a.timeouts += b.timeouts;
    a.ignored += b.ignored;
    a.recounts += b.recounts;
}

fn restartable(e: &TransferError) -> bool {
    matches!(
        e,
        TransferError::Timeout { .. }
            | TransferError::Protocol { .. }
            | TransferError::Cancelled
            | TransferError::InvalidSequence
    )
}

/// The lists a mission uploads: always the mission, plus fence and rally when present.
pub fn lists_of(mission: &Mission) -> Vec<MissionKind> {
    let mut v = vec![MissionKind::Mission];
    if !mission.fence.is_empty() {
        v.push(MissionKind::Fence);
    }
    if !mission.rally.is_empty() {
        v.push(MissionKind::Rally);
    }
    v
}

/// The mission as it goes to a vehicle with firmware `fw` (build `build`): on ArduPilot every
/// item is [`ardupilot::prepare`]d (NaN in dropped params → 0, no location for commands that
/// keep none, whole-metre rally altitudes) and what ArduPilot would refuse or mangle is refused
/// here, before any byte is sent. Other firmware get the mission unchanged.
pub fn prepare_for(
    mission: &Mission,
    fw: Firmware,
    build: ardupilot::Build,
) -> Result<Mission, (MissionKind, TransferError)> {
    if fw != Firmware::ArduPilot {
        return Ok(mission.clone());
    }
    let mut out = mission.clone();
    let bad = |kind: MissionKind, i: usize, reason: String| {
        (
            kind,
            TransferError::InvalidMission {
                reason: format!("{} item {}: {reason} (ArduPilot)", kind.name(), i + 1),
            },
        )
    };
    for (i, it) in out.items.iter_mut().enumerate() {
        *it = ardupilot::prepare(it, build).map_err(|r| bad(MissionKind::Mission, i, r))?;
    }
    for (i, it) in out.rally.iter_mut().enumerate() {
        *it = ardupilot::prepare_rally(it).map_err(|r| bad(MissionKind::Rally, i, r))?;
    }
    Ok(out)
}

/// Upload every list of `mission` and verify each by downloading it back.
pub async fn upload_and_verify(
    link: &mut Link,
    mission: &Mission,
    opts: &TransferOptions,
    cfg: proto::Config,
    progress: Progress<'_>,
) -> Result<UploadReport, LinkError> {
    let vehicle = link.vehicle();
    let target = vehicle.address;
    let fw = vehicle.firmware;
    let mut report = UploadReport {
        vehicle,
        verified: Vec::new(),
        warnings: Vec::new(),
        stats: UploadStats::default(),
        restarts: 0,
    };
    if mission.firmware != fw && mission.firmware != Firmware::Generic {
        report.warnings.push(format!(
            "the file is for {} but the vehicle reports {}",
            firmware_name(mission.firmware),
            firmware_name(fw)
        ));
    }
    let fail = |kind, error, items_sent| LinkError::Transfer {
        op: Op::Upload,
        kind,
        system: target.system,
        holds: holds_after_upload_failure(fw, kind, items_sent),
        error,
    };
    let build = vehicle.build();
    let prepared = prepare_for(mission, fw, build).map_err(|(kind, e)| fail(kind, e, 0))?;
    let mission = &prepared;
    for kind in lists_of(mission) {
        let items =
            wire::mission_to_wire(mission, kind, fw, target).map_err(|e| fail(kind, e, 0))?;
        let mut restarts = 0;
        let mut no_space = 0;
        // No restart begins after this (a vehicle that keeps abandoning is not retried forever).
        let give_up = link.now() + cfg.patience_for(items.len());
        loop {
            link.drain();
            let mut up = Upload::new(link.now(), target, kind, items.clone(), cfg);
            up.limit_patience(give_up);
            let phase = format!("upload {}", kind.name());
            let r = link
                .run(&mut up, &mut |d, t| progress(&phase, d, t))
                .await?;
            sum(&mut report.stats, up.stats());
            report.warnings.extend(up.warnings().iter().cloned());
            let mut late_error = None;
            let acked = match r {
                Ok(()) => true,
                Err(TransferError::Unconfirmed { ack }) => {
                    report.warnings.push(format!(
                        "the {} upload drew \"{ack}\" after its last item instead of ACCEPTED \
                         (ArduPilot answers a late duplicate item so); relying on the read-back",
                        kind.name()
                    ));
                    late_error = Some(*ack);
                    false
                }
                Err(TransferError::Timeout {
                    step: Step::Ack, ..
                }) => {
                    report.warnings.push(format!(
                        "no MISSION_ACK for the {} upload; relying on the read-back",
                        kind.name()
                    ));
                    false
                }
                Err(TransferError::NoSpace)
                    if up.stats().items_sent == 0 && no_space < opts.no_space_retries =>
                {
                    let wait = opts.no_space_backoff * 2u32.pow(no_space);
                    no_space += 1;
                    report.warnings.push(format!(
                        "vehicle answered NO_SPACE (ArduPilot does so just after boot); retrying in {wait:?}"
                    ));
                    tokio::time::sleep(wait).await;
                    continue;
                }
                Err(e) if restartable(&e) && restarts < opts.restarts && link.now() < give_up => {
                    restarts += 1;
                    report.restarts += 1;
                    report
                        .warnings
                        .push(format!("{} upload restarted after: {e}", kind.name()));
                    continue;
                }
                Err(e) => return Err(fail(kind, e, up.stats().items_sent)),
            };
            // Verify by reading back.
            let got = match read_back(link, kind, cfg, opts, progress, Some(give_up)).await {
                Ok(g) => g,
                Err(LinkError::Transfer { error, .. }) => {
                    return Err(LinkError::Transfer {
                        op: Op::Verify,
                        kind,
                        system: target.system,
                        error,
                        holds: format!(
                            "The upload was {}acknowledged but could not be read back, so it is \
                             not verified. Check with `terraplan download` before flying.",
                            if acked { "" } else { "not " }
                        ),
                    })
                }
                Err(e) => return Err(e),
            };
            let mut held = Mission::default();
            wire::wire_into_mission(&mut held, kind, fw, &got);
            let diffs = verify::compare_for(
                kind,
                fw,
                build,
                wire::list_of(mission, kind),
                wire::list_of(&held, kind),
            );
            if diffs.is_empty() {
                report
                    .verified
                    .push((kind, wire::list_of(mission, kind).len()));
                break;
            }
            if let Some(e) = late_error {
                // The error ack was real: the vehicle refused the last item.
                return Err(fail(kind, e, up.stats().items_sent));
            }
            if !acked {
                // The vehicle gave up before completing: treat as the timeout it was.
                if restarts < opts.restarts && link.now() < give_up {
                    restarts += 1;
                    report.restarts += 1;
                    report.warnings.push(format!(
                        "{} upload restarted: not acknowledged and the read-back differs",
                        kind.name()
                    ));
                    continue;
                }
                return Err(fail(
                    kind,
                    TransferError::Timeout {
                        step: Step::Ack,
                        retries: cfg.retries,
                    },
                    up.stats().items_sent,
                ));
            }
            return Err(LinkError::Verify {
                diffs,
                holds: "The vehicle accepted the upload but holds something else. Do not fly it: \
                        re-run the upload or `terraplan clear`, then check with `terraplan download`."
                    .to_string(),
            });
        }
    }
    Ok(report)
}

async fn read_back(
    link: &mut Link,
    kind: MissionKind,
    cfg: proto::Config,
    opts: &TransferOptions,
    progress: Progress<'_>,
    give_up: Option<proto::Time>,
) -> Result<Vec<wire::RawItem>, LinkError> {
    let mut attempts = 0;
    // No restart after this: the upload's deadline for a verification, else its own.
    let give_up = give_up.unwrap_or_else(|| link.now() + cfg.patience_for(0));
    loop {
        link.drain();
        let target = link.vehicle().address;
        let mut cfg = cfg;
        if link.vehicle().firmware == Firmware::ArduPilot && cfg.window <= 1 {
            // ArduPilot answers each MISSION_REQUEST_INT at once: keep several in flight.
            cfg.window = proto::ARDUPILOT_WINDOW;
        }
        let mut d = Download::new(link.now(), target, kind, cfg);
        let phase = format!("verify {}", kind.name());
        match link.run(&mut d, &mut |a, t| progress(&phase, a, t)).await? {
            Ok(items) => return Ok(items),
            Err(e) if restartable(&e) && attempts < opts.restarts && link.now() < give_up => {
                attempts += 1
            }
            Err(error) => {
                return Err(LinkError::Transfer {
                    op: Op::Download,
                    kind,
                    system: target.system,
                    error,
                    holds: String::new(),
                })
            }
        }
    }
}

/// Download the given lists into a mission (ArduPilot's seq 0 becomes [`Mission::home`]).
pub async fn download(
    link: &mut Link,
    kinds: &[MissionKind],
    cfg: proto::Config,
    opts: &TransferOptions,
    progress: Progress<'_>,
) -> Result<Mission, LinkError> {
    let fw = link.vehicle().firmware;
    let mut m = Mission {
        firmware: fw,
        ..Mission::default()
    };
    for &kind in kinds {
        let items = read_back(link, kind, cfg, opts, progress, None)
            .await
            .map_err(|e| match e {
                LinkError::Transfer {
                    op,
                    kind,
                    system,
                    error,
                    ..
                } => LinkError::Transfer {
                    op,
                    kind,
                    system,
                    error,
                    holds: "Nothing on the vehicle was changed.".into(),
                },
                e => e,
            })?;
        wire::wire_into_mission(&mut m, kind, fw, &items);
        check_storable(kind, wire::list_of(&m, kind))?;
    }
    Ok(m)
}

/// Refuse downloaded items a mission file cannot hold as they are: a position command in a
/// global frame whose latitude, longitude or altitude is unset (INT32_MAX / NaN) would be
/// written as `nan`, which no reader accepts.
fn check_storable(
    kind: MissionKind,
    items: &[crate::mission::MissionItem],
) -> Result<(), LinkError> {
    for (i, it) in items.iter().enumerate() {
        if !(wire::is_global(it.frame) && crate::mission::cmd::has_position(it.command)) {
            continue;
        }
        for (p, name) in [(4, "latitude"), (5, "longitude"), (6, "altitude")] {
            if !it.params[p].is_finite() {
                return Err(LinkError::Unstorable {
                    reason: format!(
                        "{} item {} (command {}) has no {name} (the vehicle sent {}), which a \
                         mission file cannot hold",
                        kind.name(),
                        i + 1,
                        it.command,
                        if p == 6 { "NaN" } else { "INT32_MAX" }
                    ),
                });
            }
        }
    }
    Ok(())
}

/// Clear the given lists (`MISSION_CLEAR_ALL` per list).
pub async fn clear(
    link: &mut Link,
    kinds: &[MissionKind],
    cfg: proto::Config,
) -> Result<(), LinkError> {
    for &kind in kinds {
        link.drain();
        let target = link.vehicle().address;
        let mut c = Clear::new(link.now(), target, kind, cfg);
        if let Err(error) = link.run(&mut c, &mut |_, _| {}).await? {
            return Err(LinkError::Transfer {
                op: Op::Clear,
                kind,
                system: target.system,
                error,
                holds: format!(
                    "The {} may or may not have been cleared; check with `terraplan download`.",
                    kind.name()
                ),
            });
        }
        // Verify, as upload does: read the list back (ArduPilot keeps its home at seq 0).
        let got = read_back(
            link,
            kind,
            cfg,
            &TransferOptions::default(),
            &mut |_, _, _| {},
            None,
        )
        .await
        .map_err(|e| match e {
            LinkError::Transfer { error, .. } => LinkError::Transfer {
                op: Op::Verify,
                kind,
                system: target.system,
                error,
                holds: format!(
                    "The clear was acknowledged but the {} could not be read back, so it is \
                         not verified; check with `terraplan download`.",
                    kind.name()
                ),
            },
            e => e,
        })?;
        let home = usize::from(wire::home_at_seq0(link.vehicle().firmware, kind));
        let held = got.len().saturating_sub(home);
        if held > 0 {
            return Err(LinkError::NotCleared {
                kind,
                system: target.system,
                held,
            });
        }
    }
    Ok(())
}
