//! Exit codes and the command-level failure type.
//!
//! Library modules return their own typed errors (`dem::DemError`, `mission::MissionFileError`,
//! `plan::PlanError`, `link::LinkError`, ...). The command layer wraps them in a [`Failure`]
//! carrying the [`Exit`] code that the README documents, so scripts can tell a bad file from a
//! vehicle that said no.

use std::fmt;

/// Process exit codes (documented in the README; keep them stable).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Exit {
    /// Success.
    Ok = 0,
    /// The command ran but found problems (`check`: unsafe leg or uncovered checkpoint).
    Findings = 1,
    /// Bad command line (clap also exits 2 on its own usage errors).
    Usage = 2,
    /// An input file is missing, unreadable, malformed or semantically invalid.
    BadInput = 3,
    /// The planning problem cannot be solved safely (e.g. no safe discretisation at the ceiling).
    Infeasible = 4,
    /// Writing an output file failed.
    Output = 5,
    /// The vehicle rejected the operation (with which MAV_MISSION_RESULT is in the message).
    VehicleRejected = 6,
    /// The vehicle did not answer in time (no heartbeat, retries exhausted).
    Timeout = 7,
    /// The upload finished but the mission read back differs from the one sent.
    VerifyFailed = 8,
    /// A bug: an invariant was broken. Please report it.
    Internal = 70,
}

impl From<Exit> for std::process::ExitCode {
    fn from(e: Exit) -> Self {
        std::process::ExitCode::from(e as u8)
    }
}

/// A failed command: the error chain to print and the exit code to return.
pub struct Failure {
    /// Which exit code the process returns.
    pub exit: Exit,
    /// The error with its context chain; printed with `{:#}`.
    pub error: anyhow::Error,
}

impl Failure {
    /// Wrap an error with an exit code.
    pub fn new(exit: Exit, error: impl Into<anyhow::Error>) -> Self {
        Failure {
            exit,
            error: error.into(),
        }
    }

    /// True when the root cause is a closed stdout (`terraplan ... | head`), which is not an error.
    pub fn is_broken_pipe(&self) -> bool {
        self.error.chain().any(|c| {
            c.downcast_ref::<std::io::Error>()
                .or_else(|| {
                    c.downcast_ref::<crate::output::OutputError>()
                        .map(|e| &e.source)
                })
                .is_some_and(|e| e.kind() == std::io::ErrorKind::BrokenPipe)
        })
    }
}

impl fmt::Debug for Failure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:?}: {:#}", self.exit, self.error)
    }
}

/// Result of a command.
pub type CmdResult = Result<Exit, Failure>;

/// Attach an exit code to any error: `reader.open(p).exit(Exit::BadInput)?`.
pub trait WithExit<T> {
    /// Convert the error into a [`Failure`] with this exit code.
    fn exit(self, exit: Exit) -> Result<T, Failure>;
}

impl<T, E: Into<anyhow::Error>> WithExit<T> for Result<T, E> {
    fn exit(self, exit: Exit) -> Result<T, Failure> {
        self.map_err(|e| Failure::new(exit, e))
    }
}
