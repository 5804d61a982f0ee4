//! The application layer: one function per command, called with a validated configuration and
//! returning an outcome or an [`AppError`]. Nothing here knows clap; the CLI (`crate::cli`)
//! builds the configurations (its `construct_config` functions are the only place that turns
//! flags into them), and tests, benchmarks or a future GUI or server call these directly.
//!
//! * [`plan`]: DEM + checkpoints -> plan -> the whole output set of `plan --out`, staged and
//!   published at once ([`crate::output::OutputSet`]).
//! * [`flight`]: a planned route -> a built, checked mission, staged with its pictures and
//!   read back before anything is published.
//! * [`homes`]: several launch points (`--home` repeated): the assignment, the bound.
//! * [`check`], [`convert`], [`upload`]: the other commands.
//! * [`limits`]: the documented bounds of every numeric setting, checked before anything is
//!   allocated.

pub mod check;
pub mod convert;
pub mod flight;
pub mod homes;
pub mod limits;
pub mod plan;
pub mod sortie;
pub mod sortie_bound;
pub mod sortie_partition;
pub mod sortie_search;
pub mod upload;

/// Why a command failed: the error chain to print and the documented exit code.
///
/// The same type as the CLI's [`crate::error::Failure`], so that the exit-code mapping lives in
/// one place (`crate::error`).
pub type AppError = crate::error::Failure;
