//! Sans-IO mission protocol state machines (quinn-proto style).
//!
//! Nothing in this module does I/O or reads a clock: every input carries an explicit `now`
//! ([`Time`], a monotonic offset from an epoch the driver chooses), and every output is a message
//! to send ([`Transfer::poll_transmit`]), a deadline ([`Transfer::poll_timeout`]) or a final
//! result ([`Transfer::poll_result`]). The driver in [`crate::link::driver`] moves the bytes and
//! sleeps; the unit tests drive the same machines with a virtual clock.
//!
//! Protocol: <https://mavlink.io/en/services/mission.html>. Constants follow its "Timeouts and
//! Retries" section: [`DEFAULT_TIMEOUT`], [`ITEM_TIMEOUT`], [`MAX_RETRIES`].
//!
//! Machines: [`upload::Upload`], [`download::Download`], [`clear::Clear`]. Wire conversions
//! between the mission model and `MISSION_ITEM_INT` are in [`wire`].

pub mod clear;
pub mod download;
pub mod upload;
pub mod wire;

#[cfg(test)]
mod tests;

use std::time::Duration;

use mavlink::dialects::ardupilotmega::{MavMessage, MavMissionResult, MavMissionType};

/// Monotonic time as an offset from the driver's epoch (the core never reads a clock).
pub type Time = Duration;

/// Default protocol timeout (mission protocol spec, "Timeouts and Retries": 1500 ms).
pub const DEFAULT_TIMEOUT: Duration = Duration::from_millis(1500);
/// Timeout while items are being transferred (spec: 250 ms per item).
pub const ITEM_TIMEOUT: Duration = Duration::from_millis(250);
/// Retries before a transfer gives up (spec: 5).
pub const MAX_RETRIES: u32 = 5;
/// Largest mission a download accepts by default (a peer must not make us allocate 65535 items).
pub const DEFAULT_MAX_DOWNLOAD: u16 = 5000;
/// Download window used with ArduPilot, which answers every request at once.
pub const ARDUPILOT_WINDOW: u16 = 8;

/// Timeouts and retry limits of one transfer (defaults from the spec).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Config {
    /// Timeout for the first exchange (count, request list, clear).
    pub timeout: Duration,
    /// Timeout between items.
    pub item_timeout: Duration,
    /// How many times a step is retried before [`TransferError::Timeout`].
    pub retries: u32,
    /// Largest `MISSION_COUNT` a download accepts ([`TransferError::TooManyItems`] above).
    pub max_download: u16,
    /// Item requests a download keeps in flight (1 = one at a time; falls back to 1 on loss).
    pub window: u16,
    /// In-place restarts of an upload (the `MISSION_COUNT` re-sent) after the vehicle's
    /// requests stopped mid-transfer, i.e. the vehicle abandoned it (MAVSDK gives up after 5
    /// requests for one item, silently). Also bounded by [`Config::patience`].
    pub recounts: u32,
    /// How long a transfer may keep restarting: no restart (in place or whole) and no answer
    /// to a repeated request begins after `patience` plus [`PATIENCE_PER_ITEM`] per item
    /// since the transfer began.
    pub patience: Duration,
}

/// Default [`Config::recounts`].
pub const DEFAULT_RECOUNTS: u32 = 10;
/// Default [`Config::patience`] (plus [`PATIENCE_PER_ITEM`] per item).
pub const DEFAULT_PATIENCE: Duration = Duration::from_secs(120);
/// What each item adds to [`Config::patience`].
pub const PATIENCE_PER_ITEM: Duration = Duration::from_millis(500);

/// Item-level retries are this many times [`Config::retries`] (see [`Config::item_retries`]).
pub const ITEM_RETRY_FACTOR: u32 = 4;

impl Config {
    /// Retries in a row allowed for one item: a download's re-requests of a missing item, an
    /// upload's answers to the vehicle's repeated requests for one item. Four times
    /// [`Config::retries`] (20 by default, 5 s at the 250 ms item timeout): while items flow
    /// the other side is plainly there, and at 30% loss each way a round trip fails about half
    /// the time, so six failures in a row (1.8% per item) would end most 50-item transfers.
    /// The first exchange (count, request list) keeps [`Config::retries`].
    pub fn item_retries(&self) -> u32 {
        self.retries.saturating_mul(ITEM_RETRY_FACTOR)
    }

    /// [`Config::patience`] for a list of `items` items.
    pub fn patience_for(&self, items: usize) -> Duration {
        let per = PATIENCE_PER_ITEM.saturating_mul(u32::try_from(items).unwrap_or(u32::MAX));
        self.patience.saturating_add(per)
    }
}

impl Default for Config {
    fn default() -> Self {
        Config {
            timeout: DEFAULT_TIMEOUT,
            item_timeout: ITEM_TIMEOUT,
            retries: MAX_RETRIES,
            max_download: DEFAULT_MAX_DOWNLOAD,
            window: 1,
            recounts: DEFAULT_RECOUNTS,
            patience: DEFAULT_PATIENCE,
        }
    }
}

/// A MAVLink system/component address.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Address {
    /// System id.
    pub system: u8,
    /// Component id.
    pub component: u8,
}

/// Which of the three mission lists a transfer is about (MAV_MISSION_TYPE).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MissionKind {
    /// MAV_MISSION_TYPE_MISSION (0).
    Mission,
    /// MAV_MISSION_TYPE_FENCE (1).
    Fence,
    /// MAV_MISSION_TYPE_RALLY (2).
    Rally,
}

impl MissionKind {
    /// The wire value.
    pub fn mav(self) -> MavMissionType {
        match self {
            MissionKind::Mission => MavMissionType::MAV_MISSION_TYPE_MISSION,
            MissionKind::Fence => MavMissionType::MAV_MISSION_TYPE_FENCE,
            MissionKind::Rally => MavMissionType::MAV_MISSION_TYPE_RALLY,
        }
    }
    /// A lower-case name for messages.
    pub fn name(self) -> &'static str {
        match self {
            MissionKind::Mission => "mission",
            MissionKind::Fence => "fence",
            MissionKind::Rally => "rally",
        }
    }
}

/// The protocol step a timeout happened in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Step {
    /// Waiting for the first request after `MISSION_COUNT` (upload).
    Count,
    /// Waiting for the request following item `seq` (upload) or for item `seq` (download).
    Item {
        /// The item.
        seq: u16,
    },
    /// All items sent, waiting for `MISSION_ACK` (upload).
    Ack,
    /// Waiting for `MISSION_COUNT` after `MISSION_REQUEST_LIST` (download).
    RequestList,
    /// Waiting for the `MISSION_ACK` of `MISSION_CLEAR_ALL`.
    Clear,
}

impl std::fmt::Display for Step {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Step::Count => write!(f, "waiting for the first item request after MISSION_COUNT"),
            Step::Item { seq } => write!(f, "at item {seq}"),
            Step::Ack => write!(f, "waiting for MISSION_ACK after the last item"),
            Step::RequestList => write!(f, "waiting for MISSION_COUNT after MISSION_REQUEST_LIST"),
            Step::Clear => write!(f, "waiting for MISSION_ACK after MISSION_CLEAR_ALL"),
        }
    }
}

/// Why a transfer failed. One variant per non-accepted `MAV_MISSION_RESULT` the vehicle can send,
/// plus the client-side outcomes (timeout, protocol violation, refused size, invalid input).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum TransferError {
    /// MAV_MISSION_ERROR (1): generic error.
    #[error("vehicle answered MAV_MISSION_ERROR (generic error)")]
    Error,
    /// MAV_MISSION_UNSUPPORTED_FRAME (2).
    #[error(
        "vehicle answered MAV_MISSION_UNSUPPORTED_FRAME (a coordinate frame is not supported)"
    )]
    UnsupportedFrame,
    /// MAV_MISSION_UNSUPPORTED (3).
    #[error(
        "vehicle answered MAV_MISSION_UNSUPPORTED (a command or mission type is not supported)"
    )]
    Unsupported,
    /// MAV_MISSION_NO_SPACE (4).
    #[error("vehicle answered MAV_MISSION_NO_SPACE (mission too long, or vehicle not ready)")]
    NoSpace,
    /// MAV_MISSION_INVALID (5).
    #[error("vehicle answered MAV_MISSION_INVALID (a parameter is invalid)")]
    Invalid,
    /// MAV_MISSION_INVALID_PARAM1 (6).
    #[error("vehicle answered MAV_MISSION_INVALID_PARAM1")]
    InvalidParam1,
    /// MAV_MISSION_INVALID_PARAM2 (7).
    #[error("vehicle answered MAV_MISSION_INVALID_PARAM2")]
    InvalidParam2,
    /// MAV_MISSION_INVALID_PARAM3 (8).
    #[error("vehicle answered MAV_MISSION_INVALID_PARAM3")]
    InvalidParam3,
    /// MAV_MISSION_INVALID_PARAM4 (9).
    #[error("vehicle answered MAV_MISSION_INVALID_PARAM4")]
    InvalidParam4,
    /// MAV_MISSION_INVALID_PARAM5_X (10).
    #[error("vehicle answered MAV_MISSION_INVALID_PARAM5_X (latitude / x)")]
    InvalidParam5X,
    /// MAV_MISSION_INVALID_PARAM6_Y (11).
    #[error("vehicle answered MAV_MISSION_INVALID_PARAM6_Y (longitude / y)")]
    InvalidParam6Y,
    /// MAV_MISSION_INVALID_PARAM7 (12).
    #[error("vehicle answered MAV_MISSION_INVALID_PARAM7 (altitude / z)")]
    InvalidParam7,
    /// MAV_MISSION_INVALID_SEQUENCE (13).
    #[error("vehicle answered MAV_MISSION_INVALID_SEQUENCE")]
    InvalidSequence,
    /// MAV_MISSION_DENIED (14).
    #[error("vehicle answered MAV_MISSION_DENIED (not accepting missions now)")]
    Denied,
    /// MAV_MISSION_OPERATION_CANCELLED (15).
    #[error("vehicle answered MAV_MISSION_OPERATION_CANCELLED")]
    Cancelled,
    /// The vehicle stopped answering: `retries` retries at `step` went unanswered.
    #[error("timeout {step} after {retries} retries")]
    Timeout {
        /// Where the transfer stopped.
        step: Step,
        /// Retries made.
        retries: u32,
    },
    /// The vehicle broke the protocol (e.g. accepted before all items were sent).
    #[error("protocol error: {reason}")]
    Protocol {
        /// What happened.
        reason: String,
    },
    /// A download announced more items than we accept.
    #[error("vehicle announced {count} items, more than the limit of {limit}")]
    TooManyItems {
        /// Announced count.
        count: u16,
        /// Our limit.
        limit: u16,
    },
    /// The vehicle said it cannot store this many items (`NO_SPACE` with ArduPilot's
    /// "Only N items are supported"): not retried.
    #[error("the vehicle stores at most {max} items and this list has {count} (MAV_MISSION_NO_SPACE); shorten the mission")]
    TooLong {
        /// Items in the list (with ArduPilot's home).
        count: usize,
        /// The vehicle's limit.
        max: u16,
    },
    /// All items went out but the only answer after the last one was an error ack that a late
    /// duplicate item also draws (`ack`); only the read-back can tell.
    #[error("no MISSION_ACCEPTED after the last item, only \"{ack}\"")]
    Unconfirmed {
        /// The ack received.
        ack: Box<TransferError>,
    },
    /// The mission cannot be sent as it is (checked before any byte is sent).
    #[error("invalid mission: {reason}")]
    InvalidMission {
        /// What is wrong.
        reason: String,
    },
}

impl TransferError {
    /// The error for a non-accepted `MAV_MISSION_RESULT`; `None` for `MAV_MISSION_ACCEPTED`.
    pub fn from_result(r: MavMissionResult) -> Option<TransferError> {
        use MavMissionResult::*;
        Some(match r {
            MAV_MISSION_ACCEPTED => return None,
            MAV_MISSION_ERROR => TransferError::Error,
            MAV_MISSION_UNSUPPORTED_FRAME => TransferError::UnsupportedFrame,
            MAV_MISSION_UNSUPPORTED => TransferError::Unsupported,
            MAV_MISSION_NO_SPACE => TransferError::NoSpace,
            MAV_MISSION_INVALID => TransferError::Invalid,
            MAV_MISSION_INVALID_PARAM1 => TransferError::InvalidParam1,
            MAV_MISSION_INVALID_PARAM2 => TransferError::InvalidParam2,
            MAV_MISSION_INVALID_PARAM3 => TransferError::InvalidParam3,
            MAV_MISSION_INVALID_PARAM4 => TransferError::InvalidParam4,
            MAV_MISSION_INVALID_PARAM5_X => TransferError::InvalidParam5X,
            MAV_MISSION_INVALID_PARAM6_Y => TransferError::InvalidParam6Y,
            MAV_MISSION_INVALID_PARAM7 => TransferError::InvalidParam7,
            MAV_MISSION_INVALID_SEQUENCE => TransferError::InvalidSequence,
            MAV_MISSION_DENIED => TransferError::Denied,
            MAV_MISSION_OPERATION_CANCELLED => TransferError::Cancelled,
        })
    }

    /// True when the vehicle said no (as opposed to not answering or a client-side refusal).
    pub fn is_rejection(&self) -> bool {
        !matches!(
            self,
            TransferError::Timeout { .. }
                | TransferError::TooManyItems { .. }
                | TransferError::InvalidMission { .. }
                | TransferError::Unconfirmed { .. }
        )
    }
}

/// The common interface of the transfer state machines, driven by [`crate::link::driver`].
///
/// Call order per event: `handle_message`/`handle_timeout`, then drain `poll_transmit`, then
/// check `poll_result`, then sleep until `poll_timeout`. A spurious `handle_timeout` (before the
/// deadline) is a no-op.
pub trait Transfer {
    /// What a successful transfer yields.
    type Output;
    /// A message from `from` arrived at `now`. Messages from other systems are ignored.
    fn handle_message(&mut self, now: Time, from: Address, msg: &MavMessage);
    /// A `MISSION_ITEM_INT` from `from` that the typed parser refused (its command or frame is
    /// outside the compiled dialect), decoded field by field. Ignored unless the transfer
    /// expects items (a download).
    fn handle_raw_item(&mut self, _now: Time, _from: Address, _item: &wire::RawItem) {}
    /// The clock reached `now`; acts only if the deadline has passed.
    fn handle_timeout(&mut self, now: Time);
    /// The next message to send to the target, if any.
    fn poll_transmit(&mut self) -> Option<MavMessage>;
    /// When [`Transfer::handle_timeout`] must be called next (`None` once finished).
    fn poll_timeout(&self) -> Option<Time>;
    /// The result, once (then `None`).
    fn poll_result(&mut self) -> Option<Result<Self::Output, TransferError>>;
    /// Progress as (done, total) steps, for a progress bar.
    fn progress(&self) -> (usize, usize);
}
