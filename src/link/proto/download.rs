//! Download one mission list: `MISSION_REQUEST_LIST` → `MISSION_COUNT` → `MISSION_REQUEST_INT`
//! per item → `MISSION_ITEM_INT` → final `MISSION_ACK`.
//!
//! The request list is re-sent on each [`Config::timeout`], at most [`Config::retries`] times in
//! a row. Items are requested [`Config::window`] at a time (the protocol permits re-requests and
//! ArduPilot answers each `MISSION_REQUEST_INT` at once, as MAVProxy relies on); on each
//! [`Config::item_timeout`] without an item the window falls back to one and the lowest missing
//! item is asked for again, at most [`Config::item_retries`] times in a row. Items may arrive in any
//! order; a duplicate is ignored. An ERROR or INVALID_SEQUENCE ack is ignored (ArduPilot's answer
//! to a late duplicate of the previous upload), any other non-accepted ack ends the download. A count above
//! [`Config::max_download`] is refused (answered with `MAV_MISSION_NO_SPACE`) before anything is
//! allocated. Items with an unexpected `seq`, another mission type or from another system are
//! ignored. Items come as [`RawItem`]s, so a command outside the compiled dialect (which the
//! driver decodes from the raw frame, [`Transfer::handle_raw_item`]) is kept verbatim.

use mavlink::dialects::ardupilotmega::{
    MavMessage, MavMissionResult, MISSION_ACK_DATA, MISSION_REQUEST_INT_DATA,
    MISSION_REQUEST_LIST_DATA,
};
use num_traits::ToPrimitive;

use super::wire::{RawItem, ToRaw};
use super::{Address, Config, MissionKind, Step, Time, Transfer, TransferError};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum State {
    RequestList,
    Items,
    Done,
}

/// The download state machine for one mission list.
#[derive(Debug)]
pub struct Download {
    target: Address,
    kind: MissionKind,
    config: Config,
    state: State,
    count: u16,
    /// Items by seq (`None` until received); allocated once the count is accepted.
    items: Vec<Option<RawItem>>,
    /// Which seqs have been requested since the last timeout.
    requested: Vec<bool>,
    received: usize,
    /// Requested, not yet received (since the last timeout).
    outstanding: usize,
    /// Lowest seq that may still need a request.
    cursor: usize,
    /// Requests kept in flight: [`Config::window`], down to 1 after the first loss.
    window: usize,
    retries: u32,
    deadline: Option<Time>,
    outbox: std::collections::VecDeque<MavMessage>,
    result: Option<Result<Vec<RawItem>, TransferError>>,
    requests_sent: usize,
    ignored_acks: usize,
}

impl Download {
    /// Start downloading the `kind` list from `target` at `now`.
    pub fn new(now: Time, target: Address, kind: MissionKind, config: Config) -> Download {
        let mut d = Download {
            target,
            kind,
            config,
            state: State::RequestList,
            count: 0,
            items: Vec::new(),
            requested: Vec::new(),
            received: 0,
            outstanding: 0,
            cursor: 0,
            window: usize::from(config.window.max(1)),
            retries: 0,
            deadline: None,
            outbox: Default::default(),
            result: None,
            requests_sent: 0,
            ignored_acks: 0,
        };
        d.send_list(now);
        d
    }

    /// Item requests sent so far (re-sends included).
    pub fn requests_sent(&self) -> usize {
        self.requests_sent
    }

    /// Error acks ignored (ArduPilot's answers to late duplicates of an upload).
    pub fn ignored_acks(&self) -> usize {
        self.ignored_acks
    }

    fn send_list(&mut self, now: Time) {
        self.outbox.push_back(MavMessage::MISSION_REQUEST_LIST(
            MISSION_REQUEST_LIST_DATA {
                target_system: self.target.system,
                target_component: self.target.component,
                mission_type: self.kind.mav(),
            },
        ));
        self.deadline = Some(now + self.config.timeout);
    }

    fn request(&mut self, seq: usize) {
        self.outbox
            .push_back(MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
                seq: seq as u16,
                target_system: self.target.system,
                target_component: self.target.component,
                mission_type: self.kind.mav(),
            }));
        self.requested[seq] = true;
        self.outstanding += 1;
        self.requests_sent += 1;
    }

    /// Keep `window` requests in flight, lowest missing seqs first; re-arm the item timer.
    fn refill(&mut self, now: Time) {
        let n = self.items.len();
        while self.outstanding < self.window {
            while self.cursor < n
                && (self.items[self.cursor].is_some() || self.requested[self.cursor])
            {
                self.cursor += 1;
            }
            if self.cursor >= n {
                break;
            }
            self.request(self.cursor);
        }
        self.deadline = Some(now + self.config.item_timeout);
    }

    fn ack(&mut self, result: MavMissionResult) {
        self.outbox
            .push_back(MavMessage::MISSION_ACK(MISSION_ACK_DATA {
                target_system: self.target.system,
                target_component: self.target.component,
                mavtype: result,
                mission_type: self.kind.mav(),
                opaque_id: 0,
            }));
    }

    fn finish(&mut self, r: Result<Vec<RawItem>, TransferError>) {
        self.state = State::Done;
        self.deadline = None;
        self.result = Some(r);
    }

    fn on_count(&mut self, now: Time, count: u16) {
        if self.state != State::RequestList {
            return; // a duplicate answer to a re-sent request list
        }
        if count > self.config.max_download {
            self.ack(MavMissionResult::MAV_MISSION_NO_SPACE);
            self.finish(Err(TransferError::TooManyItems {
                count,
                limit: self.config.max_download,
            }));
            return;
        }
        self.count = count;
        self.retries = 0;
        if count == 0 {
            self.ack(MavMissionResult::MAV_MISSION_ACCEPTED);
            self.finish(Ok(Vec::new()));
            return;
        }
        self.items = vec![None; count as usize];
        self.requested = vec![false; count as usize];
        self.state = State::Items;
        self.refill(now);
    }

    fn on_item(&mut self, now: Time, item: &RawItem) {
        let seq = item.seq as usize;
        if self.state != State::Items || seq >= self.items.len() || self.items[seq].is_some() {
            return;
        }
        if self.requested[seq] {
            self.outstanding -= 1;
        }
        self.items[seq] = Some(*item);
        self.received += 1;
        self.retries = 0;
        if self.received == self.items.len() {
            self.ack(MavMissionResult::MAV_MISSION_ACCEPTED);
            let items = std::mem::take(&mut self.items)
                .into_iter()
                .flatten()
                .collect();
            self.finish(Ok(items));
        } else {
            self.refill(now);
        }
    }

    fn first_missing(&self) -> u16 {
        self.items.iter().position(|i| i.is_none()).unwrap_or(0) as u16
    }
}

impl Transfer for Download {
    type Output = Vec<RawItem>;

    fn handle_message(&mut self, now: Time, from: Address, msg: &MavMessage) {
        if self.state == State::Done || from != self.target {
            return;
        }
        let kind = self.kind.mav();
        match msg {
            MavMessage::MISSION_COUNT(c) if c.mission_type == kind => self.on_count(now, c.count),
            MavMessage::MISSION_ITEM_INT(i) if i.mission_type == kind => {
                self.on_item(now, &i.raw())
            }
            MavMessage::MISSION_ACK(a) if a.mission_type == kind => {
                match TransferError::from_result(a.mavtype) {
                    // ArduPilot's answer to a late duplicate item of the upload before this
                    // download (GCS_MAVLINK::handle_mission_item when not receiving,
                    // MissionItemProtocol::handle_mission_item): not about this transfer.
                    Some(TransferError::Error | TransferError::InvalidSequence) => {
                        self.ignored_acks += 1
                    }
                    Some(e) => self.finish(Err(e)),
                    None => {}
                }
            }
            _ => {}
        }
    }

    fn handle_raw_item(&mut self, now: Time, from: Address, item: &RawItem) {
        if self.state == State::Done
            || from != self.target
            || Some(item.mission_type) != self.kind.mav().to_u8()
        {
            return;
        }
        self.on_item(now, item);
    }

    fn handle_timeout(&mut self, now: Time) {
        match self.deadline {
            Some(d) if now >= d => {}
            _ => return,
        }
        let step = match self.state {
            State::RequestList => Step::RequestList,
            State::Items => Step::Item {
                seq: self.first_missing(),
            },
            State::Done => return,
        };
        let limit = match self.state {
            State::Items => self.config.item_retries(),
            _ => self.config.retries,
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
            State::RequestList => self.send_list(now),
            _ => {
                // A loss: fall back to one request at a time, from the lowest missing seq.
                self.window = 1;
                self.requested.fill(false);
                self.outstanding = 0;
                self.cursor = 0;
                self.refill(now);
            }
        }
    }

    fn poll_transmit(&mut self) -> Option<MavMessage> {
        self.outbox.pop_front()
    }

    fn poll_timeout(&self) -> Option<Time> {
        self.deadline
    }

    fn poll_result(&mut self) -> Option<Result<Self::Output, TransferError>> {
        self.result.take()
    }

    fn progress(&self) -> (usize, usize) {
        let done = self.received + usize::from(self.state != State::RequestList);
        (done, self.count as usize + 1)
    }
}
