//! Download one mission list: `MISSION_REQUEST_LIST` → `MISSION_COUNT` → `MISSION_REQUEST_INT`
//! per item → `MISSION_ITEM_INT` → final `MISSION_ACK`.
//!
//! The request list is re-sent on each [`Config::timeout`], the current item request on each
//! [`Config::item_timeout`], each at most [`Config::retries`] times in a row. A count above
//! [`Config::max_download`] is refused (answered with `MAV_MISSION_NO_SPACE`) before anything is
//! allocated. Items with an unexpected `seq`, another mission type or from another system are
//! ignored.

use mavlink::dialects::common::{
    MavMessage, MavMissionResult, MISSION_ACK_DATA, MISSION_ITEM_INT_DATA,
    MISSION_REQUEST_INT_DATA, MISSION_REQUEST_LIST_DATA,
};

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
    items: Vec<MISSION_ITEM_INT_DATA>,
    retries: u32,
    deadline: Option<Time>,
    outbox: std::collections::VecDeque<MavMessage>,
    result: Option<Result<Vec<MISSION_ITEM_INT_DATA>, TransferError>>,
    requests_sent: usize,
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
            retries: 0,
            deadline: None,
            outbox: Default::default(),
            result: None,
            requests_sent: 0,
        };
        d.send_list(now);
        d
    }

    /// Item requests sent so far (re-sends included).
    pub fn requests_sent(&self) -> usize {
        self.requests_sent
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

    fn request_next(&mut self, now: Time) {
        self.outbox
            .push_back(MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
                seq: self.items.len() as u16,
                target_system: self.target.system,
                target_component: self.target.component,
                mission_type: self.kind.mav(),
            }));
        self.requests_sent += 1;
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

    fn finish(&mut self, r: Result<Vec<MISSION_ITEM_INT_DATA>, TransferError>) {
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
        self.items = Vec::with_capacity(count as usize);
        self.state = State::Items;
        self.request_next(now);
    }

    fn on_item(&mut self, now: Time, item: &MISSION_ITEM_INT_DATA) {
        if self.state != State::Items || item.seq as usize != self.items.len() {
            return;
        }
        self.items.push(item.clone());
        self.retries = 0;
        if self.items.len() == self.count as usize {
            self.ack(MavMissionResult::MAV_MISSION_ACCEPTED);
            let items = std::mem::take(&mut self.items);
            self.finish(Ok(items));
        } else {
            self.request_next(now);
        }
    }
}

impl Transfer for Download {
    type Output = Vec<MISSION_ITEM_INT_DATA>;

    fn handle_message(&mut self, now: Time, from: Address, msg: &MavMessage) {
        if self.state == State::Done || from != self.target {
            return;
        }
        let kind = self.kind.mav();
        match msg {
            MavMessage::MISSION_COUNT(c) if c.mission_type == kind => self.on_count(now, c.count),
            MavMessage::MISSION_ITEM_INT(i) if i.mission_type == kind => self.on_item(now, i),
            MavMessage::MISSION_ACK(a) if a.mission_type == kind => {
                if let Some(e) = TransferError::from_result(a.mavtype) {
                    self.finish(Err(e));
                }
            }
            _ => {}
        }
    }

    fn handle_timeout(&mut self, now: Time) {
        match self.deadline {
            Some(d) if now >= d => {}
            _ => return,
        }
        let step = match self.state {
            State::RequestList => Step::RequestList,
            State::Items => Step::Item {
                seq: self.items.len() as u16,
            },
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
            State::RequestList => self.send_list(now),
            _ => self.request_next(now),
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
        let done = self.items.len() + usize::from(self.state != State::RequestList);
        (done, self.count as usize + 1)
    }
}
