//! Compare the mission we sent with the one read back from the vehicle.
//!
//! Tolerances (issue 5): latitude/longitude 1e-7° (the wire resolution), altitude 1 cm;
//! commands, frames (normalised the way vehicles do: 5→0, 6→3, 11→10) and autocontinue exactly;
//! params 1-4 to `f32` precision. On ArduPilot the item compared is what ArduPilot keeps of the
//! one sent ([`super::ardupilot`]: dropped params 0, integer fields truncated, NAV_LAND's yaw
//! ±1, centimetre altitudes, whole-metre rally altitudes); only commands outside that table are
//! compared loosely (params within 0.5, `NaN` equal to 0). ArduPilot's seq 0 (home) is never
//! compared: the callers pass lists without it.

use super::ardupilot::{self, Build};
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

/// Every difference between `sent` and `got` (both without ArduPilot's home), for a copter
/// build on ArduPilot (see [`compare_for`]).
pub fn compare(
    kind: MissionKind,
    firmware: Firmware,
    sent: &[MissionItem],
    got: &[MissionItem],
) -> Vec<Difference> {
    compare_for(kind, firmware, Build::Copter, sent, got)
}

/// Every difference between `sent` and `got` (both without ArduPilot's home).
///
/// On ArduPilot each sent item is first replaced by what ArduPilot keeps of it
/// ([`super::ardupilot::stored`], [`super::ardupilot::stored_rally`]), which is then compared
/// exactly (f32 precision); only commands outside that table keep the loose comparison (params
/// within 0.5, NaN equal to 0).
pub fn compare_for(
    kind: MissionKind,
    firmware: Firmware,
    build: Build,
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
        // What the vehicle should hold: on ArduPilot, what it keeps of the item.
        let expected = if !ardupilot {
            Some(*s)
        } else if kind == MissionKind::Rally {
            Some(ardupilot::stored_rally(s))
        } else if kind == MissionKind::Mission {
            ardupilot::stored(s, build)
        } else {
            None
        };
        let exact = expected.is_some();
        let e = expected.unwrap_or(*s);
        let loose = ardupilot && !exact;
        if e.command != g.command {
            diff(format!("command {} became {}", s.command, g.command));
            continue;
        }
        if frame::normalise(e.frame) != frame::normalise(g.frame) {
            diff(format!("frame {} became {}", s.frame, g.frame));
        }
        if kind != MissionKind::Rally && e.autocontinue != g.autocontinue {
            diff(format!(
                "autocontinue {} became {}",
                s.autocontinue, g.autocontinue
            ));
        }
        for p in 0..4 {
            let (a, b) = (e.params[p], g.params[p]);
            let tol = if loose {
                0.5
            } else {
                f64::from(f32::EPSILON) * a.abs().max(1.0)
            };
            if !close(a, b, tol, loose) {
                diff(format!("param{} {} became {b}", p + 1, s.params[p]));
            }
        }
        let xy_tol = if is_global(e.frame) {
            DEG_TOL
        } else if is_local(e.frame) {
            1e-4 + 1e-9
        } else {
            0.5
        };
        for (p, name) in [(4, "latitude/param5"), (5, "longitude/param6")] {
            let (a, b) = (e.params[p], g.params[p]);
            if !close(a, b, xy_tol, loose) {
                diff(format!("{name} {} became {b}", s.params[p]));
            }
        }
        let (a, b) = (e.params[6], g.params[6]);
        let z_tol = ALT_TOL.max(f64::from(f32::EPSILON) * a.abs());
        if !close(a, b, z_tol, loose) {
            diff(format!("altitude/param7 {} became {b}", s.params[6]));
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

#[cfg(test)]
mod ardupilot_tests {
    use super::*;
    use crate::mission::cmd;

    /// Issue 18.1: NAV_LAND's NaN yaw is held as +1 by ArduPilot; that verifies, a -1 does not,
    /// and a hold time changed beyond ArduPilot's truncation is still caught.
    #[test]
    fn ardupilot_read_back_is_compared_with_what_ardupilot_keeps() {
        let mut land =
            MissionItem::nav(cmd::NAV_LAND, frame::GLOBAL_RELATIVE_ALT, 40.3, -105.6, 0.0);
        land.params[3] = f64::NAN;
        let mut held = land;
        held.params[3] = 1.0;
        let ap = Firmware::ArduPilot;
        assert!(compare_for(MissionKind::Mission, ap, Build::Copter, &[land], &[held]).is_empty());
        held.params[3] = -1.0;
        assert_eq!(
            compare_for(MissionKind::Mission, ap, Build::Copter, &[land], &[held]).len(),
            1
        );
        // On PX4 the NaN must come back as NaN.
        held.params[3] = 1.0;
        assert!(!compare(MissionKind::Mission, Firmware::Px4, &[land], &[held]).is_empty());

        let mut wp = MissionItem::nav(
            cmd::NAV_WAYPOINT,
            frame::GLOBAL_RELATIVE_ALT,
            40.3,
            -105.6,
            50.0,
        );
        wp.params[0] = 3.7;
        let mut got = wp;
        got.params[0] = 3.0;
        assert!(compare_for(MissionKind::Mission, ap, Build::Copter, &[wp], &[got]).is_empty());
        got.params[0] = 4.0;
        assert!(!compare_for(MissionKind::Mission, ap, Build::Copter, &[wp], &[got]).is_empty());
        // ArduPlane keeps the acceptance radius instead, and drops the hold.
        wp.params[1] = 12.0;
        let mut plane = wp;
        plane.params[0] = 0.0;
        assert!(compare_for(MissionKind::Mission, ap, Build::Plane, &[wp], &[plane]).is_empty());
        assert!(!compare_for(MissionKind::Mission, ap, Build::Copter, &[wp], &[plane]).is_empty());
    }
}
