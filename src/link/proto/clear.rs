//! Clear one mission list: `MISSION_CLEAR_ALL` → `MISSION_ACK`, re-sent on each
//! [`Config::timeout`] at most [`Config::retries`] times.

use mavlink::dialects::ardupilotmega::{MavMessage, MISSION_CLEAR_ALL_DATA};

use super::{Address, Config, MissionKind, Step, Time, Transfer, TransferError};

/// The clear state machine for one mission list.
#[derive(Debug)]
pub struct Clear {
    target: Address,
    kind: MissionKind,
    config: Config,
    retries: u32,
    deadline: Option<Time>,
    outbox: Vec<MavMessage>,
    result: Option<Result<(), TransferError>>,
    done: bool,
}

impl Clear {
    /// Start clearing the `kind` list on `target` at `now`.
    pub fn new(now: Time, target: Address, kind: MissionKind, config: Config) -> Clear {
        let mut c = Clear {
            target,
            kind,
            config,
            retries: 0,
            deadline: None,
            outbox: Vec::new(),
            result: None,
            done: false,
        };
        c.send(now);
        c
    }

    fn send(&mut self, now: Time) {
        self.outbox
            .push(MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA {
                target_system: self.target.system,
                target_component: self.target.component,
                mission_type: self.kind.mav(),
            }));
        self.deadline = Some(now + self.config.timeout);
    }

    fn finish(&mut self, r: Result<(), TransferError>) {
        self.done = true;
        self.deadline = None;
        self.result = Some(r);
    }
}

impl Transfer for Clear {
    type Output = ();

    fn handle_message(&mut self, _now: Time, from: Address, msg: &MavMessage) {
        if self.done || from != self.target {
            return;
        }
        if let MavMessage::MISSION_ACK(a) = msg {
            if a.mission_type == self.kind.mav() {
                match TransferError::from_result(a.mavtype) {
                    None => self.finish(Ok(())),
                    Some(e) => self.finish(Err(e)),
                }
            }
        }
    }

    fn handle_timeout(&mut self, now: Time) {
        match self.deadline {
            Some(d) if now >= d && !self.done => {}
            _ => return,
        }
        if self.retries >= self.config.retries {
            self.finish(Err(TransferError::Timeout {
                step: Step::Clear,
                retries: self.retries,
            }));
            return;
        }
        self.retries += 1;
        self.send(now);
    }

    fn poll_transmit(&mut self) -> Option<MavMessage> {
        if self.outbox.is_empty() {
            None
        } else {
            Some(self.outbox.remove(0))
        }
    }

    fn poll_timeout(&self) -> Option<Time> {
        self.deadline
    }

    fn poll_result(&mut self) -> Option<Result<(), TransferError>> {
        self.result.take()
    }

    fn progress(&self) -> (usize, usize) {
        (usize::from(self.done), 1)
    }
}
