//! Upload one mission list: `MISSION_COUNT` → answer each `MISSION_REQUEST_INT` (or legacy
//! `MISSION_REQUEST`, which ArduPilot and older PX4 send) with `MISSION_ITEM_INT` → `MISSION_ACK`.
//!
//! Behaviour (after MAVSDK's `UploadWorkItem` and the spec):
//! * The count is re-sent on each [`Config::timeout`] until the first request, at most
//!   [`Config::retries`] times.
//! * A request for the next new item sends it; a request for an item already sent is answered
//!   again (the item was lost, or the vehicle restarted the transfer). Requests for one item
//!   in a row are bounded by [`Config::item_retries`]; a request beyond the next item, for
//!   another mission type, or from another system is ignored.
//! * While items flow we never send items unprompted (a duplicate item makes ArduPilot answer
//!   `MAV_MISSION_INVALID_SEQUENCE`); the vehicle re-requests on its own timer (MAVSDK every
//!   0.5 s), so we wait [`Config::timeout`], refreshed by every valid request.
//! * Silence mid-transfer means the vehicle abandoned it (MAVSDK stops after 5 requests for one
//!   item without a word): the `MISSION_COUNT` is re-sent at once, so the vehicle starts over
//!   (ArduPilot restarts on a count from the same GCS; a busy PX4 answers `MAV_MISSION_ERROR`,
//!   which is then ignored). At most [`Config::recounts`] times and only within
//!   [`Config::patience_for`]; [`Config::retries`] silent timeouts in a row end the upload.
//!   ([`Config::item_timeout`] is the re-request timer of downloads, where we ask.)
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
    /// The count re-sent after the vehicle went silent mid-transfer.
    Recount,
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

/// Warnings an upload keeps (see `Upload::warn`).
pub const MAX_WARNINGS: usize = 16;

/// Retries of the silent wait after the last item (so this + 1 [`Config::timeout`]s, 4.5 s by
/// default) before the upload ends with `Timeout { step: Ack }` and the read-back decides (at
/// most [`Config::retries`]).
pub const WAIT_ACK_RETRIES: u32 = 2;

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
    /// In-place restarts (count re-sent after the vehicle abandoned the transfer).
    pub recounts: usize,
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
    /// Count re-sends before the first request (SendCount), or silent timeouts in a row.
    retries: u32,
    /// The item last requested, and how many requests for it came in a row after the first.
    last_request: Option<usize>,
    same_requests: u32,
    /// In-place restarts made.
    recounts: u32,
    /// After this, no restart and no answer to a repeated request ([`Config::patience_for`]).
    patience_until: Time,
    deadline: Option<Time>,
    outbox: std::collections::VecDeque<MavMessage>,
    result: Option<Result<(), TransferError>>,
    stats: UploadStats,
    warnings: Vec<String>,
    dropped_warnings: usize,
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
            last_request: None,
            same_requests: 0,
            recounts: 0,
            patience_until: now + config.patience_for(0),
            deadline: None,
            outbox: Default::default(),
            result: None,
            stats: UploadStats::default(),
            warnings: Vec::new(),
            dropped_warnings: 0,
            late_error: None,
            vehicle_max: None,
        };
        u.patience_until = now + config.patience_for(u.items.len());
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

    /// End the patience at `until` if that is sooner ([`Config::patience_for`] counts from
    /// this upload's start; a restarted upload shares the deadline of the first attempt).
    pub fn limit_patience(&mut self, until: Time) {
        self.patience_until = self.patience_until.min(until);
    }

    /// Counters so far.
    pub fn stats(&self) -> UploadStats {
        self.stats
    }

    /// Non-fatal oddities seen (e.g. INVALID_SEQUENCE acks mid-transfer).
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// Record a warning; at most [`MAX_WARNINGS`] are kept (a vehicle spamming error acks
    /// must not grow memory), then one line says how many more were dropped.
    fn warn(&mut self, w: String) {
        if self.warnings.len() < MAX_WARNINGS {
            self.warnings.push(w);
        } else {
            self.dropped_warnings += 1;
            let more = format!("... and {} more warnings", self.dropped_warnings);
            if self.warnings.len() == MAX_WARNINGS {
                self.warnings.push(more);
            } else if let Some(last) = self.warnings.last_mut() {
                *last = more;
            }
        }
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
        // The vehicle is there: silence so far is forgiven.
        self.retries = 0;
        if self.last_request == Some(seq) {
            self.same_requests += 1;
        } else {
            self.same_requests = 0;
        }
        self.last_request = Some(seq);
        if seq == self.next {
            self.send_item(seq);
            self.next += 1;
        } else {
            // A repeated request: our item (or their earlier request) was lost, or the vehicle
            // started over. It is there and retrying on its own timer, so allow item_retries
            // requests for one item in a row, and none past the patience.
            if self.same_requests > self.config.item_retries() || now >= self.patience_until {
                self.finish(Err(TransferError::Timeout {
                    step: Step::Item { seq: seq as u16 },
                    retries: self.same_requests,
                }));
                return;
            }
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
                } else if (self.state == State::SendCount && self.next == 0 && self.retries > 0)
                    || self.state == State::Recount
                {
                    // An accepted ack right after a re-sent count of a non-empty mission is
                    // most likely the ack of an earlier transfer: ignore it (the read-back
                    // decides in any case).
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
                self.warn(format!(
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
            // A vehicle still busy with the abandoned-looking transfer (PX4: "Mission upload
            // busy, already receiving seq", MAV_MISSION_ERROR): keep re-sending the count.
            Some(e @ (TransferError::Error | TransferError::InvalidSequence))
                if self.state == State::Recount =>
            {
                self.warn(format!(
                    "vehicle answered \"{e}\" to the re-sent MISSION_COUNT (still busy?)"
                ));
            }
            Some(TransferError::InvalidSequence) if self.state != State::SendCount => {
                self.warn(format!(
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
            State::SendCount | State::Recount => Step::Count,
            State::SendItems => Step::Item {
                seq: (self.next - 1) as u16,
            },
            State::WaitAck => Step::Ack,
            State::Done => return,
        };
        // After the last item a silent vehicle either holds the mission (its ack was lost)
        // or abandoned on the last item; the read-back tells, so do not wait long.
        let limit = if self.state == State::WaitAck {
            self.config.retries.min(WAIT_ACK_RETRIES)
        } else {
            self.config.retries
        };
        if self.retries >= limit {
            self.finish(Err(TransferError::Timeout {
                step,
                retries: self.retries,
            }));
            return;
        }
        self.retries += 1;
        match self.state {
            State::SendCount | State::Recount => self.send_count(now),
            State::SendItems
                if self.recounts < self.config.recounts && now < self.patience_until =>
            {
                // The vehicle's requests stopped mid-transfer: it gave up. Start over.
                self.recounts += 1;
                self.stats.recounts += 1;
                self.warn(format!(
                    "the vehicle stopped requesting {} items after item {}; MISSION_COUNT \
                     re-sent (restart {} in place)",
                    self.kind.name(),
                    self.next - 1,
                    self.recounts
                ));
                self.state = State::Recount;
                self.last_request = None;
                self.same_requests = 0;
                self.send_count(now);
            }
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
