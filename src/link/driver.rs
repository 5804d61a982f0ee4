//! The tokio driver: owns the MAVLink connection, sends our GCS heartbeat at 1 Hz, discovers the
//! target from its HEARTBEAT and pumps a [`Transfer`] (messages in, messages out, sleeping until
//! its deadline), like quinn's `ConnectionDriver`. All protocol decisions live in
//! [`crate::link::proto`].

use std::sync::Arc;
use std::time::{Duration, Instant};

use mavlink::dialects::ardupilotmega::{
    MavAutopilot, MavMessage, MavModeFlag, MavState, MavType, HEARTBEAT_DATA,
};
use mavlink::{AsyncMavConnection, MavHeader};
use num_traits::ToPrimitive;
use tokio::sync::mpsc;
use tokio::task::JoinHandle;

use super::proto::wire::{RawItem, MISSION_ITEM_INT_ID};
use super::proto::{Address, Config, Time, Transfer, TransferError};
use super::url::LinkUrl;
use super::LinkError;
use crate::mission::Firmware;

/// The connection type we use.
type Conn = mavlink::AsyncConnection<MavMessage>;

/// Our own address: system 255, MAV_COMP_ID_MISSIONPLANNER (190), the usual GCS ids.
pub const GCS: Address = Address {
    system: 255,
    component: 190,
};

/// How to open a link.
#[derive(Debug, Clone)]
pub struct LinkOptions {
    /// Fixed target (`--target-system/--target-component`); `None` = first autopilot heard.
    pub target: Option<Address>,
    /// Our system/component id.
    pub own: Address,
    /// How long to wait for the vehicle's heartbeat.
    pub heartbeat_timeout: Duration,
    /// MAVLink 2 signing key (32 bytes); outgoing messages are signed and unsigned ones refused.
    pub signing_key: Option<[u8; 32]>,
    /// Signing link id.
    pub signing_link_id: u8,
    /// Protocol timeouts and retries.
    pub config: Config,
}

impl Default for LinkOptions {
    fn default() -> Self {
        LinkOptions {
            target: None,
            own: GCS,
            heartbeat_timeout: Duration::from_secs(5),
            signing_key: None,
            signing_link_id: 0,
            config: Config::default(),
        }
    }
}

/// The vehicle on the other end, as learnt from its heartbeat.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct VehicleInfo {
    /// Its address.
    pub address: Address,
    /// Firmware from MAV_AUTOPILOT (3 ArduPilot, 12 PX4, else generic).
    pub firmware: Firmware,
    /// The raw MAV_AUTOPILOT number (`None` when no heartbeat was heard and ids were given).
    pub autopilot: Option<u8>,
    /// The raw MAV_TYPE of its heartbeat (`None` when none was heard).
    pub mav_type: Option<u8>,
}

impl VehicleInfo {
    /// The ArduPilot build (plane or not) from the heartbeat's MAV_TYPE.
    pub fn build(&self) -> super::ardupilot::Build {
        super::ardupilot::Build::from_mav_type(self.mav_type)
    }
}

/// Message counters of a link.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkStats {
    /// Messages sent by transfers (heartbeats excluded).
    pub sent: usize,
    /// Messages received from the target during transfers.
    pub received: usize,
}

/// What the reader task passes on.
// Boxing every parsed message to shrink the rare RawItem would cost an allocation per
// message for nothing.
#[allow(clippy::large_enum_variant)]
enum Incoming {
    /// A parsed message.
    Msg(MavHeader, MavMessage),
    /// A CRC-valid `MISSION_ITEM_INT` the typed parser refused (a MAV_CMD or MAV_FRAME outside
    /// the ardupilotmega dialect), decoded field by field so a download keeps it verbatim.
    RawItem(Address, RawItem),
}

/// Parse one raw frame: the typed message, or for a `MISSION_ITEM_INT` the typed parser
/// refuses, its fields as numbers; `None` for anything else that does not parse.
fn parse_raw(raw: &mavlink::MAVLinkMessageRaw) -> Option<Incoming> {
    use mavlink::Message;
    let header = MavHeader {
        system_id: raw.system_id(),
        component_id: raw.component_id(),
        sequence: raw.sequence(),
    };
    match MavMessage::parse(raw.version(), raw.message_id(), raw.payload()) {
        Ok(m) => Some(Incoming::Msg(header, m)),
        Err(_) if raw.message_id() == MISSION_ITEM_INT_ID => Some(Incoming::RawItem(
            Address {
                system: raw.system_id().min(255) as u8,
                component: raw.component_id(),
            },
            RawItem::decode(raw.payload()),
        )),
        Err(_) => None,
    }
}

/// An open link to one vehicle.
pub struct Link {
    conn: Arc<Conn>,
    rx: mpsc::Receiver<Incoming>,
    epoch: Instant,
    own: Address,
    vehicle: VehicleInfo,
    url: LinkUrl,
    tasks: Vec<JoinHandle<()>>,
    /// Counters.
    pub stats: LinkStats,
}

impl Drop for Link {
    fn drop(&mut self) {
        for t in &self.tasks {
            t.abort();
        }
    }
}

/// True for MAV_TYPEs that are not vehicles: antenna tracker (5), GCS (6), onboard controller
/// (18), gimbal (26), ADS-B (27), camera (30), charging station (31), FLARM (32), servo (33),
/// OpenDroneID (34), battery (36), parachute (37), log (38), OSD (39), IMU (40), GPS (41),
/// winch (42), illuminator (44).
pub fn is_peripheral(mav_type: u8) -> bool {
    matches!(mav_type, 5 | 6 | 18 | 26 | 27 | 30..=34 | 36..=42 | 44)
}

/// The firmware an autopilot number stands for, or `None` for non-autopilots: components whose
/// MAV_TYPE is not a vehicle (GCS, camera, gimbal, ...) and MAV_AUTOPILOT values other than
/// generic (0), ArduPilot (3) and PX4 (12) (MAV_AUTOPILOT_INVALID, 8, is what non-autopilot
/// components send).
pub fn autopilot_firmware(autopilot: u8, mav_type: u8) -> Option<Firmware> {
    if is_peripheral(mav_type) {
        return None;
    }
    match autopilot {
        0 | 3 | 12 => Some(Firmware::from_mav_autopilot(autopilot)),
        _ => None,
    }
}

/// The component a link waits for, for messages.
fn waited_for(opts: &LinkOptions) -> String {
    match opts.target {
        Some(t) => format!("system {} component {}", t.system, t.component),
        None => "any autopilot (MAV_AUTOPILOT generic, ArduPilot or PX4 on a vehicle MAV_TYPE)"
            .to_string(),
    }
}

/// What to check when no heartbeat came over `url`.
fn heartbeat_hint(url: &LinkUrl) -> &'static str {
    use super::url::Mode;
    match url.mode {
        Mode::UdpIn => {
            "is the vehicle sending to this address? for udpin the vehicle must send to us"
        }
        Mode::UdpOut | Mode::TcpOut => "is the vehicle on this address?",
        Mode::Serial { .. } => {
            "is the baud rate the vehicle's? telemetry radios usually run at 57600, USB \
             autopilots at 115200, and at a wrong rate nothing parses; is another program \
             holding the port?"
        }
    }
}

/// What to check when opening `url` failed with `e` (serial devices: missing or not ours).
fn connect_hint(url: &LinkUrl, e: &std::io::Error) -> String {
    if !matches!(url.mode, super::url::Mode::Serial { .. }) {
        return String::new();
    }
    let dev = &url.host;
    match e.kind() {
        std::io::ErrorKind::NotFound => format!(
            "; there is no serial device {dev} (is the radio or autopilot plugged in? \
             `ls /dev/serial/by-id/` lists the ones there are)"
        ),
        std::io::ErrorKind::PermissionDenied => format!(
            "; no permission to open {dev} (on Linux, join its group, usually `dialout`, \
             and log in again)"
        ),
        _ => String::new(),
    }
}

impl Link {
    /// Connect to `url` and wait for the target's heartbeat.
    pub async fn connect(url: &LinkUrl, opts: &LinkOptions) -> Result<Link, LinkError> {
        let addr = url.to_mavlink();
        let mut conn: Conn = tokio::time::timeout(
            opts.heartbeat_timeout,
            mavlink::connect_async::<MavMessage>(&addr),
        )
        .await
        .map_err(|_| LinkError::NoHeartbeat {
            url: url.to_string(),
            waited_for: waited_for(opts),
            heard: String::new(),
            waited: opts.heartbeat_timeout,
            hint: heartbeat_hint(url),
        })?
        .map_err(|error| LinkError::Connect {
            url: url.to_string(),
            hint: connect_hint(url, &error),
            error,
        })?;
        conn.set_allow_recv_any_version(true);
        if let Some(key) = opts.signing_key {
            conn.setup_signing(Some(mavlink::SigningConfig::new(
                key,
                opts.signing_link_id,
                true,
                false,
            )));
        }
        let conn = Arc::new(conn);
        let (tx, rx) = mpsc::channel(4096);
        let reader = {
            let conn = conn.clone();
            tokio::spawn(async move {
                loop {
                    // Raw frames (CRC and signature checked by the crate), parsed here, so a
                    // mission item naming a command outside the dialect is not lost.
                    match conn.recv_raw().await {
                        Ok(raw) => {
                            let Some(incoming) = parse_raw(&raw) else {
                                continue;
                            };
                            if tx.send(incoming).await.is_err() {
                                break;
                            }
                        }
                        // A message we cannot parse (another dialect, bad CRC, bad signature):
                        // skip it. TCP reports these instead of retrying like UDP does.
                        Err(mavlink::error::MessageReadError::Parse(_)) => continue,
                        Err(mavlink::error::MessageReadError::Io(e))
                            if e.kind() == std::io::ErrorKind::Interrupted
                                || e.kind() == std::io::ErrorKind::WouldBlock =>
                        {
                            continue
                        }
                        Err(_) => break,
                    }
                }
            })
        };
        let own = opts.own;
        let beat = {
            let conn = conn.clone();
            tokio::spawn(async move {
                let header = MavHeader {
                    system_id: own.system as u32,
                    component_id: own.component,
                    sequence: 0,
                };
                let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                    custom_mode: 0,
                    mavtype: MavType::MAV_TYPE_GCS,
                    autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
                    base_mode: MavModeFlag::empty(),
                    system_status: MavState::MAV_STATE_ACTIVE,
                    mavlink_version: 3,
                });
                let mut tick = tokio::time::interval(Duration::from_secs(1));
                loop {
                    tick.tick().await;
                    let _ = conn.send(&header, &hb).await;
                }
            })
        };
        let mut link = Link {
            conn,
            rx,
            epoch: Instant::now(),
            own,
            vehicle: VehicleInfo {
                address: opts.target.unwrap_or(Address {
                    system: 1,
                    component: 1,
                }),
                firmware: Firmware::Generic,
                autopilot: None,
                mav_type: None,
            },
            url: url.clone(),
            tasks: vec![reader, beat],
            stats: LinkStats::default(),
        };
        link.vehicle = link.discover(opts).await?;
        Ok(link)
    }

    async fn discover(&mut self, opts: &LinkOptions) -> Result<VehicleInfo, LinkError> {
        let deadline = tokio::time::Instant::now() + opts.heartbeat_timeout;
        // Components heard and ignored, for the error message (bounded).
        let mut ignored: Vec<String> = Vec::new();
        loop {
            let next = tokio::time::timeout_at(deadline, self.rx.recv()).await;
            let (h, msg) = match next {
                Err(_) => {
                    let heard = if ignored.is_empty() {
                        String::new()
                    } else {
                        format!("; heard and ignored: {}", ignored.join(", "))
                    };
                    return Err(LinkError::NoHeartbeat {
                        url: self.url.to_string(),
                        waited_for: waited_for(opts),
                        heard,
                        waited: opts.heartbeat_timeout,
                        hint: heartbeat_hint(&self.url),
                    });
                }
                Ok(None) => {
                    return Err(LinkError::Closed {
                        url: self.url.to_string(),
                    })
                }
                Ok(Some(Incoming::Msg(h, m))) => (h, m),
                Ok(Some(Incoming::RawItem(..))) => continue,
            };
            let MavMessage::HEARTBEAT(hb) = msg else {
                continue;
            };
            let from = Address {
                system: h.system_id.min(255) as u8,
                component: h.component_id,
            };
            let autopilot = hb.autopilot.to_u8().unwrap_or(u8::MAX);
            let mav_type = hb.mavtype.to_u8().unwrap_or(u8::MAX);
            let mut note = |why: &str| {
                let s = format!(
                    "system {} component {} (MAV_TYPE {mav_type}, MAV_AUTOPILOT {autopilot}: {why})",
                    from.system, from.component
                );
                if ignored.len() < 4 && !ignored.contains(&s) {
                    ignored.push(s);
                }
            };
            let Some(firmware) = autopilot_firmware(autopilot, mav_type) else {
                note("not an autopilot");
                continue;
            };
            if let Some(t) = opts.target {
                if t != from {
                    note("not the requested target");
                    continue;
                }
            }
            return Ok(VehicleInfo {
                address: from,
                firmware,
                autopilot: Some(autopilot),
                mav_type: Some(mav_type),
            });
        }
    }

    /// The vehicle this link talks to.
    pub fn vehicle(&self) -> VehicleInfo {
        self.vehicle
    }

    /// Our own address.
    pub fn own(&self) -> Address {
        self.own
    }

    /// The address this link was opened with.
    pub fn url(&self) -> &LinkUrl {
        &self.url
    }

    /// Protocol time now (offset from the link's epoch), for starting a transfer.
    pub fn now(&self) -> Time {
        self.epoch.elapsed()
    }

    /// Drive `t` to completion. `progress(done, total)` is called after every event.
    /// Returns the transfer's own result; `Err` only when the link itself failed.
    pub async fn run<T: Transfer>(
        &mut self,
        t: &mut T,
        progress: &mut dyn FnMut(usize, usize),
    ) -> Result<Result<T::Output, TransferError>, LinkError> {
        let header = MavHeader {
            system_id: self.own.system as u32,
            component_id: self.own.component,
            sequence: 0,
        };
        loop {
            while let Some(m) = t.poll_transmit() {
                self.conn
                    .send(&header, &m)
                    .await
                    .map_err(|e| LinkError::Send {
                        url: self.url.to_string(),
                        reason: e.to_string(),
                    })?;
                self.stats.sent += 1;
            }
            let (done, total) = t.progress();
            progress(done, total);
            if let Some(r) = t.poll_result() {
                return Ok(r);
            }
            let Some(deadline) = t.poll_timeout() else {
                return Err(LinkError::Internal {
                    reason: "transfer has neither a result nor a deadline".into(),
                });
            };
            let sleep = tokio::time::sleep_until((self.epoch + deadline).into());
            tokio::select! {
                m = self.rx.recv() => match m {
                    Some(Incoming::RawItem(from, item)) => {
                        if from == self.vehicle.address {
                            self.stats.received += 1;
                        }
                        t.handle_raw_item(self.epoch.elapsed(), from, &item);
                    }
                    Some(Incoming::Msg(h, msg)) => {
                        let from = Address {
                            system: h.system_id.min(255) as u8,
                            component: h.component_id,
                        };
                        if from == self.vehicle.address {
                            self.stats.received += 1;
                        }
                        t.handle_message(self.epoch.elapsed(), from, &msg);
                    }
                    None => return Err(LinkError::Closed { url: self.url.to_string() }),
                },
                _ = sleep => {}
            }
            // Compare with the clock rather than trusting which branch fired (quinn's
            // `drive_timer`): a spurious call is a no-op in the core.
            t.handle_timeout(self.epoch.elapsed());
        }
    }

    /// Forget messages that arrived while no transfer was running (stale requests and acks).
    pub fn drain(&mut self) {
        while self.rx.try_recv().is_ok() {}
    }
}
