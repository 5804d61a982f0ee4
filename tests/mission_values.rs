//! Unset and absurd values in mission and checkpoint files (issue 14, items 1 and 2).
//!
//! * a `nan` latitude in a `.waypoints` file or a `null` latitude/longitude in a `.plan` is
//!   refused at read (exit 3, naming the file, the line and the field) by `check` and
//!   `convert`: `check` never calls such a mission SAFE;
//! * altitudes beyond `f32` or beyond what is physically sensible are refused at write and read,
//!   with the value named; [`Mission::validate_sendable`] refuses what the link must not send;
//! * property-based fuzzing of the `.plan`, `.waypoints` and checkpoint CSV/GeoJSON parsers from
//!   bytes and from mutated valid files: no panic, and every accepted mission or checkpoint
//!   holds only finite in-range values. The case count is small by default; set
//!   `PROPTEST_CASES` to run longer (README, "Tests").

use std::path::Path;

use terraplan::mission::io::{read_mission, render_mission, write_mission, ExportExtras};
use terraplan::mission::validate::{AltitudePolicy, MAX_ITEMS};
use terraplan::mission::{cmd, frame, GeoPoint, Mission, MissionItem};

use crate::support;

/// A mission over the bundled tile: home, takeoff, two waypoints high above the peak, RTL.
fn peak_waypoints(lat2: &str) -> String {
    let (lat, lon) = (40.255113, -105.616875);
    let rows = [
        format!(
            "0\t1\t0\t16\t0\t0\t0\t0\t{lat:.6}\t{:.6}\t3636\t1",
            lon - 0.0303
        ),
        format!(
            "1\t0\t0\t22\t0\t0\t0\t0\t{lat:.6}\t{:.6}\t4400\t1",
            lon - 0.0303
        ),
        format!(
            "2\t0\t0\t16\t0\t0\t0\t0\t{lat2}\t{:.6}\t4400\t1",
            lon - 0.0303
        ),
        format!(
            "3\t0\t0\t16\t0\t0\t0\t0\t{lat:.6}\t{:.6}\t4400\t1",
            lon + 0.0303
        ),
        "4\t0\t2\t20\t0\t0\t0\t0\t0\t0\t0\t1".to_string(),
    ];
    format!("QGC WPL 110\n{}\n", rows.join("\n"))
}

fn check_cli(file: &Path) -> std::process::Output {
    support::run(&[
        "check",
        file.to_str().unwrap(),
        "--dem",
        support::bundled_tile().to_str().unwrap(),
        "--clearance",
        "30",
    ])
}

fn assert_refused(o: &std::process::Output, needles: &[&str]) {
    let err = support::stderr(o);
    assert_eq!(o.status.code(), Some(3), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(
        !support::stdout(o).contains("SAFE"),
        "{}",
        support::stdout(o)
    );
    for n in needles {
        assert!(err.contains(n), "error lacks {n:?}: {err}");
    }
}

#[test]
fn a_nan_latitude_in_waypoints_is_refused_by_check_and_convert_naming_the_line() {
    let dir = support::tempdir();
    let good = dir.path().join("good.waypoints");
    std::fs::write(&good, peak_waypoints("40.255113")).unwrap();
    let o = check_cli(&good);
    assert_eq!(o.status.code(), Some(0), "{}", support::stdout(&o));

    for (name, lat) in [("nan.waypoints", "nan"), ("big.waypoints", "1e308")] {
        let bad = dir.path().join(name);
        std::fs::write(&bad, peak_waypoints(lat)).unwrap();
        // Line 4 is seq 2 (the header is line 1).
        let needles = [name, "line 4", "field 9 (latitude)", "NAV_WAYPOINT"];
        assert_refused(&check_cli(&bad), &needles);
        let o = support::run_in(dir.path(), &["convert", name, "out.plan"]);
        assert_refused(&o, &needles);
        assert!(!dir.path().join("out.plan").exists());
    }
}

/// A `.plan` of the peak mission, written by terraplan from the good `.waypoints`.
fn peak_plan() -> String {
    let m = terraplan::mission::wpl::parse(&peak_waypoints("40.255113")).unwrap();
    render_mission(Path::new("x.plan"), &m, &ExportExtras::default()).unwrap()
}

#[test]
fn a_plan_item_with_null_latitude_or_longitude_is_refused_naming_the_item_and_line() {
    let dir = support::tempdir();
    let plan = peak_plan();
    // The first waypoint's params: [..., lat, lon, alt]; the takeoff has the same lon.
    let lon = "-105.647175";
    assert!(plan.contains(lon), "{plan}");
    for (name, text, field) in [
        (
            "nulllat.plan",
            plan.replacen("40.255113,", "null,", 2),
            "latitude (param5) is not set",
        ),
        (
            "nulllon.plan",
            plan.replacen(&format!("{lon},"), "null,", 1),
            "longitude (param6) is not set",
        ),
    ] {
        assert_ne!(text, plan);
        let p = dir.path().join(name);
        std::fs::write(&p, &text).unwrap();
        let needles = [name, field, "in the item ending at line", "doJumpId 1"];
        assert_refused(&check_cli(&p), &needles);
        let o = support::run_in(dir.path(), &["convert", name, "out.waypoints"]);
        assert_refused(&o, &needles);
    }
    // A home of null is refused too (it is not "three numbers").
    let p = dir.path().join("nullhome.plan");
    let home_lat = "\n            40.255113,\n";
    assert!(plan.contains(home_lat));
    std::fs::write(&p, plan.replacen(home_lat, "\n            null,\n", 1)).unwrap();
    assert_refused(&check_cli(&p), &["nullhome.plan", "plannedHomePosition"]);
}

fn wp(lat: f64, lon: f64, alt: f64) -> MissionItem {
    MissionItem::nav(cmd::NAV_WAYPOINT, frame::GLOBAL, lat, lon, alt)
}

fn mission(items: Vec<MissionItem>) -> Mission {
    Mission {
        home: Some(GeoPoint {
            lat: 40.25,
            lon: -105.6,
            alt: 3000.0,
        }),
        items,
        ..Mission::default()
    }
}

#[test]
fn absurd_altitudes_are_refused_at_write_and_read_with_the_value() {
    let dir = support::tempdir();
    for (alt, shown) in [
        (1e308, "altitude (param7) is 1000000000000000000000"),
        (
            1e39,
            "altitude (param7) is 1000000000000000000000000000000000000000",
        ),
        (
            -1000.0,
            "altitude (param7) is -1000, outside -500..=100000 m",
        ),
    ] {
        let m = mission(vec![wp(40.25, -105.6, 3500.0), wp(40.26, -105.6, alt)]);
        for name in ["a.plan", "a.waypoints"] {
            let p = dir.path().join(name);
            let e = write_mission(&p, &m).unwrap_err().to_string();
            assert!(
                e.contains(name) && e.contains("mission item 2") && e.contains(shown),
                "{e}"
            );
            assert!(!p.exists(), "{name}: nothing is written");
        }
        assert!(m.validate_sendable().is_err());
    }
    // At read: the same values typed into files.
    let good = mission(vec![wp(40.25, -105.6, 3500.0), wp(40.26, -105.6, 3600.0)]);
    for name in ["r.plan", "r.waypoints"] {
        let text = render_mission(Path::new(name), &good, &ExportExtras::default()).unwrap();
        // The .plan's param7 (the last of `params`; the `Altitude` key is QGC's display copy).
        let needle = if name.ends_with("plan") {
            "\n                    3600\n"
        } else {
            "3600.000000"
        };
        assert!(text.contains(needle), "{text}");
        let p = dir.path().join(name);
        std::fs::write(
            &p,
            text.replacen(
                needle,
                &needle
                    .replace("3600.000000", "1e308")
                    .replace("3600", "1e308"),
                1,
            ),
        )
        .unwrap();
        let e = read_mission(&p).unwrap_err().to_string();
        assert!(
            e.contains(name) && e.contains("altitude (param7) is 1000000000"),
            "{e}"
        );
        // A param beyond f32 is refused as well (it would be sent as inf).
        let text = render_mission(Path::new(name), &good, &ExportExtras::default()).unwrap();
        let p1 = if name.ends_with("plan") {
            text.replacen(
                "\"params\": [\n                    0,",
                "\"params\": [\n                    1e39,",
                1,
            )
        } else {
            text.replacen("\t0\t16\t0.000000", "\t0\t16\t1e39", 2)
        };
        assert_ne!(p1, text, "{name}");
        std::fs::write(&p, p1).unwrap();
        let e = read_mission(&p).unwrap_err().to_string();
        assert!(
            e.contains("param1 is 1000000000000000000000000000000000000000"),
            "{e}"
        );
    }
}

#[test]
fn the_terrain_check_refuses_an_unset_position_built_in_memory() {
    let tiles = terraplan::dem::TileSet::open(&[support::bundled_tile()]).unwrap();
    let mut m = mission(vec![
        MissionItem::nav(cmd::NAV_TAKEOFF, frame::GLOBAL, 0.0, 0.0, 4400.0),
        wp(40.255, -105.64, 4400.0),
        wp(40.255, -105.58, 4400.0),
    ]);
    m.home = Some(GeoPoint {
        lat: 40.255,
        lon: -105.64,
        alt: 3600.0,
    });
    let opts = terraplan::mission::check::CheckOptions {
        clearance: 30.0,
        ..Default::default()
    };
    let r = terraplan::mission::check::check(&m, &tiles, &opts).unwrap();
    assert!(
        r.safe,
        "{}",
        terraplan::mission::check::render_text(&r, "m")
    );
    m.items[2].params[4] = f64::NAN;
    let e = terraplan::mission::check::check(&m, &tiles, &opts).unwrap_err();
    assert!(
        e.to_string()
            .starts_with("item 3: NAV_WAYPOINT: latitude (param5) is not set"),
        "{e}"
    );
    m.items[2].params[4] = 40.255;
    m.home.as_mut().unwrap().lon = f64::NAN;
    assert!(terraplan::mission::check::check(&m, &tiles, &opts).is_err());
}

#[test]
fn more_items_than_a_vehicle_holds_are_refused_without_reading_them_all() {
    let mut text = String::from("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t40\t-105\t3000\t1\n");
    for seq in 1..=MAX_ITEMS + 1 {
        text.push_str(&format!("{seq}\t0\t0\t16\t0\t0\t0\t0\t40\t-105\t3000\t1\n"));
    }
    let e = terraplan::mission::wpl::parse(&text)
        .unwrap_err()
        .to_string();
    assert!(e.contains("more than 65534 items"), "{e}");
    let m = mission(vec![wp(40.0, -105.0, 3000.0); MAX_ITEMS + 1]);
    let e = m.validate_sendable().unwrap_err().to_string();
    assert!(e.contains("65535 mission items"), "{e}");
}

#[test]
fn checkpoint_files_with_unset_or_absurd_coordinates_are_refused_by_line() {
    let p = Path::new("cps.csv");
    for (row, needle) in [
        ("nan,-105.6", "line 3: lat \"nan\" is not a finite number"),
        ("40.2,inf", "line 3: lon \"inf\" is not a finite number"),
        (
            "91,-105.6",
            "line 3: lat \"91\" is outside -90..=90 degrees",
        ),
    ] {
        let text = format!("lat,lon\n40.1,-105.6\n{row}\n40.3,-105.6\n");
        let e = terraplan::checkpoints::parse_csv(p, &text)
            .unwrap_err()
            .to_string();
        assert!(e.contains("cps.csv") && e.contains(needle), "{e}");
    }
    let g = r#"{"type":"FeatureCollection","features":[{"type":"Feature","geometry":{"type":"Point","coordinates":[200,40]},"properties":{}}]}"#;
    let e = terraplan::checkpoints::parse_geojson(Path::new("c.geojson"), g)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("feature 1: longitude 200 is outside -180..=180"),
        "{e}"
    );
}

// ----------------------------------------------------------------------------------------------
// Fuzzing from bytes

mod fuzz {
    use super::*;
    use proptest::prelude::*;

    /// `PROPTEST_CASES` when set, else `default` (kept small for CI).
    fn cases(default: u32) -> u32 {
        std::env::var("PROPTEST_CASES")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(default)
    }

    fn seeds() -> Vec<String> {
        let m = terraplan::mission::wpl::parse(&peak_waypoints("40.255113")).unwrap();
        let mut fenced = m.clone();
        for (lat, lon) in [(40.2, -105.7), (40.3, -105.7), (40.3, -105.5)] {
            fenced.fence.push(MissionItem {
                command: cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                frame: frame::GLOBAL,
                params: [3.0, 0.0, 0.0, 0.0, lat, lon, 0.0],
                autocontinue: false,
            });
        }
        fenced.rally.push(MissionItem {
            autocontinue: false,
            ..MissionItem::nav(
                cmd::NAV_RALLY_POINT,
                frame::GLOBAL_RELATIVE_ALT,
                40.25,
                -105.6,
                50.0,
            )
        });
        vec![
            peak_waypoints("40.255113"),
            render_mission(Path::new("a.plan"), &fenced, &ExportExtras::default()).unwrap(),
            "lat,lon,name\n40.1,-105.6,a\n40.2,-105.6,b\n".to_string(),
            terraplan::checkpoints::to_geojson(&[terraplan::checkpoints::Checkpoint {
                name: "a".into(),
                lat: 40.1,
                lon: -105.6,
            }]),
        ]
    }

    /// Everything a reader accepted holds only finite, in-range values.
    fn accepted_is_valid(bytes: &[u8]) {
        let text = String::from_utf8_lossy(bytes);
        if let Ok(m) = terraplan::mission::wpl::parse(&text) {
            m.validate_values(AltitudePolicy::Required)
                .unwrap_or_else(|e| panic!("wpl accepted {e}: {text:?}"));
        }
        if let Ok(m) = terraplan::mission::qgc_plan::parse(&text) {
            m.validate_values(AltitudePolicy::UnsetAllowed)
                .unwrap_or_else(|e| panic!("plan accepted {e}: {text:?}"));
            // What the .plan reader accepts, its writer writes.
            render_mission(Path::new("x.plan"), &m, &ExportExtras::default())
                .unwrap_or_else(|e| panic!("plan accepted but cannot write {e}: {text:?}"));
        }
        for cps in [
            terraplan::checkpoints::parse_csv(Path::new("f.csv"), &text),
            terraplan::checkpoints::parse_geojson(Path::new("f.geojson"), &text),
        ]
        .into_iter()
        .flatten()
        {
            for c in cps {
                assert!(
                    c.lat.abs() <= 90.0 && c.lon.abs() <= 180.0,
                    "checkpoint {c:?} accepted: {text:?}"
                );
            }
        }
    }

    /// Tokens that make values unset or absurd, spliced into valid files.
    const TOKENS: &[&str] = &[
        "nan", "NaN", "null", "inf", "-inf", "1e308", "1e39", "-1e39", "1e400", "91", "-181",
        "3e9", "0", "-0", "\t", "\n", ",", "\"", "{", "}", "[", "]", "\u{feff}", "\r\n",
    ];

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(cases(64)))]

        #[test]
        fn random_bytes_never_panic_and_accept_only_valid_values(
            bytes in prop::collection::vec(any::<u8>(), 0..2048)
        ) {
            accepted_is_valid(&bytes);
        }

        #[test]
        fn mutated_valid_files_never_panic_and_accept_only_valid_values(
            which in 0usize..4,
            edits in prop::collection::vec((0usize..100_000, 0usize..12, 0usize..TOKENS.len()), 1..6),
        ) {
            let mut text = seeds()[which].clone();
            for (at, cut, tok) in edits {
                let chars: Vec<usize> = text.char_indices().map(|(i, _)| i).collect();
                let start = chars.get(at % chars.len().max(1)).copied().unwrap_or(0);
                let end = chars
                    .get((at % chars.len().max(1)) + cut)
                    .copied()
                    .unwrap_or(text.len());
                text = format!("{}{}{}", &text[..start], TOKENS[tok], &text[end..]);
            }
            accepted_is_valid(text.as_bytes());
        }
    }
}
