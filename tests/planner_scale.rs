//! Medium-N planning (issue #13.4): a few hundred checkpoints from `checkpoints random` on a
//! real DEM plan (exit 0), pass `terraplan check` (safe and every checkpoint covered), leave no
//! checkpoint unvisited in plan.json, and give the same plan for the same seed. On
//! `../shared/dem/N44W072.hgt` (White Mountains, the route-quality case: AL 800 m, Sd 30 m,
//! Rc 150 m, valleys between ridges above AL - Sd) when it is there, else on the bundled RMNP
//! tile (AL 3700 m, Sd 50 m, Rc 250 m); the test says which ran. Speed is measured in
//! BENCHMARKS.md, not asserted here.

use std::path::{Path, PathBuf};

use crate::support;

/// Checkpoints of the medium-N case.
const N: &str = "200";

struct Case {
    dem: PathBuf,
    ceiling: &'static str,
    clearance: &'static str,
    radius: &'static str,
    margin: &'static str,
}

fn case() -> Case {
    match support::shared_dir().map(|d| d.join("dem").join("N44W072.hgt")) {
        Some(p) if p.exists() => {
            eprintln!("planner_scale: {N} checkpoints on the shared N44W072.hgt");
            Case {
                dem: p,
                ceiling: "800",
                clearance: "30",
                radius: "150",
                margin: "30000",
            }
        }
        _ => {
            eprintln!(
                "planner_scale: ../shared/dem/N44W072.hgt not found; {N} checkpoints on the bundled RMNP tile"
            );
            Case {
                dem: support::bundled_tile(),
                ceiling: "3700",
                clearance: "50",
                radius: "250",
                margin: "500",
            }
        }
    }
}

fn plan(dir: &Path, c: &Case, cps: &Path, out: &str) -> serde_json::Value {
    let o = support::run_in(
        dir,
        &[
            "plan",
            "--dem",
            c.dem.to_str().unwrap(),
            "--checkpoints",
            cps.to_str().unwrap(),
            "--ceiling",
            c.ceiling,
            "--clearance",
            c.clearance,
            "--radius",
            c.radius,
            "--seed",
            "2",
            "--out",
            out,
        ],
    );
    assert_eq!(
        o.status.code(),
        Some(0),
        "plan: {}{}",
        support::stdout(&o),
        support::stderr(&o)
    );
    let text = std::fs::read_to_string(dir.join(out).join("plan.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

#[test]
fn a_few_hundred_random_checkpoints_on_a_real_dem_plan_check_and_repeat() {
    let c = case();
    let tmp = support::tempdir();
    let dir = tmp.path();
    let o = support::run_in(
        dir,
        &[
            "checkpoints",
            "random",
            "--dem",
            c.dem.to_str().unwrap(),
            "--count",
            N,
            "--ceiling",
            c.ceiling,
            "--clearance",
            c.clearance,
            "--seed",
            "2",
            "--margin",
            c.margin,
            "--out",
            "cps.csv",
        ],
    );
    assert_eq!(o.status.code(), Some(0), "{}", support::stderr(&o));
    let cps = dir.join("cps.csv");
    let a = plan(dir, &c, &cps, "a");
    assert_eq!(a["checkpoints"].as_array().unwrap().len(), 200);
    assert!(a["unvisited"].as_array().unwrap().is_empty(), "unvisited");
    assert_eq!(a["utility"]["f4"], 0, "collided points");
    let o = support::run_in(
        dir,
        &[
            "check",
            dir.join("a").join("mission.plan").to_str().unwrap(),
            "--dem",
            c.dem.to_str().unwrap(),
            "--clearance",
            c.clearance,
            "--checkpoints",
            cps.to_str().unwrap(),
            "--radius",
            c.radius,
        ],
    );
    assert_eq!(
        o.status.code(),
        Some(0),
        "check: {}{}",
        support::stdout(&o),
        support::stderr(&o)
    );
    // Same seed, same plan.
    let b = plan(dir, &c, &cps, "b");
    assert_eq!(a["path"], b["path"]);
    assert_eq!(a["order"], b["order"]);
    assert_eq!(a["utility"], b["utility"]);
}
