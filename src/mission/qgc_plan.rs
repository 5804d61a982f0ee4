//! QGroundControl `.plan` files (JSON), read and written.
//!
//! # Written form
//! As QGroundControl 4.x writes it: `fileType "Plan"`, `version 1`, `groundStation`,
//! `mission` (`version 2`, `firmwareType`, `vehicleType`, `cruiseSpeed`, `hoverSpeed`,
//! `globalPlanAltitudeMode`, `plannedHomePosition [lat, lon, alt AMSL]`, `items` of `SimpleItem`),
//! `geoFence` (`version 2`, `polygons`, `circles`) and `rallyPoints` (`version 2`, `points`).
//! Keys are sorted, indentation is 4 spaces, arrays have one element per line (Qt's
//! `QJsonDocument::Indented`), `NaN` params are `null`. Numbers are written in the shortest form
//! that reads back to the same `f64`, so the output is deterministic and loses nothing.
//! Items whose command specifies a coordinate also get QGC's `AltitudeMode`, `Altitude` and
//! `AMSLAltAboveTerrain` keys (1 relative for frame 3, 2 absolute for frame 0, 4 terrain frame
//! for frame 10), which QGC uses to rebuild the frame on load. `doJumpId` is the item's index + 1.
//!
//! # Read forms
//! * Plan files of QGC 3.x/4.x (`mission.version` 1 or 2): `SimpleItem`s; `ComplexItem`s of type
//!   `survey` and `CorridorScan` through the `TransectStyleComplexItem`'s embedded `Items` (the
//!   simple items QGC would send); other complex items are refused, naming the item.
//! * Older QGC forms: items with `coordinate` plus four `params` (or `param1`..`param4`), and
//!   `.mission` files (`fileType "Mission"`, `plannedHomePosition` as an item object).
//! * A survey whose `Items` are empty (QGC regenerates them from the polygon) is refused: terraplan
//!   does not generate survey patterns.
//! * `geoFence` polygons and circles become fence items (MAV_CMD 5001/5002 vertices with the
//!   vertex count in param1, 5003/5004 circles with the radius in param1); `rallyPoints` become
//!   rally items (MAV_CMD 5100, frame 3); both with `autocontinue` false, as MAVSDK's importer
//!   makes them. QGC's optional `breachReturn` point is not kept.
//! * `params` are authoritative: for QGC's "calculated above terrain" mode (AltitudeMode 3) the
//!   AMSL altitude in param7 is what QGC sends (`null` until QGC computed it).
//! * A `DO_JUMP`'s param1 names a `doJumpId`; it is renumbered to the target's index + 1.

use std::collections::BTreeMap;

use serde::de::Error as _;
use serde::Deserialize;

#[cfg(test)]
use super::json::fmt_json_num;
use super::json::Json;
use super::validate::{
    check_home, check_item, AltitudePolicy, InvalidMission, ValueError, MAX_ITEMS,
};
use super::{cmd, frame, Firmware, GeoPoint, Mission, MissionItem, Vehicle};

/// Exclusion fence circle (alias of [`cmd::NAV_FENCE_CIRCLE_EXCLUSION`]).
pub use super::cmd::NAV_FENCE_CIRCLE_EXCLUSION as FENCE_CIRCLE_EXCLUSION;
/// Inclusion fence circle (alias of [`cmd::NAV_FENCE_CIRCLE_INCLUSION`]).
pub use super::cmd::NAV_FENCE_CIRCLE_INCLUSION as FENCE_CIRCLE_INCLUSION;
/// Fence vertex of an exclusion polygon (alias of [`cmd::NAV_FENCE_POLYGON_VERTEX_EXCLUSION`]).
pub use super::cmd::NAV_FENCE_POLYGON_VERTEX_EXCLUSION as FENCE_POLYGON_EXCLUSION;
/// Fence vertex of an inclusion polygon (alias of [`cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION`]).
pub use super::cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION as FENCE_POLYGON_INCLUSION;

/// QGC's default cruise speed (m/s), written when the mission has none.
pub const DEFAULT_CRUISE_SPEED: f64 = 15.0;
/// QGC's default hover speed (m/s), written when the mission has none.
pub const DEFAULT_HOVER_SPEED: f64 = 5.0;

// ---------------------------------------------------------------------------------------------
// Writer

/// QGC's AltitudeMode for a frame, or `None` when QGC has no mode for it.
fn altitude_mode(f: u8) -> Option<u8> {
    match frame::normalise(f) {
        frame::GLOBAL_RELATIVE_ALT => Some(1),
        frame::GLOBAL => Some(2),
        frame::GLOBAL_TERRAIN_ALT => Some(4),
        _ => None,
    }
}

/// True for commands QGC saves with `Altitude`/`AltitudeMode` keys (they specify a coordinate).
fn qgc_specifies_coordinate(command: u16) -> bool {
    const DO_LAND_START: u16 = 189;
    const DO_REPOSITION: u16 = 192;
    const DO_SET_ROI_LOCATION: u16 = 195;
    const DO_SET_ROI: u16 = 201;
    (cmd::has_position(command)
        && command != cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION
        && command != cmd::NAV_RALLY_POINT)
        || matches!(
            command,
            DO_LAND_START | DO_REPOSITION | DO_SET_ROI_LOCATION | DO_SET_ROI
        )
}

fn item_json(item: &MissionItem, do_jump_id: usize) -> Json {
    let mut m = BTreeMap::new();
    if qgc_specifies_coordinate(item.command) {
        if let Some(mode) = altitude_mode(item.frame) {
            m.insert("AMSLAltAboveTerrain".to_string(), Json::Null);
            m.insert("Altitude".to_string(), Json::Num(item.alt()));
            m.insert("AltitudeMode".to_string(), Json::Num(f64::from(mode)));
        }
    }
    m.insert("autoContinue".to_string(), Json::Bool(item.autocontinue));
    m.insert("command".to_string(), Json::Num(f64::from(item.command)));
    m.insert("doJumpId".to_string(), Json::Num(do_jump_id as f64));
    m.insert("frame".to_string(), Json::Num(f64::from(item.frame)));
    m.insert("params".to_string(), Json::nums(&item.params));
    m.insert("type".to_string(), Json::Str("SimpleItem".to_string()));
    Json::Obj(m)
}

/// Why a mission cannot be written as `.plan`; each names the item (0-based index in its list).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PlanWriteError {
    /// A DO_JUMP whose target is no item.
    #[error("mission item {index}: DO_JUMP to {target}, but a jump target is an item number 1..={count} (item index + 1, the doJumpId)")]
    DoJump {
        /// The DO_JUMP's index.
        index: usize,
        /// Its param1.
        target: f64,
        /// How many items the mission has.
        count: usize,
    },
    /// A polygon vertex with a bad vertex count.
    #[error("fence item {index}: polygon vertex with vertex count {count} (param1 must be >= 3)")]
    VertexCount {
        /// The vertex's index.
        index: usize,
        /// Its param1.
        count: f64,
    },
    /// A polygon whose vertices do not follow.
    #[error("fence item {index}: polygon of {count} vertices is not followed by {count} vertices of the same kind")]
    Polygon {
        /// The first vertex's index.
        index: usize,
        /// The vertex count.
        count: usize,
    },
    /// A fence item that is no fence command.
    #[error("fence item {index}: MAV_CMD {command} is not a fence polygon vertex or circle")]
    NotFence {
        /// The item's index.
        index: usize,
        /// Its command.
        command: u16,
    },
    /// A rally item that is no rally point.
    #[error("rally item {index}: MAV_CMD {command} is not a rally point (5100)")]
    NotRally {
        /// The item's index.
        index: usize,
        /// Its command.
        command: u16,
    },
    /// A rally point not relative to home.
    #[error(
        "rally item {index}: frame {frame} (QGC .plan rally points are relative to home, frame 3)"
    )]
    RallyFrame {
        /// The item's index.
        index: usize,
        /// Its frame.
        frame: u8,
    },
    /// A value the format (or a vehicle) cannot hold.
    #[error(transparent)]
    Value(#[from] InvalidMission),
}

fn fence_json(fence: &[MissionItem]) -> Result<Json, PlanWriteError> {
    let mut polygons = Vec::new();
    let mut circles = Vec::new();
    let mut i = 0;
    while i < fence.len() {
        let it = &fence[i];
        match it.command {
            FENCE_POLYGON_INCLUSION | FENCE_POLYGON_EXCLUSION => {
                let n = it.params[0];
                if !(n.is_finite() && n >= 3.0 && n.fract() == 0.0) {
                    return Err(PlanWriteError::VertexCount { index: i, count: n });
                }
                let n = n as usize;
                if i + n > fence.len() || fence[i..i + n].iter().any(|v| v.command != it.command) {
                    return Err(PlanWriteError::Polygon { index: i, count: n });
                }
                let pts = fence[i..i + n]
                    .iter()
                    .map(|v| Json::nums(&[v.lat(), v.lon()]))
                    .collect();
                polygons.push(Json::obj([
                    (
                        "inclusion",
                        Json::Bool(it.command == FENCE_POLYGON_INCLUSION),
                    ),
                    ("polygon", Json::Arr(pts)),
                    ("version", Json::Num(1.0)),
                ]));
                i += n;
            }
            FENCE_CIRCLE_INCLUSION | FENCE_CIRCLE_EXCLUSION => {
                circles.push(Json::obj([
                    (
                        "circle",
                        Json::obj([
                            ("center", Json::nums(&[it.lat(), it.lon()])),
                            ("radius", Json::Num(it.params[0])),
                        ]),
                    ),
                    (
                        "inclusion",
                        Json::Bool(it.command == FENCE_CIRCLE_INCLUSION),
                    ),
                    ("version", Json::Num(1.0)),
                ]));
                i += 1;
            }
            other => {
                return Err(PlanWriteError::NotFence {
                    index: i,
                    command: other,
                })
            }
        }
    }
    Ok(Json::obj([
        ("circles", Json::Arr(circles)),
        ("polygons", Json::Arr(polygons)),
        ("version", Json::Num(2.0)),
    ]))
}

fn rally_json(rally: &[MissionItem]) -> Result<Json, PlanWriteError> {
    let mut points = Vec::new();
    for (i, it) in rally.iter().enumerate() {
        if it.command != cmd::NAV_RALLY_POINT {
            return Err(PlanWriteError::NotRally {
                index: i,
                command: it.command,
            });
        }
        if frame::normalise(it.frame) != frame::GLOBAL_RELATIVE_ALT {
            return Err(PlanWriteError::RallyFrame {
                index: i,
                frame: it.frame,
            });
        }
        points.push(Json::nums(&[it.lat(), it.lon(), it.alt()]));
    }
    Ok(Json::obj([
        ("points", Json::Arr(points)),
        ("version", Json::Num(2.0)),
    ]))
}

/// The planned home written to `plannedHomePosition`: the mission's home, else the first
/// positional item's position at altitude 0 (QGC requires the key).
fn home_for_file(mission: &Mission) -> [f64; 3] {
    if let Some(h) = mission.home {
        return [h.lat, h.lon, h.alt];
    }
    mission
        .items
        .iter()
        .find(|i| i.is_positional())
        .map(|i| [i.lat(), i.lon(), 0.0])
        .unwrap_or([0.0, 0.0, 0.0])
}

/// The `.plan` text for a mission. Fails when a `DO_JUMP` names no item (its param1 is the
/// target's index + 1, which becomes the target's `doJumpId`), or when the fence or rally items
/// cannot be written as QGC geofence polygons/circles or rally points, or when a value is one a
/// reader would refuse ([`Mission::validate_values`]; an unset altitude is written as `null`).
pub fn to_string(mission: &Mission) -> Result<String, PlanWriteError> {
    mission.validate_values(AltitudePolicy::UnsetAllowed)?;
    let n = mission.items.len();
    for (i, it) in mission.items.iter().enumerate() {
        let t = it.params[0];
        if it.command == cmd::DO_JUMP && !(t.fract() == 0.0 && t >= 1.0 && t <= n as f64) {
            return Err(PlanWriteError::DoJump {
                index: i,
                target: t,
                count: n,
            });
        }
    }
    let items: Vec<Json> = mission
        .items
        .iter()
        .enumerate()
        .map(|(i, it)| item_json(it, i + 1))
        .collect();
    let modes: Vec<u8> = mission
        .items
        .iter()
        .filter(|i| qgc_specifies_coordinate(i.command))
        .filter_map(|i| altitude_mode(i.frame))
        .collect();
    let global_mode = match modes.first() {
        None => 1,
        Some(&m) if modes.iter().all(|&x| x == m) => m,
        Some(_) => 0,
    };
    let mission_obj = Json::obj([
        (
            "cruiseSpeed",
            Json::Num(mission.cruise_speed.unwrap_or(DEFAULT_CRUISE_SPEED)),
        ),
        (
            "firmwareType",
            Json::Num(f64::from(mission.firmware.mav_autopilot())),
        ),
        ("globalPlanAltitudeMode", Json::Num(f64::from(global_mode))),
        (
            "hoverSpeed",
            Json::Num(mission.hover_speed.unwrap_or(DEFAULT_HOVER_SPEED)),
        ),
        ("items", Json::Arr(items)),
        ("plannedHomePosition", Json::nums(&home_for_file(mission))),
        (
            "vehicleType",
            Json::Num(f64::from(mission.vehicle.mav_type())),
        ),
        ("version", Json::Num(2.0)),
    ]);
    let doc = Json::obj([
        ("fileType", Json::Str("Plan".to_string())),
        ("geoFence", fence_json(&mission.fence)?),
        ("groundStation", Json::Str("terraplan".to_string())),
        ("mission", mission_obj),
        ("rallyPoints", rally_json(&mission.rally)?),
        ("version", Json::Num(1.0)),
    ]);
    Ok(doc.to_document())
}

// ---------------------------------------------------------------------------------------------
// Reader

/// One `items` entry, already converted (a complex item yields several simple items). The
/// conversion runs inside `Deserialize` so that serde_json appends the line of the item.
struct ParsedItem {
    items: Vec<(MissionItem, Option<i64>)>,
    notes: Vec<String>,
}

#[derive(Deserialize)]
struct RawItem {
    #[serde(rename = "type")]
    kind: Option<String>,
    command: Option<u16>,
    frame: Option<u8>,
    params: Option<Vec<Option<f64>>>,
    #[serde(rename = "autoContinue")]
    auto_continue: Option<bool>,
    #[serde(rename = "doJumpId")]
    do_jump_id: Option<i64>,
    #[serde(rename = "AltitudeMode")]
    altitude_mode: Option<u8>,
    // Older QGC `.mission` items.
    id: Option<i64>,
    coordinate: Option<Vec<Option<f64>>>,
    #[serde(default, deserialize_with = "keep_null")]
    param1: Option<serde_json::Value>,
    #[serde(default, deserialize_with = "keep_null")]
    param2: Option<serde_json::Value>,
    #[serde(default, deserialize_with = "keep_null")]
    param3: Option<serde_json::Value>,
    #[serde(default, deserialize_with = "keep_null")]
    param4: Option<serde_json::Value>,
    // Complex items.
    #[serde(rename = "complexItemType")]
    complex_type: Option<String>,
    #[serde(rename = "TransectStyleComplexItem")]
    transect: Option<RawTransect>,
}

/// A present key, `null` included, is `Some` (a missing key is `None` through `default`).
fn keep_null<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> Result<Option<serde_json::Value>, D::Error> {
    serde_json::Value::deserialize(d).map(Some)
}

#[derive(Deserialize)]
struct RawTransect {
    #[serde(rename = "Items")]
    items: Option<Vec<ParsedItem>>,
}

/// Why one `items` entry cannot be read (inside [`PlanError::Item`], which adds the line).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ItemError {
    /// No `type` key.
    #[error("{what}: missing \"type\"")]
    MissingType {
        /// The item ("item with doJumpId 3").
        what: String,
    },
    /// An item type terraplan does not know.
    #[error("{what}: unknown item type \"{kind}\" (expected SimpleItem or ComplexItem)")]
    UnknownType {
        /// The item.
        what: String,
        /// Its `type`.
        kind: String,
    },
    /// A survey without its generated items.
    #[error("ComplexItem \"{complex}\" ({what}) has no (or empty) TransectStyleComplexItem.Items, so its waypoints exist only as QGC's survey settings; open and save it in QGroundControl 4 so it writes them")]
    EmptyComplex {
        /// The item.
        what: String,
        /// Its `complexItemType`.
        complex: String,
    },
    /// A complex item terraplan cannot expand.
    #[error("ComplexItem \"{complex}\" ({what}) cannot be read: terraplan expands only \"survey\" and \"CorridorScan\" items; convert it to simple waypoints in QGroundControl first")]
    UnsupportedComplex {
        /// The item.
        what: String,
        /// Its `complexItemType`.
        complex: String,
    },
    /// A required key is missing.
    #[error("SimpleItem ({what}) is missing \"{key}\"")]
    MissingKey {
        /// The item.
        what: String,
        /// The key.
        key: &'static str,
    },
    /// An array has the wrong length.
    #[error("SimpleItem ({what}): \"{key}\" has {count} entries, expected {expected}")]
    Count {
        /// The item.
        what: String,
        /// The key (`params`, `coordinate`).
        key: &'static str,
        /// Entries found.
        count: usize,
        /// Entries expected.
        expected: usize,
    },
    /// A param key that is not a number.
    #[error("SimpleItem ({what}): \"param{param}\" is {text}, not a number")]
    NotNumber {
        /// The item.
        what: String,
        /// Which param (1-4).
        param: usize,
        /// The JSON found.
        text: String,
    },
    /// A value unset or out of range (see [`super::validate`]).
    #[error("SimpleItem ({what}, {command}): {error}")]
    Value {
        /// The item.
        what: String,
        /// The command's name.
        command: String,
        /// What is wrong (naming the field).
        error: ValueError,
    },
}

thread_local! {
    /// The typed error of the item whose conversion failed last: serde carries only a message
    /// out of `Deserialize`, so the item's error waits here for [`parse_with_notes`].
    static ITEM_FAILURE: std::cell::RefCell<Option<ItemError>> = const { std::cell::RefCell::new(None) };
}

/// Marks errors raised after a whole item was read: serde_json then reports the position just
/// past the item, which [`parse`] turns into [`PlanError::Item`] ("in the item ending at line N").
const ITEM_ERROR: &str = "\u{1}item:";

impl<'de> Deserialize<'de> for ParsedItem {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let raw = RawItem::deserialize(d)?;
        raw.convert().map_err(|e| {
            let msg = format!("{ITEM_ERROR}{e}");
            ITEM_FAILURE.with(|f| *f.borrow_mut() = Some(e));
            D::Error::custom(msg)
        })
    }
}

fn nan_if_null(v: Option<f64>) -> f64 {
    v.unwrap_or(f64::NAN)
}

impl RawItem {
    fn describe(&self) -> String {
        match (self.do_jump_id.or(self.id), self.command) {
            (Some(j), _) => format!("item with doJumpId {j}"),
            (None, Some(c)) => format!("item with command {c}"),
            (None, None) => "item".to_string(),
        }
    }

    fn convert(self) -> Result<ParsedItem, ItemError> {
        let what = self.describe();
        match self.kind.as_deref() {
            Some("SimpleItem") | Some("missionItem") => self.simple(&what),
            Some("ComplexItem") => {
                let ty = self.complex_type.clone().unwrap_or_default();
                match (ty.as_str(), self.transect) {
                    ("survey" | "CorridorScan", Some(RawTransect { items: Some(items) }))
                        if !items.is_empty() =>
                    {
                        let mut notes: Vec<String> =
                            items.iter().flat_map(|p| p.notes.clone()).collect();
                        let items: Vec<_> = items.into_iter().flat_map(|p| p.items).collect();
                        notes.push(format!(
                            "ComplexItem \"{ty}\" ({what}) was expanded into its {} simple items; the survey's own settings (polygon, camera) are not kept",
                            items.len()
                        ));
                        Ok(ParsedItem { items, notes })
                    }
                    ("survey" | "CorridorScan", _) => {
                        Err(ItemError::EmptyComplex { what, complex: ty })
                    }
                    _ => Err(ItemError::UnsupportedComplex { what, complex: ty }),
                }
            }
            Some(other) => Err(ItemError::UnknownType {
                kind: other.chars().take(40).collect(),
                what,
            }),
            None => Err(ItemError::MissingType { what }),
        }
    }

    fn simple(self, what: &str) -> Result<ParsedItem, ItemError> {
        let missing = |key| ItemError::MissingKey {
            what: what.to_string(),
            key,
        };
        let count = |key, count, expected| ItemError::Count {
            what: what.to_string(),
            key,
            count,
            expected,
        };
        let command = self.command.ok_or_else(|| missing("command"))?;
        let frame = self.frame.ok_or_else(|| missing("frame"))?;
        let autocontinue = self.auto_continue.ok_or_else(|| missing("autoContinue"))?;
        let params: [f64; 7] = match (self.params, self.coordinate) {
            // QGC's first plan form: four params plus a coordinate.
            (Some(p), Some(c)) if p.len() == 4 && c.len() == 3 => [
                nan_if_null(p[0]),
                nan_if_null(p[1]),
                nan_if_null(p[2]),
                nan_if_null(p[3]),
                nan_if_null(c[0]),
                nan_if_null(c[1]),
                nan_if_null(c[2]),
            ],
            (Some(p), _) => {
                if p.len() != 7 {
                    return Err(count("params", p.len(), 7));
                }
                let mut out = [0.0; 7];
                for (o, v) in out.iter_mut().zip(p) {
                    *o = nan_if_null(v);
                }
                out
            }
            (None, Some(c)) => {
                if c.len() != 3 {
                    return Err(count("coordinate", c.len(), 3));
                }
                // Missing params are 0, `null` is NaN.
                let p = |v: Option<serde_json::Value>, k: usize| match v {
                    None => Ok(0.0),
                    Some(serde_json::Value::Null) => Ok(f64::NAN),
                    Some(x) => x.as_f64().ok_or_else(|| ItemError::NotNumber {
                        what: what.to_string(),
                        param: k,
                        text: x.to_string().chars().take(40).collect(),
                    }),
                };
                [
                    p(self.param1, 1)?,
                    p(self.param2, 2)?,
                    p(self.param3, 3)?,
                    p(self.param4, 4)?,
                    nan_if_null(c[0]),
                    nan_if_null(c[1]),
                    nan_if_null(c[2]),
                ]
            }
            (None, None) => return Err(missing("params")),
        };
        let item = MissionItem {
            command,
            frame,
            params,
            autocontinue,
        };
        check_item(&item, AltitudePolicy::UnsetAllowed).map_err(|error| ItemError::Value {
            what: what.to_string(),
            command: cmd::label(command),
            error,
        })?;
        let mut notes = Vec::new();
        let unset_alt = super::validate::needs_position(command)
            && !cmd::is_fence(command)
            && params[6].is_nan();
        if unset_alt && self.altitude_mode == Some(3) {
            notes.push(format!(
                "{what}: QGC \"calculated above terrain\" altitude that QGC has not computed yet (param7 null); it cannot be flown as is"
            ));
        } else if unset_alt {
            notes.push(format!(
                "{what}: the altitude (param7) is null; it cannot be checked, flown or uploaded as is"
            ));
        }
        Ok(ParsedItem {
            items: vec![(item, self.do_jump_id.or(self.id))],
            notes,
        })
    }
}

#[derive(Deserialize)]
struct RawRoot {
    #[serde(rename = "fileType")]
    file_type: Option<String>,
    version: Option<i64>,
    mission: Option<RawMission>,
    #[serde(rename = "geoFence")]
    geo_fence: Option<RawFence>,
    #[serde(rename = "rallyPoints")]
    rally_points: Option<RawRally>,
    // Older `.mission` files keep the mission keys at the top level.
    #[serde(flatten)]
    legacy: RawMission,
}

#[derive(Deserialize, Default)]
struct RawMission {
    version: Option<i64>,
    #[serde(rename = "firmwareType")]
    firmware_type: Option<u8>,
    #[serde(rename = "vehicleType")]
    vehicle_type: Option<u8>,
    #[serde(rename = "cruiseSpeed")]
    cruise_speed: Option<f64>,
    #[serde(rename = "hoverSpeed")]
    hover_speed: Option<f64>,
    items: Option<Vec<ParsedItem>>,
    #[serde(rename = "plannedHomePosition")]
    planned_home: Option<serde_json::Value>,
}

#[derive(Deserialize)]
struct RawFence {
    version: Option<i64>,
    #[serde(rename = "breachReturn")]
    breach_return: Option<serde_json::Value>,
    polygons: Option<Vec<RawPolygon>>,
    circles: Option<Vec<RawCircle>>,
}

#[derive(Deserialize)]
struct RawPolygon {
    inclusion: Option<bool>,
    polygon: Vec<[f64; 2]>,
}

#[derive(Deserialize)]
struct RawCircle {
    inclusion: Option<bool>,
    circle: RawCircleInner,
}

#[derive(Deserialize)]
struct RawCircleInner {
    center: [f64; 2],
    radius: f64,
}

#[derive(Deserialize)]
struct RawRally {
    version: Option<i64>,
    points: Option<Vec<[f64; 3]>>,
}

/// Why `.plan` text cannot be read; each names the key or item and, where serde_json knows it,
/// the line.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PlanError {
    /// Not JSON (serde_json's message names the line and column).
    #[error("malformed JSON: {message}")]
    Syntax {
        /// serde_json's message.
        message: String,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
    },
    /// JSON of the wrong shape (a key of the wrong type; serde_json's message names the line).
    #[error("{message}")]
    Shape {
        /// serde_json's message.
        message: String,
        /// 1-based line.
        line: usize,
    },
    /// One `items` entry cannot be read.
    #[error("{error} (in the item ending at line {line})")]
    Item {
        /// The line where the item ends.
        line: usize,
        /// What is wrong.
        error: ItemError,
    },
    /// No `fileType`.
    #[error("missing \"fileType\" (not a QGroundControl plan file)")]
    NoFileType,
    /// Another `fileType`.
    #[error("\"fileType\" is \"{0}\", expected \"Plan\" (a QGroundControl plan file)")]
    FileType(String),
    /// A top-level `version` other than 1.
    #[error("top-level \"version\" is {0}; terraplan reads QGC plan files of version 1")]
    Version(i64),
    /// A section's `version` terraplan does not read.
    #[error("\"{key}\" is {version}; terraplan reads {what} versions 1 and 2")]
    SectionVersion {
        /// The key (`mission.version`, ...).
        key: &'static str,
        /// The version found.
        version: i64,
        /// What the section is.
        what: &'static str,
    },
    /// A required key is missing (named with its path).
    #[error("missing {0}")]
    Missing(String),
    /// `plannedHomePosition` is not three numbers.
    #[error("{0}")]
    Home(String),
    /// A DO_JUMP to no item.
    #[error("mission item {index}: DO_JUMP to doJumpId {target}, which no item has")]
    JumpTarget {
        /// The DO_JUMP's index.
        index: usize,
        /// Its param1.
        target: f64,
    },
    /// A fence polygon with fewer than 3 vertices.
    #[error("geoFence.polygons[{index}] has {count} vertices, at least 3 needed")]
    PolygonTooFew {
        /// The polygon's index.
        index: usize,
        /// Its vertex count.
        count: usize,
    },
    /// A value unset or out of range, with where it is (`geoFence.circles[0]`, ...).
    #[error("{location}: {error}")]
    Value {
        /// Where the value is.
        location: String,
        /// What is wrong.
        error: ValueError,
    },
    /// More items than a vehicle holds.
    #[error("{count} {what}; a vehicle holds at most {MAX_ITEMS}")]
    TooMany {
        /// `mission items`, `geofence items` or `rally points`.
        what: &'static str,
        /// How many.
        count: usize,
    },
}

fn parse_home(v: &serde_json::Value) -> Result<GeoPoint, PlanError> {
    let arr = match v {
        serde_json::Value::Array(a) => a.clone(),
        serde_json::Value::Object(o) => match o.get("coordinate") {
            Some(serde_json::Value::Array(a)) => a.clone(),
            _ => {
                return Err(PlanError::Home(
                    "\"plannedHomePosition\" object has no \"coordinate\" array".into(),
                ))
            }
        },
        _ => {
            return Err(PlanError::Home(
                "\"plannedHomePosition\" is neither [lat, lon, alt] nor an item".into(),
            ))
        }
    };
    let nums: Option<Vec<f64>> = arr.iter().map(|x| x.as_f64()).collect();
    match nums.as_deref() {
        Some([lat, lon, alt]) => {
            let h = GeoPoint {
                lat: *lat,
                lon: *lon,
                alt: *alt,
            };
            check_home(&h).map_err(|error| PlanError::Value {
                location: "\"plannedHomePosition\"".into(),
                error,
            })?;
            Ok(h)
        }
        _ => Err(PlanError::Home(format!(
            "\"plannedHomePosition\" must be three numbers [lat, lon, alt], found {}",
            serde_json::Value::Array(arr)
                .to_string()
                .chars()
                .take(80)
                .collect::<String>()
        ))),
    }
}

/// Every item of `items` checked ([`check_item`]); `location(i)` names item `i` in errors.
fn check_values(
    items: &[MissionItem],
    what: &'static str,
    location: impl Fn(usize) -> String,
) -> Result<(), PlanError> {
    if items.len() > MAX_ITEMS {
        return Err(PlanError::TooMany {
            what,
            count: items.len(),
        });
    }
    for (i, it) in items.iter().enumerate() {
        check_item(it, AltitudePolicy::UnsetAllowed).map_err(|error| PlanError::Value {
            location: location(i),
            error,
        })?;
    }
    Ok(())
}

/// Parse `.plan` (or older `.mission`) text. Errors name the key, the item and, for malformed
/// JSON and item problems, the line and column.
pub fn parse(text: &str) -> Result<Mission, PlanError> {
    parse_with_notes(text).map(|(m, _)| m)
}

/// Like [`parse`], also returning notes on what was read differently from the file (expanded
/// complex items, uncomputed terrain altitudes, a dropped geofence breach-return point).
///
/// Every item's values are checked ([`check_item`]): a positional item needs its latitude and
/// longitude (`null` there is refused, naming the item and its line), and every value must be in
/// range; an unset altitude (`null` param7) is read, with a note.
pub fn parse_with_notes(text: &str) -> Result<(Mission, Vec<String>), PlanError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    ITEM_FAILURE.with(|f| f.borrow_mut().take());
    let root: RawRoot = serde_json::from_str(text).map_err(|e| match e.classify() {
        serde_json::error::Category::Syntax | serde_json::error::Category::Eof => {
            PlanError::Syntax {
                message: e.to_string(),
                line: e.line(),
                column: e.column(),
            }
        }
        _ => {
            let msg = e.to_string();
            let item = ITEM_FAILURE.with(|f| f.borrow_mut().take());
            match (msg.starts_with(ITEM_ERROR), item) {
                (true, Some(error)) => PlanError::Item {
                    line: e.line(),
                    error,
                },
                _ => PlanError::Shape {
                    message: msg,
                    line: e.line(),
                },
            }
        }
    })?;
    let (m, legacy) = match root.file_type.as_deref() {
        Some("Plan") => {
            match root.version {
                Some(1) => {}
                Some(v) => return Err(PlanError::Version(v)),
                None => return Err(PlanError::Missing("top-level \"version\"".into())),
            }
            let m = root
                .mission
                .ok_or_else(|| PlanError::Missing("\"mission\" object".into()))?;
            (m, false)
        }
        Some("Mission") => (root.legacy, true),
        Some(other) => return Err(PlanError::FileType(other.chars().take(40).collect())),
        None => return Err(PlanError::NoFileType),
    };
    if !legacy {
        match m.version {
            Some(1 | 2) => {}
            Some(v) => {
                return Err(PlanError::SectionVersion {
                    key: "mission.version",
                    version: v,
                    what: "mission",
                })
            }
            None => return Err(PlanError::Missing("\"mission.version\"".into())),
        }
    }
    let prefix = if legacy { "" } else { "mission." };
    let parsed = m
        .items
        .ok_or_else(|| PlanError::Missing(format!("\"{prefix}items\"")))?;
    let home = match &m.planned_home {
        Some(v) => Some(parse_home(v)?),
        None if legacy => None,
        None => return Err(PlanError::Missing("\"mission.plannedHomePosition\"".into())),
    };
    let firmware_type = m
        .firmware_type
        .ok_or_else(|| PlanError::Missing(format!("\"{prefix}firmwareType\"")))?;
    let vehicle_type = m
        .vehicle_type
        .ok_or_else(|| PlanError::Missing(format!("\"{prefix}vehicleType\"")))?;

    let mut notes: Vec<String> = parsed.iter().flat_map(|p| p.notes.clone()).collect();
    let flat: Vec<(MissionItem, Option<i64>)> = parsed.into_iter().flat_map(|p| p.items).collect();
    let mut items: Vec<MissionItem> = flat.iter().map(|(i, _)| *i).collect();
    // DO_JUMP param1 names a doJumpId; renumber it to the target's index + 1.
    if items.iter().any(|i| i.command == cmd::DO_JUMP) {
        let ids: BTreeMap<i64, usize> = flat
            .iter()
            .enumerate()
            .filter_map(|(idx, (_, id))| id.map(|id| (id, idx)))
            .collect();
        for (idx, it) in items.iter_mut().enumerate() {
            if it.command == cmd::DO_JUMP {
                let target = it.params[0];
                let found = (target.is_finite() && target.fract() == 0.0)
                    .then(|| ids.get(&(target as i64)))
                    .flatten();
                match found {
                    Some(&t) => it.params[0] = (t + 1) as f64,
                    None => return Err(PlanError::JumpTarget { index: idx, target }),
                }
            }
        }
    }
    check_values(&items, "mission items", |i| {
        format!("mission item {i} (doJumpId {})", i + 1)
    })?;

    let mut fence = Vec::new();
    if let Some(f) = root.geo_fence {
        if f.breach_return.as_ref().is_some_and(|v| !v.is_null()) {
            notes.push(
                "geoFence.breachReturn is not kept (terraplan's mission model has no breach-return point)"
                    .to_string(),
            );
        }
        match f.version {
            Some(1 | 2) | None => {}
            Some(v) => {
                return Err(PlanError::SectionVersion {
                    key: "geoFence.version",
                    version: v,
                    what: "geofence",
                })
            }
        }
        for (pi, p) in f.polygons.unwrap_or_default().into_iter().enumerate() {
            if p.polygon.len() < 3 {
                return Err(PlanError::PolygonTooFew {
                    index: pi,
                    count: p.polygon.len(),
                });
            }
            let command = if p.inclusion.unwrap_or(true) {
                FENCE_POLYGON_INCLUSION
            } else {
                FENCE_POLYGON_EXCLUSION
            };
            let n = p.polygon.len() as f64;
            for [lat, lon] in p.polygon {
                fence.push(MissionItem {
                    command,
                    frame: frame::GLOBAL,
                    params: [n, 0.0, 0.0, 0.0, lat, lon, 0.0],
                    autocontinue: false,
                });
            }
        }
        for c in f.circles.unwrap_or_default() {
            let command = if c.inclusion.unwrap_or(true) {
                FENCE_CIRCLE_INCLUSION
            } else {
                FENCE_CIRCLE_EXCLUSION
            };
            let [lat, lon] = c.circle.center;
            fence.push(MissionItem {
                command,
                frame: frame::GLOBAL,
                params: [c.circle.radius, 0.0, 0.0, 0.0, lat, lon, 0.0],
                autocontinue: false,
            });
        }
    }
    let mut rally = Vec::new();
    if let Some(r) = root.rally_points {
        match r.version {
            Some(1 | 2) | None => {}
            Some(v) => {
                return Err(PlanError::SectionVersion {
                    key: "rallyPoints.version",
                    version: v,
                    what: "rally point",
                })
            }
        }
        for [lat, lon, alt] in r.points.unwrap_or_default() {
            rally.push(MissionItem {
                command: cmd::NAV_RALLY_POINT,
                frame: frame::GLOBAL_RELATIVE_ALT,
                params: [0.0, 0.0, 0.0, 0.0, lat, lon, alt],
                autocontinue: false,
            });
        }
    }
    check_values(&fence, "geofence items", |i| format!("geofence item {i}"))?;
    check_values(&rally, "rally points", |i| {
        format!("rallyPoints.points[{i}]")
    })?;

    let mission = Mission {
        firmware: Firmware::from_mav_autopilot(firmware_type),
        vehicle: Vehicle::from_mav_type(vehicle_type),
        home,
        cruise_speed: m.cruise_speed,
        hover_speed: m.hover_speed,
        items,
        fence,
        rally,
    };
    Ok((mission, notes))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Mission {
        Mission {
            firmware: Firmware::Px4,
            vehicle: Vehicle::Copter,
            home: Some(GeoPoint {
                lat: 47.3977507,
                lon: 8.5456075,
                alt: 488.93101752001763,
            }),
            cruise_speed: Some(15.0),
            hover_speed: Some(5.0),
            items: vec![
                MissionItem {
                    params: [15.0, 0.0, 0.0, f64::NAN, 47.3977507, 8.5456075, 50.0],
                    ..MissionItem::nav(cmd::NAV_TAKEOFF, 3, 0.0, 0.0, 0.0)
                },
                MissionItem::nav(cmd::NAV_WAYPOINT, 3, 47.39777106, 8.5466122, 50.0),
                MissionItem {
                    command: 20,
                    frame: 2,
                    params: [0.0; 7],
                    autocontinue: true,
                },
            ],
            fence: vec![],
            rally: vec![],
        }
    }

    #[test]
    fn numbers_are_shortest_round_trip_without_exponent() {
        assert_eq!(fmt_json_num(15.0), "15");
        assert_eq!(fmt_json_num(-0.0), "0");
        assert_eq!(fmt_json_num(47.39777106), "47.39777106");
        assert_eq!(fmt_json_num(1e-7), "0.0000001");
        assert_eq!(fmt_json_num(f64::NAN), "null");
        assert_eq!(fmt_json_num(488.93101752001763), "488.93101752001763");
    }

    #[test]
    fn writer_formats_like_qgc() {
        let text = to_string(&sample()).unwrap();
        assert!(text.starts_with("{\n    \"fileType\": \"Plan\",\n    \"geoFence\": {\n        \"circles\": [\n        ],\n"));
        assert!(text.contains("\n                \"params\": [\n                    15,\n                    0,\n                    0,\n                    null,\n                    47.3977507,\n"));
        assert!(text.contains("\"AltitudeMode\": 1,"));
        assert!(text.ends_with("    \"version\": 1\n}\n"));
        // RTL has no coordinate: no altitude keys for it.
        assert_eq!(text.matches("\"AltitudeMode\"").count(), 2);
    }

    #[test]
    fn write_then_read_is_identity() {
        let m = sample();
        let back = parse(&to_string(&m).unwrap()).unwrap();
        assert_eq!(back.items.len(), 3);
        assert!(back.items[0].params[3].is_nan());
        assert_eq!(back.home, m.home);
        assert_eq!(back.items[1], m.items[1]);
        assert_eq!(back.items[2], m.items[2]);
        assert_eq!(back.firmware, Firmware::Px4);
    }

    #[test]
    fn errors_name_the_problem_and_line() {
        let bad = to_string(&sample())
            .unwrap()
            .replace("\"command\": 16,", "");
        let e = parse(&bad).unwrap_err().to_string();
        assert!(
            e.contains("missing \"command\"") && e.contains("line "),
            "{e}"
        );
        let e = parse("{\"fileType\": \"Plan\", \"version\": 1,")
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("malformed JSON") && e.contains("line 1"),
            "{e}"
        );
        let e = parse(
            &to_string(&sample())
                .unwrap()
                .replace("    \"version\": 1\n}", "    \"version\": 7\n}"),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("\"version\" is 7"), "{e}");
        let e = parse("{\"fileType\": \"Plan\", \"version\": 1}")
            .unwrap_err()
            .to_string();
        assert!(e.contains("missing \"mission\""), "{e}");
    }

    #[test]
    fn do_jump_to_no_item_is_refused_on_write() {
        let mut m = sample();
        m.items.push(MissionItem {
            command: cmd::DO_JUMP,
            frame: 2,
            params: [9.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            autocontinue: true,
        });
        assert!(to_string(&m)
            .unwrap_err()
            .to_string()
            .contains("DO_JUMP to 9"));
        m.items[3].params[0] = 2.0;
        let back = parse(&to_string(&m).unwrap()).unwrap();
        assert!((back.items[3].params[0] - 2.0).abs() < 1e-12);
    }

    #[test]
    fn fence_and_rally_round_trip() {
        let mut m = sample();
        for (lat, lon) in [(47.0, 8.0), (47.1, 8.0), (47.1, 8.1)] {
            m.fence.push(MissionItem {
                command: FENCE_POLYGON_INCLUSION,
                frame: 0,
                params: [3.0, 0.0, 0.0, 0.0, lat, lon, 0.0],
                autocontinue: false,
            });
        }
        m.fence.push(MissionItem {
            command: FENCE_CIRCLE_EXCLUSION,
            frame: 0,
            params: [25.5, 0.0, 0.0, 0.0, 47.05, 8.05, 0.0],
            autocontinue: false,
        });
        m.rally.push(MissionItem {
            autocontinue: false,
            ..MissionItem::nav(cmd::NAV_RALLY_POINT, 3, 47.02, 8.02, 30.0)
        });
        let back = parse(&to_string(&m).unwrap()).unwrap();
        assert_eq!(back.fence, m.fence);
        assert_eq!(back.rally, m.rally);
    }
}
