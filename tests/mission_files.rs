//! Mission file formats (issue 4): `.plan`, `.waypoints`, GeoJSON, KML and `terraplan convert`.
//!
//! * every `../shared/reference` file loads and round-trips;
//! * golden files for fixed missions, byte for byte (regenerate with `UPDATE_GOLDEN=1`);
//! * independent parsers: MAVSDK 4's own importers (`tests/peers/mavsdk_import.py`, run against a
//!   MAVSDK autopilot over loopback UDP) and pymavlink's `mavwp` (`tests/peers/pymavlink_wp.py`)
//!   read what terraplan writes, and the content they report is compared with the mission;
//! * bad input gives a clear error naming the file and line, and `convert` exits 3.

use std::path::{Path, PathBuf};
use std::process::Command;

use terraplan::mission::io::{
    read_mission, read_mission_with_notes, render_mission, write_mission, write_mission_with,
    ExportCheckpoint, ExportExtras,
};
use terraplan::mission::qgc_plan::{
    FENCE_CIRCLE_EXCLUSION, FENCE_CIRCLE_INCLUSION, FENCE_POLYGON_INCLUSION,
};
use terraplan::mission::{cmd, frame, Firmware, GeoPoint, Mission, MissionItem, Vehicle};

use crate::support;

// ----------------------------------------------------------------------------------------------
// Fixed missions

fn item(command: u16, frame: u8, params: [f64; 7]) -> MissionItem {
    MissionItem {
        command,
        frame,
        params,
        autocontinue: true,
    }
}

/// A fence or rally item: `autocontinue` false, as `.plan` readers (QGC's, MAVSDK's, ours) make them.
fn geo_item(command: u16, frame: u8, params: [f64; 7]) -> MissionItem {
    MissionItem {
        autocontinue: false,
        ..item(command, frame, params)
    }
}

/// A copter survey in AMSL (the terraplan default), PX4, with unset yaw (NaN) on the legs.
fn copter_amsl() -> Mission {
    let nan = f64::NAN;
    let home = GeoPoint {
        lat: 40.3401234,
        lon: -105.6501234,
        alt: 3012.35,
    };
    let mut items = vec![item(
        cmd::NAV_TAKEOFF,
        frame::GLOBAL,
        [0.0, 0.0, 0.0, nan, home.lat, home.lon, 3262.35],
    )];
    let legs = [
        (40.3452001, -105.6439876, 3262.35),
        (40.3511119, -105.6388888, 3301.5),
        (40.3478123, -105.6301234, 3330.0),
        (40.3401234, -105.6350001, 3290.25),
    ];
    for (lat, lon, alt) in legs {
        items.push(item(
            cmd::NAV_WAYPOINT,
            frame::GLOBAL,
            [0.0, 2.0, 0.0, nan, lat, lon, alt],
        ));
    }
    items.push(item(
        cmd::NAV_WAYPOINT,
        frame::GLOBAL,
        [0.0, 0.0, 0.0, nan, home.lat, home.lon, 3262.35],
    ));
    items.push(item(cmd::NAV_RETURN_TO_LAUNCH, frame::MISSION, [0.0; 7]));
    Mission {
        firmware: Firmware::Px4,
        vehicle: Vehicle::Copter,
        home: Some(home),
        cruise_speed: Some(12.0),
        hover_speed: Some(6.5),
        items,
        fence: vec![],
        rally: vec![],
    }
}

/// A fixed-wing ArduPilot mission relative to home, with speed change, loiter, jump and land.
fn plane_relative() -> Mission {
    let home = GeoPoint {
        lat: -35.363262,
        lon: 149.165237,
        alt: 584.09,
    };
    let items = vec![
        item(
            cmd::NAV_TAKEOFF,
            frame::GLOBAL_RELATIVE_ALT,
            [15.0, 0.0, 0.0, 0.0, -35.3629910, 149.1651920, 60.0],
        ),
        item(
            cmd::DO_CHANGE_SPEED,
            frame::MISSION,
            [0.0, 22.0, -1.0, 0.0, 0.0, 0.0, 0.0],
        ),
        item(
            cmd::NAV_WAYPOINT,
            frame::GLOBAL_RELATIVE_ALT,
            [0.0, 0.0, 0.0, 0.0, -35.3528450, 149.1756660, 120.0],
        ),
        item(
            cmd::NAV_LOITER_TURNS,
            frame::GLOBAL_RELATIVE_ALT,
            [2.0, 0.0, 80.0, 1.0, -35.3432140, 149.1859050, 120.0],
        ),
        item(
            cmd::DO_JUMP,
            frame::MISSION,
            [3.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
        item(
            cmd::NAV_WAYPOINT,
            frame::GLOBAL_TERRAIN_ALT,
            [0.0, 0.0, 0.0, 0.0, -35.3551234, 149.1701234, 90.0],
        ),
        item(
            cmd::NAV_LAND,
            frame::GLOBAL_RELATIVE_ALT,
            [0.0, 0.0, 0.0, 0.0, -35.363262, 149.165237, 0.0],
        ),
    ];
    Mission {
        firmware: Firmware::ArduPilot,
        vehicle: Vehicle::Plane,
        home: Some(home),
        cruise_speed: Some(22.0),
        hover_speed: Some(5.0),
        items,
        fence: vec![],
        rally: vec![],
    }
}

/// The copter mission with a geofence (inclusion polygon, exclusion circle) and two rally points
/// (`.plan` only: QGC WPL has no place for them).
fn copter_with_fence() -> Mission {
    let mut m = copter_amsl();
    let poly = [
        (40.335, -105.660),
        (40.356, -105.660),
        (40.356, -105.625),
        (40.335, -105.625),
    ];
    for (lat, lon) in poly {
        m.fence.push(geo_item(
            FENCE_POLYGON_INCLUSION,
            frame::GLOBAL,
            [4.0, 0.0, 0.0, 0.0, lat, lon, 0.0],
        ));
    }
    m.fence.push(geo_item(
        FENCE_CIRCLE_EXCLUSION,
        frame::GLOBAL,
        [120.5, 0.0, 0.0, 0.0, 40.3480001, -105.6420002, 0.0],
    ));
    m.fence.push(geo_item(
        FENCE_CIRCLE_INCLUSION,
        frame::GLOBAL,
        [3000.0, 0.0, 0.0, 0.0, 40.3450001, -105.6420002, 0.0],
    ));
    for (lat, lon) in [(40.3420001, -105.6480002), (40.3500003, -105.6350004)] {
        m.rally.push(geo_item(
            cmd::NAV_RALLY_POINT,
            frame::GLOBAL_RELATIVE_ALT,
            [0.0, 0.0, 0.0, 0.0, lat, lon, 50.0],
        ));
    }
    m
}

fn copter_extras() -> ExportExtras {
    let m = copter_amsl();
    // A densely sampled stand-in for the planner's spline through the legs.
    let mut path = Vec::new();
    let pts: Vec<[f64; 3]> = m
        .items
        .iter()
        .filter(|i| i.is_positional())
        .map(|i| [i.lat(), i.lon(), i.alt()])
        .collect();
    for w in pts.windows(2) {
        for k in 0..4 {
            let t = f64::from(k) / 4.0;
            path.push([
                w[0][0] + t * (w[1][0] - w[0][0]),
                w[0][1] + t * (w[1][1] - w[0][1]),
                w[0][2] + t * (w[1][2] - w[0][2]),
            ]);
        }
    }
    ExportExtras {
        path,
        checkpoints: vec![
            ExportCheckpoint {
                name: "C1".into(),
                lat: 40.3450001,
                lon: -105.6440002,
            },
            ExportCheckpoint {
                name: "C2 <north>".into(),
                lat: 40.3505003,
                lon: -105.6390004,
            },
        ],
        radius: Some(150.0),
        title: Some("terraplan golden copter".into()),
    }
}

// ----------------------------------------------------------------------------------------------
// Comparison within a format's precision

#[derive(Clone, Copy)]
struct Tol {
    deg: f64,
    metres: f64,
}

/// `.plan` keeps every f64 exactly; QGC WPL keeps 8 decimals of degrees, 6 of metres/params.
const PLAN_TOL: Tol = Tol {
    deg: 0.0,
    metres: 0.0,
};
const WPL_TOL: Tol = Tol {
    deg: 5.1e-9,
    metres: 5.1e-7,
};

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a.is_nan() && b.is_nan()) || (a - b).abs() <= tol
}

fn assert_items_eq(what: &str, a: &[MissionItem], b: &[MissionItem], tol: Tol) {
    assert_eq!(a.len(), b.len(), "{what}: item count");
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert_eq!(x.command, y.command, "{what}: item {i} command");
        assert_eq!(x.frame, y.frame, "{what}: item {i} frame");
        assert_eq!(
            x.autocontinue, y.autocontinue,
            "{what}: item {i} autocontinue"
        );
        for k in 0..7 {
            let t = if k == 4 || k == 5 {
                tol.deg
            } else {
                tol.metres
            };
            assert!(
                close(x.params[k], y.params[k], t),
                "{what}: item {i} param{} {} vs {}",
                k + 1,
                x.params[k],
                y.params[k]
            );
        }
    }
}

fn assert_missions_eq(what: &str, a: &Mission, b: &Mission, tol: Tol, same_meta: bool) {
    match (a.home, b.home) {
        (None, None) => {}
        (Some(x), Some(y)) => {
            assert!(
                close(x.lat, y.lat, tol.deg)
                    && close(x.lon, y.lon, tol.deg)
                    && close(x.alt, y.alt, tol.metres),
                "{what}: home {x:?} vs {y:?}"
            );
        }
        (x, y) => panic!("{what}: home {x:?} vs {y:?}"),
    }
    assert_items_eq(what, &a.items, &b.items, tol);
    assert_items_eq(&format!("{what} fence"), &a.fence, &b.fence, tol);
    assert_items_eq(&format!("{what} rally"), &a.rally, &b.rally, tol);
    if same_meta {
        assert_eq!(a.firmware, b.firmware, "{what}: firmware");
        assert_eq!(a.vehicle, b.vehicle, "{what}: vehicle");
        assert_eq!(a.cruise_speed, b.cruise_speed, "{what}: cruise speed");
        assert_eq!(a.hover_speed, b.hover_speed, "{what}: hover speed");
    }
}

/// True when a positional item has no altitude (a `.plan` may hold that, `.waypoints` not).
fn unset_altitude(m: &Mission) -> bool {
    m.validate_values(terraplan::mission::validate::AltitudePolicy::Required)
        .is_err()
}

fn reference_files(test: &str) -> Option<Vec<PathBuf>> {
    let dir = support::shared_or_skip(test, "reference")?;
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("read reference dir")
        .map(|e| e.expect("dir entry").path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    assert!(
        files.len() >= 7,
        "expected the 7 reference files in {dir:?}"
    );
    Some(files)
}

// ----------------------------------------------------------------------------------------------
// Reference files

#[test]
fn every_reference_file_loads_and_round_trips() {
    let Some(files) = reference_files("every_reference_file_loads_and_round_trips") else {
        return;
    };
    let tmp = support::tempdir();
    for f in &files {
        let name = f.file_name().unwrap().to_string_lossy().into_owned();
        let m = read_mission(f).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(!m.items.is_empty(), "{name}: no items");
        // Same format: lossless within the format's precision.
        let is_plan = name.ends_with(".plan");
        let same = tmp.path().join(format!(
            "same-{name}{}",
            if is_plan { "" } else { ".waypoints" }
        ));
        write_mission(&same, &m).unwrap();
        let back = read_mission(&same).unwrap();
        let tol = if is_plan { PLAN_TOL } else { WPL_TOL };
        assert_missions_eq(&name, &m, &back, tol, true);
        // The other format keeps items and home (.waypoints has no firmware/vehicle/speeds).
        let other = tmp.path().join(format!(
            "other-{name}.{}",
            if is_plan { "waypoints" } else { "plan" }
        ));
        if is_plan && unset_altitude(&m) {
            // QGC's uncomputed terrain altitude (`null`) has no .waypoints form: refused, named.
            let e = write_mission(&other, &m).unwrap_err().to_string();
            assert!(e.contains("altitude (param7) is not set"), "{name}: {e}");
            assert!(!other.exists(), "{name}");
            continue;
        }
        write_mission(&other, &m).unwrap();
        let back = read_mission(&other).unwrap();
        assert_missions_eq(
            &format!("{name} via other format"),
            &m,
            &back,
            WPL_TOL,
            false,
        );
        // Writing twice gives the same bytes.
        let again = render_mission(&same, &back, &ExportExtras::default()).unwrap();
        let again2 = render_mission(&same, &back, &ExportExtras::default()).unwrap();
        assert_eq!(again, again2, "{name}: deterministic");
    }
}

#[test]
fn reference_content_is_read_as_qgc_and_ardupilot_mean_it() {
    let Some(dir) = support::shared_or_skip("reference_content", "reference") else {
        return;
    };
    let m = read_mission(&dir.join("qgc_TerrainTest-ArduCopter.plan")).unwrap();
    assert_eq!(m.firmware, Firmware::ArduPilot);
    assert_eq!(m.vehicle, Vehicle::Copter);
    assert_eq!(m.items.len(), 11);
    let frames: Vec<u8> = m.items.iter().map(|i| i.frame).collect();
    assert_eq!(frames, [3, 3, 2, 0, 3, 0, 3, 10, 3, 3, 3]);
    assert!((m.items[3].alt() - 159.26).abs() < 1e-9);
    assert!(
        m.items[5].alt().is_nan(),
        "AltitudeMode 3 item with null param7"
    );
    assert!(m.items[0].params[3].is_nan());
    assert_eq!(m.items[2].command, cmd::DO_CHANGE_SPEED);

    let m = read_mission(&dir.join("ardupilot_copter_terrain_mission.txt")).unwrap();
    let h = m.home.unwrap();
    assert!((h.lat + 35.363262).abs() < 1e-12 && (h.alt - 985.0).abs() < 1e-9);
    assert_eq!(m.items.len(), 4, "line 0 is home, not an item");
    assert_eq!(m.items[1].frame, frame::GLOBAL_TERRAIN_ALT);
    assert!((m.items[1].lat() - 36.319240).abs() < 1e-12);

    // No trailing newline, frame 5; line 0 is a takeoff, read as home with a note saying so.
    let (m, notes) =
        read_mission_with_notes(&dir.join("mavsdk_mission_planner_sample.txt")).unwrap();
    assert_eq!(m.items.len(), 3);
    assert_eq!(notes.len(), 1, "{notes:?}");
    assert!(notes[0].contains("MAV_CMD 22") && notes[0].contains("home"));
    let (_, notes) = read_mission_with_notes(&dir.join("qgc_TerrainTest-ArduCopter.plan")).unwrap();
    assert_eq!(notes.len(), 1, "{notes:?}");
    assert!(notes[0].contains("doJumpId 6") && notes[0].contains("calculated above terrain"));
    assert_eq!(m.items[2].command, cmd::NAV_RETURN_TO_LAUNCH);

    // A byte order mark and CRLF line ends (files saved on Windows) read the same.
    let tmp = support::tempdir();
    for name in [
        "mavsdk_qgroundcontrol_sample.plan",
        "qgc_MissionPlanner.waypoints",
    ] {
        let text = std::fs::read_to_string(dir.join(name)).unwrap();
        let p = tmp.path().join(name);
        std::fs::write(&p, format!("\u{feff}{}", text.replace('\n', "\r\n"))).unwrap();
        let tol = if name.ends_with(".plan") {
            PLAN_TOL
        } else {
            WPL_TOL
        };
        assert_missions_eq(
            name,
            &read_mission(&dir.join(name)).unwrap(),
            &read_mission(&p).unwrap(),
            tol,
            true,
        );
    }

    // Re-writing QGC's own file reproduces it byte for byte except the ground station name.
    let orig = std::fs::read_to_string(dir.join("mavsdk_qgroundcontrol_sample.plan")).unwrap();
    let m = read_mission(&dir.join("mavsdk_qgroundcontrol_sample.plan")).unwrap();
    let ours = render_mission(Path::new("x.plan"), &m, &ExportExtras::default()).unwrap();
    assert_eq!(
        ours,
        orig.replace(
            "\"groundStation\": \"QGroundControl\"",
            "\"groundStation\": \"terraplan\""
        )
    );
}

// ----------------------------------------------------------------------------------------------
// Golden files

fn golden_cases() -> Vec<(&'static str, Mission, ExportExtras)> {
    vec![
        ("copter_amsl.plan", copter_amsl(), ExportExtras::default()),
        (
            "copter_amsl.waypoints",
            copter_amsl(),
            ExportExtras::default(),
        ),
        ("copter_amsl.geojson", copter_amsl(), copter_extras()),
        ("copter_amsl.kml", copter_amsl(), copter_extras()),
        (
            "plane_relative.plan",
            plane_relative(),
            ExportExtras::default(),
        ),
        (
            "plane_relative.waypoints",
            plane_relative(),
            ExportExtras::default(),
        ),
        (
            "plane_relative.kml",
            plane_relative(),
            ExportExtras::default(),
        ),
        (
            "copter_fence.plan",
            copter_with_fence(),
            ExportExtras::default(),
        ),
        (
            "copter_fence.geojson",
            copter_with_fence(),
            ExportExtras::default(),
        ),
        (
            "copter_fence.kml",
            copter_with_fence(),
            ExportExtras::default(),
        ),
    ]
}

/// `got` against the golden file byte for byte: `Some(true)` when equal, `Some(false)` when
/// not (a missing golden file panics with how to make it). With `UPDATE_GOLDEN=1` the golden
/// file is written from `got` instead and the answer is `None`.
fn golden_matches(golden: &std::path::Path, got: &[u8]) -> Option<bool> {
    if std::env::var("UPDATE_GOLDEN").as_deref() == Ok("1") {
        std::fs::create_dir_all(golden.parent().unwrap()).unwrap();
        std::fs::write(golden, got).unwrap();
        return None;
    }
    let want = std::fs::read(golden)
        .unwrap_or_else(|e| panic!("{golden:?}: {e} (run with UPDATE_GOLDEN=1)"));
    Some(got == want)
}

#[test]
fn golden_files_match_byte_for_byte() {
    let dir = support::root().join("tests/golden");
    let tmp = support::tempdir();
    let mut mismatches = Vec::new();
    for (name, mission, extras) in golden_cases() {
        let out = tmp.path().join(name);
        write_mission_with(&out, &mission, &extras).unwrap();
        let got = std::fs::read(&out).unwrap();
        let golden = dir.join(name);
        let Some(same) = golden_matches(&golden, &got) else {
            continue;
        };
        if !same {
            mismatches.push(name);
        }
        // Readable formats read back to the mission.
        if name.ends_with(".plan") || name.ends_with(".waypoints") {
            let back = read_mission(&golden).unwrap();
            let tol = if name.ends_with(".plan") {
                PLAN_TOL
            } else {
                WPL_TOL
            };
            assert_missions_eq(name, &mission, &back, tol, name.ends_with(".plan"));
        }
    }
    assert!(
        mismatches.is_empty(),
        "output differs from tests/golden for {mismatches:?} (review, then UPDATE_GOLDEN=1)"
    );
}

#[test]
fn geojson_and_kml_exports_parse_and_carry_the_mission() {
    let m = copter_amsl();
    let extras = copter_extras();
    let gj = render_mission(Path::new("m.geojson"), &m, &extras).unwrap();
    let v: serde_json::Value = serde_json::from_str(&gj).expect("GeoJSON is JSON");
    assert_eq!(v["type"], "FeatureCollection");
    let feats = v["features"].as_array().unwrap();
    let kind = |k: &str| {
        feats
            .iter()
            .filter(|f| f["properties"]["kind"] == k)
            .collect::<Vec<_>>()
    };
    let line = kind("mission");
    assert_eq!(line.len(), 1);
    let coords = line[0]["geometry"]["coordinates"].as_array().unwrap();
    let positional: Vec<&MissionItem> = m.items.iter().filter(|i| i.is_positional()).collect();
    assert_eq!(coords.len(), positional.len());
    for (c, it) in coords.iter().zip(&positional) {
        assert!((c[0].as_f64().unwrap() - it.lon()).abs() < 1e-8);
        assert!((c[1].as_f64().unwrap() - it.lat()).abs() < 1e-8);
        assert!((c[2].as_f64().unwrap() - it.alt()).abs() < 0.006);
    }
    assert_eq!(kind("waypoint").len(), positional.len());
    assert_eq!(kind("checkpoint").len(), 2);
    assert_eq!(kind("checkpoint")[0]["properties"]["radius_m"], 150.0);
    assert_eq!(kind("checkpoint_radius").len(), 2);
    assert_eq!(
        kind("path")[0]["geometry"]["coordinates"]
            .as_array()
            .unwrap()
            .len(),
        extras.path.len()
    );

    let kml = render_mission(Path::new("m.kml"), &m, &extras).unwrap();
    assert!(kml.starts_with("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<kml xmlns=\"http://www.opengis.net/kml/2.2\">"));
    assert!(kml.contains("<name>C2 &lt;north&gt;</name>"));
    assert_eq!(
        kml.matches("<Placemark>").count(),
        1 + positional.len() + 1 + 2 + 1,
        "mission line, waypoints, spline, checkpoints, home"
    );
    // The flown line is absolute with the items' AMSL altitudes.
    let line_start = kml.find("Mission (straight legs as flown)").unwrap();
    let line = &kml[line_start..];
    assert!(line.contains("<altitudeMode>absolute</altitudeMode>"));
    assert!(line.contains("-105.64398760,40.34520010,3262.35 -105.63888880,40.35111190,3301.50"));
    // Every tag opened is closed (a cheap well-formedness check).
    for tag in [
        "Placemark",
        "Folder",
        "LineString",
        "Point",
        "coordinates",
        "Document",
    ] {
        assert_eq!(
            kml.matches(&format!("<{tag}>")).count(),
            kml.matches(&format!("</{tag}>")).count(),
            "{tag}"
        );
    }
}

// ----------------------------------------------------------------------------------------------
// Independent parsers

/// The files the peers check: the golden missions and every reference file converted by the
/// `terraplan convert` binary, with the mission each holds.
fn files_for_peers(dir: &Path, test: &str) -> Vec<(PathBuf, Mission)> {
    let mut out = Vec::new();
    for (name, mission, extras) in golden_cases() {
        if name.ends_with(".plan") || name.ends_with(".waypoints") {
            let p = dir.join(name);
            write_mission_with(&p, &mission, &extras).unwrap();
            out.push((p, mission));
        }
    }
    if let Some(files) = reference_files(test) {
        for f in files {
            let stem = f.file_name().unwrap().to_string_lossy().replace('.', "_");
            for ext in ["plan", "waypoints"] {
                let p = dir.join(format!("conv_{stem}.{ext}"));
                let o = support::run(&["convert", f.to_str().unwrap(), p.to_str().unwrap()]);
                if ext == "waypoints" && unset_altitude(&read_mission(&f).unwrap()) {
                    // Refused (exit 3), naming the item: see every_reference_file_loads...
                    assert_eq!(o.status.code(), Some(3), "{}", support::stderr(&o));
                    assert!(support::stderr(&o).contains("altitude (param7) is not set"));
                    continue;
                }
                assert!(o.status.success(), "convert {f:?}: {}", support::stderr(&o));
                let m = read_mission(&f).unwrap();
                out.push((p, m));
            }
        }
    }
    out
}

fn run_peer(python: &Path, script: &str, files: &[&Path]) -> Vec<serde_json::Value> {
    let mut c = Command::new(python);
    c.arg(support::root().join("tests/peers").join(script));
    c.args(files);
    c.env("TERRAPLAN_PEER_DEADLINE", "90");
    // MAVSDK's server leaves a component-metadata folder in its TMPDIR: a private one.
    let tmp = tempfile::tempdir().expect("peer temp dir");
    c.env("TMPDIR", tmp.path());
    let out = c.output().expect("run python peer");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{script} failed ({:?}):\n{stdout}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    let rows: Vec<serde_json::Value> = stdout
        .lines()
        .filter(|l| l.starts_with('{'))
        .map(|l| serde_json::from_str(l).expect("peer JSON line"))
        .collect();
    assert_eq!(rows.len(), files.len(), "{script}: one line per file");
    rows
}

fn f(v: &serde_json::Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

/// Compare one imported row `[seq, frame, command, current, autocontinue, p1..p4, x, y, z]`
/// with a mission item (x/y as MISSION_ITEM_INT 1e-7 degrees when `int_xy`).
fn assert_row(what: &str, row: &serde_json::Value, seq: usize, it: &MissionItem, int_xy: bool) {
    let r = row.as_array().unwrap();
    assert_eq!(r[0].as_u64().unwrap() as usize, seq, "{what}: seq");
    assert_eq!(r[1].as_u64().unwrap(), u64::from(it.frame), "{what}: frame");
    assert_eq!(
        r[2].as_u64().unwrap(),
        u64::from(it.command),
        "{what}: command"
    );
    assert_eq!(
        r[4].as_u64().unwrap(),
        u64::from(it.autocontinue),
        "{what}: autocontinue"
    );
    for k in 0..4 {
        assert!(
            close(
                f(&r[5 + k]),
                it.params[k],
                1e-5 * it.params[k].abs().max(1.0)
            ),
            "{what}: param{} {} vs {}",
            k + 1,
            r[5 + k],
            it.params[k]
        );
    }
    let (x, y) = (f(&r[9]), f(&r[10]));
    if int_xy {
        let want = |d: f64| {
            if d.is_finite() {
                (d * 1e7).round()
            } else {
                0.0
            }
        };
        assert!(
            (x - want(it.lat())).abs() <= 1.0,
            "{what}: x {x} vs lat {}",
            it.lat()
        );
        assert!(
            (y - want(it.lon())).abs() <= 1.0,
            "{what}: y {y} vs lon {}",
            it.lon()
        );
    } else {
        assert!(close(x, it.lat(), 1e-7), "{what}: lat {x} vs {}", it.lat());
        assert!(close(y, it.lon(), 1e-7), "{what}: lon {y} vs {}", it.lon());
    }
    // z is a float32 on the wire.
    assert!(
        close(f(&r[11]), it.alt(), 1e-4 * it.alt().abs().max(1.0)),
        "{what}: z {} vs {}",
        r[11],
        it.alt()
    );
}

fn home_item(m: &Mission) -> MissionItem {
    let h = m.home.unwrap_or(GeoPoint {
        lat: 0.0,
        lon: 0.0,
        alt: 0.0,
    });
    MissionItem::nav(cmd::NAV_WAYPOINT, frame::GLOBAL, h.lat, h.lon, h.alt)
}

#[test]
fn mavsdk_importers_accept_every_file_terraplan_writes() {
    let Some(python) =
        support::python_or_skip("mavsdk_importers_accept_every_file_terraplan_writes")
    else {
        return;
    };
    let tmp = support::tempdir();
    let cases = files_for_peers(
        tmp.path(),
        "mavsdk_importers_accept_every_file_terraplan_writes",
    );
    let paths: Vec<&Path> = cases.iter().map(|(p, _)| p.as_path()).collect();
    let rows = run_peer(&python, "mavsdk_import.py", &paths);
    for ((path, m), row) in cases.iter().zip(&rows) {
        let what = path.file_name().unwrap().to_string_lossy().into_owned();
        assert_eq!(row["ok"], true, "{what}: {row}");
        let mission = row["mission"].as_array().unwrap();
        if what.ends_with(".plan") {
            // QGC plans: home is not an item; items keep their order and content.
            assert_eq!(mission.len(), m.items.len(), "{what}: items");
            for (i, (r, it)) in mission.iter().zip(&m.items).enumerate() {
                assert_row(&format!("{what} item {i}"), r, i, it, true);
            }
            assert_eq!(
                row["rally"].as_array().unwrap().len(),
                m.rally.len(),
                "{what}: rally"
            );
            for (i, (r, it)) in row["rally"]
                .as_array()
                .unwrap()
                .iter()
                .zip(&m.rally)
                .enumerate()
            {
                assert_row(&format!("{what} rally {i}"), r, i, it, true);
            }
            let fence = row["geofence"].as_array().unwrap();
            assert_eq!(fence.len(), m.fence.len(), "{what}: geofence items");
            for (r, it) in fence.iter().zip(&m.fence) {
                let r = r.as_array().unwrap();
                assert_eq!(
                    r[2].as_u64().unwrap(),
                    u64::from(it.command),
                    "{what}: fence command"
                );
                assert!(
                    (f(&r[5]) - it.params[0]).abs() < 1e-3,
                    "{what}: fence param1"
                );
                assert!(
                    (f(&r[9]) - (it.lat() * 1e7).round()).abs() <= 1.0,
                    "{what}: fence lat"
                );
                assert!(
                    (f(&r[10]) - (it.lon() * 1e7).round()).abs() <= 1.0,
                    "{what}: fence lon"
                );
            }
        } else {
            // Mission Planner files: MAVSDK keeps line 0 (home) as item 0.
            assert_eq!(mission.len(), m.items.len() + 1, "{what}: home + items");
            assert_row(&format!("{what} home"), &mission[0], 0, &home_item(m), true);
            for (i, (r, it)) in mission[1..].iter().zip(&m.items).enumerate() {
                assert_row(&format!("{what} item {}", i + 1), r, i + 1, it, true);
            }
        }
    }
}

#[test]
fn pymavlink_loads_every_waypoints_file_terraplan_writes() {
    let Some(python) = support::python_or_skip("pymavlink_loads_every_waypoints_file") else {
        return;
    };
    let tmp = support::tempdir();
    let cases: Vec<(PathBuf, Mission)> =
        files_for_peers(tmp.path(), "pymavlink_loads_every_waypoints_file")
            .into_iter()
            .filter(|(p, _)| p.extension().is_some_and(|e| e == "waypoints"))
            .collect();
    assert!(cases.len() >= 2);
    let paths: Vec<&Path> = cases.iter().map(|(p, _)| p.as_path()).collect();
    let rows = run_peer(&python, "pymavlink_wp.py", &paths);
    for ((path, m), row) in cases.iter().zip(&rows) {
        let what = path.file_name().unwrap().to_string_lossy().into_owned();
        assert_eq!(row["ok"], true, "{what}: {row}");
        let items = row["items"].as_array().unwrap();
        assert_eq!(
            row["count"].as_u64().unwrap() as usize,
            m.items.len() + 1,
            "{what}"
        );
        assert_row(&format!("{what} home"), &items[0], 0, &home_item(m), false);
        for (i, (r, it)) in items[1..].iter().zip(&m.items).enumerate() {
            assert_row(&format!("{what} item {}", i + 1), r, i + 1, it, false);
        }
    }
}

/// Python's own XML parser (xml.etree) reads every KML terraplan writes; the mission line's
/// altitude mode and coordinates, and the placemark count, are compared with the mission.
#[test]
fn kml_exports_parse_with_an_independent_xml_parser() {
    let Some(python) = support::python_or_skip("kml_exports_parse_with_an_independent_xml_parser")
    else {
        return;
    };
    const SCRIPT: &str = r#"
import json, sys
import xml.etree.ElementTree as ET
ns = {"k": "http://www.opengis.net/kml/2.2"}
for path in sys.argv[1:]:
    root = ET.parse(path).getroot()
    assert root.tag == "{http://www.opengis.net/kml/2.2}kml", root.tag
    marks = root.findall(".//k:Placemark", ns)
    line = None
    for m in marks:
        if m.findtext("k:name", namespaces=ns) == "Mission (straight legs as flown)":
            ls = m.find("k:LineString", ns)
            pts = [[float(v) for v in c.split(",")] for c in ls.findtext("k:coordinates", namespaces=ns).split()]
            line = {"mode": ls.findtext("k:altitudeMode", namespaces=ns), "coords": pts}
    print(json.dumps({"file": path, "placemarks": len(marks), "line": line}))
"#;
    let tmp = support::tempdir();
    let mut cases = Vec::new();
    for (name, mission, extras) in golden_cases() {
        if name.ends_with(".kml") {
            let p = tmp.path().join(name);
            write_mission_with(&p, &mission, &extras).unwrap();
            cases.push((p, mission, extras));
        }
    }
    let out = Command::new(&python)
        .arg("-c")
        .arg(SCRIPT)
        .args(cases.iter().map(|(p, _, _)| p))
        .output()
        .expect("run python");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let rows: Vec<serde_json::Value> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(rows.len(), cases.len());
    for ((p, m, extras), row) in cases.iter().zip(&rows) {
        let what = p.file_name().unwrap().to_string_lossy().into_owned();
        let flown: Vec<&MissionItem> = m.items.iter().filter(|i| i.is_positional()).collect();
        let n_fence_shapes = m
            .fence
            .iter()
            .filter(|i| i.command != FENCE_POLYGON_INCLUSION)
            .count()
            + usize::from(m.fence.iter().any(|i| i.command == FENCE_POLYGON_INCLUSION));
        let expected = 1
            + flown.len()
            + usize::from(!extras.path.is_empty())
            + extras.checkpoints.len()
            + n_fence_shapes
            + m.rally.len()
            + usize::from(m.home.is_some());
        assert_eq!(
            row["placemarks"].as_u64().unwrap() as usize,
            expected,
            "{what}"
        );
        let line = &row["line"];
        let coords = line["coords"].as_array().unwrap();
        assert_eq!(coords.len(), flown.len(), "{what}");
        let all_amsl = flown.iter().all(|i| i.frame == frame::GLOBAL);
        if all_amsl {
            assert_eq!(line["mode"], "absolute", "{what}");
        }
        for (c, it) in coords.iter().zip(&flown) {
            assert!((f(&c[0]) - it.lon()).abs() < 1e-8, "{what}: lon");
            assert!((f(&c[1]) - it.lat()).abs() < 1e-8, "{what}: lat");
            if all_amsl {
                assert!((f(&c[2]) - it.alt()).abs() < 0.006, "{what}: alt");
            }
        }
    }
}

// ----------------------------------------------------------------------------------------------
// Other QGC forms

#[test]
fn survey_complex_items_expand_and_other_complex_items_are_refused_by_name() {
    let simple = |id: u32, lat: f64| {
        format!(
            r#"{{"autoContinue": true, "command": 16, "doJumpId": {id}, "frame": 3,
                "params": [0, 0, 0, null, {lat}, 8.5, 50], "type": "SimpleItem"}}"#
        )
    };
    let survey = format!(
        r#"{{"type": "ComplexItem", "complexItemType": "survey", "version": 5,
            "TransectStyleComplexItem": {{"Items": [{}, {}, {}],
              "VisualTransectPoints": [[47.1, 8.5], [47.2, 8.5]]}},
            "polygon": [[47.1, 8.4], [47.2, 8.4], [47.2, 8.6]]}}"#,
        simple(2, 47.1),
        simple(3, 47.15),
        simple(4, 47.2)
    );
    let jump = r#"{"autoContinue": true, "command": 177, "doJumpId": 5, "frame": 2,
        "params": [3, 2, 0, 0, 0, 0, 0], "type": "SimpleItem"}"#;
    let plan = |items: &str| {
        format!(
            r#"{{"fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
            "geoFence": {{"circles": [], "polygons": [], "version": 2}},
            "rallyPoints": {{"points": [], "version": 2}},
            "mission": {{"version": 2, "firmwareType": 12, "vehicleType": 2, "cruiseSpeed": 15,
              "hoverSpeed": 5, "plannedHomePosition": [47.0, 8.5, 400],
              "items": [{items}]}}}}"#
        )
    };
    let tmp = support::tempdir();
    let p = tmp.path().join("survey.plan");
    std::fs::write(&p, plan(&format!("{}, {survey}, {jump}", simple(1, 47.05)))).unwrap();
    let (m, notes) = read_mission_with_notes(&p).unwrap();
    assert_eq!(m.items.len(), 5);
    assert!(
        notes
            .iter()
            .any(|n| n.contains("\"survey\"") && n.contains("3 simple items")),
        "{notes:?}"
    );
    assert!((m.items[3].lat() - 47.2).abs() < 1e-12);
    assert_eq!(m.items[4].command, cmd::DO_JUMP);
    assert!(
        (m.items[4].params[0] - 3.0).abs() < 1e-12,
        "jump to doJumpId 3 = item index 2 + 1"
    );

    // A survey without its generated items is refused, not read as nothing.
    let empty = r#"{"type": "ComplexItem", "complexItemType": "survey", "version": 5,
        "TransectStyleComplexItem": {"Items": [], "VisualTransectPoints": []}}"#;
    std::fs::write(&p, plan(&format!("{}, {empty}", simple(1, 47.05)))).unwrap();
    let e = read_mission(&p).unwrap_err().to_string();
    assert!(e.contains("\"survey\"") && e.contains("empty"), "{e}");

    // QGC's first plan form: four params and a coordinate.
    let old_form = r#"{"autoContinue": true, "command": 16, "doJumpId": 1, "frame": 3,
        "coordinate": [47.3, 8.4, 55], "params": [0, 0, 0, null], "type": "SimpleItem"}"#;
    std::fs::write(&p, plan(old_form)).unwrap();
    let m = read_mission(&p).unwrap();
    assert!((m.items[0].lat() - 47.3).abs() < 1e-12 && (m.items[0].alt() - 55.0).abs() < 1e-12);
    assert!(m.items[0].params[3].is_nan());

    let structure = r#"{"type": "ComplexItem", "complexItemType": "StructureScan", "version": 3}"#;
    std::fs::write(&p, plan(&format!("{}, {structure}", simple(1, 47.05)))).unwrap();
    let e = read_mission(&p).unwrap_err().to_string();
    assert!(
        e.contains("survey.plan") && e.contains("\"StructureScan\"") && e.contains("line "),
        "{e}"
    );
}

#[test]
fn older_qgc_mission_files_are_read() {
    let text = r#"{
    "fileType": "Mission", "version": 2, "groundStation": "QGroundControl",
    "firmwareType": 3, "vehicleType": 2,
    "plannedHomePosition": {"autoContinue": true, "command": 16, "coordinate": [47.1, 8.2, 420],
        "frame": 0, "id": 0, "param1": 0, "param2": 0, "param3": 0, "param4": 0, "type": "missionItem"},
    "items": [
        {"autoContinue": true, "command": 22, "coordinate": [47.1, 8.2, 30], "frame": 3, "id": 1,
         "param1": 15, "param2": 0, "param3": 0, "param4": 0, "type": "missionItem"},
        {"autoContinue": true, "command": 16, "coordinate": [47.11, 8.21, 40], "frame": 3, "id": 2,
         "param1": 0, "param2": 0, "param3": 0, "param4": null, "type": "missionItem"}
    ]
}"#;
    let tmp = support::tempdir();
    let p = tmp.path().join("old.plan");
    std::fs::write(&p, text).unwrap();
    let m = read_mission(&p).unwrap();
    assert_eq!(m.firmware, Firmware::ArduPilot);
    assert_eq!(m.items.len(), 2);
    assert!((m.home.unwrap().alt - 420.0).abs() < 1e-12);
    assert!((m.items[0].params[0] - 15.0).abs() < 1e-12);
    assert!((m.items[1].lat() - 47.11).abs() < 1e-12);
    assert!(m.items[1].params[3].is_nan());
}

// ----------------------------------------------------------------------------------------------
// Bad input and `convert`

fn convert(dir: &Path, input: &str, output: &str) -> std::process::Output {
    support::run_in(dir, &["convert", input, output])
}

#[test]
fn bad_input_gives_exit_3_and_an_error_naming_file_and_line() {
    let tmp = support::tempdir();
    let d = tmp.path();
    let good_plan = render_mission(
        Path::new("x.plan"),
        &copter_amsl(),
        &ExportExtras::default(),
    )
    .unwrap();
    let good_wpl = render_mission(
        Path::new("x.waypoints"),
        &copter_amsl(),
        &ExportExtras::default(),
    )
    .unwrap();
    let cases: Vec<(&str, String, Vec<&str>)> = vec![
        (
            "truncated.plan",
            good_plan[..good_plan.len() / 2].to_string(),
            vec!["malformed JSON", "line "],
        ),
        (
            "notjson.plan",
            "QGC WPL 110\n".to_string(),
            vec!["line 1", "rename it to .waypoints"],
        ),
        (
            "version.plan",
            good_plan.replace("    \"version\": 1\n}", "    \"version\": 2\n}"),
            vec!["\"version\" is 2"],
        ),
        (
            "missionversion.plan",
            good_plan.replace("        \"version\": 2\n", "        \"version\": 9\n"),
            vec!["\"mission.version\" is 9"],
        ),
        (
            "nocommand.plan",
            good_plan.replacen("\"command\": 16,", "", 1),
            vec!["missing \"command\"", "line "],
        ),
        (
            "noparams.plan",
            good_plan.replacen("\"frame\": 0,", "", 1),
            vec!["missing \"frame\"", "line "],
        ),
        (
            "badtype.plan",
            good_plan.replacen("\"command\": 16,", "\"command\": \"sixteen\",", 1),
            vec!["invalid type", "line "],
        ),
        (
            "nohome.plan",
            good_plan.replace("\"plannedHomePosition\"", "\"plannedHome\""),
            vec!["plannedHomePosition"],
        ),
        (
            "spaces.waypoints",
            good_wpl.replacen("\t", " ", 30),
            vec!["line 2", "spaces"],
        ),
        (
            "fields.waypoints",
            good_wpl.replacen("\t1\n2\t", "\n2\t", 1),
            vec!["line 3", "11 tab-separated fields"],
        ),
        (
            "number.waypoints",
            good_wpl.replacen("40.34520010", "40.3452x", 1),
            vec!["line 4", "latitude", "not a number"],
        ),
        (
            "header.waypoints",
            good_wpl.replacen("QGC WPL 110", "QGC WPL 100", 1),
            vec!["line 1", "version 100"],
        ),
        (
            "crlf-bad.txt",
            good_wpl
                .replace('\n', "\r\n")
                .replacen("\t0\t16\t", "\t0\t", 1),
            vec!["line 2", "11 tab-separated"],
        ),
        ("empty.plan", String::new(), vec!["malformed JSON"]),
        (
            "json.waypoints",
            good_plan.clone(),
            vec!["line 1", "rename it to .plan"],
        ),
        (
            "garbage.plan",
            "<html>not a plan</html>".to_string(),
            vec!["malformed JSON", "line 1 column 1"],
        ),
        (
            "binary.waypoints",
            "\u{0}\u{1}garbage".to_string(),
            vec!["line 1", "header"],
        ),
    ];
    for (name, text, needles) in cases {
        std::fs::write(d.join(name), text).unwrap();
        let o = convert(d, name, "out.kml");
        let err = support::stderr(&o);
        assert_eq!(o.status.code(), Some(3), "{name}: {err}");
        assert!(
            err.contains(name),
            "{name}: error does not name the file: {err}"
        );
        for n in needles {
            assert!(err.contains(n), "{name}: error lacks {n:?}: {err}");
        }
        assert!(!err.contains("panicked"), "{name}: {err}");
        assert!(
            !d.join("out.kml").exists(),
            "{name}: no output on bad input"
        );
    }
    // Non-UTF-8 bytes.
    std::fs::write(d.join("latin1.waypoints"), b"QGC WPL 110\n\xff\xfe\n").unwrap();
    let o = convert(d, "latin1.waypoints", "out.plan");
    assert_eq!(o.status.code(), Some(3));
    assert!(support::stderr(&o).contains("UTF-8"));
    // Missing file.
    let o = convert(d, "missing.plan", "out.plan");
    assert_eq!(o.status.code(), Some(3));
    assert!(support::stderr(&o).contains("missing.plan"));
}

#[test]
fn convert_works_by_extension_refuses_unknown_ones_and_never_overwrites_input() {
    let tmp = support::tempdir();
    let d = tmp.path();
    write_mission(&d.join("in.plan"), &copter_amsl()).unwrap();
    let before = std::fs::read(d.join("in.plan")).unwrap();

    for out in ["a.waypoints", "a.txt", "a.geojson", "a.kml", "b.plan"] {
        let o = convert(d, "in.plan", out);
        assert!(o.status.success(), "{out}: {}", support::stderr(&o));
        assert!(
            support::stdout(&o).contains("7 mission items"),
            "{}",
            support::stdout(&o)
        );
    }
    assert_eq!(read_mission(&d.join("a.txt")).unwrap().items.len(), 7);
    // QGC can save a plan as .txt: read by content.
    std::fs::copy(d.join("in.plan"), d.join("plan-as.txt")).unwrap();
    let o = convert(d, "plan-as.txt", "d.waypoints");
    assert!(o.status.success(), "{}", support::stderr(&o));
    assert_missions_eq(
        "plan as txt",
        &copter_amsl(),
        &read_mission(&d.join("d.waypoints")).unwrap(),
        WPL_TOL,
        false,
    );
    // .waypoints -> .plan keeps items and home.
    let o = convert(d, "a.waypoints", "c.plan");
    assert!(o.status.success());
    assert_missions_eq(
        "wpl->plan",
        &copter_amsl(),
        &read_mission(&d.join("c.plan")).unwrap(),
        WPL_TOL,
        false,
    );

    let o = convert(d, "in.plan", "out.csv");
    assert_eq!(o.status.code(), Some(2), "{}", support::stderr(&o));
    assert!(support::stderr(&o).contains("unknown output extension"));
    std::fs::write(d.join("in.json"), "{}").unwrap();
    let o = convert(d, "in.json", "out.plan");
    assert_eq!(o.status.code(), Some(3));
    assert!(support::stderr(&o).contains("in.json"));
    let o = convert(d, "a.kml", "out.plan");
    assert_eq!(o.status.code(), Some(3));
    assert!(support::stderr(&o).contains("export format"));

    let o = convert(d, "in.plan", "in.plan");
    assert_eq!(o.status.code(), Some(2));
    let o = convert(d, "in.plan", "./sub/../in.plan");
    assert_ne!(o.status.code(), Some(0));
    assert_eq!(
        std::fs::read(d.join("in.plan")).unwrap(),
        before,
        "input untouched"
    );
}

#[test]
fn a_mission_with_fence_is_refused_for_waypoints_and_the_old_file_survives() {
    let tmp = support::tempdir();
    let d = tmp.path();
    write_mission(&d.join("fence.plan"), &copter_with_fence()).unwrap();
    std::fs::write(d.join("old.waypoints"), "keep me").unwrap();
    let o = convert(d, "fence.plan", "old.waypoints");
    assert_eq!(o.status.code(), Some(3));
    assert!(
        support::stderr(&o).contains("geofence"),
        "{}",
        support::stderr(&o)
    );
    assert_eq!(
        std::fs::read_to_string(d.join("old.waypoints")).unwrap(),
        "keep me"
    );
    let leftovers: Vec<_> = std::fs::read_dir(d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
    // The fence survives a .plan round trip.
    let o = convert(d, "fence.plan", "again.plan");
    assert!(o.status.success());
    assert_missions_eq(
        "fence",
        &copter_with_fence(),
        &read_mission(&d.join("again.plan")).unwrap(),
        PLAN_TOL,
        true,
    );
}

// ----------------------------------------------------------------------------------------------
// Property: write -> read is the identity within each format's precision

mod roundtrip_props {
    use super::*;
    use proptest::prelude::*;

    /// `PROPTEST_CASES` when set (to run longer), else `default` (kept small for CI);
    /// `ProptestConfig::with_cases` alone would ignore the variable.
    fn proptest_cases(default: u32) -> u32 {
        std::env::var("PROPTEST_CASES")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(default)
    }

    fn param() -> impl Strategy<Value = f64> {
        prop_oneof![
            4 => -10_000.0f64..10_000.0,
            1 => Just(0.0),
            1 => Just(f64::NAN),
        ]
    }

    fn mission_item() -> impl Strategy<Value = MissionItem> {
        (
            prop::sample::select(vec![16u16, 17, 19, 20, 21, 22, 82, 177, 178, 201, 2000]),
            prop::sample::select(vec![0u8, 2, 3, 5, 6, 10, 11]),
            [param(), param(), param(), param()],
            -90.0f64..90.0,
            -180.0f64..180.0,
            prop_oneof![4 => -500.0f64..9000.0, 1 => Just(f64::NAN)],
            any::<bool>(),
        )
            .prop_map(|(command, frame, p, lat, lon, alt, autocontinue)| {
                // A DO_JUMP must name an existing item in .plan; keep its target at item 1.
                let p0 = if command == cmd::DO_JUMP { 1.0 } else { p[0] };
                // A position needs its altitude (an unset one is refused by .waypoints).
                let alt = if cmd::has_position(command) && alt.is_nan() {
                    0.0
                } else {
                    alt
                };
                MissionItem {
                    command,
                    frame,
                    params: [p0, p[1], p[2], p[3], lat, lon, alt],
                    autocontinue,
                }
            })
    }

    fn mission() -> impl Strategy<Value = Mission> {
        (
            prop::collection::vec(mission_item(), 1..40),
            (-89.0f64..89.0, -179.0f64..179.0, -400.0f64..8000.0),
            prop::sample::select(vec![Firmware::Generic, Firmware::ArduPilot, Firmware::Px4]),
            prop::sample::select(vec![Vehicle::Copter, Vehicle::Plane, Vehicle::Other(19)]),
            1.0f64..40.0,
        )
            .prop_map(
                |(items, (lat, lon, alt), firmware, vehicle, speed)| Mission {
                    firmware,
                    vehicle,
                    home: Some(GeoPoint { lat, lon, alt }),
                    cruise_speed: Some(speed),
                    hover_speed: Some(speed / 2.0),
                    items,
                    fence: vec![],
                    rally: vec![],
                },
            )
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(proptest_cases(200)))]

        #[test]
        fn plan_write_read_is_exact(m in mission()) {
            let text = render_mission(Path::new("p.plan"), &m, &ExportExtras::default()).unwrap();
            let back = terraplan::mission::qgc_plan::parse(&text).unwrap();
            assert_missions_eq("plan", &m, &back, PLAN_TOL, true);
        }

        #[test]
        fn waypoints_write_read_is_within_precision(m in mission()) {
            let text =
                render_mission(Path::new("p.waypoints"), &m, &ExportExtras::default()).unwrap();
            let back = terraplan::mission::wpl::parse(&text).unwrap();
            assert_missions_eq("waypoints", &m, &back, WPL_TOL, false);
        }

        #[test]
        fn readers_never_panic_on_mangled_files(
            m in mission(),
            cut in 0usize..4000,
            junk in "[ \t\r\n0-9a-z{}\\[\\],.:\"-]{0,12}",
        ) {
            for name in ["p.plan", "p.waypoints"] {
                let text = render_mission(Path::new(name), &m, &ExportExtras::default()).unwrap();
                let at = text.char_indices().map(|(i, _)| i).nth(cut % text.len().max(1)).unwrap_or(0);
                let mangled = format!("{}{junk}{}", &text[..at], &text[(at + 3).min(text.len())..]);
                let _ = terraplan::mission::qgc_plan::parse(&mangled);
                let _ = terraplan::mission::wpl::parse(&mangled);
            }
        }
    }
}

/// `terraplan plan` on the bundled tile with a fixed seed writes the same mission files, byte
/// for byte, as the committed golden files (regenerate with `UPDATE_GOLDEN=1` after a change
/// that is meant to alter plans). 120 generations keep it quick; the planner is deterministic
/// for a seed whatever the thread count, so this pins the whole chain from DEM to files.
#[test]
fn plan_on_the_bundled_tile_matches_golden_files() {
    let dir = support::root().join("tests/golden");
    let tmp = support::tempdir();
    let out = tmp.path().join("out");
    let o = support::run(&[
        "plan",
        "--seed",
        "7",
        "--generations",
        "120",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", support::stderr(&o));
    let mut mismatches = Vec::new();
    for f in ["mission.plan", "mission.waypoints", "mission.geojson"] {
        let got = std::fs::read(out.join(f)).unwrap();
        let golden = dir.join(format!("rmnp-seed7-{f}"));
        let Some(same) = golden_matches(&golden, &got) else {
            continue;
        };
        if !same {
            mismatches.push(f);
        }
    }
    assert!(
        mismatches.is_empty(),
        "plan output differs from tests/golden for {mismatches:?} (UPDATE_GOLDEN=1 if intended)"
    );
    // The golden mission is itself safe by the independent check.
    let o = support::run(&[
        "check",
        dir.join("rmnp-seed7-mission.plan").to_str().unwrap(),
        "--dem",
        "dem/rmnp-dem.tif",
        "--clearance",
        "50",
        "--checkpoints",
        "missions/rmnp-40.csv",
        "--radius",
        "250",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", support::stdout(&o));
}

#[test]
fn a_missing_mission_file_is_named_with_its_os_error_once() {
    let dir = support::tempdir();
    let missing = dir.path().join("missing.plan");
    let m = missing.to_str().unwrap();
    let tile = support::bundled_tile();
    for args in [
        vec![
            "check",
            m,
            "--dem",
            tile.to_str().unwrap(),
            "--clearance",
            "50",
        ],
        vec!["convert", m, "out.waypoints"],
        vec!["upload", m, "--url", "udpout:127.0.0.1:9"],
    ] {
        let r = support::run_in(dir.path(), &args);
        let err = support::stderr(&r);
        assert_eq!(r.status.code(), Some(3), "{args:?}: {err}");
        assert!(err.contains(m), "{args:?}: {err}");
        assert_eq!(
            err.matches("No such file or directory").count(),
            1,
            "{args:?}: the OS error is said once: {err}"
        );
    }
}

#[test]
fn the_panic_hook_reports_an_internal_error_with_exit_70() {
    // A forced panic (TERRAPLAN_TEST_FORCE_PANIC, documented in docs/reliability.md) goes
    // through the binary's panic hook: exit 70, "internal error, please report", never
    // Rust's own "panicked at" message and exit 101.
    let r = Command::new(support::bin())
        .args([
            "checkpoints",
            "check",
            "--dem",
            "dem/rmnp-dem.tif",
            "missions/rmnp-40.csv",
        ])
        .current_dir(support::root())
        .env("TERRAPLAN_TEST_FORCE_PANIC", "1")
        .output()
        .unwrap();
    let err = support::stderr(&r);
    assert_eq!(r.status.code(), Some(70), "{err}");
    assert!(
        err.contains(
            "terraplan: internal error, please report: forced by TERRAPLAN_TEST_FORCE_PANIC"
        ),
        "{err}"
    );
    assert!(!err.contains("panicked at"), "{err}");
    // Without the variable the same command works.
    let ok = support::run(&[
        "checkpoints",
        "check",
        "--dem",
        "dem/rmnp-dem.tif",
        "missions/rmnp-40.csv",
    ]);
    assert_ne!(ok.status.code(), Some(70));
}
