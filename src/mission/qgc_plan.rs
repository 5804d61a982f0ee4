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

use super::{cmd, frame, Firmware, GeoPoint, Mission, MissionItem, Vehicle};

/// Fence vertex of an inclusion polygon (MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION).
pub const FENCE_POLYGON_INCLUSION: u16 = 5001;
/// Fence vertex of an exclusion polygon (MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION).
pub const FENCE_POLYGON_EXCLUSION: u16 = 5002;
/// Inclusion fence circle (MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION).
pub const FENCE_CIRCLE_INCLUSION: u16 = 5003;
/// Exclusion fence circle (MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION).
pub const FENCE_CIRCLE_EXCLUSION: u16 = 5004;

/// QGC's default cruise speed (m/s), written when the mission has none.
pub const DEFAULT_CRUISE_SPEED: f64 = 15.0;
/// QGC's default hover speed (m/s), written when the mission has none.
pub const DEFAULT_HOVER_SPEED: f64 = 5.0;

// ---------------------------------------------------------------------------------------------
// A small JSON tree written the way Qt's QJsonDocument::Indented does.

/// A JSON value with a writer that formats like QGroundControl (Qt) does.
#[derive(Debug, Clone)]
pub(crate) enum Json {
    /// `null`.
    Null,
    /// `true` / `false`.
    Bool(bool),
    /// A number; non-finite values are written as `null`.
    Num(f64),
    /// A string.
    Str(String),
    /// An array.
    Arr(Vec<Json>),
    /// An object; keys are written sorted.
    Obj(BTreeMap<String, Json>),
}

impl Json {
    /// An object from `(key, value)` pairs.
    pub(crate) fn obj<I: IntoIterator<Item = (&'static str, Json)>>(pairs: I) -> Json {
        Json::Obj(pairs.into_iter().map(|(k, v)| (k.to_string(), v)).collect())
    }

    /// A number array.
    pub(crate) fn nums(v: &[f64]) -> Json {
        Json::Arr(v.iter().map(|&x| Json::Num(x)).collect())
    }

    /// The whole document, 4-space indented, ending in a newline.
    pub(crate) fn to_document(&self) -> String {
        let mut out = String::new();
        self.write(&mut out, 0);
        out.push('\n');
        out
    }

    fn write(&self, out: &mut String, level: usize) {
        match self {
            Json::Null => out.push_str("null"),
            Json::Bool(b) => out.push_str(if *b { "true" } else { "false" }),
            Json::Num(x) => out.push_str(&fmt_json_num(*x)),
            Json::Str(s) => write_json_str(out, s),
            Json::Arr(items) => {
                out.push_str("[\n");
                for (i, v) in items.iter().enumerate() {
                    indent(out, level + 1);
                    v.write(out, level + 1);
                    if i + 1 < items.len() {
                        out.push(',');
                    }
                    out.push('\n');
                }
                indent(out, level);
                out.push(']');
            }
            Json::Obj(map) => {
                out.push_str("{\n");
                for (i, (k, v)) in map.iter().enumerate() {
                    indent(out, level + 1);
                    write_json_str(out, k);
                    out.push_str(": ");
                    v.write(out, level + 1);
                    if i + 1 < map.len() {
                        out.push(',');
                    }
                    out.push('\n');
                }
                indent(out, level);
                out.push('}');
            }
        }
    }
}

fn indent(out: &mut String, level: usize) {
    for _ in 0..level {
        out.push_str("    ");
    }
}

/// Shortest decimal that reads back to the same `f64` (no exponent), `null` when not finite.
pub(crate) fn fmt_json_num(x: f64) -> String {
    if !x.is_finite() {
        return "null".to_string();
    }
    if x == 0.0 {
        // Also turns -0 into 0.
        return "0".to_string();
    }
    format!("{x}")
}

fn write_json_str(out: &mut String, s: &str) {
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            '\t' => out.push_str("\\t"),
            c if (c as u32) < 0x20 => out.push_str(&format!("\\u{:04x}", c as u32)),
            c => out.push(c),
        }
    }
    out.push('"');
}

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

fn fence_json(fence: &[MissionItem]) -> Result<Json, String> {
    let mut polygons = Vec::new();
    let mut circles = Vec::new();
    let mut i = 0;
    while i < fence.len() {
        let it = &fence[i];
        match it.command {
            FENCE_POLYGON_INCLUSION | FENCE_POLYGON_EXCLUSION => {
                let n = it.params[0];
                if !(n.is_finite() && n >= 3.0 && n.fract() == 0.0) {
                    return Err(format!(
                        "fence item {i}: polygon vertex with vertex count {n} (param1 must be >= 3)"
                    ));
                }
                let n = n as usize;
                if i + n > fence.len() || fence[i..i + n].iter().any(|v| v.command != it.command) {
                    return Err(format!(
                        "fence item {i}: polygon of {n} vertices is not followed by {n} vertices of the same kind"
                    ));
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
                return Err(format!(
                    "fence item {i}: MAV_CMD {other} is not a fence polygon vertex or circle"
                ))
            }
        }
    }
    Ok(Json::obj([
        ("circles", Json::Arr(circles)),
        ("polygons", Json::Arr(polygons)),
        ("version", Json::Num(2.0)),
    ]))
}

fn rally_json(rally: &[MissionItem]) -> Result<Json, String> {
    let mut points = Vec::new();
    for (i, it) in rally.iter().enumerate() {
        if it.command != cmd::NAV_RALLY_POINT {
            return Err(format!(
                "rally item {i}: MAV_CMD {} is not a rally point (5100)",
                it.command
            ));
        }
        if frame::normalise(it.frame) != frame::GLOBAL_RELATIVE_ALT {
            return Err(format!(
                "rally item {i}: frame {} (QGC .plan rally points are relative to home, frame 3)",
                it.frame
            ));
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
/// cannot be written as QGC geofence polygons/circles or rally points.
pub fn to_string(mission: &Mission) -> Result<String, String> {
    let n = mission.items.len();
    for (i, it) in mission.items.iter().enumerate() {
        let t = it.params[0];
        if it.command == cmd::DO_JUMP && !(t.fract() == 0.0 && t >= 1.0 && t <= n as f64) {
            return Err(format!(
                "mission item {i}: DO_JUMP to {t}, but a jump target is an item number 1..={n} (item index + 1, the doJumpId)"
            ));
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

/// Marks errors raised after a whole item was read: serde_json then reports the position just
/// past the item, which [`parse`] rewords as "in the item ending at line N".
const ITEM_ERROR: &str = "\u{1}item:";

impl<'de> Deserialize<'de> for ParsedItem {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let raw = RawItem::deserialize(d)?;
        raw.convert()
            .map_err(|m| D::Error::custom(format!("{ITEM_ERROR}{m}")))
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

    fn convert(self) -> Result<ParsedItem, String> {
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
                    ("survey" | "CorridorScan", _) => Err(format!(
                        "ComplexItem \"{ty}\" ({what}) has no (or empty) TransectStyleComplexItem.Items, so its waypoints exist only as QGC's survey settings; open and save it in QGroundControl 4 so it writes them"
                    )),
                    _ => Err(format!(
                        "ComplexItem \"{ty}\" ({what}) cannot be read: terraplan expands only \"survey\" and \"CorridorScan\" items; convert it to simple waypoints in QGroundControl first"
                    )),
                }
            }
            Some(other) => Err(format!(
                "{what}: unknown item type \"{other}\" (expected SimpleItem or ComplexItem)"
            )),
            None => Err(format!("{what}: missing \"type\"")),
        }
    }

    fn simple(self, what: &str) -> Result<ParsedItem, String> {
        let command = self
            .command
            .ok_or_else(|| format!("SimpleItem ({what}) is missing \"command\""))?;
        let frame = self
            .frame
            .ok_or_else(|| format!("SimpleItem ({what}) is missing \"frame\""))?;
        let autocontinue = self
            .auto_continue
            .ok_or_else(|| format!("SimpleItem ({what}) is missing \"autoContinue\""))?;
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
                    return Err(format!(
                        "SimpleItem ({what}): \"params\" has {} entries, expected 7",
                        p.len()
                    ));
                }
                let mut out = [0.0; 7];
                for (o, v) in out.iter_mut().zip(p) {
                    *o = nan_if_null(v);
                }
                out
            }
            (None, Some(c)) => {
                if c.len() != 3 {
                    return Err(format!(
                        "item ({what}): \"coordinate\" has {} entries, expected 3",
                        c.len()
                    ));
                }
                // Missing params are 0, `null` is NaN.
                let p = |v: Option<serde_json::Value>, k: usize| match v {
                    None => Ok(0.0),
                    Some(serde_json::Value::Null) => Ok(f64::NAN),
                    Some(x) => x
                        .as_f64()
                        .ok_or_else(|| format!("item ({what}): \"param{k}\" is {x}, not a number")),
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
            (None, None) => return Err(format!("SimpleItem ({what}) is missing \"params\"")),
        };
        let mut notes = Vec::new();
        if self.altitude_mode == Some(3) && params[6].is_nan() {
            notes.push(format!(
                "{what}: QGC \"calculated above terrain\" altitude that QGC has not computed yet (param7 null); it cannot be flown as is"
            ));
        }
        Ok(ParsedItem {
            items: vec![(
                MissionItem {
                    command,
                    frame,
                    params,
                    autocontinue,
                },
                self.do_jump_id.or(self.id),
            )],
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

fn parse_home(v: &serde_json::Value) -> Result<GeoPoint, String> {
    let arr = match v {
        serde_json::Value::Array(a) => a.clone(),
        serde_json::Value::Object(o) => match o.get("coordinate") {
            Some(serde_json::Value::Array(a)) => a.clone(),
            _ => return Err("\"plannedHomePosition\" object has no \"coordinate\" array".into()),
        },
        _ => return Err("\"plannedHomePosition\" is neither [lat, lon, alt] nor an item".into()),
    };
    let nums: Option<Vec<f64>> = arr.iter().map(|x| x.as_f64()).collect();
    match nums.as_deref() {
        Some([lat, lon, alt]) => Ok(GeoPoint {
            lat: *lat,
            lon: *lon,
            alt: *alt,
        }),
        _ => Err(format!(
            "\"plannedHomePosition\" must be three numbers [lat, lon, alt], found {}",
            serde_json::Value::Array(arr)
        )),
    }
}

fn check_lat_lon(items: &[MissionItem], what: &str) -> Result<(), String> {
    for (i, it) in items.iter().enumerate() {
        if cmd::has_position(it.command) {
            let (lat, lon) = (it.lat(), it.lon());
            if (lat.is_finite() && !(-90.0..=90.0).contains(&lat))
                || (lon.is_finite() && !(-180.0..=180.0).contains(&lon))
            {
                return Err(format!(
                    "{what} {i} (doJumpId {}): latitude {lat} / longitude {lon} out of range",
                    i + 1
                ));
            }
        }
    }
    Ok(())
}

/// Parse `.plan` (or older `.mission`) text. Errors name the key, the item and, for malformed
/// JSON and item problems, the line and column.
pub fn parse(text: &str) -> Result<Mission, String> {
    parse_with_notes(text).map(|(m, _)| m)
}

/// Like [`parse`], also returning notes on what was read differently from the file (expanded
/// complex items, uncomputed terrain altitudes, a dropped geofence breach-return point).
pub fn parse_with_notes(text: &str) -> Result<(Mission, Vec<String>), String> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let root: RawRoot = serde_json::from_str(text).map_err(|e| match e.classify() {
        serde_json::error::Category::Syntax | serde_json::error::Category::Eof => {
            format!("malformed JSON: {e}")
        }
        _ => {
            let msg = e.to_string();
            match msg.strip_prefix(ITEM_ERROR) {
                Some(rest) => {
                    let rest = rest.rsplit_once(" at line ").map_or(rest, |(m, _)| m);
                    format!("{rest} (in the item ending at line {})", e.line())
                }
                None => msg,
            }
        }
    })?;
    let (m, legacy) = match root.file_type.as_deref() {
        Some("Plan") => {
            match root.version {
                Some(1) => {}
                Some(v) => {
                    return Err(format!(
                        "top-level \"version\" is {v}; terraplan reads QGC plan files of version 1"
                    ))
                }
                None => return Err("missing top-level \"version\"".into()),
            }
            let m = root
                .mission
                .ok_or_else(|| "missing \"mission\" object".to_string())?;
            (m, false)
        }
        Some("Mission") => (root.legacy, true),
        Some(other) => {
            return Err(format!(
                "\"fileType\" is \"{other}\", expected \"Plan\" (a QGroundControl plan file)"
            ))
        }
        None => return Err("missing \"fileType\" (not a QGroundControl plan file)".into()),
    };
    if !legacy {
        match m.version {
            Some(1 | 2) => {}
            Some(v) => {
                return Err(format!(
                    "\"mission.version\" is {v}; terraplan reads mission versions 1 and 2"
                ))
            }
            None => return Err("missing \"mission.version\"".into()),
        }
    }
    let prefix = if legacy { "" } else { "mission." };
    let parsed = m
        .items
        .ok_or_else(|| format!("missing \"{prefix}items\""))?;
    let home = match &m.planned_home {
        Some(v) => Some(parse_home(v)?),
        None if legacy => None,
        None => return Err("missing \"mission.plannedHomePosition\"".into()),
    };
    let firmware_type = m
        .firmware_type
        .ok_or_else(|| format!("missing \"{prefix}firmwareType\""))?;
    let vehicle_type = m
        .vehicle_type
        .ok_or_else(|| format!("missing \"{prefix}vehicleType\""))?;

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
                    None => {
                        return Err(format!(
                            "mission item {idx}: DO_JUMP to doJumpId {target}, which no item has"
                        ))
                    }
                }
            }
        }
    }
    check_lat_lon(&items, "mission item")?;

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
                return Err(format!(
                    "\"geoFence.version\" is {v}; terraplan reads geofence versions 1 and 2"
                ))
            }
        }
        for (pi, p) in f.polygons.unwrap_or_default().into_iter().enumerate() {
            if p.polygon.len() < 3 {
                return Err(format!(
                    "geoFence.polygons[{pi}] has {} vertices, at least 3 needed",
                    p.polygon.len()
                ));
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
                return Err(format!(
                    "\"rallyPoints.version\" is {v}; terraplan reads rally point versions 1 and 2"
                ))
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
    check_lat_lon(&fence, "geofence item")?;
    check_lat_lon(&rally, "rally point")?;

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
        let e = parse(&bad).unwrap_err();
        assert!(
            e.contains("missing \"command\"") && e.contains("line "),
            "{e}"
        );
        let e = parse("{\"fileType\": \"Plan\", \"version\": 1,").unwrap_err();
        assert!(
            e.starts_with("malformed JSON") && e.contains("line 1"),
            "{e}"
        );
        let e = parse(
            &to_string(&sample())
                .unwrap()
                .replace("    \"version\": 1\n}", "    \"version\": 7\n}"),
        )
        .unwrap_err();
        assert!(e.contains("\"version\" is 7"), "{e}");
        let e = parse("{\"fileType\": \"Plan\", \"version\": 1}").unwrap_err();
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
        assert!(to_string(&m).unwrap_err().contains("DO_JUMP to 9"));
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
