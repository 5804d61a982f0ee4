//! QGC WPL 110 text missions (`.waypoints`, `.txt`), as Mission Planner, MAVProxy and QGC use.
//!
//! # Format
//! A header line `QGC WPL 110`, then one line per item with 12 tab-separated fields:
//! `seq current frame command param1 param2 param3 param4 lat lon alt autocontinue`.
//! Line 0 (the first item line) is the home position, as ArduPilot holds it at mission seq 0; it
//! becomes [`Mission::home`] (a home of latitude 0 and longitude 0 is read as "no home").
//! The reader accepts LF and CRLF line ends, a UTF-8 byte order mark, trailing blank lines and
//! `nan` params; it refuses anything else with the line number: another header or version,
//! spaces instead of tabs, a wrong field count, a number that does not parse, a `seq` out of
//! order.
//!
//! # Written form (deterministic)
//! LF line ends; params 1-4 and altitude with 6 decimals (micrometres), latitude and longitude
//! with 8 decimals (about 1 mm, finer than MAVLink's 1e-7 degrees); `nan` for unset params;
//! `current` is 1 on the home line only. The format has no geofence or rally section, so a
//! mission with fence or rally items is refused rather than written without them.

use super::validate::{
    check_home, check_item, AltitudePolicy, Field, InvalidMission, ValueError, MAX_ITEMS,
};
use super::{frame, GeoPoint, Mission, MissionItem};

/// The only header terraplan reads and writes.
pub const HEADER: &str = "QGC WPL 110";

const FIELD_NAMES: [&str; 12] = [
    "seq",
    "current",
    "frame",
    "command",
    "param1",
    "param2",
    "param3",
    "param4",
    "latitude",
    "longitude",
    "altitude",
    "autocontinue",
];

/// A float with `decimals` decimals, `nan` when not a number, never `-0.000`.
fn fmt_fixed(v: f64, decimals: usize) -> String {
    if v.is_nan() {
        return "nan".to_string();
    }
    let s = format!("{v:.decimals$}");
    match s.strip_prefix('-') {
        Some(rest) if rest.chars().all(|c| c == '0' || c == '.') => rest.to_string(),
        _ => s,
    }
}

fn line(seq: usize, current: bool, it: &MissionItem) -> String {
    let p = &it.params;
    format!(
        "{seq}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\n",
        u8::from(current),
        it.frame,
        it.command,
        fmt_fixed(p[0], 6),
        fmt_fixed(p[1], 6),
        fmt_fixed(p[2], 6),
        fmt_fixed(p[3], 6),
        fmt_fixed(p[4], 8),
        fmt_fixed(p[5], 8),
        fmt_fixed(p[6], 6),
        u8::from(it.autocontinue),
    )
}

/// Why a mission cannot be written as `.waypoints`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum WplWriteError {
    /// The format has no geofence or rally section.
    #[error("QGC WPL 110 has no geofence or rally section, and this mission has {fence} geofence and {rally} rally items; write a .plan file to keep them")]
    FenceOrRally {
        /// Geofence items.
        fence: usize,
        /// Rally items.
        rally: usize,
    },
    /// A value the format (or a vehicle) cannot hold.
    #[error(transparent)]
    Value(#[from] InvalidMission),
}

/// The `.waypoints` text for a mission; refuses missions with geofence or rally items, and
/// values a reader would refuse ([`Mission::validate_values`], an altitude is required).
pub fn to_string(mission: &Mission) -> Result<String, WplWriteError> {
    if !mission.fence.is_empty() || !mission.rally.is_empty() {
        return Err(WplWriteError::FenceOrRally {
            fence: mission.fence.len(),
            rally: mission.rally.len(),
        });
    }
    mission.validate_values(AltitudePolicy::Required)?;
    let h = mission.home.unwrap_or(GeoPoint {
        lat: 0.0,
        lon: 0.0,
        alt: 0.0,
    });
    let home = MissionItem::nav(super::cmd::NAV_WAYPOINT, frame::GLOBAL, h.lat, h.lon, h.alt);
    let mut out = String::with_capacity(64 * (mission.items.len() + 2));
    out.push_str(HEADER);
    out.push('\n');
    out.push_str(&line(0, true, &home));
    for (i, it) in mission.items.iter().enumerate() {
        out.push_str(&line(i + 1, false, it));
    }
    Ok(out)
}

/// A field of a `.waypoints` line: its 0-based position, shown as "field N (name)".
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WplField(pub usize);

impl std::fmt::Display for WplField {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "field {} ({})", self.0 + 1, FIELD_NAMES[self.0])
    }
}

/// Why `.waypoints` text cannot be read; every error names the line (1-based, the header is
/// line 1) and, where one is at fault, the field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum WplError {
    /// Another QGC WPL version.
    #[error(
        "line 1: QGC WPL version {version}; terraplan reads version 110 (header \"{HEADER}\")"
    )]
    Version {
        /// The version found.
        version: String,
    },
    /// No QGC WPL header.
    #[error("line 1: expected the header \"{HEADER}\", found \"{found}\" (not a QGC WPL mission)")]
    Header {
        /// The first line (at most 40 characters).
        found: String,
    },
    /// Fields separated by spaces.
    #[error("line {line}: fields are separated by spaces; QGC WPL 110 needs exactly one tab between fields")]
    Spaces {
        /// The line.
        line: usize,
    },
    /// Not 12 fields.
    #[error("line {line}: {count} tab-separated fields, expected 12 (seq, current, frame, command, param1-4, latitude, longitude, altitude, autocontinue)")]
    FieldCount {
        /// The line.
        line: usize,
        /// How many fields it has.
        count: usize,
    },
    /// An integer field does not parse (or does not fit).
    #[error("line {line}: {field} is \"{text}\", not a valid integer")]
    Integer {
        /// The line.
        line: usize,
        /// The field.
        field: WplField,
        /// The text found.
        text: String,
    },
    /// A number field does not parse.
    #[error("line {line}: {field} is \"{text}\", not a number")]
    Number {
        /// The line.
        line: usize,
        /// The field.
        field: WplField,
        /// The text found.
        text: String,
    },
    /// A number field is infinite.
    #[error("line {line}: {field} is infinite")]
    Infinite {
        /// The line.
        line: usize,
        /// The field.
        field: WplField,
    },
    /// A 0/1 field holds something else.
    #[error("line {line}: {field} is \"{text}\", expected 0 or 1")]
    Flag {
        /// The line.
        line: usize,
        /// The field.
        field: WplField,
        /// The text found.
        text: String,
    },
    /// Items out of order.
    #[error("line {line}: seq {seq}, expected {expected} (items must be numbered 0, 1, 2, ... in order)")]
    Seq {
        /// The line.
        line: usize,
        /// The seq found.
        seq: usize,
        /// The seq expected.
        expected: usize,
    },
    /// An item's value is unset or out of range (see [`super::validate`]).
    #[error("line {line}: {field} of item {seq} ({command}): {error}")]
    Value {
        /// The line.
        line: usize,
        /// The item's seq.
        seq: usize,
        /// The command's name.
        command: String,
        /// The field.
        field: WplField,
        /// What is wrong.
        error: ValueError,
    },
    /// The home line's position is unset or out of range.
    #[error("line {line}: {field} of the home line (seq 0): {error}")]
    Home {
        /// The line.
        line: usize,
        /// The field.
        field: WplField,
        /// What is wrong.
        error: ValueError,
    },
    /// More items than a vehicle holds.
    #[error("line {line}: more than {MAX_ITEMS} items; a vehicle holds at most {MAX_ITEMS}")]
    TooMany {
        /// The line.
        line: usize,
    },
}

fn value_field(f: Field) -> WplField {
    WplField(4 + f.index())
}

fn parse_int<T: std::str::FromStr>(s: &str, field: usize, line: usize) -> Result<T, WplError> {
    s.parse().map_err(|_| WplError::Integer {
        line,
        field: WplField(field),
        text: s.to_string(),
    })
}

fn parse_float(s: &str, field: usize, line: usize) -> Result<f64, WplError> {
    let v: f64 = s.parse().map_err(|_| WplError::Number {
        line,
        field: WplField(field),
        text: s.to_string(),
    })?;
    if v.is_infinite() {
        return Err(WplError::Infinite {
            line,
            field: WplField(field),
        });
    }
    Ok(v)
}

fn parse_flag(s: &str, field: usize, line: usize) -> Result<bool, WplError> {
    match s {
        "0" => Ok(false),
        "1" => Ok(true),
        _ => Err(WplError::Flag {
            line,
            field: WplField(field),
            text: s.to_string(),
        }),
    }
}

/// Parse QGC WPL 110 text. Errors start with `line N:` (1-based, the header is line 1).
pub fn parse(text: &str) -> Result<Mission, WplError> {
    parse_with_notes(text).map(|(m, _)| m)
}

/// Like [`parse`], also returning notes on what was read differently from the file (a line 0
/// that is not a plain home waypoint, which QGC and ArduPilot treat as home but PX4 would fly).
///
/// Every item's values are checked ([`super::validate::check_item`]): a positional item needs
/// its latitude, longitude and altitude (`nan` there is refused, naming the line and field),
/// and every value must be in range. A home line of latitude 0 and longitude 0 means "no home";
/// any other home must be a valid position.
pub fn parse_with_notes(text: &str) -> Result<(Mission, Vec<String>), WplError> {
    let mut notes = Vec::new();
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut lines = text.split('\n').map(|l| l.strip_suffix('\r').unwrap_or(l));
    let header = lines.next().unwrap_or("").trim();
    if header != HEADER {
        let mut words = header.split_whitespace();
        if let (Some("QGC"), Some("WPL"), Some(v)) = (words.next(), words.next(), words.next()) {
            return Err(WplError::Version {
                version: v.chars().take(40).collect(),
            });
        }
        return Err(WplError::Header {
            found: header.chars().take(40).collect(),
        });
    }
    let mut home = None;
    let mut items = Vec::new();
    let mut seq_expected = 0usize;
    for (idx, raw) in lines.enumerate() {
        let lineno = idx + 2;
        let l = raw.trim();
        if l.is_empty() {
            continue;
        }
        let fields: Vec<&str> = l.split('\t').map(str::trim).collect();
        if fields.iter().any(|f| f.contains(char::is_whitespace)) {
            return Err(WplError::Spaces { line: lineno });
        }
        if fields.len() != 12 {
            return Err(WplError::FieldCount {
                line: lineno,
                count: fields.len(),
            });
        }
        let seq: usize = parse_int(fields[0], 0, lineno)?;
        if seq != seq_expected {
            return Err(WplError::Seq {
                line: lineno,
                seq,
                expected: seq_expected,
            });
        }
        if seq > MAX_ITEMS {
            return Err(WplError::TooMany { line: lineno });
        }
        seq_expected += 1;
        let _current = parse_flag(fields[1], 1, lineno)?;
        let frame: u8 = parse_int(fields[2], 2, lineno)?;
        let command: u16 = parse_int(fields[3], 3, lineno)?;
        let mut params = [0.0; 7];
        for (k, p) in params.iter_mut().enumerate() {
            *p = parse_float(fields[4 + k], 4 + k, lineno)?;
        }
        let autocontinue = parse_flag(fields[11], 11, lineno)?;
        let (lat, lon) = (params[4], params[5]);
        if seq == 0 {
            if command != super::cmd::NAV_WAYPOINT {
                notes.push(format!(
                    "line {lineno}: line 0 is MAV_CMD {command} (frame {frame}), read as the home position as QGroundControl and ArduPilot do; a PX4 vehicle would have flown it as the first item"
                ));
            }
            if !(lat == 0.0 && lon == 0.0) {
                let h = GeoPoint {
                    lat,
                    lon,
                    alt: params[6],
                };
                check_home(&h).map_err(|error| WplError::Home {
                    line: lineno,
                    field: value_field(error.field()),
                    error,
                })?;
                home = Some(h);
            }
            continue;
        }
        let item = MissionItem {
            command,
            frame,
            params,
            autocontinue,
        };
        check_item(&item, AltitudePolicy::Required).map_err(|error| WplError::Value {
            line: lineno,
            seq,
            command: super::cmd::label(command),
            field: value_field(error.field()),
            error,
        })?;
        items.push(item);
    }
    let mission = Mission {
        home,
        items,
        ..Mission::default()
    };
    Ok((mission, notes))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::cmd;

    #[test]
    fn fixed_formatting() {
        assert_eq!(fmt_fixed(0.0, 6), "0.000000");
        assert_eq!(fmt_fixed(-0.0000001, 6), "0.000000");
        assert_eq!(fmt_fixed(-35.363262, 8), "-35.36326200");
        assert_eq!(fmt_fixed(f64::NAN, 6), "nan");
    }

    #[test]
    fn writes_home_on_line_zero_and_tabs() {
        let m = Mission {
            home: Some(GeoPoint {
                lat: -35.363262,
                lon: 149.165237,
                alt: 584.09,
            }),
            items: vec![MissionItem::nav(cmd::NAV_TAKEOFF, 3, 0.0, 0.0, 50.0)],
            ..Mission::default()
        };
        let t = to_string(&m).unwrap();
        assert_eq!(
            t,
            "QGC WPL 110\n0\t1\t0\t16\t0.000000\t0.000000\t0.000000\t0.000000\t-35.36326200\t149.16523700\t584.090000\t1\n1\t0\t3\t22\t0.000000\t0.000000\t0.000000\t0.000000\t0.00000000\t0.00000000\t50.000000\t1\n"
        );
        let back = parse(&t.replace('\n', "\r\n")).unwrap();
        assert_eq!(back.home, m.home);
        assert_eq!(back.items, m.items);
    }

    #[test]
    fn errors_name_the_line() {
        let ok = "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t1\t2\t3\t1\n";
        assert!(parse(ok).is_ok());
        let e = parse(&ok.replace('\t', " ")).unwrap_err().to_string();
        assert!(e.starts_with("line 2:") && e.contains("spaces"), "{e}");
        let e = parse("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t1\t2\t3\t1\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("line 2:") && e.contains("11 tab-separated"),
            "{e}"
        );
        let e = parse("QGC WPL 120\n").unwrap_err().to_string();
        assert!(e.contains("version 120"), "{e}");
        let e = parse("{\"fileType\": \"Plan\"}").unwrap_err().to_string();
        assert!(e.starts_with("line 1:"), "{e}");
        let e = parse(&format!("{ok}1\t0\t3\t16\t0\t0\t0\t0\t4x\t2\t3\t1\n"))
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("line 3:") && e.contains("latitude"), "{e}");
        let e = parse(&format!("{ok}2\t0\t3\t16\t0\t0\t0\t0\t4\t2\t3\t1\n"))
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("line 3:") && e.contains("seq 2"), "{e}");
    }

    #[test]
    fn fence_is_refused_not_dropped() {
        let m = Mission {
            fence: vec![MissionItem::nav(5003, 0, 1.0, 2.0, 0.0)],
            ..Mission::default()
        };
        assert!(to_string(&m).unwrap_err().to_string().contains("geofence"));
    }
}
