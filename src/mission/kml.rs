//! KML export (write only) for Google Earth, with absolute altitudes.
//!
//! The document holds: the mission's straight legs as flown (`altitudeMode absolute`, extruded to
//! the ground, when every altitude AMSL is known; `relativeToGround` when all items are in the
//! terrain frame; otherwise clamped to the ground with a note), a folder of waypoints (each with
//! its own altitude mode), the planned spline (absolute) when given, checkpoints with their Rc
//! circles (clamped to the ground), the geofence, rally points and home.
//!
//! Coordinates are written as `lon,lat,alt` with 8 decimals for degrees and 2 for metres.

use std::fmt::Write as _;

use super::export::{amsl_of, circle, command_name, drawable, fence_shapes, ExportExtras};
use super::{frame, Mission};

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn coord(lat: f64, lon: f64, alt: f64) -> String {
    let alt = if alt.is_finite() { alt } else { 0.0 };
    format!("{},{},{}", fixed(lon, 8), fixed(lat, 8), fixed(alt, 2))
}

/// `v` with `d` decimals, never `-0.00`.
fn fixed(v: f64, d: usize) -> String {
    let s = format!("{v:.d$}");
    match s.strip_prefix('-') {
        Some(rest) if rest.chars().all(|c| c == '0' || c == '.') => rest.to_string(),
        _ => s,
    }
}

fn coords<I: IntoIterator<Item = (f64, f64, f64)>>(pts: I) -> String {
    pts.into_iter()
        .map(|(lat, lon, alt)| coord(lat, lon, alt))
        .collect::<Vec<_>>()
        .join(" ")
}

const STYLES: &str = r#"    <Style id="mission">
      <LineStyle><color>ff00a5ff</color><width>3</width></LineStyle>
      <PolyStyle><color>3300a5ff</color></PolyStyle>
    </Style>
    <Style id="path">
      <LineStyle><color>ffff00ff</color><width>2</width></LineStyle>
    </Style>
    <Style id="waypoint">
      <IconStyle><scale>0.7</scale><Icon><href>http://maps.google.com/mapfiles/kml/shapes/placemark_circle.png</href></Icon></IconStyle>
    </Style>
    <Style id="home">
      <IconStyle><Icon><href>http://maps.google.com/mapfiles/kml/shapes/homegardenbusiness.png</href></Icon></IconStyle>
    </Style>
    <Style id="checkpoint">
      <IconStyle><color>ff00ff00</color><Icon><href>http://maps.google.com/mapfiles/kml/shapes/target.png</href></Icon></IconStyle>
      <LineStyle><color>ff00ff00</color><width>2</width></LineStyle>
    </Style>
    <Style id="fence">
      <LineStyle><color>ff0000ff</color><width>2</width></LineStyle>
    </Style>
"#;

/// The KML text for a mission and the planner's extras.
pub fn to_string(mission: &Mission, extras: &ExportExtras, title: &str) -> String {
    let home = mission.home.as_ref();
    let mut o = String::new();
    o.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    o.push_str("<kml xmlns=\"http://www.opengis.net/kml/2.2\">\n  <Document>\n");
    let _ = writeln!(o, "    <name>{}</name>", esc(title));
    o.push_str(STYLES);

    let flown: Vec<(usize, &super::MissionItem)> = mission
        .items
        .iter()
        .enumerate()
        .filter(|(_, it)| drawable(it))
        .collect();
    let amsl: Vec<Option<f64>> = flown.iter().map(|(_, it)| amsl_of(it, home)).collect();
    if flown.len() >= 2 {
        let all_terrain = flown.iter().all(|(_, it)| {
            frame::normalise(it.frame) == frame::GLOBAL_TERRAIN_ALT && it.alt().is_finite()
        });
        let (mode, note, pts): (&str, &str, Vec<(f64, f64, f64)>) = if amsl
            .iter()
            .all(Option::is_some)
        {
            (
                "absolute",
                "altitudes AMSL",
                flown
                    .iter()
                    .zip(&amsl)
                    .map(|((_, it), a)| (it.lat(), it.lon(), a.unwrap_or(0.0)))
                    .collect(),
            )
        } else if all_terrain {
            (
                "relativeToGround",
                "altitudes above terrain (frame 10)",
                flown
                    .iter()
                    .map(|(_, it)| (it.lat(), it.lon(), it.alt()))
                    .collect(),
            )
        } else {
            (
                    "clampToGround",
                    "altitudes mixed or unknown (no home for relative items, or terrain frame): drawn on the ground",
                    flown.iter().map(|(_, it)| (it.lat(), it.lon(), 0.0)).collect(),
                )
        };
        o.push_str("    <Placemark>\n      <name>Mission (straight legs as flown)</name>\n");
        let _ = writeln!(o, "      <description>{}</description>", esc(note));
        o.push_str("      <styleUrl>#mission</styleUrl>\n      <LineString>\n");
        if mode == "clampToGround" {
            o.push_str("        <tessellate>1</tessellate>\n");
        } else {
            o.push_str("        <extrude>1</extrude>\n");
        }
        let _ = writeln!(o, "        <altitudeMode>{mode}</altitudeMode>");
        let _ = writeln!(o, "        <coordinates>{}</coordinates>", coords(pts));
        o.push_str("      </LineString>\n    </Placemark>\n");
    }

    if !flown.is_empty() {
        o.push_str("    <Folder>\n      <name>Waypoints</name>\n");
        for ((i, it), a) in flown.iter().zip(&amsl) {
            let (mode, alt, what) = match a {
                Some(a) => ("absolute", *a, format!("{:.2} m AMSL", a)),
                None if frame::normalise(it.frame) == frame::GLOBAL_TERRAIN_ALT
                    && it.alt().is_finite() =>
                {
                    (
                        "relativeToGround",
                        it.alt(),
                        format!("{:.2} m above terrain", it.alt()),
                    )
                }
                None => (
                    "clampToGround",
                    0.0,
                    format!("altitude {} in frame {} (unknown AMSL)", it.alt(), it.frame),
                ),
            };
            o.push_str("      <Placemark>\n");
            let _ = writeln!(
                o,
                "        <name>{} {}</name>",
                i + 1,
                command_name(it.command)
            );
            let _ = writeln!(
                o,
                "        <description>seq {}, frame {}, {}</description>",
                i + 1,
                it.frame,
                esc(&what)
            );
            o.push_str("        <styleUrl>#waypoint</styleUrl>\n        <Point>\n");
            let _ = writeln!(o, "          <altitudeMode>{mode}</altitudeMode>");
            let _ = writeln!(
                o,
                "          <coordinates>{}</coordinates>",
                coord(it.lat(), it.lon(), alt)
            );
            o.push_str("        </Point>\n      </Placemark>\n");
        }
        o.push_str("    </Folder>\n");
    }

    if !extras.path.is_empty() {
        o.push_str("    <Placemark>\n      <name>Planned spline</name>\n");
        o.push_str("      <styleUrl>#path</styleUrl>\n      <LineString>\n");
        o.push_str("        <altitudeMode>absolute</altitudeMode>\n");
        let _ = writeln!(
            o,
            "        <coordinates>{}</coordinates>",
            coords(extras.path.iter().map(|p| (p[0], p[1], p[2])))
        );
        o.push_str("      </LineString>\n    </Placemark>\n");
    }

    if !extras.checkpoints.is_empty() {
        o.push_str("    <Folder>\n      <name>Checkpoints</name>\n");
        let radius = extras.radius.filter(|r| r.is_finite() && *r > 0.0);
        for c in &extras.checkpoints {
            o.push_str("      <Placemark>\n");
            let _ = writeln!(o, "        <name>{}</name>", esc(&c.name));
            if let Some(r) = radius {
                let _ = writeln!(o, "        <description>Rc {r:.2} m</description>");
            }
            o.push_str("        <styleUrl>#checkpoint</styleUrl>\n        <MultiGeometry>\n");
            o.push_str(
                "          <Point>\n            <altitudeMode>clampToGround</altitudeMode>\n",
            );
            let _ = writeln!(
                o,
                "            <coordinates>{}</coordinates>",
                coord(c.lat, c.lon, 0.0)
            );
            o.push_str("          </Point>\n");
            if let Some(r) = radius {
                o.push_str("          <LineString>\n            <tessellate>1</tessellate>\n            <altitudeMode>clampToGround</altitudeMode>\n");
                let _ = writeln!(
                    o,
                    "            <coordinates>{}</coordinates>",
                    coords(
                        circle(c.lat, c.lon, r, 72)
                            .iter()
                            .map(|p| (p[0], p[1], 0.0))
                    )
                );
                o.push_str("          </LineString>\n");
            }
            o.push_str("        </MultiGeometry>\n      </Placemark>\n");
        }
        o.push_str("    </Folder>\n");
    }

    let (polys, circles) = fence_shapes(&mission.fence);
    if !polys.is_empty() || !circles.is_empty() {
        o.push_str("    <Folder>\n      <name>Geofence</name>\n");
        let mut rings: Vec<(String, Vec<[f64; 2]>)> = Vec::new();
        for (inc, mut pts) in polys {
            if let Some(&first) = pts.first() {
                pts.push(first);
            }
            let kind = if inc { "inclusion" } else { "exclusion" };
            rings.push((format!("{kind} polygon"), pts));
        }
        for (inc, lat, lon, r) in circles {
            let kind = if inc { "inclusion" } else { "exclusion" };
            rings.push((format!("{kind} circle {r:.2} m"), circle(lat, lon, r, 72)));
        }
        for (name, pts) in rings {
            o.push_str("      <Placemark>\n");
            let _ = writeln!(o, "        <name>{}</name>", esc(&name));
            o.push_str("        <styleUrl>#fence</styleUrl>\n        <LineString>\n          <tessellate>1</tessellate>\n          <altitudeMode>clampToGround</altitudeMode>\n");
            let _ = writeln!(
                o,
                "          <coordinates>{}</coordinates>",
                coords(pts.iter().map(|p| (p[0], p[1], 0.0)))
            );
            o.push_str("        </LineString>\n      </Placemark>\n");
        }
        o.push_str("    </Folder>\n");
    }

    if !mission.rally.is_empty() {
        o.push_str("    <Folder>\n      <name>Rally points</name>\n");
        for (i, it) in mission.rally.iter().enumerate() {
            let (mode, alt) = match amsl_of(it, home) {
                Some(a) => ("absolute", a),
                None => ("clampToGround", 0.0),
            };
            o.push_str("      <Placemark>\n");
            let _ = writeln!(o, "        <name>Rally {}</name>", i + 1);
            o.push_str("        <Point>\n");
            let _ = writeln!(o, "          <altitudeMode>{mode}</altitudeMode>");
            let _ = writeln!(
                o,
                "          <coordinates>{}</coordinates>",
                coord(it.lat(), it.lon(), alt)
            );
            o.push_str("        </Point>\n      </Placemark>\n");
        }
        o.push_str("    </Folder>\n");
    }

    if let Some(h) = home {
        o.push_str("    <Placemark>\n      <name>Home</name>\n      <styleUrl>#home</styleUrl>\n      <Point>\n");
        if h.alt.is_finite() {
            o.push_str("        <altitudeMode>absolute</altitudeMode>\n");
        } else {
            o.push_str("        <altitudeMode>clampToGround</altitudeMode>\n");
        }
        let _ = writeln!(
            o,
            "        <coordinates>{}</coordinates>",
            coord(h.lat, h.lon, h.alt)
        );
        o.push_str("      </Point>\n    </Placemark>\n");
    }
    o.push_str("  </Document>\n</kml>\n");
    o
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::{cmd, GeoPoint, MissionItem};

    #[test]
    fn absolute_altitudes_from_home() {
        let m = Mission {
            home: Some(GeoPoint {
                lat: 40.0,
                lon: -105.0,
                alt: 2500.0,
            }),
            items: vec![
                MissionItem::nav(cmd::NAV_WAYPOINT, 3, 40.0, -105.0, 100.0),
                MissionItem::nav(cmd::NAV_WAYPOINT, 0, 40.001, -105.0, 2700.0),
            ],
            ..Mission::default()
        };
        let k = to_string(&m, &ExportExtras::default(), "a & b");
        assert!(k.contains("<name>a &amp; b</name>"));
        assert!(k.contains("<altitudeMode>absolute</altitudeMode>\n        <coordinates>-105.00000000,40.00000000,2600.00 -105.00000000,40.00100000,2700.00</coordinates>"), "{k}");
    }
}
