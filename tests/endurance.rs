//! Issue #16.1: the flight-time estimate of any mission, and `check --endurance`.
//!
//! The arithmetic is checked on hand-built missions with the expected numbers worked out here
//! by hand, on a real imported reference mission (../shared/reference), and through the CLI.

use std::path::Path;

use terraplan::mission::endurance::{self, Limits, Model, EARTH_RADIUS_M};
use terraplan::mission::{cmd, frame, GeoPoint, Mission, MissionItem, Vehicle};

use crate::support;

/// One hundredth of a degree of arc on the estimate's sphere, metres (1111.95 m).
fn arc(deg: f64) -> f64 {
    EARTH_RADIUS_M * deg.to_radians()
}

fn eq(a: f64, b: f64, what: &str) {
    assert!(
        (a - b).abs() <= 1e-6 * b.abs().max(1.0),
        "{what}: {a} vs {b}"
    );
}

/// A copter along the equator, heights above home (frame 3): takeoff to 30 m, east 0.01 deg
/// with a 10 s hold, east 0.01 deg more climbing to 60 m, back to home, land.
fn copter_out_and_back() -> Mission {
    let mut hold = MissionItem::nav(
        cmd::NAV_WAYPOINT,
        frame::GLOBAL_RELATIVE_ALT,
        0.0,
        0.01,
        30.0,
    );
    hold.params[0] = 10.0;
    Mission {
        vehicle: Vehicle::Copter,
        home: Some(GeoPoint {
            lat: 0.0,
            lon: 0.0,
            alt: 100.0,
        }),
        hover_speed: Some(5.0),
        cruise_speed: Some(15.0),
        items: vec![
            MissionItem::nav(cmd::NAV_TAKEOFF, frame::GLOBAL_RELATIVE_ALT, 0.0, 0.0, 30.0),
            hold,
            MissionItem::nav(
                cmd::NAV_WAYPOINT,
                frame::GLOBAL_RELATIVE_ALT,
                0.0,
                0.02,
                60.0,
            ),
            MissionItem::nav(
                cmd::NAV_WAYPOINT,
                frame::GLOBAL_RELATIVE_ALT,
                0.0,
                0.0,
                60.0,
            ),
            MissionItem::nav(cmd::NAV_LAND, frame::GLOBAL_RELATIVE_ALT, 0.0, 0.0, 0.0),
        ],
        ..Default::default()
    }
}

#[test]
fn copter_out_and_back_by_hand() {
    let m = copter_out_and_back();
    let model = Model {
        climb_rate: 3.0,
        descent_rate: 2.0,
        ..Model::default()
    };
    let t = endurance::estimate(&m, &model);
    let l = arc(0.01);
    // Copter: the mission's hoverSpeed, 5 m/s.
    eq(t.speed_m_s, 5.0, "speed");
    // Takeoff: 30 m at 3 m/s.
    eq(t.takeoff_s, 10.0, "takeoff");
    // Cruise: L at 5 m/s, then L at 5 m/s while climbing 30 m (10 s < L/5 = 222 s).
    eq(t.cruise_s, 2.0 * l / 5.0, "cruise");
    // Hover: the 10 s hold in param1.
    eq(t.hover_s, 10.0, "hover");
    // Return: 2L back to home at 5 m/s.
    eq(t.return_s, 2.0 * l / 5.0, "return");
    // Landing: 60 m at 2 m/s.
    eq(t.landing_s, 30.0, "landing");
    eq(t.total_s, 50.0 + 4.0 * l / 5.0, "total");
    eq(t.distance_m, 4.0 * l, "distance");
    assert!(!t.implied_return && !t.unbounded);

    // The verdict: 50 + 4L/5 = 939.56 s. A 20-minute endurance less 20% = 960 s fits; 19
    // minutes (912 s usable) does not; the distance limit counts the 4L = 4.448 km.
    let lim = |min: f64, km: Option<f64>| Limits {
        endurance_s: Some(min * 60.0),
        max_distance_m: km.map(|k| k * 1000.0),
        reserve_pct: 20.0,
    };
    assert!(lim(20.0, None).verdict(&t).fits);
    let v = lim(19.0, None).verdict(&t);
    assert!(!v.fits);
    assert!(
        v.reasons[0].contains("exceeds the usable 15 min 12 s"),
        "{v:?}"
    );
    assert!(lim(20.0, Some(5.6)).verdict(&t).fits); // 4.48 km usable
    assert!(!lim(20.0, Some(5.5)).verdict(&t).fits); // 4.40 km usable
}

#[test]
fn plane_amsl_change_speed_and_rtl_by_hand() {
    let mut speed = MissionItem {
        command: cmd::DO_CHANGE_SPEED,
        frame: frame::MISSION,
        params: [0.0, 10.0, -1.0, 0.0, 0.0, 0.0, 0.0],
        autocontinue: true,
    };
    speed.params[0] = 1.0;
    let m = Mission {
        vehicle: Vehicle::Plane,
        home: Some(GeoPoint {
            lat: 0.0,
            lon: 0.0,
            alt: 1000.0,
        }),
        cruise_speed: Some(20.0),
        hover_speed: Some(5.0),
        items: vec![
            MissionItem::nav(cmd::NAV_TAKEOFF, frame::GLOBAL, 0.0, 0.0, 1100.0),
            speed,
            // 0.0001 deg (11.1 m) while climbing 60 m: the climb (20 s) sets the time.
            MissionItem::nav(cmd::NAV_WAYPOINT, frame::GLOBAL, 0.0, 0.0001, 1160.0),
            MissionItem::nav(cmd::NAV_WAYPOINT, frame::GLOBAL, 0.0, 0.01, 1160.0),
            MissionItem {
                command: cmd::NAV_RETURN_TO_LAUNCH,
                frame: frame::MISSION,
                params: [0.0; 7],
                autocontinue: true,
            },
        ],
        ..Default::default()
    };
    let t = endurance::estimate(&m, &Model::default());
    let l = arc(0.01);
    // A plane starts at its cruiseSpeed; DO_CHANGE_SPEED sets 10 m/s before any leg.
    eq(t.speed_m_s, 20.0, "speed");
    eq(t.takeoff_s, 100.0 / 3.0, "takeoff");
    eq(t.cruise_s, 20.0 + 0.99 * l / 10.0, "cruise");
    eq(t.return_s, l / 10.0, "return");
    eq(t.landing_s, 160.0 / 3.0, "landing");
    eq(t.hover_s, 0.0, "hover");
    eq(
        t.total_s,
        100.0 / 3.0 + 20.0 + 0.99 * l / 10.0 + l / 10.0 + 160.0 / 3.0,
        "total",
    );
    eq(t.distance_m, 2.0 * l, "distance");
}

#[test]
fn loiter_time_and_turns_count_as_hover() {
    let mut lt = MissionItem::nav(
        cmd::NAV_LOITER_TIME,
        frame::GLOBAL_RELATIVE_ALT,
        0.0,
        0.0,
        30.0,
    );
    lt.params[0] = 45.0;
    let mut turns = MissionItem::nav(
        cmd::NAV_LOITER_TURNS,
        frame::GLOBAL_RELATIVE_ALT,
        0.0,
        0.0,
        30.0,
    );
    turns.params[0] = 2.0;
    turns.params[2] = 50.0;
    let m = Mission {
        home: Some(GeoPoint {
            lat: 0.0,
            lon: 0.0,
            alt: 0.0,
        }),
        hover_speed: Some(5.0),
        items: vec![
            MissionItem::nav(cmd::NAV_TAKEOFF, frame::GLOBAL_RELATIVE_ALT, 0.0, 0.0, 30.0),
            lt,
            turns,
            MissionItem::nav(cmd::NAV_LAND, frame::GLOBAL_RELATIVE_ALT, 0.0, 0.0, 0.0),
        ],
        ..Default::default()
    };
    let t = endurance::estimate(&m, &Model::default());
    // 45 s + two turns of a 50 m circle at 5 m/s (2 * 2 pi 50 / 5 = 125.66 s).
    eq(
        t.hover_s,
        45.0 + 2.0 * 2.0 * std::f64::consts::PI * 50.0 / 5.0,
        "hover",
    );
    eq(t.takeoff_s, 10.0, "takeoff");
    eq(t.landing_s, 10.0, "landing");
    eq(t.cruise_s + t.return_s, 0.0, "no legs");
}

/// An independent haversine for the reference mission (not the library's function).
fn hav(a: (f64, f64), b: (f64, f64)) -> f64 {
    let r = 6_371_008.8f64;
    let (p1, p2) = (a.0.to_radians(), b.0.to_radians());
    let h = ((p2 - p1) / 2.0).sin().powi(2)
        + p1.cos() * p2.cos() * ((b.1 - a.1).to_radians() / 2.0).sin().powi(2);
    2.0 * r * h.sqrt().asin()
}

#[test]
fn a_real_qgc_reference_mission() {
    let Some(p) = support::shared_or_skip(
        "endurance_reference_mission",
        "reference/qgc_simple_square.plan",
    ) else {
        return;
    };
    let m = terraplan::mission::io::read_mission(&p).expect("reads");
    let t = endurance::estimate(&m, &Model::default());
    // The file: a PX4 copter, hoverSpeed 5, home 47.397742,8.545594 at 488 m; takeoff to 20 m
    // above home at home, then four waypoints of a square at 20 m, and no land or RTL item.
    let pts = [
        (47.397742, 8.545594),
        (47.398742, 8.546594),
        (47.398742, 8.544594),
        (47.396742, 8.544594),
        (47.396742, 8.546594),
    ];
    let legs: f64 = pts.windows(2).map(|w| hav(w[0], w[1])).sum();
    let back = hav(pts[4], pts[0]);
    eq(t.speed_m_s, 5.0, "hoverSpeed");
    eq(t.takeoff_s, 20.0 / 3.0, "takeoff");
    assert!(t.implied_return, "no land/RTL: return and landing added");
    eq(t.cruise_s, legs / 5.0, "cruise");
    eq(t.return_s, back / 5.0, "return");
    eq(t.landing_s, 20.0 / 3.0, "landing");
    eq(t.distance_m, legs + back, "distance");
    eq(
        t.total_s,
        t.takeoff_s + t.cruise_s + t.hover_s + t.return_s + t.landing_s,
        "parts add up",
    );
}

fn golden_plan() -> std::path::PathBuf {
    support::root().join("tests/golden/rmnp-seed7-mission.plan")
}

#[test]
fn cli_check_endurance_verdicts_and_exit_codes() {
    let plan = golden_plan();
    let m = terraplan::mission::io::read_mission(&plan).expect("golden plan reads");
    let t = endurance::estimate(&m, &Model::default());
    let min = t.total_s / 60.0;
    let tile = support::bundled_tile();
    let run = |extra: &[&str]| {
        let mut args: Vec<String> = vec![
            "check".into(),
            plan.display().to_string(),
            "--dem".into(),
            tile.display().to_string(),
            "--clearance".into(),
            "50".into(),
        ];
        args.extend(extra.iter().map(|s| s.to_string()));
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        support::run(&a)
    };
    // Without a limit: the estimate is printed, the verdict is the terrain check's (0).
    let o = run(&[]);
    assert_eq!(o.status.code(), Some(0), "{}", support::stderr(&o));
    assert!(support::stdout(&o).contains("estimated flight time"));
    // The limit with the 20% reserve: an endurance of exactly total/0.8 fits, 1% less does not.
    let fits = format!("{}", min / 0.8 * 1.0001);
    let over = format!("{}", min / 0.8 * 0.99);
    let o = run(&["--endurance", &fits]);
    assert_eq!(o.status.code(), Some(0), "{}", support::stdout(&o));
    assert!(support::stdout(&o).contains("ENDURANCE OK"));
    let o = run(&["--endurance", &over]);
    assert_eq!(o.status.code(), Some(1), "over the endurance is exit 1");
    let so = support::stdout(&o);
    assert!(so.contains("OVER ENDURANCE"), "{so}");
    assert!(so.contains("20% reserve"), "{so}");
    // --reserve 0: the raw endurance.
    let o = run(&[
        "--endurance",
        &format!("{}", min * 1.0001),
        "--reserve",
        "0",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", support::stdout(&o));
    // JSON: the estimate and the verdict.
    let o = run(&["--endurance", &over, "--json"]);
    assert_eq!(o.status.code(), Some(1));
    let j: serde_json::Value = serde_json::from_str(&support::stdout(&o)).expect("JSON");
    assert_eq!(j["ok"], false);
    assert_eq!(j["endurance"]["verdict"]["fits"], false);
    let total = j["endurance"]["flight_time"]["total_s"].as_f64().unwrap();
    eq(total, t.total_s, "JSON total");
    // Bad numbers: exit 2 naming the flag.
    for (flag, v) in [
        ("--endurance", "0"),
        ("--reserve", "100"),
        ("--max-distance", "nan"),
    ] {
        let o = run(&[flag, v]);
        assert_eq!(o.status.code(), Some(2), "{flag} {v}");
        assert!(
            support::stderr(&o).contains(flag),
            "{}",
            support::stderr(&o)
        );
    }
}

#[test]
fn limits_none_never_judge() {
    let t = endurance::estimate(&copter_out_and_back(), &Model::default());
    let v = Limits::none().verdict(&t);
    assert!(v.fits && v.reasons.is_empty());
    let _ = Path::new("");
}
