//! Value checks: what a mission may hold to be written to a file or sent to a vehicle (issue 14).
//!
//! [`Mission::validate_sendable`] is the one check to run before anything goes to a vehicle:
//! every value finite and within what MAVLink's `MISSION_ITEM_INT` carries (latitude/longitude
//! as degrees x 1e7 in an `i32`, |lat| <= 90, |lon| <= 180; params 1-4 and the altitude as
//! `f32`) and physically sensible (altitudes within [`MIN_ALT_M`]..=[`MAX_ALT_M`]). `NaN` is
//! allowed only where MAVLink defines it as "unset": params 1-4, and params 5-7 of commands that
//! are not a position (the wire carries a `NaN` `x`/`y` as `INT32_MAX`, MAVLink's "unset").
//!
//! The readers ([`super::wpl`], [`super::qgc_plan`]) and writers ([`super::io`]) run the same
//! per-item check ([`check_item`]), so a file terraplan accepts or writes holds no value the
//! link would refuse, with one documented exception: a `.plan` item whose altitude is `null`
//! (QGroundControl's "calculated above terrain" mode before QGC computed it) is read and written
//! ([`AltitudePolicy::UnsetAllowed`]); `check` refuses to judge it and `validate_sendable`
//! refuses to send it.

use std::fmt;

use super::{cmd, frame, GeoPoint, Mission, MissionItem};

/// Lowest altitude terraplan accepts, metres (in the item's frame; the Dead Sea shore is -430 m).
pub const MIN_ALT_M: f64 = -500.0;
/// Highest altitude terraplan accepts, metres (in the item's frame; far above any UAV).
pub const MAX_ALT_M: f64 = 100_000.0;
/// Most items one list can hold on a vehicle (`MISSION_COUNT.count` is a `u16`, and ArduPilot
/// keeps home at seq 0 of the mission list).
pub const MAX_ITEMS: usize = 65_534;

/// Which value of an item or of the home position.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Field {
    /// param1..param4 (1-based).
    Param(u8),
    /// param5 of a positional command.
    Latitude,
    /// param6 of a positional command.
    Longitude,
    /// param7 of a positional command.
    Altitude,
    /// param5..param7 of a command that is not a position (5, 6 or 7).
    Other(u8),
}

impl Field {
    /// The param index (0-based) the field is stored in.
    pub fn index(self) -> usize {
        match self {
            Field::Param(k) | Field::Other(k) => usize::from(k) - 1,
            Field::Latitude => 4,
            Field::Longitude => 5,
            Field::Altitude => 6,
        }
    }
}

impl fmt::Display for Field {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Field::Param(k) | Field::Other(k) => write!(f, "param{k}"),
            Field::Latitude => f.write_str("latitude (param5)"),
            Field::Longitude => f.write_str("longitude (param6)"),
            Field::Altitude => f.write_str("altitude (param7)"),
        }
    }
}

/// What is wrong with one value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ValueError {
    /// The value is unset (`NaN`, `nan` in `.waypoints`, `null` in `.plan`) where the command needs it.
    #[error("{field} is not set (NaN/null), but {command} needs it")]
    Unset {
        /// Which value.
        field: Field,
        /// The command's name.
        command: String,
    },
    /// The value is infinite.
    #[error("{field} is {value}, not a finite number")]
    Infinite {
        /// Which value.
        field: Field,
        /// `inf` or `-inf`.
        value: f64,
    },
    /// The value is outside its range.
    #[error("{field} is {value}, outside {min}..={max}{unit}")]
    OutOfRange {
        /// Which value.
        field: Field,
        /// The value.
        value: f64,
        /// Lowest allowed.
        min: f64,
        /// Highest allowed.
        max: f64,
        /// `" m"`, `" degrees"` or `""`.
        unit: &'static str,
    },
    /// The value must be a finite number > 0.
    #[error("{field} is {value}; {what} must be a finite number > 0")]
    NotPositive {
        /// Which value.
        field: Field,
        /// The value.
        value: f64,
        /// What the value is.
        what: &'static str,
    },
}

impl ValueError {
    /// The value at fault.
    pub fn field(&self) -> Field {
        match self {
            ValueError::Unset { field, .. }
            | ValueError::Infinite { field, .. }
            | ValueError::OutOfRange { field, .. }
            | ValueError::NotPositive { field, .. } => *field,
        }
    }
}

/// Whether an unset (`NaN`) altitude of a positional item is accepted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AltitudePolicy {
    /// Refused (`.waypoints`, and anything sent to a vehicle).
    Required,
    /// Accepted (`.plan`: QGroundControl's not yet computed "calculated above terrain" altitude).
    UnsetAllowed,
}

/// True when params 5/6/7 of `command` are a position that must be set: the positional commands
/// ([`cmd::has_position`]) and the geofence vertices and circles.
pub fn needs_position(command: u16) -> bool {
    cmd::has_position(command) || cmd::is_fence(command)
}

fn range(field: Field, v: f64, min: f64, max: f64, unit: &'static str) -> Result<(), ValueError> {
    if v.is_infinite() {
        return Err(ValueError::Infinite { field, value: v });
    }
    if !(min..=max).contains(&v) {
        return Err(ValueError::OutOfRange {
            field,
            value: v,
            min,
            max,
            unit,
        });
    }
    Ok(())
}

/// A value carried as an `f32` on the wire: `NaN` or finite within `f32`'s range.
fn f32_value(field: Field, v: f64) -> Result<(), ValueError> {
    if v.is_nan() {
        return Ok(());
    }
    let m = f64::from(f32::MAX);
    range(field, v, -m, m, "")
}

/// The wire scale of params 5/6 for a frame (as `MISSION_ITEM_INT` carries them).
fn xy_scale(f: u8) -> f64 {
    if frame::is_global(f) {
        1e7
    } else if frame::is_local(f) {
        1e4
    } else {
        1.0
    }
}

/// Check one item's values (see the module docs). Fence items need a latitude and longitude
/// but no altitude; a fence circle's radius (param1) must be a finite number > 0.
pub fn check_item(item: &MissionItem, altitude: AltitudePolicy) -> Result<(), ValueError> {
    let p = &item.params;
    for (k, &v) in (1u8..).zip(&p[..4]) {
        f32_value(Field::Param(k), v)?;
    }
    if needs_position(item.command) {
        let unset = |field| ValueError::Unset {
            field,
            command: cmd::label(item.command),
        };
        for (field, v, lim) in [
            (Field::Latitude, p[4], 90.0),
            (Field::Longitude, p[5], 180.0),
        ] {
            if v.is_nan() {
                return Err(unset(field));
            }
            range(field, v, -lim, lim, " degrees")?;
        }
        if cmd::is_fence(item.command) {
            f32_value(Field::Other(7), p[6])?;
        } else if p[6].is_nan() {
            if altitude == AltitudePolicy::Required {
                return Err(unset(Field::Altitude));
            }
        } else {
            range(Field::Altitude, p[6], MIN_ALT_M, MAX_ALT_M, " m")?;
        }
        if matches!(
            item.command,
            cmd::NAV_FENCE_CIRCLE_INCLUSION | cmd::NAV_FENCE_CIRCLE_EXCLUSION
        ) && !(p[0].is_finite() && p[0] > 0.0)
        {
            return Err(ValueError::NotPositive {
                field: Field::Param(1),
                value: p[0],
                what: "a fence circle's radius",
            });
        }
    } else {
        let lim = f64::from(i32::MAX - 1) / xy_scale(item.frame);
        for k in [5u8, 6] {
            let v = p[usize::from(k) - 1];
            if !v.is_nan() {
                range(Field::Other(k), v, -lim, lim, "")?;
            }
        }
        f32_value(Field::Other(7), p[6])?;
    }
    Ok(())
}

/// Check a home position: latitude, longitude and altitude set, in range.
pub fn check_home(h: &GeoPoint) -> Result<(), ValueError> {
    for (field, v, min, max, unit) in [
        (Field::Latitude, h.lat, -90.0, 90.0, " degrees"),
        (Field::Longitude, h.lon, -180.0, 180.0, " degrees"),
        (Field::Altitude, h.alt, MIN_ALT_M, MAX_ALT_M, " m"),
    ] {
        if v.is_nan() {
            return Err(ValueError::Unset {
                field,
                command: "the home position".into(),
            });
        }
        range(field, v, min, max, unit)?;
    }
    Ok(())
}

/// Which list of a mission.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum List {
    /// Mission items.
    Mission,
    /// Geofence items.
    Fence,
    /// Rally items.
    Rally,
}

impl fmt::Display for List {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            List::Mission => "mission item",
            List::Fence => "geofence item",
            List::Rally => "rally item",
        })
    }
}

/// A mission that must not be written or sent, naming the item and the value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum InvalidMission {
    /// One item's value (`number` is 1-based in its list, as QGC and `.waypoints` number
    /// mission items: home is 0).
    #[error("{list} {number} ({command}): {error}")]
    Item {
        /// Which list.
        list: List,
        /// 1-based number in the list.
        number: usize,
        /// The command's name.
        command: String,
        /// What is wrong.
        error: ValueError,
    },
    /// The home position.
    #[error("home position: {0}")]
    Home(ValueError),
    /// A list longer than a vehicle can hold.
    #[error("{count} {list}s; a vehicle holds at most {MAX_ITEMS}")]
    TooMany {
        /// Which list.
        list: List,
        /// How many items it has.
        count: usize,
    },
}

impl Mission {
    /// Every item of every list and the home position, checked with `altitude` for positional
    /// items' altitudes; the first problem found.
    pub fn validate_values(&self, altitude: AltitudePolicy) -> Result<(), InvalidMission> {
        if let Some(h) = &self.home {
            check_home(h).map_err(InvalidMission::Home)?;
        }
        for (list, items) in [
            (List::Mission, &self.items),
            (List::Fence, &self.fence),
            (List::Rally, &self.rally),
        ] {
            if items.len() > MAX_ITEMS {
                return Err(InvalidMission::TooMany {
                    list,
                    count: items.len(),
                });
            }
            for (i, it) in items.iter().enumerate() {
                check_item(it, altitude).map_err(|error| InvalidMission::Item {
                    list,
                    number: i + 1,
                    command: cmd::label(it.command),
                    error,
                })?;
            }
        }
        Ok(())
    }

    /// The check to run before sending a mission to a vehicle: every value finite (or `NaN`
    /// where MAVLink defines it as unset) and within what `MISSION_ITEM_INT` carries and what is
    /// physically sensible; positional items need their latitude, longitude and altitude. See
    /// the [module docs](self).
    pub fn validate_sendable(&self) -> Result<(), InvalidMission> {
        self.validate_values(AltitudePolicy::Required)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wp(lat: f64, lon: f64, alt: f64) -> MissionItem {
        MissionItem::nav(cmd::NAV_WAYPOINT, frame::GLOBAL, lat, lon, alt)
    }

    fn mission(items: Vec<MissionItem>) -> Mission {
        Mission {
            home: Some(GeoPoint {
                lat: 40.0,
                lon: -105.0,
                alt: 2500.0,
            }),
            items,
            ..Mission::default()
        }
    }

    #[test]
    fn a_plain_mission_is_sendable() {
        let mut it = wp(40.001, -105.0, 2600.0);
        it.params[3] = f64::NAN; // yaw unset
        let rtl = MissionItem {
            command: cmd::NAV_RETURN_TO_LAUNCH,
            frame: frame::MISSION,
            params: [f64::NAN; 7],
            autocontinue: true,
        };
        mission(vec![it, rtl]).validate_sendable().unwrap();
    }

    #[test]
    fn unset_or_absurd_positions_are_refused_by_item_and_field() {
        let cases = [
            (
                wp(f64::NAN, -105.0, 100.0),
                "mission item 2 (NAV_WAYPOINT): latitude (param5) is not set",
            ),
            (wp(40.0, f64::NAN, 100.0), "longitude (param6) is not set"),
            (wp(40.0, -105.0, f64::NAN), "altitude (param7) is not set"),
            (
                wp(90.5, -105.0, 100.0),
                "latitude (param5) is 90.5, outside -90..=90 degrees",
            ),
            (wp(40.0, 180.5, 100.0), "longitude (param6) is 180.5"),
            (
                wp(40.0, -105.0, 1e308),
                "altitude (param7) is 100000000000000000000",
            ),
            (
                wp(40.0, -105.0, f64::INFINITY),
                "altitude (param7) is inf, not a finite number",
            ),
            (wp(40.0, -105.0, -501.0), "outside -500..=100000 m"),
        ];
        for (bad, needle) in cases {
            let e = mission(vec![wp(40.0, -105.0, 100.0), bad])
                .validate_sendable()
                .unwrap_err()
                .to_string();
            assert!(e.contains(needle), "{e} lacks {needle}");
        }
    }

    #[test]
    fn params_must_fit_the_wire() {
        let mut it = wp(40.0, -105.0, 100.0);
        it.params[0] = 1e39;
        let e = mission(vec![it])
            .validate_sendable()
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("param1 is 1000000000000000000000000000000000000000"),
            "{e}"
        );
        let jump = MissionItem {
            command: cmd::DO_JUMP,
            frame: frame::MISSION,
            params: [1.0, 1.0, 0.0, 0.0, 3e9, 0.0, 0.0],
            autocontinue: true,
        };
        let e = mission(vec![jump])
            .validate_sendable()
            .unwrap_err()
            .to_string();
        assert!(e.contains("param5 is 3000000000"), "{e}");
    }

    #[test]
    fn home_and_fence_are_checked() {
        let mut m = mission(vec![wp(40.0, -105.0, 100.0)]);
        m.home.as_mut().unwrap().alt = f64::NAN;
        let e = m.validate_sendable().unwrap_err().to_string();
        assert!(
            e.starts_with("home position: altitude (param7) is not set"),
            "{e}"
        );
        let mut m = mission(vec![wp(40.0, -105.0, 100.0)]);
        m.fence.push(MissionItem {
            command: cmd::NAV_FENCE_CIRCLE_INCLUSION,
            frame: frame::GLOBAL,
            params: [f64::NAN, 0.0, 0.0, 0.0, 40.0, -105.0, 0.0],
            autocontinue: false,
        });
        let e = m.validate_sendable().unwrap_err().to_string();
        assert!(
            e.starts_with("geofence item 1 (NAV_FENCE_CIRCLE_INCLUSION): param1"),
            "{e}"
        );
    }

    #[test]
    fn a_plan_may_hold_an_unset_altitude_but_not_send_it() {
        let m = mission(vec![wp(40.0, -105.0, f64::NAN)]);
        m.validate_values(AltitudePolicy::UnsetAllowed).unwrap();
        assert!(m.validate_sendable().is_err());
    }
}
