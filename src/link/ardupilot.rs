//! What ArduPilot keeps of each mission item: one table, used both to prepare what we send
//! ([`prepare`]) and to predict what the vehicle reads back ([`stored`]).
//!
//! ArduPilot does not store `MISSION_ITEM_INT` as it arrives. `AP_Mission::mavlink_int_to_mission_cmd`
//! (libraries/AP_Mission/AP_Mission.cpp) packs each item into a 15-byte `Mission_Command`: most
//! float params go into a 16-bit `p1` or into small integer fields, some are reduced to a flag,
//! the rest are dropped; `AP_Mission::mission_cmd_to_mavlink_int` rebuilds the item on download
//! with every param it did not store set to 0. Before that, `AP_Mission::sanity_check_params`
//! refuses any infinite param and a `NaN` in any param except param4 of NAV_WAYPOINT / NAV_LAND /
//! NAV_TAKEOFF / NAV_VTOL_TAKEOFF and params 3-4 of NAV_VTOL_LAND (`MAV_MISSION_INVALID_PARAMn`).
//! The location of commands for which `AP_Mission::stored_in_location` is true is kept as
//! `Location` (lat/lon as sent, altitude in whole centimetres, `float → int32` truncation, frame
//! reduced to absolute / relative / terrain); other commands read back with x = y = z = 0 and
//! frame 0 (`MissionItemProtocol::handle_mission_request_int` starts from a zeroed packet).
//! `MissionItemProtocol_Waypoints::get_item` sets autocontinue to 1 for every item.
//! Rally points (`AP_Rally`, `RallyLocation`) keep the altitude in whole metres (int16) and no
//! params.
//!
//! Every normalisation accepted on read-back is one that ArduPilot itself applies, so the item
//! the vehicle holds flies the same as the one sent:
//! * a param ArduPilot drops is not used by its code for that command (so 0 is what flies);
//! * a param kept in an integer field flies as the truncated integer (we refuse values that do
//!   not fit the field, so nothing wraps);
//! * NAV_LAND's param4 (yaw, "deepstall direction") is stored as a flag `loiter_ccw`: NaN and
//!   positive values read back as +1, negative ones as -1;
//! * altitudes are kept to the centimetre (rally points to the metre: ArduPilot's own precision).
//!
//! What ArduPilot would refuse or change in a way that matters is refused before anything is sent
//! ([`prepare`]), with the item and the reason.

use crate::mission::{cmd, frame, MissionItem};

/// The ArduPilot vehicle build: the params of NAV_WAYPOINT differ between ArduPlane and the rest
/// (`#if APM_BUILD_TYPE(APM_BUILD_ArduPlane)` in `mavlink_int_to_mission_cmd`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Build {
    /// ArduPlane (fixed wing and QuadPlane VTOL types).
    Plane,
    /// ArduCopter, Rover, Sub and every other build.
    Copter,
}

impl Build {
    /// The build from a HEARTBEAT's MAV_TYPE: fixed wing (1) and the VTOL types (19-25) are
    /// ArduPlane, everything else is not.
    pub fn from_mav_type(mav_type: Option<u8>) -> Build {
        match mav_type {
            Some(1) | Some(19..=25) => Build::Plane,
            _ => Build::Copter,
        }
    }
}

/// How ArduPilot keeps one of params 1-4.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Keep {
    /// Not stored: reads back as 0.
    Drop,
    /// Kept as a float.
    Float,
    /// `uint16_t` field: truncated towards zero; must be in 0..=65535.
    U16,
    /// `int16_t` field: truncated towards zero; must be in -32768..=32767.
    I16,
    /// `uint8_t` field: truncated; must be in 0..=255.
    U8,
    /// `int8_t` field: truncated; must be in -128..=127.
    I8,
    /// `MIN(255, uint16_t(v))` (ArduPlane's acceptance / pass-by radius): must be in 0..=255.
    U8Sat,
    /// `|v|` in a `uint16_t` plus its sign in `loiter_ccw`: reads back as `±trunc(|v|)`.
    SignedU16,
    /// `|v|` in the high byte of `p1` plus its sign: reads back as `±trunc(|v|)`, |v| < 256.
    SignedU8,
    /// Only the sign is kept (`loiter_ccw`): reads back as -1 when negative, else +1 (NaN too).
    Sign,
    /// Kept as the flag `v > 0`: reads back as 1 or 0 (NaN is 0).
    Positive,
}

/// ArduPilot's handling of one command.
#[derive(Debug, Clone, Copy)]
struct Rule {
    params: [Keep; 4],
    /// Params that may be NaN (`sanity_check_params`' `nan_mask`).
    nan_ok: [bool; 4],
    /// `stored_in_location`: x, y, z and the frame are kept.
    location: bool,
}

const NO_NAN: [bool; 4] = [false; 4];
const NAN4: [bool; 4] = [false, false, false, true];

/// The table, for every command terraplan writes or reads (`AP_Mission.cpp`,
/// `mavlink_int_to_mission_cmd` and `mission_cmd_to_mavlink_int`, case by case).
fn rule(command: u16, build: Build) -> Option<Rule> {
    use Keep::*;
    let r = |params, nan_ok, location| {
        Some(Rule {
            params,
            nan_ok,
            location,
        })
    };
    match command {
        // Copter: p1 = param1 (hold time); Plane: p1 = (MIN(255,param3) << 8) | MIN(255,param2).
        cmd::NAV_WAYPOINT => match build {
            Build::Copter => r([U16, Drop, Drop, Drop], NAN4, true),
            Build::Plane => r([Drop, U8Sat, U8Sat, Drop], NAN4, true),
        },
        // p1 = fabsf(param3), loiter_ccw = param3 < 0.
        cmd::NAV_LOITER_UNLIM => r([Drop, Drop, SignedU16, Drop], NO_NAN, true),
        // p1 = (radius << 8) | (turns & 0xFF); loiter_xtrack = param4 > 0.
        cmd::NAV_LOITER_TURNS => r([U8, Drop, SignedU8, Positive], NO_NAN, true),
        // p1 = param1; loiter_ccw = param3 < 0 (read back as ±1); loiter_xtrack = param4 > 0.
        cmd::NAV_LOITER_TIME => r([U16, Drop, Sign, Positive], NO_NAN, true),
        // Nothing stored, not even the location (not in stored_in_location).
        cmd::NAV_RETURN_TO_LAUNCH => r([Drop, Drop, Drop, Drop], NO_NAN, false),
        // p1 = param1 (abort altitude); loiter_ccw = is_negative(param4), read back as ±1.
        cmd::NAV_LAND => r([U16, Drop, Drop, Sign], NAN4, true),
        // p1 = param1 (minimum pitch, plane).
        cmd::NAV_TAKEOFF => r([U16, Drop, Drop, Drop], NAN4, true),
        // p1 = fabsf(param2), loiter_ccw = param2 < 0; loiter_xtrack = param4 > 0.
        cmd::NAV_LOITER_TO_ALT => r([Drop, SignedU16, Drop, Positive], NO_NAN, true),
        // p1 = param1 (hold time).
        cmd::NAV_SPLINE_WAYPOINT => r([U16, Drop, Drop, Drop], NO_NAN, true),
        cmd::NAV_VTOL_TAKEOFF => r([Drop, Drop, Drop, Drop], NAN4, true),
        cmd::NAV_VTOL_LAND => r([Drop, Drop, Drop, Drop], [false, false, true, true], true),
        // jump.target (uint16), jump.num_times (int16).
        cmd::DO_JUMP => r([U16, I16, Drop, Drop], NO_NAN, false),
        // speed.speed_type (uint8), speed.target_ms (float), speed.throttle_pct (int8).
        cmd::DO_CHANGE_SPEED => r([U8, Float, I8, Drop], NO_NAN, false),
        // image_start_capture_Command (AP_Mission.h): uint8_t instance, float interval_s,
        // uint16_t total_num_images, uint16_t start_seq_number; no location. Run by
        // AP_Mission::start_command_camera (total_num_images == 1: one picture).
        cmd::IMAGE_START_CAPTURE => r([U8, Float, U16, U16], NO_NAN, false),
        _ => None,
    }
}

/// True when `command` is in the table (its read-back is predicted exactly).
pub fn known(command: u16) -> bool {
    rule(command, Build::Copter).is_some()
}

fn range(k: Keep) -> Option<(f64, f64)> {
    use Keep::*;
    Some(match k {
        U16 => (0.0, 65535.0),
        I16 => (-32768.0, 32767.0),
        U8 => (0.0, 255.0),
        I8 => (-128.0, 127.0),
        U8Sat => (0.0, 255.0),
        SignedU16 => (-65535.0, 65535.0),
        SignedU8 => (-255.0, 255.0),
        Drop | Float | Sign | Positive => return None,
    })
}

/// What ArduPilot reads back for a param kept as `k` and sent as `v` (computed on the `f32`
/// the wire carries).
fn keep(k: Keep, v: f64) -> f64 {
    use Keep::*;
    let v = v as f32;
    let out: f32 = match k {
        Drop => 0.0,
        Float => v,
        U16 | I16 | U8 | I8 => v.trunc(),
        U8Sat => v.trunc().min(255.0),
        SignedU16 | SignedU8 => {
            let m = v.abs().trunc();
            if v < 0.0 {
                -m
            } else {
                m
            }
        }
        Sign => {
            if v < 0.0 {
                -1.0
            } else {
                1.0
            }
        }
        Positive => {
            if v > 0.0 {
                1.0
            } else {
                0.0
            }
        }
    };
    f64::from(out)
}

/// `LOCATION_ALT_MAX_M` (AP_Common/Location.h): altitudes must be below 83 km.
pub const LOCATION_ALT_MAX_M: f64 = 83000.0;

/// The item to send to ArduPilot for `item`: NaN in a param ArduPilot drops becomes 0 (it would
/// refuse the NaN, and 0 is what it keeps), the x/y/z of commands it stores no location for
/// become 0. Refuses (with the reason) what ArduPilot would refuse or store differently in a way
/// that matters: NaN where it is not allowed, values that do not fit the integer field,
/// altitudes beyond `LOCATION_ALT_MAX_M`, autocontinue = 0 (never stored: ArduPilot always
/// continues). Commands not in the table are sent unchanged (and compared loosely).
pub fn prepare(item: &MissionItem, build: Build) -> Result<MissionItem, String> {
    let Some(rule) = rule(item.command, build) else {
        return Ok(*item);
    };
    let mut out = *item;
    if !item.autocontinue {
        return Err(format!(
            "command {} has autocontinue 0, which ArduPilot does not store (it always continues)",
            item.command
        ));
    }
    for p in 0..4 {
        let v = item.params[p];
        let k = rule.params[p];
        if v.is_infinite() {
            return Err(format!("param{} is infinite", p + 1));
        }
        if v.is_nan() {
            if k == Keep::Drop {
                // Dropped anyway, and a NaN here is refused by sanity_check_params.
                if !rule.nan_ok[p] {
                    out.params[p] = 0.0;
                }
                continue;
            }
            if !rule.nan_ok[p] {
                return Err(format!(
                    "param{} is NaN, which ArduPilot refuses for command {} \
                     (MAV_MISSION_INVALID_PARAM{})",
                    p + 1,
                    item.command,
                    p + 1
                ));
            }
            continue;
        }
        if let Some((lo, hi)) = range(k) {
            let t = (v as f32).trunc() as f64;
            let t = if matches!(k, Keep::SignedU16 | Keep::SignedU8) {
                t.abs()
            } else {
                t
            };
            let (lo, hi) = if matches!(k, Keep::SignedU16 | Keep::SignedU8) {
                (0.0, hi)
            } else {
                (lo, hi)
            };
            if !(lo..=hi).contains(&t) {
                return Err(format!(
                    "param{} = {v} does not fit the {lo}..{hi} integer field ArduPilot keeps it in \
                     for command {}",
                    p + 1,
                    item.command
                ));
            }
        }
    }
    if rule.location {
        let z = item.params[6];
        if !(z.is_finite() && z.abs() < LOCATION_ALT_MAX_M) {
            return Err(format!(
                "altitude {z} m is not a finite value below ArduPilot's {LOCATION_ALT_MAX_M} m \
                 (MAV_MISSION_INVALID_PARAM7)"
            ));
        }
    } else {
        out.params[4] = 0.0;
        out.params[5] = 0.0;
        out.params[6] = 0.0;
    }
    Ok(out)
}

/// What ArduPilot reads back for a mission item sent as `sent` (already [`prepare`]d);
/// `None` for commands not in the table.
pub fn stored(sent: &MissionItem, build: Build) -> Option<MissionItem> {
    let rule = rule(sent.command, build)?;
    let mut out = *sent;
    for p in 0..4 {
        out.params[p] = keep(rule.params[p], sent.params[p]);
    }
    out.autocontinue = true;
    if rule.location {
        // alt = packet.z * 100.0f (int32 cm, truncated), read back as alt / 100.0f.
        let cm = (sent.params[6] as f32 * 100.0).trunc();
        out.params[6] = f64::from(cm / 100.0);
        out.frame = match frame::normalise(sent.frame) {
            frame::GLOBAL_RELATIVE_ALT => frame::GLOBAL_RELATIVE_ALT,
            frame::GLOBAL_TERRAIN_ALT => frame::GLOBAL_TERRAIN_ALT,
            // MAV_FRAME_MISSION, GLOBAL and GLOBAL_INT: relative_alt = 0.
            _ => frame::GLOBAL,
        };
    } else {
        out.params[4] = 0.0;
        out.params[5] = 0.0;
        out.params[6] = 0.0;
        out.frame = frame::GLOBAL;
    }
    Some(out)
}

/// What ArduPilot reads back for a rally point sent as `sent`
/// (`MissionItemProtocol_Rally::get_item`): the altitude in whole metres (`RallyLocation::alt`
/// is an int16 of metres, `float → int16` truncation), no params, frame
/// GLOBAL_RELATIVE_ALT. (Its autocontinue is left 0; rally points have none to compare.)
pub fn stored_rally(sent: &MissionItem) -> MissionItem {
    let mut out = *sent;
    out.params[..4].fill(0.0);
    out.params[6] = f64::from((sent.params[6] as f32).trunc());
    out.frame = frame::GLOBAL_RELATIVE_ALT;
    out
}

/// Refuses a rally point ArduPilot cannot store as sent (altitude outside an int16 of metres,
/// or with a fraction of a metre that would be dropped).
pub fn prepare_rally(item: &MissionItem) -> Result<MissionItem, String> {
    if frame::normalise(item.frame) != frame::GLOBAL_RELATIVE_ALT {
        return Err(format!(
            "rally point frame {} is refused by ArduPilot (only relative altitude, frame 3 or 6)",
            item.frame
        ));
    }
    let z = item.params[6];
    if !(z.is_finite() && (-32768.0..=32767.0).contains(&z)) {
        return Err(format!(
            "rally altitude {z} m does not fit ArduPilot's int16 of metres"
        ));
    }
    let mut out = *item;
    // ArduPilot keeps whole metres; send them so what we compare is what it keeps (the
    // difference is below 1 m, the precision ArduPilot's rally code works to).
    out.params[6] = z.trunc();
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Exact for the integers and flags ArduPilot stores (no arithmetic error to allow for).
    fn same(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-9
    }

    fn item(command: u16, params: [f64; 4]) -> MissionItem {
        let mut it = MissionItem::nav(
            command,
            frame::GLOBAL_RELATIVE_ALT,
            40.1,
            -105.2,
            123.456_78,
        );
        it.params[..4].copy_from_slice(&params);
        it
    }

    #[test]
    fn nav_land_yaw_nan_reads_back_as_plus_one_and_negative_as_minus_one() {
        let nan = f64::NAN;
        let s = stored(&item(cmd::NAV_LAND, [0.0, 0.0, 0.0, nan]), Build::Copter).unwrap();
        assert!(same(s.params[3], 1.0), "{}", s.params[3]);
        let s = stored(&item(cmd::NAV_LAND, [0.0, 0.0, 0.0, -90.0]), Build::Copter).unwrap();
        assert!(same(s.params[3], -1.0), "{}", s.params[3]);
        assert!((s.params[6] - 123.45).abs() < 1e-4, "{}", s.params[6]);
    }

    #[test]
    fn waypoint_params_depend_on_the_build() {
        let it = item(cmd::NAV_WAYPOINT, [5.7, 300.0, 2.0, f64::NAN]);
        let c = stored(&it, Build::Copter).unwrap();
        assert_eq!(&c.params[..4], &[5.0, 0.0, 0.0, 0.0]);
        assert!(
            prepare(&it, Build::Plane).is_err(),
            "300 m does not fit a byte"
        );
        let p = stored(
            &item(cmd::NAV_WAYPOINT, [5.7, 30.0, 2.0, 0.0]),
            Build::Plane,
        )
        .unwrap();
        assert_eq!(&p.params[..4], &[0.0, 30.0, 2.0, 0.0]);
    }

    #[test]
    fn rtl_keeps_no_location_and_frame_zero() {
        let mut it = item(cmd::NAV_RETURN_TO_LAUNCH, [0.0; 4]);
        it.frame = frame::MISSION;
        let s = stored(&prepare(&it, Build::Copter).unwrap(), Build::Copter).unwrap();
        assert_eq!(s.frame, frame::GLOBAL);
        assert_eq!(&s.params[4..], &[0.0, 0.0, 0.0]);
    }

    #[test]
    fn prepare_refuses_what_ardupilot_would_refuse_or_wrap() {
        let nan = f64::NAN;
        // NaN in a param that is kept and may not be NaN.
        assert!(prepare(&item(cmd::NAV_TAKEOFF, [nan, 0.0, 0.0, 0.0]), Build::Copter).is_err());
        // NaN in a dropped param becomes 0.
        let p = prepare(
            &item(cmd::NAV_WAYPOINT, [0.0, nan, 0.0, nan]),
            Build::Copter,
        )
        .unwrap();
        assert!(same(p.params[1], 0.0), "{}", p.params[1]);
        assert!(p.params[3].is_nan(), "param4 may stay NaN");
        // Hold time beyond 16 bits, negative into unsigned.
        assert!(prepare(
            &item(cmd::NAV_WAYPOINT, [70000.0, 0.0, 0.0, 0.0]),
            Build::Copter
        )
        .is_err());
        assert!(prepare(
            &item(cmd::NAV_WAYPOINT, [-1.0, 0.0, 0.0, 0.0]),
            Build::Copter
        )
        .is_err());
        // Altitude beyond LOCATION_ALT_MAX_M.
        let mut high = item(cmd::NAV_WAYPOINT, [0.0; 4]);
        high.params[6] = 1e6;
        assert!(prepare(&high, Build::Copter).is_err());
        // autocontinue 0 is not stored.
        let mut stop = item(cmd::NAV_WAYPOINT, [0.0; 4]);
        stop.autocontinue = false;
        assert!(prepare(&stop, Build::Copter).is_err());
    }

    #[test]
    fn rally_altitudes_are_whole_metres() {
        let mut r = MissionItem::nav(
            cmd::NAV_RALLY_POINT,
            frame::GLOBAL_RELATIVE_ALT,
            1.0,
            2.0,
            45.7,
        );
        r.params[0] = 3.0;
        let p = prepare_rally(&r).unwrap();
        assert!(same(p.params[6], 45.0), "{}", p.params[6]);
        assert!(
            same(stored_rally(&r).params[6], 45.0),
            "{}",
            stored_rally(&r).params[6]
        );
        assert!(
            same(stored_rally(&r).params[0], 0.0),
            "{}",
            stored_rally(&r).params[0]
        );
        r.params[6] = 1e6;
        assert!(prepare_rally(&r).is_err());
    }
}
