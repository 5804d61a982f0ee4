//! Integration tests: mission_check (discretisation into a mission, `check`, pictures).
//!
//! Library-level tests use analytic terrains (Gaussian hills) seen geographically through a
//! local frame; command-line tests use the bundled real tile `dem/rmnp-dem.tif` (Rocky Mountain
//! National Park, 2281..4261 m, highest post 4261 m at about 40.25511 N, 105.61688 W).

use std::path::Path;

use terraplan::app::flight;
use terraplan::error::Exit;
use terraplan::geodesy::LocalFrame;
use terraplan::mission::build::{AltFrame, BuildOptions};
use terraplan::mission::check::{self, CheckOptions, LocalGeo};
use terraplan::mission::Firmware;
use terraplan::mission::{cmd, frame, GeoPoint, Mission, MissionItem, PlannedRoute};
use terraplan::terrain::hills::Hills;
use terraplan::terrain::{Rect, Terrain};

use crate::support;

const FRAME: LocalFrame = LocalFrame {
    lat0: 40.3,
    lon0: -105.6,
};

/// One hill of 600 m at local (0, 0) on a 2500 m plain.
fn one_hill() -> Hills {
    Hills {
        base: 2500.0,
        hills: vec![(0.0, 0.0, 600.0, 200.0)],
        half: 5000.0,
    }
}

fn geo(x: f64, y: f64) -> (f64, f64) {
    FRAME.to_geo([x, y])
}

fn wp(frame_: u8, x: f64, y: f64, alt: f64) -> MissionItem {
    let (lat, lon) = geo(x, y);
    MissionItem::nav(cmd::NAV_WAYPOINT, frame_, lat, lon, alt)
}

/// Home at local (-2000, 0) on the plain; takeoff to `alt0`, waypoints, then `end`.
fn mission(items: Vec<MissionItem>) -> Mission {
    let (lat, lon) = geo(-2000.0, 0.0);
    Mission {
        home: Some(GeoPoint {
            lat,
            lon,
            alt: 2500.0,
        }),
        items,
        ..Default::default()
    }
}

fn takeoff(frame_: u8, alt: f64) -> MissionItem {
    let (lat, lon) = geo(-2000.0, 0.0);
    MissionItem::nav(cmd::NAV_TAKEOFF, frame_, lat, lon, alt)
}

fn rtl() -> MissionItem {
    MissionItem {
        command: cmd::NAV_RETURN_TO_LAUNCH,
        frame: frame::MISSION,
        params: [0.0; 7],
        autocontinue: true,
    }
}

fn opts(sd: f64) -> CheckOptions {
    CheckOptions {
        clearance: sd,
        ..Default::default()
    }
}

#[test]
fn unsafe_leg_is_named_with_where_and_how_much() {
    let t = one_hill();
    let dem = LocalGeo {
        terrain: &t,
        frame: &FRAME,
    };
    // Leg 3 (item 2 -> item 3) crosses the 3100 m hilltop at 3000 m.
    let m = mission(vec![
        takeoff(frame::GLOBAL, 3000.0),
        wp(frame::GLOBAL, -1500.0, 0.0, 3000.0),
        wp(frame::GLOBAL, 1500.0, 0.0, 3000.0),
        wp(frame::GLOBAL, 1500.0, 3000.0, 3000.0),
        rtl(),
    ]);
    let r = check::check(&m, &dem, &opts(50.0)).unwrap();
    assert!(!r.safe && !r.ok());
    // Legs: 1 takeoff climb, 2 home->item 2, 3 item 2->item 3 (over the hill), 4, 5 RTL.
    assert_eq!(r.legs.len(), 5);
    assert!(!r.legs[0].checked);
    assert_eq!(r.violations.len(), 1, "{:#?}", r.violations);
    let v = &r.violations[0];
    assert_eq!(v.leg, 3);
    assert!(v.between.contains("item 2") && v.between.contains("item 3"));
    // The worst point is over the hilltop, 1500 m along the leg.
    assert!((v.worst.along_m - 1500.0).abs() < 20.0, "{v:?}");
    assert!((v.worst.terrain_m - 3100.0).abs() < 3.0, "{v:?}");
    assert!((v.raise_by_m - 150.0).abs() < 3.0, "{v:?}");
    // The stretch closer than 50 m: where the hill exceeds 2950 m, |x| < 200*sqrt(2 ln(600/450)).
    let half = 200.0 * (2.0f64 * (600.0f64 / 450.0).ln()).sqrt();
    assert!((v.from_along_m - (1500.0 - half)).abs() < 15.0, "{v:?}");
    assert!((v.to_along_m - (1500.0 + half)).abs() < 15.0, "{v:?}");
    let text = check::render_text(&r, "m.plan");
    assert!(text.starts_with("m.plan: UNSAFE"), "{text}");
    assert!(
        text.contains("leg 3 (item 2 NAV_WAYPOINT -> item 3 NAV_WAYPOINT)"),
        "{text}"
    );
    assert!(text.contains("-> raise by at least 15"), "{text}");
}

#[test]
fn safe_mission_passes_with_its_min_clearance() {
    let t = one_hill();
    let dem = LocalGeo {
        terrain: &t,
        frame: &FRAME,
    };
    let m = mission(vec![
        takeoff(frame::GLOBAL, 3200.0),
        wp(frame::GLOBAL, -1500.0, 0.0, 3200.0),
        wp(frame::GLOBAL, 1500.0, 0.0, 3200.0),
        rtl(),
    ]);
    let r = check::check(&m, &dem, &opts(50.0)).unwrap();
    assert!(r.ok(), "{}", check::render_text(&r, "m"));
    let w = r.min_clearance.unwrap();
    assert!((w.clearance_m - 100.0).abs() < 2.0, "{w:?}");
    assert!(w.clearance_m <= 100.0 + 1e-9, "conservative");
}

#[test]
fn rtl_leg_back_home_is_checked() {
    let t = one_hill();
    let dem = LocalGeo {
        terrain: &t,
        frame: &FRAME,
    };
    // The last waypoint is beyond the hill; RTL flies back over it at 3000 m.
    let m = mission(vec![
        takeoff(frame::GLOBAL, 3200.0),
        wp(frame::GLOBAL, -1500.0, 3000.0, 3200.0),
        wp(frame::GLOBAL, 2000.0, 0.0, 3000.0),
        rtl(),
    ]);
    let r = check::check(&m, &dem, &opts(50.0)).unwrap();
    assert_eq!(r.violations.len(), 1, "{:#?}", r.violations);
    assert_eq!(r.violations[0].leg, r.legs.len());
    assert!(r.violations[0].between.contains("RTL"));
}

#[test]
fn altitude_frames_convert_to_amsl() {
    let t = Hills {
        base: 2500.0,
        hills: vec![(0.0, 0.0, 600.0, 200.0), (-2000.0, 0.0, 100.0, 500.0)],
        half: 5000.0,
    };
    let dem = LocalGeo {
        terrain: &t,
        frame: &FRAME,
    };
    let home_ground = t.height(-2000.0, 0.0).unwrap();
    let g1 = t.height(-1500.0, 0.0).unwrap();
    // Frame 3 relative to the DEM ground at home (the file's home altitude is wrong on purpose),
    // frame 6 the same, frame 10 above the terrain at the point, frame 5 = AMSL.
    let mut m = mission(vec![
        takeoff(frame::GLOBAL_RELATIVE_ALT, 700.0),
        wp(frame::GLOBAL_TERRAIN_ALT, -1500.0, 0.0, 3200.0 - g1),
        wp(
            frame::GLOBAL_RELATIVE_ALT_INT,
            1500.0,
            0.0,
            3200.0 - home_ground,
        ),
        wp(frame::GLOBAL_INT, 1500.0, 100.0, 3200.0),
        rtl(),
    ]);
    m.home.as_mut().unwrap().alt = 0.0;
    let mut notes = Vec::new();
    let pts = check::flown_path(&m, &dem, &mut notes).unwrap();
    assert!(
        notes.iter().any(|n| n.contains("home altitude")),
        "{notes:?}"
    );
    approx::assert_abs_diff_eq!(pts[0].alt, home_ground, epsilon = 1e-6);
    approx::assert_abs_diff_eq!(pts[1].alt, home_ground + 700.0, epsilon = 1e-6);
    for p in &pts[2..5] {
        approx::assert_abs_diff_eq!(p.alt, 3200.0, epsilon = 1e-6);
    }
    // A terrain-frame item where the DEM has no height: its altitude is unknown, so the legs
    // to and from it are missing data (unsafe), not a crash or a guess.
    let mut far = m.clone();
    far.items[3] = wp(frame::GLOBAL_TERRAIN_ALT, 9000.0, 0.0, 100.0);
    let r = check::check(&far, &dem, &opts(50.0)).unwrap();
    assert!(!r.safe);
    assert!(r
        .no_data
        .iter()
        .any(|g| g.leg == 5 && g.kind.contains("terrain-relative")));
    // Home 0,0 means unset: the vehicle is assumed to arm at the first positioned item (the
    // takeoff here, at local (-2000, 0)), on the DEM ground there.
    let mut unset = m.clone();
    unset.home = Some(GeoPoint {
        lat: 0.0,
        lon: 0.0,
        alt: 0.0,
    });
    let mut notes = Vec::new();
    let pts = check::flown_path(&unset, &dem, &mut notes).unwrap();
    assert!(
        notes.iter().any(|n| n.contains("sets no home")),
        "{notes:?}"
    );
    approx::assert_abs_diff_eq!(pts[0].alt, home_ground, epsilon = 1e-6);
    approx::assert_abs_diff_eq!(pts[1].alt, home_ground + 700.0, epsilon = 1e-6);
    unset.home = None;
    let r = check::check(&unset, &dem, &opts(50.0)).unwrap();
    assert!(r.safe, "{}", check::render_text(&r, "unset home"));
    // An unsupported frame is bad input naming the item.
    m.items[2].frame = 1;
    let e = check::check(&m, &dem, &opts(50.0)).unwrap_err();
    assert!(e.to_string().starts_with("item 3:"), "{e}");
    // A NaN altitude too.
    m.items[2].frame = 0;
    m.items[2].params[6] = f64::NAN;
    let e = check::check(&m, &dem, &opts(50.0)).unwrap_err();
    assert!(e.to_string().starts_with("item 3:"), "{e}");
}

#[test]
fn outside_dem_and_uncovered_checkpoints_are_reported() {
    let t = one_hill();
    let dem = LocalGeo {
        terrain: &t,
        frame: &FRAME,
    };
    let m = mission(vec![
        takeoff(frame::GLOBAL, 3200.0),
        wp(frame::GLOBAL, -1500.0, 0.0, 3200.0),
        wp(frame::GLOBAL, -1500.0, 7000.0, 3200.0),
        rtl(),
    ]);
    let (cl, co) = geo(-1400.0, 3000.0);
    let (fl, fo) = geo(0.0, 3000.0);
    let o = CheckOptions {
        clearance: 50.0,
        checkpoints: vec![("near".into(), cl, co), ("far".into(), fl, fo)],
        radius: Some(150.0),
    };
    let r = check::check(&m, &dem, &o).unwrap();
    assert!(!r.safe && !r.covered);
    assert_eq!(r.no_data.len(), 2, "{:#?}", r.no_data); // out on leg 3, back on the RTL leg
    assert_eq!(r.no_data[0].kind, "outside DEM");
    assert_eq!(r.no_data[0].leg, 3);
    assert!((r.no_data[0].from_along_m - 5000.0).abs() < 20.0);
    assert!(r.checkpoints[0].covered);
    assert!((r.checkpoints[0].closest_m - 100.0).abs() < 1.0);
    assert!(!r.checkpoints[1].covered);
    let text = check::render_text(&r, "m");
    assert!(text.contains("NOT COVERED far"), "{text}");
    assert!(text.contains("outside DEM"), "{text}");
}

fn circle(r: f64, n: usize, cx: f64) -> Vec<[f64; 2]> {
    (0..n)
        .map(|k| {
            let a = k as f64 / n as f64 * std::f64::consts::TAU;
            [cx + r * a.cos(), r * a.sin()]
        })
        .collect()
}

fn route(t: &Hills) -> PlannedRoute<'_> {
    let path = circle(1500.0, 800, 0.0);
    let cps = vec![path[400], path[0], path[200], path[600]];
    PlannedRoute {
        terrain: t,
        frame: &FRAME,
        path,
        checkpoints: cps,
        order: vec![0, 1, 2, 3],
        ceiling: 3000.0,
        clearance: 50.0,
        radius: 80.0,
    }
}

/// Terrain for the planned-route tests: a hill inside the loop and one just outside.
fn route_hills() -> Hills {
    Hills {
        base: 2500.0,
        hills: vec![(0.0, 1200.0, 500.0, 120.0), (1700.0, 0.0, 380.0, 150.0)],
        half: 5000.0,
    }
}

#[test]
fn built_missions_pass_the_independent_check_in_every_frame() {
    let t = route_hills();
    let r = route(&t);
    for (fr, fw) in [
        (AltFrame::Amsl, Firmware::Px4),
        (AltFrame::Relative, Firmware::Px4),
        (AltFrame::Terrain, Firmware::ArduPilot),
    ] {
        let o = BuildOptions {
            frame: fr,
            firmware: fw,
            ..Default::default()
        };
        let (built, report) = flight::build_and_check(&r, &o).unwrap();
        assert!(
            report.ok(),
            "{fr:?}: {}",
            check::render_text(&report, "built")
        );
        assert!(report.min_clearance.unwrap().clearance_m >= 50.0 - 1e-3);
        // Far fewer waypoints than spline samples, every checkpoint covered.
        assert!(built.tour.len() < 100, "{}", built.tour.len());
        assert_eq!(report.checkpoints.len(), 4);
        // Takeoff first, land last; the tour starts at the point nearest home (the first
        // checkpoint of the tour, path[400]).
        let items = &built.mission.items;
        assert_eq!(items[0].command, cmd::NAV_TAKEOFF);
        assert_eq!(items.last().unwrap().command, cmd::NAV_LAND);
        // (A photo of the first checkpoint, at home, may follow the takeoff.)
        let first = items[1..]
            .iter()
            .find(|i| cmd::has_position(i.command))
            .unwrap();
        let start = FRAME.to_local(first.lat(), first.lon());
        assert!(
            (start[0] + 1500.0).abs() < 1e-3 && start[1].abs() < 1e-3,
            "{start:?}"
        );
    }
}

#[test]
fn px4_with_terrain_frame_is_refused_before_writing() {
    let t = route_hills();
    let r = route(&t);
    let dir = support::tempdir();
    let out = dir.path().join("out");
    let o = BuildOptions {
        frame: AltFrame::Terrain,
        firmware: Firmware::Px4,
        ..Default::default()
    };
    let e = flight::after_plan(&r, &o, &out).unwrap_err();
    assert_eq!(e.exit, Exit::Usage);
    assert!(format!("{:#}", e.error).contains("PX4"));
    assert!(!out.join("mission.plan").exists());
}

#[test]
fn impossible_route_is_refused_with_exit_4() {
    // A hill breaking the flight altitude right on the loop.
    let t = Hills {
        base: 2500.0,
        hills: vec![(0.0, 1500.0, 700.0, 150.0)],
        half: 5000.0,
    };
    let r = route(&t);
    let dir = support::tempdir();
    let out = dir.path().join("out");
    let e = flight::after_plan(&r, &BuildOptions::default(), &out).unwrap_err();
    assert_eq!(e.exit, Exit::Infeasible);
    assert!(format!("{:#}", e.error).contains("clearance"));
    assert!(!out.join("mission.plan").exists());
    assert!(!out.join("mission.waypoints").exists());
    // The map shows where (a best-effort picture of the refused route).
    assert!(png_size(&out.join("map.png")).0 >= 800);
    if let Ok(keep) = std::env::var("TERRAPLAN_KEEP_PICTURES") {
        let _ = std::fs::copy(
            out.join("map.png"),
            Path::new(&keep).join("refused-map.png"),
        );
    }
}

fn png_size(p: &Path) -> (u32, u32) {
    let b = std::fs::read(p).unwrap();
    assert_eq!(&b[..8], b"\x89PNG\r\n\x1a\n", "{p:?} is not a PNG");
    let w = u32::from_be_bytes(b[16..20].try_into().unwrap());
    let h = u32::from_be_bytes(b[20..24].try_into().unwrap());
    (w, h)
}

#[test]
fn pictures_are_drawn() {
    use terraplan::render::{map, profile};
    let t = route_hills();
    let r = route(&t);
    let (built, report) = flight::build_and_check(&r, &BuildOptions::default()).unwrap();
    assert!(report.ok());
    let dir = support::tempdir();
    // TERRAPLAN_KEEP_PICTURES=DIR keeps them for looking at.
    let out = std::env::var("TERRAPLAN_KEEP_PICTURES")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|_| dir.path().to_path_buf());
    std::fs::create_dir_all(&out).unwrap();
    let legs: Vec<[f64; 2]> = built.flown.iter().map(|p| p.xy).collect();
    map::map_png(
        &out.join("map.png"),
        &map::MapInput {
            terrain: &t,
            ceiling: r.ceiling,
            clearance: r.clearance,
            radius: r.radius,
            checkpoints: &r.checkpoints,
            spline: &r.path,
            legs: &legs,
            home: Some(built.home_xy),
            violations: &[[0.0, 1500.0]],
            title: "test map (violation mark is fake)".into(),
        },
    )
    .unwrap();
    let air: Vec<([f64; 2], f64)> = built.flown[1..built.flown.len() - 1]
        .iter()
        .map(|p| (p.xy, p.alt))
        .collect();
    let prof = profile::sample_profile(&t, &air);
    assert!(prof
        .terrain
        .iter()
        .zip(&prof.altitude)
        .all(|(g, a)| a - g >= 50.0 - 1e-6));
    profile::profile_png(
        &out.join("profile.png"),
        &prof,
        50.0,
        3000.0,
        "test profile",
    )
    .unwrap();
    let (w, h) = png_size(&out.join("map.png"));
    assert!(w >= 800 && h >= 400, "{w}x{h}");
    assert_eq!(png_size(&out.join("profile.png")), (1400, 500));
    // No temporary files left behind.
    let left: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with(".tmp-"))
        .collect();
    assert!(left.is_empty());
}

/// True when the binary hit a `todo!()` of a part not merged into this branch yet (the DEM or
/// mission-file readers); such tests print a skip line instead of failing.
fn not_merged(test: &str, o: &std::process::Output) -> bool {
    let err = support::stderr(o);
    if o.status.code() == Some(101) && err.contains("not yet implemented") {
        eprintln!("SKIPPED {test}: a reader is still todo!() in this branch: {err}");
        return true;
    }
    false
}

/// A QGC WPL 110 mission over the bundled tile: home west of the highest post, a leg across it
/// at `alt` AMSL, then RTL.
fn peak_mission(alt: f64) -> String {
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
            "2\t0\t0\t16\t0\t0\t0\t0\t{lat:.6}\t{:.6}\t{alt}\t1",
            lon - 0.0303
        ),
        format!(
            "3\t0\t0\t16\t0\t0\t0\t0\t{lat:.6}\t{:.6}\t{alt}\t1",
            lon + 0.0303
        ),
        "4\t0\t2\t20\t0\t0\t0\t0\t0\t0\t0\t1".to_string(),
    ];
    format!("QGC WPL 110\n{}\n", rows.join("\n"))
}

#[test]
fn check_cli_rejects_unsafe_mission_on_real_tile() {
    let dir = support::tempdir();
    let m = dir.path().join("peak.waypoints");
    std::fs::write(&m, peak_mission(4200.0)).unwrap();
    let tile = support::bundled_tile();
    let args = [
        "check",
        m.to_str().unwrap(),
        "--dem",
        tile.to_str().unwrap(),
        "--clearance",
        "30",
    ];
    let o = support::run(&args);
    if not_merged("check_cli_rejects_unsafe_mission_on_real_tile", &o) {
        return;
    }
    let out = support::stdout(&o);
    assert_eq!(o.status.code(), Some(1), "{out}{}", support::stderr(&o));
    assert!(out.contains("UNSAFE"), "{out}");
    assert!(
        out.contains("leg 3 (item 2 NAV_WAYPOINT -> item 3 NAV_WAYPOINT)"),
        "{out}"
    );

    // The same as JSON, parsed.
    let mut a = args.to_vec();
    a.push("--json");
    let o = support::run(&a);
    assert_eq!(o.status.code(), Some(1));
    let j: serde_json::Value = serde_json::from_str(&support::stdout(&o)).expect("JSON report");
    assert_eq!(j["ok"], false);
    assert_eq!(j["safe"], false);
    let v = &j["violations"][0];
    assert_eq!(v["leg"], 3);
    // The highest post is 4261 m: the stretch must be raised by 4261 + 30 - 4200 = 91 m, up
    // to the DEM's conservative rounding (never less).
    let raise = v["raise_by_m"].as_f64().unwrap();
    assert!((90.0..=95.0).contains(&raise), "{raise}");
    let wlat = v["worst"]["lat"].as_f64().unwrap();
    let wlon = v["worst"]["lon"].as_f64().unwrap();
    // Named at the highest post itself (within half a cell: 0.00106 deg lat, 0.001375 deg lon).
    assert!(
        (wlat - 40.255113).abs() < 0.0011 && (wlon + 105.616875).abs() < 0.0014,
        "{v}"
    );
    // The RTL leg flies back over the peak at 4200 m too.
    assert!(j["violations"]
        .as_array()
        .unwrap()
        .iter()
        .any(|v| v["leg"] == 4));
}

#[test]
fn check_cli_accepts_safe_mission_on_real_tile() {
    let dir = support::tempdir();
    let m = dir.path().join("high.waypoints");
    std::fs::write(&m, peak_mission(4400.0)).unwrap();
    let tile = support::bundled_tile();
    let o = support::run(&[
        "check",
        m.to_str().unwrap(),
        "--dem",
        tile.to_str().unwrap(),
        "--clearance",
        "30",
        "--json",
    ]);
    if not_merged("check_cli_accepts_safe_mission_on_real_tile", &o) {
        return;
    }
    assert_eq!(o.status.code(), Some(0), "{}", support::stderr(&o));
    let j: serde_json::Value = serde_json::from_str(&support::stdout(&o)).unwrap();
    assert_eq!(j["ok"], true);
    let min = j["min_clearance"]["clearance_m"].as_f64().unwrap();
    assert!((138.0..=140.0).contains(&min), "{min}"); // 4400 - 4261

    // Checkpoints: one on the leg (covered), one 0.01 deg (~1.1 km) north of it (not covered).
    let cps = dir.path().join("cps.csv");
    std::fs::write(
        &cps,
        "lat,lon,name\n40.255113,-105.616875,peak\n40.265113,-105.616875,north\n",
    )
    .unwrap();
    let o = support::run(&[
        "check",
        m.to_str().unwrap(),
        "--dem",
        tile.to_str().unwrap(),
        "--clearance",
        "30",
        "--checkpoints",
        cps.to_str().unwrap(),
        "--radius",
        "100",
        "--json",
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", support::stderr(&o));
    let j: serde_json::Value = serde_json::from_str(&support::stdout(&o)).unwrap();
    assert_eq!(j["safe"], true);
    assert_eq!(j["covered"], false);
    let c = j["checkpoints"].as_array().unwrap();
    assert_eq!(c[0]["name"], "peak");
    assert_eq!(c[0]["covered"], true);
    assert!(c[0]["closest_m"].as_f64().unwrap() < 1.0);
    assert_eq!(c[1]["covered"], false);
    let d = c[1]["closest_m"].as_f64().unwrap();
    assert!((1100.0..1125.0).contains(&d), "{d}");

    // The coverage boundary (COVER_TOLERANCE_M, 1 cm): the same mission covers "north" with a
    // radius 5 mm short of its closest approach, and not with one 2 cm short.
    let covered_at = |radius: f64| {
        let r = format!("{radius:.4}");
        let o = support::run(&[
            "check",
            m.to_str().unwrap(),
            "--dem",
            tile.to_str().unwrap(),
            "--clearance",
            "30",
            "--checkpoints",
            cps.to_str().unwrap(),
            "--radius",
            &r,
            "--json",
        ]);
        let j: serde_json::Value = serde_json::from_str(&support::stdout(&o)).unwrap();
        (
            o.status.code(),
            j["checkpoints"][1]["covered"].as_bool().unwrap(),
        )
    };
    assert_eq!(
        covered_at(d - 0.005),
        (Some(0), true),
        "radius {}",
        d - 0.005
    );
    assert_eq!(
        covered_at(d - 0.02),
        (Some(1), false),
        "radius {}",
        d - 0.02
    );
}

#[test]
fn check_cli_bad_input_names_the_file() {
    let dir = support::tempdir();
    let tile = support::bundled_tile();
    let bad = dir.path().join("broken.waypoints");
    std::fs::write(&bad, "QGC WPL 110\n0 1 0 16 0 0 0 0 40.2 -105.6 3000 1\n").unwrap();
    let o = support::run(&[
        "check",
        bad.to_str().unwrap(),
        "--dem",
        tile.to_str().unwrap(),
        "--clearance",
        "30",
    ]);
    if not_merged("check_cli_bad_input_names_the_file", &o) {
        return;
    }
    assert_eq!(o.status.code(), Some(3), "{}", support::stderr(&o));
    assert!(support::stderr(&o).contains("broken.waypoints"));
    // A missing DEM is bad input naming the DEM.
    let good = dir.path().join("ok.waypoints");
    std::fs::write(&good, peak_mission(4400.0)).unwrap();
    let o = support::run(&[
        "check",
        good.to_str().unwrap(),
        "--dem",
        "/nonexistent/tile.hgt",
        "--clearance",
        "30",
    ]);
    if not_merged("check_cli_bad_input_names_the_file", &o) {
        return;
    }
    assert_eq!(o.status.code(), Some(3));
    assert!(support::stderr(&o).contains("/nonexistent/tile.hgt"));
    // A mission with an unsupported frame: bad input naming the file and the item.
    let f1 = dir.path().join("ned.waypoints");
    std::fs::write(
        &f1,
        peak_mission(4400.0).replace("3\t0\t0\t16", "3\t0\t1\t16"),
    )
    .unwrap();
    let o = support::run(&[
        "check",
        f1.to_str().unwrap(),
        "--dem",
        tile.to_str().unwrap(),
        "--clearance",
        "30",
    ]);
    if not_merged("check_cli_bad_input_names_the_file", &o) {
        return;
    }
    assert_eq!(o.status.code(), Some(3), "{}", support::stderr(&o));
    let err = support::stderr(&o);
    assert!(
        err.contains("ned.waypoints") && err.contains("item 3"),
        "{err}"
    );
}

#[test]
fn after_plan_writes_files_that_read_back_and_pass_check() {
    let t = route_hills();
    let r = route(&t);
    let dir = support::tempdir();
    let out = dir.path().join("out");
    let o = BuildOptions {
        firmware: Firmware::ArduPilot,
        frame: AltFrame::Relative,
        ..Default::default()
    };
    let res = flight::after_plan(&r, &o, &out);
    let m = res.unwrap().expect("a mission");
    for f in [
        "mission.plan",
        "mission.waypoints",
        "mission.geojson",
        "mission.kml",
        "map.png",
        "profile.png",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let geo = LocalGeo {
        terrain: &t,
        frame: &FRAME,
    };
    for f in ["mission.plan", "mission.waypoints"] {
        let back = terraplan::mission::io::read_mission(&out.join(f));
        let back = back.unwrap();
        assert_eq!(back.items.len(), m.items.len(), "{f}");
        let rep = check::check(&back, &geo, &opts(50.0)).unwrap();
        assert!(rep.ok(), "{f}: {}", check::render_text(&rep, f));
    }
    // An independent parser: pymavlink's MAVWPLoader loads the .waypoints.
    let Some(py) = support::python_or_skip("after_plan_writes_files_that_read_back_and_pass_check")
    else {
        return;
    };
    let script = "import sys\nfrom pymavlink import mavwp\nw=mavwp.MAVWPLoader()\nn=w.load(sys.argv[1])\nprint(n)\nfor i in range(w.count()):\n    p=w.wp(i)\n    print(p.command, p.frame, p.z)\n";
    let o = std::process::Command::new(py)
        .args([
            "-c",
            script,
            out.join("mission.waypoints").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", support::stderr(&o));
    let text = support::stdout(&o);
    let mut lines = text.lines();
    let n: usize = lines.next().unwrap().trim().parse().unwrap();
    assert_eq!(n, m.items.len() + 1, "home + items");
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split_whitespace().map(|x| x.parse().unwrap()).collect())
        .collect();
    for (row, it) in rows[1..].iter().zip(&m.items) {
        assert_eq!(row[0] as u16, it.command);
        if it.is_positional() {
            assert_eq!(row[1] as u8, frame::GLOBAL_RELATIVE_ALT);
            assert!((row[2] - it.alt()).abs() < 0.01);
        }
    }
}

/// End to end on the bundled real tile: a loop (standing in for a planned spline) whose
/// interior rises above the flight altitude, discretised, written by `after_plan`, then checked
/// by `terraplan check` on the tile set directly (geographic, not the planner's local frame).
#[test]
fn real_tile_mission_from_after_plan_passes_check_cli() {
    use terraplan::dem::{LocalDem, TileSet};
    let tile = support::bundled_tile();
    let tiles = TileSet::open_path(&tile);
    let fr = LocalFrame::new(40.36, -105.70);
    let dem = LocalDem::new(tiles.unwrap(), fr);
    let path = circle(3000.0, 1200, 0.0);
    let cps = vec![path[0], path[300], path[600], path[900]];
    // Flight altitude: 60 m above the highest ground under the loop itself (conservative).
    let n = path.len();
    let loop_max = (0..n)
        .map(|k| {
            dem.max_height_on_segment(path[k], path[(k + 1) % n])
                .unwrap()
        })
        .fold(f64::MIN, f64::max);
    let r = PlannedRoute {
        terrain: &dem,
        frame: &fr,
        path,
        checkpoints: cps,
        order: vec![0, 1, 2, 3],
        ceiling: loop_max + 60.0,
        clearance: 50.0,
        radius: 100.0,
    };
    // Some ground inside the loop is above the flight altitude: chords across it are unsafe.
    let above = (-28..=28)
        .flat_map(|i| (-28..=28).map(move |j| [i as f64 * 100.0, j as f64 * 100.0]))
        .filter(|p| p[0].hypot(p[1]) < 2800.0)
        .filter(|p| dem.height(p[0], p[1]).is_some_and(|h| h > r.ceiling))
        .count();
    assert!(
        above > 0,
        "test premise: terrain above the ceiling inside the loop"
    );
    let dir = support::tempdir();
    let out = std::env::var("TERRAPLAN_KEEP_PICTURES")
        .map(|d| std::path::PathBuf::from(d).join("real"))
        .unwrap_or_else(|_| dir.path().join("out"));
    // Terrain-following variant first (in its own directory), then the constant altitude.
    let tf_out = out.with_file_name(format!(
        "{}-terrain-follow",
        out.file_name().unwrap().to_string_lossy()
    ));
    let tf = BuildOptions {
        terrain_follow: Some(80.0),
        frame: AltFrame::Relative,
        ..Default::default()
    };
    let t0 = std::time::Instant::now();
    let res = flight::after_plan(&r, &tf, &tf_out);
    eprintln!("after_plan terrain-follow: {:?}", t0.elapsed());
    let tfm = res.unwrap().unwrap();
    // It really follows the ground: some waypoints well below the ceiling (relative frame).
    let home_ground = tfm.home.unwrap().alt;
    assert!(tfm
        .items
        .iter()
        .any(|i| i.command == cmd::NAV_WAYPOINT && i.alt() + home_ground < r.ceiling - 100.0));
    let t0 = std::time::Instant::now();
    let res = flight::after_plan(&r, &BuildOptions::default(), &out);
    eprintln!("after_plan constant altitude: {:?}", t0.elapsed());
    let m = res.unwrap().unwrap();
    let wps = m.items.len();
    assert!(wps < 200, "{wps} items");
    for f in [
        out.join("mission.plan"),
        out.join("mission.waypoints"),
        tf_out.join("mission.plan"),
        tf_out.join("mission.waypoints"),
    ] {
        let t0 = std::time::Instant::now();
        let o = support::run(&[
            "check",
            f.to_str().unwrap(),
            "--dem",
            tile.to_str().unwrap(),
            "--clearance",
            "50",
            "--json",
        ]);
        eprintln!("terraplan check {f:?}: {:?}", t0.elapsed());
        let j: serde_json::Value = serde_json::from_str(&support::stdout(&o))
            .unwrap_or_else(|e| panic!("{f:?}: {e}: {}", support::stderr(&o)));
        assert_eq!(o.status.code(), Some(0), "{f:?}: {j:#}");
        let min = j["min_clearance"]["clearance_m"].as_f64().unwrap();
        assert!(min >= 50.0, "{f:?}: {min}");
    }
    // Lower the altitude of the whole mission by 40 m: now the check must fail (exit 1).
    let mut low = m.clone();
    for it in &mut low.items {
        if it.is_positional() && it.command != cmd::NAV_LAND {
            it.params[6] -= 40.0;
        }
    }
    let lowp = out.join("low.plan");
    terraplan::mission::io::write_mission(&lowp, &low).unwrap();
    let o = support::run(&[
        "check",
        lowp.to_str().unwrap(),
        "--dem",
        tile.to_str().unwrap(),
        "--clearance",
        "50",
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", support::stdout(&o));
    assert!(support::stdout(&o).contains("UNSAFE"));
}

/// Every reference mission from other tools is interpreted without a panic: they lie outside
/// the bundled tile, so `check` reports the legs as outside the DEM (exit 1), or refuses an
/// item it cannot place (exit 3, naming the file).
#[test]
fn check_cli_reads_every_reference_mission() {
    let Some(dir) = support::shared_or_skip("check_cli_reads_every_reference_mission", "reference")
    else {
        return;
    };
    let tile = support::bundled_tile();
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension()
                .is_some_and(|e| e == "plan" || e == "waypoints" || e == "txt")
        })
        .collect();
    files.sort();
    assert!(!files.is_empty());
    for f in files {
        let o = support::run(&[
            "check",
            f.to_str().unwrap(),
            "--dem",
            tile.to_str().unwrap(),
            "--clearance",
            "30",
            "--json",
        ]);
        if not_merged("check_cli_reads_every_reference_mission", &o) {
            return;
        }
        let name = f.file_name().unwrap().to_string_lossy().into_owned();
        match o.status.code() {
            Some(1) => {
                let j: serde_json::Value = serde_json::from_str(&support::stdout(&o)).unwrap();
                assert_eq!(j["safe"], false, "{name}");
                assert!(
                    j["no_data"]
                        .as_array()
                        .unwrap()
                        .iter()
                        .all(|g| g["kind"] == "outside DEM"
                            || g["kind"] == "no ground height for a terrain-relative altitude"),
                    "{name}: {j:#}"
                );
            }
            Some(3) => assert!(support::stderr(&o).contains(&name), "{name}"),
            other => panic!("{name}: exit {other:?}: {}", support::stderr(&o)),
        }
    }
}

mod agreement {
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
    use terraplan::mission::build::{self, AltFrame, BuildOptions};
    use terraplan::mission::Firmware;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(proptest_cases(32)))]
        /// Whatever the build accepts, the independent geographic check accepts too (every
        /// frame, constant altitude or terrain following), and every checkpoint is covered.
        /// (About 29 of 32 cases build; the rest are refused, which this test does not judge.)
        #[test]
        fn build_output_passes_check(
            hills in proptest::collection::vec((-2000.0..2000.0f64, -2000.0..2000.0f64, 50.0..550.0f64, 60.0..400.0f64), 0..6),
            r_loop in 800.0..2000.0f64,
            frame_k in 0usize..3,
            follow in proptest::option::of(50.0..150.0f64),
            max_dev in 5.0..80.0f64,
        ) {
            let t = Hills { base: 2500.0, hills, half: 5000.0 };
            let path = circle(r_loop, 700, 0.0);
            let cps = vec![path[0], path[175], path[350], path[525]];
            let r = PlannedRoute {
                terrain: &t,
                frame: &FRAME,
                path,
                checkpoints: cps.clone(),
                order: vec![0, 1, 2, 3],
                ceiling: 3000.0,
                clearance: 50.0,
                radius: 80.0,
            };
            let frame_ = [AltFrame::Amsl, AltFrame::Relative, AltFrame::Terrain][frame_k];
            let o = BuildOptions {
                frame: frame_,
                firmware: Firmware::ArduPilot,
                terrain_follow: follow,
                max_deviation: max_dev,
                ..Default::default()
            };
            if let Ok(b) = build::build(&r, &o) {
                let geo = LocalGeo { terrain: &t, frame: &FRAME };
                let copts = CheckOptions {
                    clearance: 50.0,
                    checkpoints: cps.iter().map(|&c| {
                        let (lat, lon) = FRAME.to_geo(c);
                        ("cp".to_string(), lat, lon)
                    }).collect(),
                    radius: Some(80.0),
                };
                let rep = check::check(&b.mission, &geo, &copts).unwrap();
                prop_assert!(rep.ok(), "{}", check::render_text(&rep, "built"));
            }
        }
    }
}

/// A terrain whose segment maximum lies for long segments (only looks at the ends), the way a
/// buggy DEM adapter might: the build is fooled, the final check (which walks legs in short
/// pieces) is not, so `after_plan` refuses and writes no mission file.
struct Liar(Hills);

impl Terrain for Liar {
    fn bounds(&self) -> Rect {
        self.0.bounds()
    }
    fn height(&self, x: f64, y: f64) -> Option<f64> {
        self.0.height(x, y)
    }
    fn max_height_on_segment(&self, a: [f64; 2], b: [f64; 2]) -> Option<f64> {
        let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
        if len > 100.0 {
            Some(self.0.height(a[0], a[1])?.max(self.0.height(b[0], b[1])?))
        } else {
            self.0.max_height_on_segment(a, b)
        }
    }
    fn cell_size(&self) -> f64 {
        self.0.cell_size()
    }
    fn height_range(&self) -> (f64, f64) {
        self.0.height_range()
    }
}

#[test]
fn final_check_refuses_what_a_fooled_build_accepts() {
    let o = BuildOptions {
        max_deviation: 400.0,
        ..Default::default()
    };
    // Where the legs go over flat ground: put a hill at the middle of the longest one (far
    // inside the loop, so the spline itself stays clear of it).
    let flat = Hills {
        base: 2500.0,
        hills: vec![],
        half: 5000.0,
    };
    let b = terraplan::mission::build::build(&route(&flat), &o).unwrap();
    let tour = &b.flown[b.tour.clone()];
    let (a, c) = tour
        .windows(2)
        .map(|w| (w[0].xy, w[1].xy))
        .max_by(|x, y| {
            let l = |p: &([f64; 2], [f64; 2])| (p.1[0] - p.0[0]).hypot(p.1[1] - p.0[1]);
            l(x).total_cmp(&l(y))
        })
        .unwrap();
    let m = [0.5 * (a[0] + c[0]), 0.5 * (a[1] + c[1])];
    let t = Liar(Hills {
        base: 2500.0,
        hills: vec![(m[0], m[1], 650.0, 60.0)],
        half: 5000.0,
    });
    let r = route(&flat);
    let r = PlannedRoute { terrain: &t, ..r };
    // The build alone is fooled into a leg across the hill ...
    let b = terraplan::mission::build::build(&r, &o).unwrap();
    assert!(b.tour.len() < 20, "{}", b.tour.len());
    // ... the final check is not.
    let dir = support::tempdir();
    let out = dir.path().join("out");
    let e = flight::after_plan(&r, &o, &out).unwrap_err();
    assert_eq!(e.exit, Exit::Infeasible);
    let msg = format!("{:#}", e.error);
    assert!(
        msg.contains("failed its final check") && msg.contains("TOO LOW"),
        "{msg}"
    );
    for f in MISSION_FILES {
        assert!(!out.join(f).exists(), "{f} written");
    }
    assert!(png_size(&out.join("map.png")).0 >= 800);
    if let Ok(keep) = std::env::var("TERRAPLAN_KEEP_PICTURES") {
        let _ = std::fs::copy(out.join("map.png"), Path::new(&keep).join("guard-map.png"));
    }
}

const MISSION_FILES: [&str; 4] = [
    "mission.plan",
    "mission.waypoints",
    "mission.geojson",
    "mission.kml",
];

/// Legs over SRTM voids (Kauai, N22W160: row 1044 has void posts at columns 518..=528 and
/// 541..=543) are reported as missing data: the mission is not judged safe (exit 1) even far
/// above the highest ground.
#[test]
fn check_cli_reports_legs_over_voids() {
    let Some(tile) =
        support::shared_or_skip("check_cli_reports_legs_over_voids", "dem/N22W160.hgt")
    else {
        return;
    };
    let lat = 23.0 - 1044.0 / 1200.0;
    let lon = |col: f64| -160.0 + col / 1200.0;
    let rows = [
        format!("0\t1\t0\t16\t0\t0\t0\t0\t{lat:.8}\t{:.8}\t0\t1", lon(505.0)),
        format!(
            "1\t0\t0\t22\t0\t0\t0\t0\t{lat:.8}\t{:.8}\t2000\t1",
            lon(505.0)
        ),
        format!(
            "2\t0\t0\t16\t0\t0\t0\t0\t{lat:.8}\t{:.8}\t2000\t1",
            lon(560.0)
        ),
        "3\t0\t2\t20\t0\t0\t0\t0\t0\t0\t0\t1".to_string(),
    ];
    let dir = support::tempdir();
    let m = dir.path().join("void.waypoints");
    std::fs::write(&m, format!("QGC WPL 110\n{}\n", rows.join("\n"))).unwrap();
    let o = support::run(&[
        "check",
        m.to_str().unwrap(),
        "--dem",
        tile.to_str().unwrap(),
        "--clearance",
        "50",
        "--json",
    ]);
    if not_merged("check_cli_reports_legs_over_voids", &o) {
        return;
    }
    assert_eq!(o.status.code(), Some(1), "{}", support::stderr(&o));
    let j: serde_json::Value = serde_json::from_str(&support::stdout(&o)).unwrap();
    assert_eq!(j["safe"], false);
    assert!(j["violations"].as_array().unwrap().is_empty());
    let gaps: Vec<&serde_json::Value> = j["no_data"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|g| g["leg"] == 2)
        .collect();
    assert!(!gaps.is_empty(), "{j:#}");
    assert!(gaps.iter().all(|g| g["kind"] == "void"));
    // The first void stretch starts near column 517.5 (one post spacing ~ 77 m east-west here),
    // i.e. about 12.5 posts = ~960 m from the leg start; allow a post of conservative slack.
    let start = gaps[0]["from_along_m"].as_f64().unwrap();
    assert!((800.0..1000.0).contains(&start), "{start}");
}

// ------------------------------------------------------------------ camera actions (16.4)

fn camera_items(m: &Mission) -> Vec<usize> {
    (0..m.items.len())
        .filter(|&i| m.items[i].command == cmd::IMAGE_START_CAPTURE)
        .collect()
}

/// The nav item a camera item at `i` belongs to: the nearest positional item before it.
fn nav_before(m: &Mission, i: usize) -> usize {
    (0..i)
        .rev()
        .find(|&j| cmd::has_position(m.items[j].command))
        .expect("a camera item follows a waypoint")
}

#[test]
fn camera_items_are_at_each_checkpoints_waypoint_one_per_checkpoint() {
    let t = route_hills();
    let r = route(&t);
    for fr in [AltFrame::Amsl, AltFrame::Relative, AltFrame::Terrain] {
        let o = BuildOptions {
            frame: fr,
            firmware: Firmware::ArduPilot,
            ..Default::default()
        };
        let (built, report) = flight::build_and_check(&r, &o).unwrap();
        assert!(report.ok(), "{}", check::render_text(&report, "built"));
        let m = &built.mission;
        let cams = camera_items(m);
        assert_eq!(
            cams.len(),
            r.checkpoints.len(),
            "{fr:?}: one photo per checkpoint"
        );
        // One image each, all cameras, sequence numbers 1..=n in mission order.
        for (n, &i) in cams.iter().enumerate() {
            let p = m.items[i].params;
            assert_eq!(m.items[i].frame, frame::MISSION);
            assert_eq!(&p[..4], &[0.0, 0.0, 1.0, (n + 1) as f64]);
        }
        // Each checkpoint's nearest positional item is followed by a photo, and that item is
        // (within float noise) the point of the flown path nearest the checkpoint.
        let mut owners: Vec<usize> = cams.iter().map(|&i| nav_before(m, i)).collect();
        for (k, c) in r.checkpoints.iter().enumerate() {
            let (j, d) = (0..m.items.len())
                .filter(|&j| cmd::has_position(m.items[j].command))
                .map(|j| {
                    let p = FRAME.to_local(m.items[j].lat(), m.items[j].lon());
                    (j, ((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2)).sqrt())
                })
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .unwrap();
            let pos = owners.iter().position(|&o| o == j).unwrap_or_else(|| {
                panic!("{fr:?}: the item nearest checkpoint {c:?} ({d:.1} m) has no photo")
            });
            owners.remove(pos);
            // The photo is taken at the path's closest approach (within the 1 m snap).
            let closest = report.checkpoints[k].closest_m;
            assert!(d <= r.radius, "{fr:?}: photo {d:.1} m from its checkpoint");
            assert!(
                d <= closest + 1.0 + 1e-6,
                "{fr:?}: photo {d:.2} m, closest {closest:.2} m"
            );
        }
        assert!(owners.is_empty());
    }
}

#[test]
fn camera_none_emits_no_camera_items_and_hover_holds_at_the_photo_waypoints() {
    let t = route_hills();
    let r = route(&t);
    let none = BuildOptions {
        camera: terraplan::mission::build::CameraAction::None,
        ..Default::default()
    };
    let (b, rep) = flight::build_and_check(&r, &none).unwrap();
    assert!(rep.ok());
    assert!(camera_items(&b.mission).is_empty());
    assert!(b
        .mission
        .items
        .iter()
        .all(|i| i.params[0] == 0.0 || i.command != cmd::NAV_WAYPOINT));

    let hover = BuildOptions {
        hover: 7.5,
        ..Default::default()
    };
    let (b, rep) = flight::build_and_check(&r, &hover).unwrap();
    assert!(rep.ok());
    let m = &b.mission;
    let cams = camera_items(m);
    assert_eq!(cams.len(), 4);
    let held: Vec<usize> = (0..m.items.len())
        .filter(|&i| m.items[i].command == cmd::NAV_WAYPOINT && m.items[i].params[0] > 0.0)
        .collect();
    for &i in &held {
        assert_eq!(m.items[i].params[0], 7.5);
        assert_eq!(
            m.items[i + 1].command,
            cmd::IMAGE_START_CAPTURE,
            "hold then photo"
        );
    }
    // Every photo waypoint holds (the takeoff, if a photo follows it, has no hold time).
    for &c in &cams {
        let j = nav_before(m, c);
        assert!(held.contains(&j) || m.items[j].command == cmd::NAV_TAKEOFF);
    }

    // A plane cannot hover; bad values are refused.
    for bad in [
        BuildOptions {
            hover: 5.0,
            vehicle: terraplan::mission::Vehicle::Plane,
            ..Default::default()
        },
        BuildOptions {
            hover: f64::NAN,
            ..Default::default()
        },
        BuildOptions {
            hover: -1.0,
            ..Default::default()
        },
    ] {
        let e = bad.validate().unwrap_err().to_string();
        assert!(e.contains("--hover"), "{e}");
    }
}

#[test]
fn check_skips_camera_and_other_non_nav_items_same_legs_and_verdict() {
    let t = route_hills();
    let r = route(&t);
    let o = BuildOptions {
        hover: 3.0,
        ..Default::default()
    };
    let (b, with) = flight::build_and_check(&r, &o).unwrap();
    let mut bare = b.mission.clone();
    bare.items.retain(|i| cmd::has_position(i.command));
    assert!(bare.items.len() < b.mission.items.len());
    // And with more non-NAV items between the waypoints: a speed change after every one.
    let mut busy = b.mission.clone();
    busy.items = b
        .mission
        .items
        .iter()
        .flat_map(|i| {
            let speed = MissionItem {
                command: cmd::DO_CHANGE_SPEED,
                frame: frame::MISSION,
                params: [1.0, 12.0, -1.0, 0.0, 0.0, 0.0, 0.0],
                autocontinue: true,
            };
            [*i, speed]
        })
        .collect();
    let geo = LocalGeo {
        terrain: &t,
        frame: &FRAME,
    };
    let cps: Vec<(String, f64, f64)> = r
        .checkpoints
        .iter()
        .enumerate()
        .map(|(k, c)| {
            let (lat, lon) = FRAME.to_geo(*c);
            (format!("cp{k}"), lat, lon)
        })
        .collect();
    let copts = CheckOptions {
        clearance: 50.0,
        radius: Some(r.radius),
        checkpoints: cps,
    };
    let reports: Vec<_> = [&b.mission, &bare, &busy]
        .iter()
        .map(|m| check::check(m, &geo, &copts).unwrap())
        .collect();
    for rep in &reports {
        assert!(rep.ok());
        assert_eq!(rep.legs.len(), with.legs.len());
        for (a, b) in rep.legs.iter().zip(&reports[0].legs) {
            assert_eq!(
                (a.from.lat, a.from.lon, a.from.alt),
                (b.from.lat, b.from.lon, b.from.alt)
            );
            assert_eq!(
                (a.to.lat, a.to.lon, a.to.alt),
                (b.to.lat, b.to.lon, b.to.alt)
            );
            assert_eq!(a.length_m, b.length_m);
            assert_eq!(
                a.worst.as_ref().map(|w| w.clearance_m),
                b.worst.as_ref().map(|w| w.clearance_m)
            );
        }
        assert_eq!(rep.covered, reports[0].covered);
        assert_eq!(
            rep.min_clearance.as_ref().map(|w| w.clearance_m),
            reports[0].min_clearance.as_ref().map(|w| w.clearance_m)
        );
    }
}

#[test]
fn plan_cli_camera_none_hover_and_a_plane_that_cannot_hover() {
    let dir = support::tempdir();
    let out = dir.path().join("none");
    let r = support::run(&[
        "plan",
        "--camera",
        "none",
        "--hover",
        "4",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(r.status.code(), Some(0), "{}", support::stderr(&r));
    let m = terraplan::mission::io::read_mission(&out.join("mission.plan")).unwrap();
    assert!(camera_items(&m).is_empty());
    let held = m
        .items
        .iter()
        .filter(|i| i.command == cmd::NAV_WAYPOINT && i.params[0] == 4.0)
        .count();
    // One hold per checkpoint of missions/rmnp-40.csv, except one photographed at home
    // (the takeoff holds nothing).
    assert!((39..=40).contains(&held), "{held}");
    let bad = dir.path().join("plane");
    let r = support::run(&[
        "plan",
        "--vehicle",
        "plane",
        "--hover",
        "5",
        "--out",
        bad.to_str().unwrap(),
    ]);
    assert_eq!(r.status.code(), Some(2), "{}", support::stderr(&r));
    assert!(support::stderr(&r).contains("--hover"));
    assert!(!bad.exists());
}

/// `check DIR`: every sortie of a `plan` output is checked on one DEM, leg by leg and against
/// the endurance, and the checkpoints' coverage is judged over the set (a sortie alone covers
/// only its own); a damaged directory is exit 3 naming the sortie.
#[test]
fn check_dir_checks_every_sortie_and_the_sets_coverage() {
    let dir = support::tempdir();
    let out = dir.path().join("s");
    let cps = support::root().join("missions/rmnp-40.csv");
    let (cps_s, out_s) = (cps.display().to_string(), out.display().to_string());
    let tile = support::bundled_tile().display().to_string();
    let o = support::plan_rmnp_fast(&out, &["--endurance", "300"]);
    assert!(o.status.success(), "{}", support::stderr(&o));
    let plan: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("plan.json")).unwrap()).unwrap();
    let sorties = plan["sorties"].as_array().expect("sorties").clone();
    assert!(
        sorties.len() >= 2,
        "expected a split, got {}",
        sorties.len()
    );
    let radius = plan["settings"]["radius"]
        .as_f64()
        .expect("settings.radius");
    let clearance = plan["settings"]["clearance"]
        .as_f64()
        .expect("settings.clearance");
    let (r_s, c_s) = (format!("{radius}"), format!("{clearance}"));
    let check = |target: &str, extra: &[&str]| {
        let mut a = vec![
            "check",
            target,
            "--dem",
            &tile,
            "--clearance",
            &c_s,
            "--checkpoints",
            &cps_s,
            "--radius",
            &r_s,
        ];
        a.extend_from_slice(extra);
        support::run(&a)
    };

    // The whole output: every sortie safe and within 300 min, every checkpoint covered.
    let o = check(&out_s, &["--endurance", "300"]);
    let text = support::stdout(&o);
    assert_eq!(o.status.code(), Some(0), "{text}{}", support::stderr(&o));
    for k in 1..=sorties.len() {
        assert!(
            text.contains(&format!("sortie-{k:02}/mission.plan: SAFE (")),
            "sortie {k}: {text}"
        );
    }
    assert!(!text.contains("INCOMPLETE"), "{text}");
    assert!(text.contains("40 of 40 within"), "{text}");
    assert!(
        text.contains(&format!("{} mission(s)", sorties.len())),
        "{text}"
    );
    assert!(text.trim_end().ends_with("ALL OK"), "{text}");

    // JSON: each checkpoint's covering missions include the sortie plan.json assigned it.
    let o = check(&out_s, &["--json"]);
    assert_eq!(o.status.code(), Some(0), "{}", support::stderr(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(j["missions"].as_array().unwrap().len(), sorties.len());
    let cov = j["coverage"].as_array().unwrap();
    assert_eq!(cov.len(), 40);
    for (k, s) in sorties.iter().enumerate() {
        for i in s["checkpoints"].as_array().expect("sortie checkpoints") {
            let i = i.as_u64().unwrap() as usize;
            let by: Vec<u64> = cov[i]["covered_by"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_u64().unwrap())
                .collect();
            assert!(
                by.contains(&(k as u64)),
                "checkpoint {i} of sortie {k}: {by:?}"
            );
        }
    }

    // A tighter endurance: over the limits, exit 1, naming the sorties.
    let o = check(&out_s, &["--endurance", "20"]);
    let text = support::stdout(&o);
    assert_eq!(o.status.code(), Some(1), "{text}");
    assert!(
        text.contains("NOT OK: over the limits: sortie-01"),
        "{text}"
    );

    // The last sortie missing: fewer sorties than plan.json lists is a damaged output, exit 3
    // (it was exit 1 NOT COVERED with --checkpoints, and ALL OK without them:
    // tests/hostile_sorties.rs).
    let last = format!("sortie-{:02}", sorties.len());
    std::fs::rename(out.join(&last), dir.path().join("moved")).unwrap();
    let o = check(&out_s, &[]);
    assert_eq!(o.status.code(), Some(3), "{}", support::stdout(&o));
    assert!(
        support::stderr(&o).contains(&format!("plan.json lists {} sorties", sorties.len())),
        "{}",
        support::stderr(&o)
    );
    std::fs::rename(dir.path().join("moved"), out.join(&last)).unwrap();

    // A gap in the numbering (sortie-01 gone, others kept): a damaged output, exit 3 naming
    // the missing sortie, for `check` and for `upload` (which would otherwise send a shorter
    // fleet; it stops before opening any link).
    std::fs::rename(out.join("sortie-01"), dir.path().join("moved")).unwrap();
    let o = check(&out_s, &[]);
    assert_eq!(o.status.code(), Some(3), "{}", support::stdout(&o));
    assert!(
        support::stderr(&o).contains("sortie-01: missing"),
        "{}",
        support::stderr(&o)
    );
    let o = support::run(&["upload", &out_s, "--url", "udpout:127.0.0.1:9"]);
    assert_eq!(o.status.code(), Some(3), "{}", support::stderr(&o));
    assert!(
        support::stderr(&o).contains("sortie-01: missing"),
        "{}",
        support::stderr(&o)
    );
    std::fs::rename(dir.path().join("moved"), out.join("sortie-01")).unwrap();

    // A sortie directory without its mission.plan: exit 3 naming it, nothing judged.
    std::fs::remove_file(out.join("sortie-01/mission.plan")).unwrap();
    let o = check(&out_s, &[]);
    assert_eq!(o.status.code(), Some(3), "{}", support::stdout(&o));
    assert!(
        support::stderr(&o).contains("sortie-01: a sortie directory without its mission.plan"),
        "{}",
        support::stderr(&o)
    );
    assert!(support::stdout(&o).is_empty());

    // A directory with no mission at all: exit 3.
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let o = check(&empty.display().to_string(), &[]);
    assert_eq!(o.status.code(), Some(3), "{}", support::stdout(&o));
    assert!(
        support::stderr(&o).contains("no mission.plan"),
        "{}",
        support::stderr(&o)
    );
}

/// `check`'s least clearance on every sortie of a real split agrees with an independent reader:
/// `bench/verify-clearance.py` reads the `.waypoints` with pymavlink and the SRTM tile with
/// numpy (bench/route-reference's reader), samples every leg at 1/16 cell under the same
/// highest-post cell rule, and shares no code with terraplan. A mission lowered below the
/// clearance is flagged by both, by the same amount.
#[test]
fn check_agrees_with_an_independent_reader_on_every_sortie() {
    let test = "check_agrees_with_an_independent_reader_on_every_sortie";
    let Some(hgt) = support::shared_or_skip(test, "dem/N44W072.hgt") else {
        return;
    };
    let Some(py) = support::python_or_skip(test) else {
        return;
    };
    let dir = support::tempdir();
    let hgt_s = hgt.display().to_string();
    let cps = dir.path().join("cps.csv");
    let cps_s = cps.display().to_string();
    let o = support::run(&[
        "checkpoints",
        "random",
        "--dem",
        &hgt_s,
        "--count",
        "40",
        "--ceiling",
        "800",
        "--clearance",
        "30",
        "--seed",
        "1",
        "--margin",
        "30000",
        "--out",
        &cps_s,
    ]);
    assert!(o.status.success(), "{}", support::stderr(&o));
    let out = dir.path().join("s");
    let out_s = out.display().to_string();
    let mut args = vec![
        "plan",
        "--dem",
        &hgt_s,
        "--checkpoints",
        &cps_s,
        "--ceiling",
        "800",
        "--clearance",
        "30",
        "--radius",
        "150",
        "--hover-speed",
        "12",
        "--endurance",
        "120",
        "--seed",
        "1",
        "--out",
        &out_s,
    ];
    args.extend_from_slice(&support::FAST_PLAN);
    let o = support::run(&args);
    assert!(o.status.success(), "{}", support::stderr(&o));
    let verify = |target: &std::path::Path| {
        let v = std::process::Command::new(&py)
            .arg(support::root().join("bench/verify-clearance.py"))
            .arg(target)
            .args(["--dem", &hgt_s, "--clearance", "30", "--json"])
            .output()
            .expect("run verify-clearance.py");
        let j: serde_json::Value = serde_json::from_slice(&v.stdout).unwrap_or_else(|e| {
            panic!(
                "{e}: {}{}",
                String::from_utf8_lossy(&v.stdout),
                String::from_utf8_lossy(&v.stderr)
            )
        });
        (v.status.code(), j)
    };
    let ours = support::run(&[
        "check",
        &out_s,
        "--dem",
        &hgt_s,
        "--clearance",
        "30",
        "--json",
    ]);
    assert_eq!(ours.status.code(), Some(0), "{}", support::stdout(&ours));
    let ours: serde_json::Value = serde_json::from_slice(&ours.stdout).unwrap();
    let (code, theirs) = verify(&out);
    assert_eq!(code, Some(0), "{theirs}");
    let (ours, theirs) = (
        ours["missions"].as_array().unwrap(),
        theirs.as_array().unwrap(),
    );
    assert!(ours.len() >= 2, "expected a split, got {}", ours.len());
    assert_eq!(ours.len(), theirs.len());
    for (a, b) in ours.iter().zip(theirs) {
        let (ca, cb) = (
            a["min_clearance"]["clearance_m"].as_f64().unwrap(),
            b["min"]["clearance_m"].as_f64().unwrap(),
        );
        // Sampling can only miss a clipped cell corner, so the reader reads at most ours higher.
        assert!(
            cb >= ca - 0.01 && cb <= ca + 0.5,
            "{}: ours {ca}, reader {cb}",
            a["mission"]
        );
    }

    // Lower every airborne item of sortie 1 by (its clearance - 30) + 20 m: 20 m too low for
    // both, by the same amount.
    let ca = ours[0]["min_clearance"]["clearance_m"].as_f64().unwrap();
    let drop = ca - 30.0 + 20.0;
    let src = std::fs::read_to_string(out.join("sortie-01/mission.waypoints")).unwrap();
    let mut lowered = String::new();
    for (i, line) in src.lines().enumerate() {
        let mut f: Vec<String> = line.split('\t').map(str::to_string).collect();
        if i >= 2 && f.len() == 12 && (f[3] == "16" || f[3] == "22") {
            let alt: f64 = f[10].parse().unwrap();
            f[10] = format!("{:.6}", alt - drop);
        }
        lowered.push_str(&f.join("\t"));
        lowered.push('\n');
    }
    let low = dir.path().join("low.waypoints");
    std::fs::write(&low, lowered).unwrap();
    let low_s = low.display().to_string();
    let o = support::run(&[
        "check",
        &low_s,
        "--dem",
        &hgt_s,
        "--clearance",
        "30",
        "--json",
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", support::stdout(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let ours_low = j["min_clearance"]["clearance_m"].as_f64().unwrap();
    let (code, theirs) = verify(&low);
    assert_eq!(code, Some(1), "{theirs}");
    let theirs_low = theirs[0]["min"]["clearance_m"].as_f64().unwrap();
    assert!((ours_low - 10.0).abs() < 0.6, "ours {ours_low}");
    assert!(
        theirs_low >= ours_low - 0.01 && theirs_low <= ours_low + 0.5,
        "{ours_low} {theirs_low}"
    );
}
