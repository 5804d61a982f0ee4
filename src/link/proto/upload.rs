//! Upload one mission list: `MISSION_COUNT` → answer each `MISSION_REQUEST_INT` (or legacy
//! `MISSION_REQUEST`, which ArduPilot and older PX4 send) with `MISSION_ITEM_INT` → `MISSION_ACK`.
//!
//! Behaviour (after MAVSDK's `UploadWorkItem` and the spec):
//! * The count is re-sent on each [`Config::timeout`] until the first request, at most
//!   [`Config::retries`] times.
//! * A request for the next new item sends it and resets the retry counter; a request for an
//!   item already sent is answered again (the item was lost) and counts as a retry, at most
//!   [`Config::item_retries`] in a row; a request
//!   beyond the next item, for another mission type, or from another system is ignored.
//! * While items flow we never send unprompted (a duplicate item makes ArduPilot answer
//!   `MAV_MISSION_INVALID_SEQUENCE`); the vehicle re-requests on its own timer, so we wait
//!   [`Config::timeout`] (refreshed by every valid request) and a silent timeout counts as a
//!   retry. ([`Config::item_timeout`] is the re-request timer of downloads, where we ask.)
//! * `MAV_MISSION_INVALID_SEQUENCE` during the transfer is a warning (ArduPilot keeps going);
//!   any other non-accepted `MISSION_ACK` ends the upload with its own error; an accepted ack
//!   before the last item was sent is a protocol error.
//! * When the final ack never arrives the result is `Timeout { step: Ack }`: the vehicle may or
//!   may not hold the mission, which the caller settles by downloading it.

use mavlink::dialects::ardupilotmega::{
    MavMessage, MavMissionResult, MISSION_COUNT_DATA, MISSION_ITEM_INT_DATA,
};

use super::{Address, Config, MissionKind, Step, Time, Transfer, TransferError};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum State {
    SendCount,
    /// NO_SPACE before any request: waiting [`NO_SPACE_GRACE`] for ArduPilot's
    /// "Only N items are supported" STATUSTEXT, which says the mission is simply too long.
    NoSpace,
    SendItems,
    WaitAck,
    Done,
}

/// How long to wait after `MAV_MISSION_NO_SPACE` for the STATUSTEXT that ArduPilot sends right
/// after it when the count exceeds what it can store (`MissionItemProtocol::handle_mission_count`:
/// `send_mission_ack(NO_SPACE)` then `GCS_SEND_TEXT("Only %u items are supported")`). The
/// NO_SPACE ArduPilot answers just after boot comes without it.
pub const NO_SPACE_GRACE: std::time::Duration = std::time::Duration::from_millis(400);

/// The `N` of ArduPilot's "Only N items are supported".
pub fn parse_only_n_items(text: &str) -> Option<u16> {
    let rest = text.trim().strip_prefix("Only ")?;
    let (n, tail) = rest.split_once(' ')?;
    if !tail.starts_with("items are supported") {
        return None;
    }
    n.parse().ok()
}

/// Counters a driver or test can inspect after the transfer.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct UploadStats {
    /// Item messages sent, including re-sends.
    pub items_sent: usize,
    /// Item re-sends after a repeated request.
    pub resends: usize,
    /// `MISSION_COUNT` messages sent.
    pub counts_sent: usize,
    /// Timeouts that fired.
    pub timeouts: usize,
    /// Messages ignored (other systems, stale or out-of-range requests).
    pub ignored: usize,
}

/// The upload state machine for one mission list.
#[derive(Debug)]
pub struct Upload {
    target: Address,
    kind: MissionKind,
    items: Vec<MISSION_ITEM_INT_DATA>,
    config: Config,
    state: State,
    /// Number of distinct items sent so far (the next new request is `next`).
    next: usize,
    retries: u32,
    deadline: Option<Time>,
    outbox: std::collections::VecDeque<MavMessage>,
    result: Option<Result<(), TransferError>>,
    stats: UploadStats,
    warnings: Vec<String>,
    /// A non-accepted ack (ERROR, INVALID_SEQUENCE) received after the last item was sent.
    late_error: Option<TransferError>,
    /// The largest list the vehicle said it can store (ArduPilot's STATUSTEXT).
    vehicle_max: Option<u16>,
}

impl Upload {
    /// Start uploading `items` (already numbered 0..n, see [`super::wire::mission_to_wire`]) to
    /// `target` at `now`; the first `MISSION_COUNT` is queued immediately.
    pub fn new(
        now: Time,
        target: Address,
        kind: MissionKind,
        items: Vec<MISSION_ITEM_INT_DATA>,
        config: Config,
    ) -> Upload {
        let mut u = Upload {
            target,
            kind,
            items,
            config,
            state: State::SendCount,
            next: 0,
            retries: 0,
            deadline: None,
            outbox: Default::default(),
            result: None,
            stats: UploadStats::default(),
            warnings: Vec::new(),
            late_error: None,
            vehicle_max: None,
        };
        if let Some(reason) = u.validate() {
            u.finish(Err(TransferError::InvalidMission { reason }));
        } else {
            u.send_count(now);
        }
        u
    }

    fn validate(&self) -> Option<String> {
        if self.items.len() > u16::MAX as usize {
            return Some(format!(
                "{} items do not fit MISSION_COUNT",
                self.items.len()
            ));
        }
        for (i, it) in self.items.iter().enumerate() {
            if it.seq as usize != i {
                return Some(format!("item {i} has seq {}", it.seq));
            }
            if it.mission_type != self.kind.mav() {
                return Some(format!("item {i} has another mission type"));
            }
        }
        None
    }

    /// Counters so far.
    pub fn stats(&self) -> UploadStats {
        self.stats
    }

    /// Non-fatal oddities seen (e.g. INVALID_SEQUENCE acks mid-transfer).
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    fn send_count(&mut self, now: Time) {
        self.outbox
            .push_back(MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                count: self.items.len() as u16,
                target_system: self.target.system,
                target_component: self.target.component,
                mission_type: self.kind.mav(),
                opaque_id: 0,
            }));
        self.stats.counts_sent += 1;
        self.deadline = Some(now + self.config.timeout);
    }

    fn send_item(&mut self, seq: usize) {
        self.outbox
            .push_back(MavMessage::MISSION_ITEM_INT(self.items[seq].clone()));
        self.stats.items_sent += 1;
    }

    fn finish(&mut self, r: Result<(), TransferError>) {
        self.state = State::Done;
        self.deadline = None;
        self.result = Some(r);
    }

    fn on_request(&mut self, now: Time, seq: u16) {
        let seq = seq as usize;
        if seq >= self.items.len() || seq > self.next {
            self.stats.ignored += 1;
            return;
        }
        if seq == self.next {
            self.send_item(seq);
            self.next += 1;
            self.retries = 0;
        } else {
            // A repeated request: our item (or their earlier request) was lost. The vehicle
            // is there and retrying on its own timer, so allow item_retries in a row.
            if self.retries >= self.config.item_retries() {
                self.finish(Err(TransferError::Timeout {
                    step: Step::Item { seq: seq as u16 },
                    retries: self.retries,
                }));
                return;
            }
            self.retries += 1;
            self.stats.resends += 1;
            self.send_item(seq);
        }
        if self.next == self.items.len() {
            self.state = State::WaitAck;
            self.deadline = Some(now + self.config.timeout);
        } else {
            // The vehicle re-requests on its own timer (MAVSDK 0.5 s, ArduPilot ~1 s), so we
            // wait the full protocol timeout for its next request, refreshed by each request.
            self.state = State::SendItems;
            self.deadline = Some(now + self.config.timeout);
        }
    }

    fn too_long(&self) -> bool {
        self.vehicle_max
            .is_some_and(|max| self.items.len() > usize::from(max))
    }

    fn finish_too_long(&mut self) {
        let max = self.vehicle_max.unwrap_or(0);
        self.finish(Err(TransferError::TooLong {
            count: self.items.len(),
            max,
        }));
    }

    fn on_ack(&mut self, now: Time, result: MavMissionResult) {
        match TransferError::from_result(result) {
            None => {
                if self.next == self.items.len() {
                    self.finish(Ok(()));
                } else if self.state == State::SendCount && self.next == 0 && self.retries > 0 {
                    // An accepted ack right after a re-sent count of a non-empty mission is
                    // most likely the ack of an earlier transfer: ignore it.
                    self.stats.ignored += 1;
                } else {
                    self.finish(Err(TransferError::Protocol {
                        reason: format!(
                            "vehicle accepted the {} after {} of {} items",
                            self.kind.name(),
                            self.next,
                            self.items.len()
                        ),
                    }));
                }
            }
            // After the last item: ArduPilot answers a late duplicate item with ERROR (not
            // receiving any more, GCS_MAVLINK::handle_mission_item) or INVALID_SEQUENCE
            // (MissionItemProtocol::handle_mission_item, seq != request_i). Neither says the
            // upload failed; wait for the ACCEPTED until the deadline, then let the read-back
            // decide (TransferError::Unconfirmed).
            Some(e @ (TransferError::Error | TransferError::InvalidSequence))
                if self.state == State::WaitAck =>
            {
                self.warnings.push(format!(
                    "vehicle answered \"{e}\" after the last item (a late duplicate?); \
                     the read-back decides"
                ));
                self.late_error.get_or_insert(e);
            }
            Some(TransferError::NoSpace) if self.state == State::SendCount && self.next == 0 => {
                if self.too_long() {
                    self.finish_too_long();
                } else {
                    self.state = State::NoSpace;
                    self.deadline = Some(now + NO_SPACE_GRACE);
                }
            }
            Some(TransferError::InvalidSequence) if self.state != State::SendCount => {
                self.warnings.push(format!(
                    "vehicle answered MAV_MISSION_INVALID_SEQUENCE after item {}",
                    self.next.saturating_sub(1)
                ));
            }
            Some(e) => self.finish(Err(e)),
        }
    }
}

impl Transfer for Upload {
    type Output = ();

    fn handle_message(&mut self, now: Time, from: Address, msg: &MavMessage) {
        if self.state == State::Done {
            return;
        }
        if from != self.target {
            self.stats.ignored += 1;
            return;
        }
        let kind = self.kind.mav();
        match msg {
            MavMessage::MISSION_REQUEST_INT(r) if r.mission_type == kind => {
                self.on_request(now, r.seq)
            }
            // Legacy request (ArduPilot, older PX4): answered with MISSION_ITEM_INT all the same.
            #[allow(deprecated)]
            MavMessage::MISSION_REQUEST(r) if r.mission_type == kind => self.on_request(now, r.seq),
            MavMessage::MISSION_ACK(a) if a.mission_type == self.kind.mav() => {
                self.on_ack(now, a.mavtype)
            }
            MavMessage::STATUSTEXT(t) => {
                let text = String::from_utf8_lossy(t.text.as_ref()).into_owned();
                let text = text.trim_end_matches('\0');
                match parse_only_n_items(text) {
                    Some(n) => {
                        self.vehicle_max = Some(n);
                        if self.state == State::NoSpace && self.too_long() {
                            self.finish_too_long();
                        }
                    }
                    None => self.stats.ignored += 1,
                }
            }
            _ => self.stats.ignored += 1,
        }
    }

    fn handle_timeout(&mut self, now: Time) {
        let Some(deadline) = self.deadline else {
            return;
        };
        if now < deadline || self.state == State::Done {
            return;
        }
        self.stats.timeouts += 1;
        if self.state == State::NoSpace {
            // No "Only N items" text: the NO_SPACE of a vehicle not ready (the caller retries).
            self.finish(Err(TransferError::NoSpace));
            return;
        }
        if self.state == State::WaitAck {
            if let Some(e) = self.late_error.take() {
                self.finish(Err(TransferError::Unconfirmed { ack: Box::new(e) }));
                return;
            }
        }
        let step = match self.state {
            State::NoSpace => Step::Count,
            State::SendCount => Step::Count,
            State::SendItems => Step::Item {
                seq: (self.next - 1) as u16,
            },
            State::WaitAck => Step::Ack,
            State::Done => return,
        };
        if self.retries >= self.config.retries {
            self.finish(Err(TransferError::Timeout {
                step,
                retries: self.retries,
            }));
            return;
        }
        self.retries += 1;
        match self.state {
            State::SendCount => self.send_count(now),
            _ => self.deadline = Some(now + self.config.timeout),
        }
    }

    fn poll_transmit(&mut self) -> Option<MavMessage> {
        self.outbox.pop_front()
    }

    fn poll_timeout(&self) -> Option<Time> {
        self.deadline
    }

    fn poll_result(&mut self) -> Option<Result<(), TransferError>> {
        self.result.take()
    }

    fn progress(&self) -> (usize, usize) {
        let done = self.next + usize::from(self.state == State::Done);
        (done, self.items.len() + 1)
    }
}
