//! Documented bounds of every numeric setting (README "Limits"). Each is checked before any
//! file is read or any memory is allocated for it; a value outside (or NaN) is a usage error
//! (exit 2) naming the flag, its value and the bound.

use anyhow::anyhow;

use super::AppError;
use crate::error::Exit;

/// A closed range `lo..=hi` for a floating-point setting, with its unit for messages.
#[derive(Debug, Clone, Copy)]
pub struct Range {
    /// The flag it bounds, e.g. `--ceiling`.
    pub flag: &'static str,
    /// Smallest allowed value.
    pub lo: f64,
    /// Largest allowed value.
    pub hi: f64,
    /// Whether `lo` itself is allowed (false: strictly greater).
    pub lo_inclusive: bool,
    /// Unit or meaning, for the message.
    pub unit: &'static str,
}

impl Range {
    /// Check `v`: finite and within the range.
    pub fn check(&self, v: f64) -> Result<f64, AppError> {
        let above_lo = if self.lo_inclusive {
            v >= self.lo
        } else {
            v > self.lo
        };
        if v.is_finite() && above_lo && v <= self.hi {
            return Ok(v);
        }
        let op = if self.lo_inclusive { "<=" } else { "<" };
        Err(AppError::new(
            Exit::Usage,
            anyhow!(
                "{} {v}: must be a finite number with {} {op} value <= {} ({})",
                self.flag,
                self.lo,
                self.hi,
                self.unit
            ),
        ))
    }

    /// Check an optional value.
    pub fn check_opt(&self, v: Option<f64>) -> Result<Option<f64>, AppError> {
        v.map(|v| self.check(v)).transpose()
    }
}

/// A closed range `lo..=hi` for a count.
#[derive(Debug, Clone, Copy)]
pub struct Count {
    /// The flag it bounds.
    pub flag: &'static str,
    /// Smallest allowed value.
    pub lo: u64,
    /// Largest allowed value.
    pub hi: u64,
    /// Why the upper bound (memory or time), for the message.
    pub why: &'static str,
}

impl Count {
    /// Check `v`.
    pub fn check(&self, v: u64) -> Result<u64, AppError> {
        if (self.lo..=self.hi).contains(&v) {
            return Ok(v);
        }
        Err(AppError::new(
            Exit::Usage,
            anyhow!(
                "{} {v}: must be between {} and {} ({})",
                self.flag,
                self.lo,
                self.hi,
                self.why
            ),
        ))
    }
}

const fn range(flag: &'static str, lo: f64, hi: f64, unit: &'static str) -> Range {
    Range {
        flag,
        lo,
        hi,
        lo_inclusive: true,
        unit,
    }
}

const fn positive(flag: &'static str, hi: f64, unit: &'static str) -> Range {
    Range {
        flag,
        lo: 0.0,
        hi,
        lo_inclusive: false,
        unit,
    }
}

/// Flight altitude / ceiling AL: metres AMSL (below the Dead Sea shore to far above any UAV;
/// MAVLink carries it as f32 metres).
pub const CEILING: Range = range("--ceiling", -500.0, 20_000.0, "metres AMSL");
/// Clearance Sd above the terrain.
pub const CLEARANCE: Range = range("--clearance", 0.0, 5_000.0, "metres");
/// Camera radius Rc (larger radii made the planner stall: issue 14.6).
pub const RADIUS: Range = range("--radius", 0.0, 10_000.0, "metres");
/// `check --radius` (must cover something).
pub const CHECK_RADIUS: Range = positive("--radius", 10_000.0, "metres");
/// Length unit of f1 and f3.
pub const LENGTH_UNIT: Range = positive("--length-unit", 100_000.0, "metres");
/// Sharpest allowed turn theta_S.
pub const MAX_TURN: Range = range("--max-turn", 0.0, 180.0, "degrees");
/// Vibrational mutation amplitude beta.
pub const MUTATION_AMPLITUDE: Range = range("--mutation-amplitude", 0.0, 1_000.0, "a factor");
/// Initial-population noise.
pub const INIT_AMPLITUDE: Range = range("--init-amplitude", 0.0, 1_000.0, "a factor");
/// One utility weight a1..a5.
pub const WEIGHT: Range = range("--weights", 0.0, 1e12, "each weight");
/// Largest deviation of the legs from the spline.
pub const MAX_DEVIATION: Range = positive("--max-deviation", 10_000.0, "metres");
/// Terrain-following height.
pub const TERRAIN_FOLLOW: Range = range("--terrain-follow", 0.0, 20_000.0, "metres AGL");
/// Climb rate in terrain-following mode.
pub const CLIMB_RATE: Range = positive("--climb-rate", 100.0, "m/s");
/// Cruise speed.
pub const CRUISE_SPEED: Range = positive("--cruise-speed", 300.0, "m/s");
/// Hover speed.
pub const HOVER_SPEED: Range = positive("--hover-speed", 100.0, "m/s");
/// A plane's take-off pitch.
pub const TAKEOFF_PITCH: Range = Range {
    flag: "--takeoff-pitch",
    lo: 0.0,
    hi: 89.999,
    lo_inclusive: false,
    unit: "degrees, below 90",
};
/// `checkpoints random --min-separation`.
pub const MIN_SEPARATION: Range = range("--min-separation", 0.0, 100_000.0, "metres");
/// `checkpoints random --margin`.
pub const MARGIN: Range = range("--margin", 0.0, 100_000.0, "metres");

/// Population size p (1,000,000 took 14.6 GB: issue 14.6).
pub const POPULATION: Count = Count {
    flag: "--population",
    lo: 2,
    hi: 10_000,
    why: "memory grows with it; the paper uses 20",
};
/// Generations G.
pub const GENERATIONS: Count = Count {
    flag: "--generations",
    lo: 0,
    hi: 1_000_000,
    why: "time grows with it; the paper uses 1000",
};
/// Path points per utility evaluation (1e9 stalled: issue 14.6).
pub const SAMPLES: Count = Count {
    flag: "--samples",
    lo: 3,
    hi: 1_000_000,
    why: "memory and time per evaluation grow with it",
};
/// Vibrational mutation period.
pub const MUTATION_EVERY: Count = Count {
    flag: "--mutation-every",
    lo: 1,
    hi: 1_000_000,
    why: "a period in generations",
};
/// FCM clusters.
pub const CLUSTERS: Count = Count {
    flag: "--clusters",
    lo: 1,
    hi: 1_000,
    why: "time grows with it",
};
/// Ant System iterations.
pub const ACO_ITERATIONS: Count = Count {
    flag: "--aco-iterations",
    lo: 0,
    hi: 100_000,
    why: "time grows with it; default 200",
};
/// Early-stop stall length.
pub const STALL: Count = Count {
    flag: "--stall",
    lo: 0,
    hi: 1_000_000,
    why: "generations",
};
/// Pattern-search evaluations.
pub const LOCAL_SEARCH: Count = Count {
    flag: "--local-search",
    lo: 0,
    hi: 100_000_000,
    why: "time grows with it; default 2000",
};
/// `checkpoints random --count`.
pub const COUNT: Count = Count {
    flag: "--count",
    lo: 1,
    hi: 100_000,
    why: "the pairwise separation test grows with its square",
};
/// `experiment --runs`.
pub const RUNS: Count = Count {
    flag: "--runs",
    lo: 1,
    hi: 10_000,
    why: "time grows with it; the paper uses 30",
};
/// `experiment --generations`.
pub const EXPERIMENT_GENERATIONS: Count = Count {
    flag: "--generations",
    lo: 1,
    hi: 1_000_000,
    why: "time grows with it; the paper uses 1000",
};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_refuse_nan_infinities_and_out_of_range_with_exit_2() {
        for v in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1e308, -501.0] {
            let e = CEILING.check(v).unwrap_err();
            assert_eq!(e.exit, Exit::Usage, "{v}");
            assert!(format!("{:#}", e.error).contains("--ceiling"), "{v}");
        }
        assert!(CEILING.check(3700.0).is_ok());
        assert!(CHECK_RADIUS.check(0.0).is_err());
        assert!(RADIUS.check(0.0).is_ok());
        assert!(RADIUS.check(1e7).is_err());
        assert!(TAKEOFF_PITCH.check(90.0).is_err());
        let e = POPULATION.check(1_000_000).unwrap_err();
        assert!(format!("{:#}", e.error).contains("10000"));
        assert!(SAMPLES.check(1_000_000_000).is_err());
        assert!(POPULATION.check(20).is_ok());
    }
}
