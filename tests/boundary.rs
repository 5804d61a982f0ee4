//! The clearance boundary (issue #13.5): the planner's collision test (utility f4, the
//! reachability check), the mission build and the final guard / `terraplan check` apply one
//! rule, ground at most `AL - Sd` along every flown segment (the highest DEM post of every cell
//! a segment crosses), with one tolerance (`mission::check::TOLERANCE_M`, half a millimetre,
//! for file rounding). On a synthetic SRTM tile whose only way between two groups of
//! checkpoints crosses a wall of posts at exactly `AL - Sd`, and 1 mm below and above it, every
//! stage gives the same verdict: the path that crosses the wall is planned, built and checked
//! safe, and 1 mm too low is refused by the planner (exit 4) and by `check` (exit 1).

use std::path::{Path, PathBuf};

use crate::support;

/// Ground everywhere but the wall, m.
const LOW: i16 = 500;
/// The wall's posts, m: `AL - Sd` exactly at AL 1030, Sd 30.
const WALL: i16 = 1000;
const SD: &str = "30";
const RC: &str = "150";

/// `N10E010.hgt` (SRTM3, 1201 x 1201 posts, row 0 at latitude 11): `LOW` everywhere except
/// five rows of `WALL` across the whole tile at latitude 10.5 (rows 598..=602), so the tile
/// has two halves joined only over the wall.
fn write_tile(dir: &Path) -> PathBuf {
    let n = 1201usize;
    let mut bytes = Vec::with_capacity(n * n * 2);
    for r in 0..n {
        let h = if (598..=602).contains(&r) { WALL } else { LOW };
        for _ in 0..n {
            bytes.extend_from_slice(&h.to_be_bytes());
        }
    }
    let p = dir.join("N10E010.hgt");
    std::fs::write(&p, bytes).unwrap();
    p
}

/// Three checkpoints 1.3 km north of the wall and three 1.3 km south of it.
fn write_checkpoints(dir: &Path) -> PathBuf {
    let mut s = String::from("lat,lon,name\n");
    for (k, (dlat, dlon)) in [
        (0.012, -0.01),
        (0.012, 0.0),
        (0.012, 0.01),
        (-0.012, 0.01),
        (-0.012, 0.0),
        (-0.012, -0.01),
    ]
    .iter()
    .enumerate()
    {
        s.push_str(&format!("{},{},cp{}\n", 10.5 + dlat, 10.5 + dlon, k + 1));
    }
    let p = dir.join("cps.csv");
    std::fs::write(&p, s).unwrap();
    p
}

fn plan(dir: &Path, tile: &Path, cps: &Path, ceiling: &str, out: &str) -> std::process::Output {
    support::run_in(
        dir,
        &[
            "plan",
            "--dem",
            tile.to_str().unwrap(),
            "--checkpoints",
            cps.to_str().unwrap(),
            "--ceiling",
            ceiling,
            "--clearance",
            SD,
            "--radius",
            RC,
            "--seed",
            "1",
            "--generations",
            "60",
            "--out",
            out,
        ],
    )
}

fn check(dir: &Path, mission: &Path, tile: &Path, cps: &Path, clearance: &str) -> i32 {
    let o = support::run_in(
        dir,
        &[
            "check",
            mission.to_str().unwrap(),
            "--dem",
            tile.to_str().unwrap(),
            "--clearance",
            clearance,
            "--checkpoints",
            cps.to_str().unwrap(),
            "--radius",
            RC,
        ],
    );
    o.status.code().unwrap_or(-1)
}

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

#[test]
fn ground_exactly_at_the_limit_plans_builds_and_checks_and_one_mm_more_is_refused_everywhere() {
    let tmp = support::tempdir();
    let dir = tmp.path();
    let tile = write_tile(dir);
    let cps = write_checkpoints(dir);

    // AL - Sd exactly at the wall (1030 - 30 = 1000), and 1 mm above it: the planner crosses
    // the wall, the build and the guard accept the crossing at exactly Sd.
    for (ceiling, least) in [("1030", 30.0), ("1030.001", 30.001)] {
        let out = format!("out-{ceiling}");
        let o = plan(dir, &tile, &cps, ceiling, &out);
        assert_eq!(
            o.status.code(),
            Some(0),
            "plan at AL {ceiling}: {}{}",
            support::stdout(&o),
            String::from_utf8_lossy(&o.stderr)
        );
        let j = json(&dir.join(&out).join("plan.json"));
        assert_eq!(j["utility"]["f4"], 0, "AL {ceiling}");
        let conservative = j["min_clearance_conservative_m"].as_f64().unwrap();
        // The path crosses the wall: its least clearance is over the wall's posts.
        assert!(
            (conservative - least).abs() < 1e-6,
            "AL {ceiling}: least clearance {conservative} over the wall, expected {least}"
        );
        let mission = dir.join(&out).join("mission.plan");
        for m in [mission.clone(), dir.join(&out).join("mission.waypoints")] {
            assert_eq!(check(dir, &m, &tile, &cps, SD), 0, "check {m:?} at Sd 30");
        }
        if ceiling == "1030" {
            // The same mission against a clearance 1 mm larger: 1 mm short, refused (exit 1),
            // as the planner refuses that problem (below); 1 mm smaller: safe.
            assert_eq!(check(dir, &mission, &tile, &cps, "30.001"), 1);
            assert_eq!(check(dir, &mission, &tile, &cps, "29.999"), 0);
        }
    }

    // AL - Sd 1 mm below the wall's top: no collision-free path joins the two groups. The
    // planner refuses (exit 4), names the cut-off checkpoints, and writes nothing.
    let o = plan(dir, &tile, &cps, "1029.999", "out-low");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(4), "{err}");
    assert!(err.contains("enclosed"), "{err}");
    assert!(!dir.join("out-low").join("mission.plan").exists());
}

#[test]
fn random_checkpoints_at_the_limit_are_always_planned() {
    // `checkpoints random` at AL 1030, Sd 30 keeps only ground at most AL - Sd less the
    // tolerance, in a 3 km box across the wall; `checkpoints check` and `plan` accept them all.
    let tmp = support::tempdir();
    let dir = tmp.path();
    let tile = write_tile(dir);
    let t = tile.to_str().unwrap();
    let o = support::run_in(
        dir,
        &[
            "checkpoints",
            "random",
            "--dem",
            t,
            "--count",
            "8",
            "--ceiling",
            "1030",
            "--clearance",
            SD,
            "--seed",
            "5",
            "--margin",
            "53000",
            "--out",
            "random.csv",
        ],
    );
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let cps = dir.join("random.csv");
    let o = support::run_in(
        dir,
        &[
            "checkpoints",
            "check",
            cps.to_str().unwrap(),
            "--dem",
            t,
            "--ceiling",
            "1030",
            "--clearance",
            SD,
        ],
    );
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let o = plan(dir, &tile, &cps, "1030", "out");
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}{}",
        support::stdout(&o),
        String::from_utf8_lossy(&o.stderr)
    );
    let mission = dir.join("out").join("mission.plan");
    assert_eq!(check(dir, &mission, &tile, &cps, SD), 0);
}

/// `N10E010.hgt` at `LOW` everywhere but one post of 1200 m at latitude 10.5, longitude 10.5
/// (row 600, column 600): the four cells around it hold a post above `AL - Sd` (1000 m at AL
/// 1030, Sd 30) although most of their ground, by bilinear interpolation, is far below.
fn write_spike_tile(dir: &Path) -> PathBuf {
    let n = 1201usize;
    let mut bytes = Vec::with_capacity(n * n * 2);
    for r in 0..n {
        for c in 0..n {
            let h: i16 = if r == 600 && c == 600 { 1200 } else { LOW };
            bytes.extend_from_slice(&h.to_be_bytes());
        }
    }
    let p = dir.join("N10E010.hgt");
    std::fs::write(&p, bytes).unwrap();
    p
}

fn checkpoints_check(dir: &Path, tile: &Path, cps: &Path, radius: Option<&str>) -> (i32, String) {
    let mut args = vec![
        "checkpoints",
        "check",
        cps.to_str().unwrap(),
        "--dem",
        tile.to_str().unwrap(),
        "--ceiling",
        "1030",
        "--clearance",
        SD,
    ];
    if let Some(r) = radius {
        args.extend(["--radius", r]);
    }
    let o = support::run_in(dir, &args);
    (o.status.code().unwrap_or(-1), support::stderr(&o))
}

#[test]
fn a_checkpoint_in_a_cell_with_a_high_post_is_judged_by_the_cell_rule() {
    // Issue #13.3: the checkpoint sits 0.8 of a cell from the 1200 m post, where the ground is
    // about 528 m, so the point rule accepted it; the guard's rule (the highest post of every
    // cell a leg crosses) cannot fly over it. `checkpoints check` without a radius refuses it
    // (naming it and the post); with the camera radius (and `plan`) it is accepted, since
    // the path may pass within 0.9 Rc, and `plan` then plans it, passing it from the side:
    // exit 0 and `check` exit 0. A checkpoint accepted by `checkpoints check` never gives exit 4.
    let tmp = support::tempdir();
    let dir = tmp.path();
    let tile = write_spike_tile(dir);
    let d = 0.8 / 1200.0;
    let mut s = String::from("lat,lon,name\n");
    s.push_str(&format!("{},{},spiky\n", 10.5 - d, 10.5 + d));
    for (k, (lat, lon)) in [(10.49, 10.49), (10.49, 10.51), (10.51, 10.5)]
        .iter()
        .enumerate()
    {
        s.push_str(&format!("{lat},{lon},cp{}\n", k + 1));
    }
    let cps = dir.join("cps.csv");
    std::fs::write(&cps, s).unwrap();
    let (code, err) = checkpoints_check(dir, &tile, &cps, None);
    assert_eq!(code, 3, "{err}");
    assert!(
        err.contains("\"spiky\"") && err.contains("post at 1200.0 m"),
        "{err}"
    );
    // Without a radius the message says how to apply the planner's 0.9 Rc rule (not "within 0 m").
    assert!(
        err.contains("--radius") && !err.contains("within 0 m"),
        "{err}"
    );
    let (code, err) = checkpoints_check(dir, &tile, &cps, Some(RC));
    assert_eq!(code, 0, "{err}");
    let o = plan(dir, &tile, &cps, "1030", "out");
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}{}",
        support::stdout(&o),
        support::stderr(&o)
    );
    let mission = dir.join("out").join("mission.plan");
    assert_eq!(check(dir, &mission, &tile, &cps, SD), 0);
    // The generator keeps to the cell rule: random checkpoints around the post are all
    // accepted without a radius.
    let o = support::run_in(
        dir,
        &[
            "checkpoints",
            "random",
            "--dem",
            tile.to_str().unwrap(),
            "--count",
            "40",
            "--ceiling",
            "1030",
            "--clearance",
            SD,
            "--seed",
            "2",
            "--margin",
            "54500",
            "--min-separation",
            "20",
            "--out",
            "random.csv",
        ],
    );
    assert_eq!(o.status.code(), Some(0), "{}", support::stderr(&o));
    let (code, err) = checkpoints_check(dir, &tile, &dir.join("random.csv"), None);
    assert_eq!(code, 0, "{err}");
}

/// `N20E020.hgt` (SRTM3): `LOW` everywhere but a square ring of `WALL` posts, five posts
/// thick, whose outer edge is at rows/columns 300 and 900: a valley of about 50 x 50 km (a
/// quarter of the tile) that only a path over the ring can reach.
fn write_valley_tile(dir: &Path) -> PathBuf {
    let n = 1201usize;
    let ring = |r: usize, c: usize| {
        let inside = |k: usize| (300..=900).contains(&k);
        let edge = |k: usize| (300..305).contains(&k) || (896..=900).contains(&k);
        inside(r) && inside(c) && (edge(r) || edge(c))
    };
    let mut bytes = Vec::with_capacity(n * n * 2);
    for r in 0..n {
        for c in 0..n {
            let h = if ring(r, c) { WALL } else { LOW };
            bytes.extend_from_slice(&h.to_be_bytes());
        }
    }
    let p = dir.join("N20E020.hgt");
    std::fs::write(&p, bytes).unwrap();
    p
}

/// Whether (lat, lon) lies inside the ring of [`write_valley_tile`] (rows/columns 305..896).
fn in_valley(lat: f64, lon: f64) -> bool {
    let r = (21.0 - lat) * 1200.0;
    let c = (lon - 20.0) * 1200.0;
    (305.0..896.0).contains(&r) && (305.0..896.0).contains(&c)
}

#[test]
fn an_enclosed_valley_is_never_generated_and_is_refused_by_name() {
    // Issue #13: at AL 1029.999 (AL - Sd 1 mm below the ring's top) the valley is enclosed.
    let tmp = support::tempdir();
    let dir = tmp.path();
    let tile = write_valley_tile(dir);
    let t = tile.to_str().unwrap();
    let random = |ceiling: &str, out: &str| {
        let o = support::run_in(
            dir,
            &[
                "checkpoints",
                "random",
                "--dem",
                t,
                "--count",
                "40",
                "--ceiling",
                ceiling,
                "--clearance",
                SD,
                "--seed",
                "7",
                "--margin",
                "2000",
                "--out",
                out,
            ],
        );
        assert_eq!(o.status.code(), Some(0), "{}", support::stderr(&o));
        let text = std::fs::read_to_string(dir.join(out)).unwrap();
        text.lines()
            .skip(1)
            .map(|l| {
                let f: Vec<&str> = l.split(',').collect();
                (
                    f[0].parse::<f64>().unwrap(),
                    f[1].parse::<f64>().unwrap(),
                    f[2].to_string(),
                )
            })
            .collect::<Vec<_>>()
    };
    let check = |cps: &str, ceiling: &str| {
        support::run_in(
            dir,
            &[
                "checkpoints",
                "check",
                cps,
                "--dem",
                t,
                "--ceiling",
                ceiling,
                "--clearance",
                SD,
                "--radius",
                RC,
            ],
        )
    };
    // With the ring passable (its top exactly at AL - Sd) the same seed puts checkpoints in
    // the valley (a quarter of the tile), so the rule below has something to reject.
    let open = random("1030", "open.csv");
    let inside: Vec<_> = open.iter().filter(|c| in_valley(c.0, c.1)).collect();
    assert!(!inside.is_empty(), "no checkpoint in the valley at AL 1030");
    assert_eq!(check("open.csv", "1030").status.code(), Some(0));

    // Enclosed: none in the valley, and `checkpoints check` accepts the set.
    let closed = random("1029.999", "closed.csv");
    assert_eq!(closed.len(), 40);
    let bad: Vec<_> = closed.iter().filter(|c| in_valley(c.0, c.1)).collect();
    assert!(bad.is_empty(), "generated in the enclosed valley: {bad:?}");
    let o = check("closed.csv", "1029.999");
    assert_eq!(o.status.code(), Some(0), "{}", support::stderr(&o));
    // Up to the first point the generator rejected, the two sets are the same draws.
    let first_in = open.iter().position(|c| in_valley(c.0, c.1)).unwrap();
    for k in 0..first_in {
        assert_eq!(
            (open[k].0, open[k].1),
            (closed[k].0, closed[k].1),
            "point {k}"
        );
    }

    // The AL 1030 set at AL 1029.999: `checkpoints check` names the enclosed checkpoints
    // (exit 3, bad checkpoint), `plan` refuses it (exit 4) naming them, writing nothing.
    let o = check("open.csv", "1029.999");
    let err = support::stderr(&o);
    assert_eq!(o.status.code(), Some(3), "{err}");
    assert!(err.contains("enclosed"), "{err}");
    for c in &inside {
        assert!(
            err.contains(&format!("{} (#", c.2)),
            "{} not named: {err}",
            c.2
        );
    }
    let o = plan(dir, &tile, &dir.join("open.csv"), "1029.999", "out-valley");
    let err = support::stderr(&o);
    assert_eq!(o.status.code(), Some(4), "{err}");
    assert!(err.contains("enclosed"), "{err}");
    assert!(err.contains(&inside[0].2), "{err}");
    assert!(!dir.join("out-valley").join("mission.plan").exists());
}
