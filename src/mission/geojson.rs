//! GeoJSON export (RFC 7946; write only) of a mission and the planner's extras.
//!
//! One `FeatureCollection` with features distinguished by the `kind` property:
//! * `home`: Point (with altitude AMSL when known);
//! * `mission`: LineString of the positional items in order: the straight legs as flown, with
//!   altitudes AMSL when every point's altitude is known (frames 0/5, or 3/6 with a home),
//!   otherwise 2-D with `"altitudes": "omitted"`;
//! * `waypoint`: a Point per positional item with `seq` (as on the vehicle, home = 0), `command`,
//!   `command_name`, `frame`, `alt` (in the item's frame) and `alt_amsl` (or null);
//! * `path`: the planned spline from [`ExportExtras::path`], 3-D, altitudes AMSL;
//! * `checkpoint`: a Point per checkpoint with `name` and `radius_m`, and `checkpoint_radius`: the
//!   Rc circle as a Polygon (72 vertices);
//! * `fence` (Polygon, `inclusion`), `fence_circle` (Polygon, `radius_m`, `inclusion`), `rally`.
//!
//! Coordinates are rounded to 1e-8 degrees and altitudes to centimetres so the output is
//! deterministic across platforms; keys are sorted.

use std::collections::BTreeMap;

use super::export::{amsl_of, circle, command_name, drawable, fence_shapes, r2, r8, ExportExtras};
use super::json::Json;
use super::{Mission, MissionItem};

fn point(lat: f64, lon: f64, alt: Option<f64>) -> Json {
    match alt {
        Some(a) => Json::nums(&[r8(lon), r8(lat), r2(a)]),
        None => Json::nums(&[r8(lon), r8(lat)]),
    }
}

fn feature(geometry: Json, props: BTreeMap<String, Json>) -> Json {
    Json::obj([
        ("geometry", geometry),
        ("properties", Json::Obj(props)),
        ("type", Json::Str("Feature".into())),
    ])
}

fn geom(kind: &str, coordinates: Json) -> Json {
    Json::obj([
        ("coordinates", coordinates),
        ("type", Json::Str(kind.into())),
    ])
}

fn props<I: IntoIterator<Item = (&'static str, Json)>>(pairs: I) -> BTreeMap<String, Json> {
    pairs.into_iter().map(|(k, v)| (k.to_string(), v)).collect()
}

fn opt_num(v: Option<f64>) -> Json {
    v.map(|x| Json::Num(r2(x))).unwrap_or(Json::Null)
}

/// A Polygon's coordinates from a ring of `[lat, lon]`; `close` repeats the first vertex.
fn ring(pts: &[[f64; 2]], close: bool) -> Json {
    let mut ring: Vec<Json> = pts.iter().map(|p| point(p[0], p[1], None)).collect();
    if let (true, Some(first)) = (close, pts.first()) {
        ring.push(point(first[0], first[1], None));
    }
    Json::Arr(vec![Json::Arr(ring)])
}

/// The GeoJSON text for a mission and the planner's extras.
pub fn to_string(mission: &Mission, extras: &ExportExtras, title: &str) -> String {
    let home = mission.home.as_ref();
    let mut features = Vec::new();
    if let Some(h) = home {
        features.push(feature(
            geom(
                "Point",
                point(h.lat, h.lon, h.alt.is_finite().then_some(h.alt)),
            ),
            props([
                ("kind", Json::Str("home".into())),
                ("alt_amsl", opt_num(h.alt.is_finite().then_some(h.alt))),
            ]),
        ));
    }
    let flown: Vec<(usize, &MissionItem)> = mission
        .items
        .iter()
        .enumerate()
        .filter(|(_, it)| drawable(it))
        .collect();
    let amsl: Vec<Option<f64>> = flown.iter().map(|(_, it)| amsl_of(it, home)).collect();
    let all_known = amsl.iter().all(Option::is_some);
    if flown.len() >= 2 {
        let coords = flown
            .iter()
            .zip(&amsl)
            .map(|((_, it), a)| point(it.lat(), it.lon(), if all_known { *a } else { None }))
            .collect();
        features.push(feature(
            geom("LineString", Json::Arr(coords)),
            props([
                ("kind", Json::Str("mission".into())),
                (
                    "altitudes",
                    Json::Str(if all_known { "amsl" } else { "omitted" }.into()),
                ),
            ]),
        ));
    }
    for ((i, it), a) in flown.iter().zip(&amsl) {
        features.push(feature(
            geom("Point", point(it.lat(), it.lon(), *a)),
            props([
                ("kind", Json::Str("waypoint".into())),
                ("seq", Json::Num((*i + 1) as f64)),
                ("command", Json::Num(f64::from(it.command))),
                ("command_name", Json::Str(command_name(it.command))),
                ("frame", Json::Num(f64::from(it.frame))),
                ("alt", opt_num(it.alt().is_finite().then_some(it.alt()))),
                ("alt_amsl", opt_num(*a)),
            ]),
        ));
    }
    if !extras.path.is_empty() {
        let coords = extras
            .path
            .iter()
            .map(|p| point(p[0], p[1], Some(p[2])))
            .collect();
        features.push(feature(
            geom("LineString", Json::Arr(coords)),
            props([("kind", Json::Str("path".into()))]),
        ));
    }
    for c in &extras.checkpoints {
        features.push(feature(
            geom("Point", point(c.lat, c.lon, None)),
            props([
                ("kind", Json::Str("checkpoint".into())),
                ("name", Json::Str(c.name.clone())),
                ("radius_m", opt_num(extras.radius)),
            ]),
        ));
        if let Some(r) = extras.radius.filter(|r| r.is_finite() && *r > 0.0) {
            features.push(feature(
                geom("Polygon", ring(&circle(c.lat, c.lon, r, 72), false)),
                props([
                    ("kind", Json::Str("checkpoint_radius".into())),
                    ("name", Json::Str(c.name.clone())),
                    ("radius_m", Json::Num(r2(r))),
                ]),
            ));
        }
    }
    let (polys, circles) = fence_shapes(&mission.fence);
    for (inclusion, pts) in polys {
        features.push(feature(
            geom("Polygon", ring(&pts, true)),
            props([
                ("kind", Json::Str("fence".into())),
                ("inclusion", Json::Bool(inclusion)),
            ]),
        ));
    }
    for (inclusion, lat, lon, r) in circles {
        features.push(feature(
            geom("Polygon", ring(&circle(lat, lon, r, 72), false)),
            props([
                ("kind", Json::Str("fence_circle".into())),
                ("inclusion", Json::Bool(inclusion)),
                ("radius_m", Json::Num(r2(r))),
            ]),
        ));
    }
    for it in &mission.rally {
        features.push(feature(
            geom("Point", point(it.lat(), it.lon(), None)),
            props([
                ("kind", Json::Str("rally".into())),
                ("frame", Json::Num(f64::from(it.frame))),
                ("alt", opt_num(it.alt().is_finite().then_some(it.alt()))),
            ]),
        ));
    }
    Json::obj([
        ("features", Json::Arr(features)),
        ("name", Json::Str(title.into())),
        ("type", Json::Str("FeatureCollection".into())),
    ])
    .to_document()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::export::EARTH_RADIUS;
    use crate::mission::{cmd, frame, GeoPoint};

    #[test]
    fn relative_altitudes_become_amsl_with_home() {
        let m = Mission {
            home: Some(GeoPoint {
                lat: 40.0,
                lon: -105.0,
                alt: 2500.0,
            }),
            items: vec![
                MissionItem::nav(
                    cmd::NAV_WAYPOINT,
                    frame::GLOBAL_RELATIVE_ALT,
                    40.0,
                    -105.0,
                    100.0,
                ),
                MissionItem::nav(cmd::NAV_WAYPOINT, frame::GLOBAL, 40.001, -105.0, 2700.0),
            ],
            ..Mission::default()
        };
        let text = to_string(&m, &ExportExtras::default(), "t");
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        let line = &v["features"][1];
        assert_eq!(line["properties"]["kind"], "mission");
        assert_eq!(line["geometry"]["coordinates"][0][2], 2600.0);
        assert_eq!(line["geometry"]["coordinates"][1][2], 2700.0);
    }

    #[test]
    fn circle_has_the_radius() {
        let pts = circle(40.0, -105.0, 100.0, 8);
        assert_eq!(pts.len(), 9);
        let dlat_m = (pts[0][0] - 40.0).to_radians() * EARTH_RADIUS;
        assert!((dlat_m - 100.0).abs() < 0.01, "{dlat_m}");
        let dlon_m = (pts[2][1] + 105.0).to_radians() * EARTH_RADIUS * 40f64.to_radians().cos();
        assert!((dlon_m - 100.0).abs() < 0.01, "{dlon_m}");
    }
}
