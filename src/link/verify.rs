//! Compare the mission we sent with the one read back from the vehicle.
//!
//! Tolerances (issue 5): latitude/longitude 1e-7° (the wire resolution), altitude 1 cm;
//! commands, frames (normalised the way vehicles do: 5→0, 6→3, 11→10) and autocontinue exactly;
//! params 1-4 to `f32` precision. ArduPilot stores some params in integer fields and reports an
//! unset (`NaN`) param as 0, so on ArduPilot params 1-4 may differ by up to 0.5 and `NaN` matches
//! 0. ArduPilot's seq 0 (home) is never compared: the callers pass lists without it.

use super::proto::wire::{is_global, is_local};
use super::proto::MissionKind;
use crate::mission::{frame, Firmware, MissionItem};

/// One difference between what was sent and what the vehicle holds.
#[derive(Debug, Clone, PartialEq)]
pub struct Difference {
    /// Which list.
    pub kind: MissionKind,
    /// Item index in terraplan's list (home excluded); `None` for the item count.
    pub index: Option<usize>,
    /// What differs, with both values.
    pub what: String,
}

impl std::fmt::Display for Difference {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.index {
            Some(i) => write!(f, "{} item {}: {}", self.kind.name(), i + 1, self.what),
            None => write!(f, "{}: {}", self.kind.name(), self.what),
        }
    }
}

/// Latitude/longitude tolerance, degrees.
pub const DEG_TOL: f64 = 1e-7 + 1e-12;
/// Altitude tolerance, metres.
pub const ALT_TOL: f64 = 0.01;

fn close(a: f64, b: f64, tol: f64, nan_is_zero: bool) -> bool {
    let norm = |v: f64| if nan_is_zero && v.is_nan() { 0.0 } else { v };
    let (a, b) = (norm(a), norm(b));
    if a.is_nan() || b.is_nan() {
        return a.is_nan() && b.is_nan();
    }
    (a - b).abs() <= tol
}

/// Every difference between `sent` and `got` (both without ArduPilot's home).
pub fn compare(
    kind: MissionKind,
    firmware: Firmware,
    sent: &[MissionItem],
    got: &[MissionItem],
) -> Vec<Difference> {
    let mut out = Vec::new();
    if sent.len() != got.len() {
        out.push(Difference {
            kind,
            index: None,
            what: format!("sent {} items, vehicle holds {}", sent.len(), got.len()),
        });
    }
    let ardupilot = firmware == Firmware::ArduPilot;
    for (i, (s, g)) in sent.iter().zip(got).enumerate() {
        let mut diff = |what: String| {
            out.push(Difference {
                kind,
                index: Some(i),
                what,
            })
        };
        if s.command != g.command {
            diff(format!("command {} became {}", s.command, g.command));
            continue;
        }
        if frame::normalise(s.frame) != frame::normalise(g.frame) {
            diff(format!("frame {} became {}", s.frame, g.frame));
        }
        if s.autocontinue != g.autocontinue {
            diff(format!(
                "autocontinue {} became {}",
                s.autocontinue, g.autocontinue
            ));
        }
        for p in 0..4 {
            let (a, b) = (s.params[p], g.params[p]);
            let tol = if ardupilot {
                0.5
            } else {
                f64::from(f32::EPSILON) * a.abs().max(1.0)
            };
            if !close(a, b, tol, ardupilot) {
                diff(format!("param{} {a} became {b}", p + 1));
            }
        }
        let xy_tol = if is_global(s.frame) {
            DEG_TOL
        } else if is_local(s.frame) {
            1e-4 + 1e-9
        } else {
            0.5
        };
        for (p, name) in [(4, "latitude/param5"), (5, "longitude/param6")] {
            let (a, b) = (s.params[p], g.params[p]);
            if !close(a, b, xy_tol, ardupilot) {
                diff(format!("{name} {a} became {b}"));
            }
        }
        let (a, b) = (s.params[6], g.params[6]);
        let z_tol = ALT_TOL.max(f64::from(f32::EPSILON) * a.abs());
        if !close(a, b, z_tol, ardupilot) {
            diff(format!("altitude/param7 {a} became {b}"));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::cmd;

    fn wp(lat: f64, lon: f64, alt: f64) -> MissionItem {
        MissionItem::nav(cmd::NAV_WAYPOINT, frame::GLOBAL_RELATIVE_ALT, lat, lon, alt)
    }

    #[test]
    fn equal_within_tolerances_and_normalised_frames() {
        let a = [wp(47.1234567, 8.7654321, 100.0)];
        let mut b = a;
        b[0].frame = frame::GLOBAL_RELATIVE_ALT_INT;
        b[0].params[4] += 0.9e-7;
        b[0].params[6] += 0.009;
        assert!(compare(MissionKind::Mission, Firmware::Px4, &a, &b).is_empty());
    }

    #[test]
    fn reports_position_altitude_command_and_count_differences() {
        let a = [wp(47.0, 8.0, 100.0), wp(47.1, 8.1, 100.0)];
        let mut b = a;
        b[0].params[5] += 2e-7;
        b[0].params[6] += 0.02;
        b[1].command = cmd::NAV_LAND;
        let d = compare(MissionKind::Mission, Firmware::Generic, &a, &b);
        assert_eq!(d.len(), 3, "{d:?}");
        let d = compare(MissionKind::Mission, Firmware::Generic, &a, &b[..1]);
        assert!(d.iter().any(|d| d.index.is_none()));
    }

    #[test]
    fn nan_matches_nan_and_on_ardupilot_zero() {
        let mut a = [wp(47.0, 8.0, 100.0)];
        a[0].params[3] = f64::NAN;
        let mut b = a;
        assert!(compare(MissionKind::Mission, Firmware::Px4, &a, &b).is_empty());
        b[0].params[3] = 0.0;
        assert!(!compare(MissionKind::Mission, Firmware::Px4, &a, &b).is_empty());
        assert!(compare(MissionKind::Mission, Firmware::ArduPilot, &a, &b).is_empty());
    }
}
