//! What the GeoJSON and KML exports share: the planner's extras they draw and the geometry
//! helpers (rounding, drawable items, circles, fence shapes, altitudes AMSL). Depends on the
//! mission model only.

use super::{cmd, frame, GeoPoint, MissionItem};

/// A checkpoint drawn in the GeoJSON and KML exports.
#[derive(Debug, Clone, PartialEq)]
pub struct ExportCheckpoint {
    /// Label (e.g. `"C3"`).
    pub name: String,
    /// Latitude, degrees.
    pub lat: f64,
    /// Longitude, degrees.
    pub lon: f64,
}

/// What the planner knows beyond the mission itself, drawn by the GeoJSON and KML exports
/// (ignored by `.plan` and `.waypoints`). `ExportExtras::default()` adds nothing.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ExportExtras {
    /// The planned spline as `[lat, lon, alt AMSL]` samples (degrees, degrees, metres); empty
    /// when there is none. Drawn as a separate line from the straight legs actually flown.
    pub path: Vec<[f64; 3]>,
    /// Checkpoints, in input order.
    pub checkpoints: Vec<ExportCheckpoint>,
    /// The camera radius Rc around each checkpoint, metres.
    pub radius: Option<f64>,
    /// A title for the document (KML `<name>`, GeoJSON `name`); defaults to the file stem.
    pub title: Option<String>,
}

/// Altitude AMSL of a positional item when it follows from the item alone (frames 0/5) or from
/// the mission's home (frames 3/6); `None` for terrain frames, unknown frames or a NaN altitude.
pub(crate) fn amsl_of(item: &MissionItem, home: Option<&GeoPoint>) -> Option<f64> {
    let alt = item.alt();
    if !alt.is_finite() {
        return None;
    }
    match frame::normalise(item.frame) {
        frame::GLOBAL => Some(alt),
        frame::GLOBAL_RELATIVE_ALT => home.filter(|h| h.alt.is_finite()).map(|h| h.alt + alt),
        _ => None,
    }
}

/// Mean Earth radius used for drawing circles, metres.
pub(crate) const EARTH_RADIUS: f64 = 6_371_008.8;

/// Degrees rounded to 1e-8.
pub(crate) fn r8(x: f64) -> f64 {
    (x * 1e8).round() / 1e8
}

/// Metres rounded to centimetres.
pub(crate) fn r2(x: f64) -> f64 {
    (x * 100.0).round() / 100.0
}

/// A short name for a MAV_CMD in export labels: [`cmd::name`] without its `NAV_` prefix
/// (`"WAYPOINT"`, `"DO_JUMP"`), `"MAV_CMD <n>"` for others.
pub(crate) fn command_name(c: u16) -> String {
    match cmd::name(c) {
        Some(n) => n.strip_prefix("NAV_").unwrap_or(n).to_string(),
        None => format!("MAV_CMD {c}"),
    }
}

/// True when the item has a drawable position (positional, and not the `0, 0` that ArduPilot
/// uses for "here" in takeoff and land items).
pub(crate) fn drawable(it: &MissionItem) -> bool {
    it.is_positional() && !(it.lat() == 0.0 && it.lon() == 0.0)
}

/// `n` points (`[lat, lon]`) of a circle of `radius` metres around `(lat, lon)`, closed (the
/// first point repeats at the end).
pub(crate) fn circle(lat: f64, lon: f64, radius: f64, n: usize) -> Vec<[f64; 2]> {
    let dlat = (radius / EARTH_RADIUS).to_degrees();
    let dlon = dlat / lat.to_radians().cos().max(1e-6);
    (0..=n)
        .map(|k| {
            let t = std::f64::consts::TAU * (k % n) as f64 / n as f64;
            [r8(lat + dlat * t.cos()), r8(lon + dlon * t.sin())]
        })
        .collect()
}

/// Fence polygons (`inclusion`, `[lat, lon]` vertices) and circles (`inclusion`, lat, lon,
/// radius) of a mission's fence items; malformed groups are skipped.
#[allow(clippy::type_complexity)]
pub(crate) fn fence_shapes(
    fence: &[MissionItem],
) -> (Vec<(bool, Vec<[f64; 2]>)>, Vec<(bool, f64, f64, f64)>) {
    let mut polys = Vec::new();
    let mut circles = Vec::new();
    let mut i = 0;
    while i < fence.len() {
        let it = &fence[i];
        match it.command {
            cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION | cmd::NAV_FENCE_POLYGON_VERTEX_EXCLUSION => {
                let n = it.params[0];
                let n = if n.is_finite() && n >= 1.0 {
                    n as usize
                } else {
                    1
                };
                let end = (i + n).min(fence.len());
                let pts = fence[i..end].iter().map(|v| [v.lat(), v.lon()]).collect();
                polys.push((it.command == cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION, pts));
                i = end;
            }
            cmd::NAV_FENCE_CIRCLE_INCLUSION | cmd::NAV_FENCE_CIRCLE_EXCLUSION => {
                circles.push((
                    it.command == cmd::NAV_FENCE_CIRCLE_INCLUSION,
                    it.lat(),
                    it.lon(),
                    it.params[0],
                ));
                i += 1;
            }
            _ => i += 1,
        }
    }
    (polys, circles)
}
