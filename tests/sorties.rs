//! Issue #16.2 and #16.3: sorties within an endurance, and several vehicles.
//!
//! Real runs of the binary on the bundled RMNP tile: a set that fits one battery is never
//! split; a set that does not is split into sorties each within the limit, every checkpoint in
//! exactly one, each sortie's files read back by the project's reader and by Python's own JSON
//! parser and passing `terraplan check --endurance`; then two sorties go to two MAVSDK
//! autopilots at once, each verified, and one failing link is reported without hiding the
//! other.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;
use terraplan::mission::endurance::{self, Model};

use crate::support;

/// The rmnp-40 plan with short GA runs (the sortie machinery is under test, not the GA).
fn plan(out: &Path, extra: &[&str]) -> std::process::Output {
    support::plan_rmnp_fast(out, extra)
}

fn read_json(p: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(p).expect("read")).expect("JSON")
}

#[test]
fn a_set_that_fits_one_battery_is_never_split() {
    let dir = support::tempdir();
    let out = dir.path().join("one");
    // 100 hours: the one tour fits.
    let o = plan(&out, &["--endurance", "6000"]);
    assert!(o.status.success(), "{}", support::stderr(&o));
    assert!(out.join("mission.plan").exists());
    assert!(!out.join("sortie-01").exists(), "never split");
    let j = read_json(&out.join("plan.json"));
    assert_eq!(j["endurance"]["fits"], true, "{}", j["endurance"]);
    let total = j["flight_time_s"].as_f64().unwrap();
    // The estimate in plan.json is the estimate of the mission file as written.
    let m = terraplan::mission::io::read_mission(&out.join("mission.plan")).unwrap();
    let t = endurance::estimate(&m, &Model::default());
    assert!(
        (t.total_s - total).abs() < 1e-6 * total,
        "{} vs {total}",
        t.total_s
    );
    assert!(support::stdout(&o).contains("estimated flight time"));
}

fn check_sortie(plan: &Path, endurance_min: f64) -> std::process::Output {
    support::run(&[
        "check",
        &plan.display().to_string(),
        "--dem",
        &support::bundled_tile().display().to_string(),
        "--clearance",
        "50",
        "--endurance",
        &format!("{endurance_min}"),
    ])
}

/// Plan rmnp-40 with a 5-hour battery (the one tour is about 12 hours at 5 m/s): sorties.
fn split_plan(out: &Path) -> Value {
    let o = plan(out, &["--endurance", "300"]);
    assert!(o.status.success(), "{}", support::stderr(&o));
    read_json(&out.join("plan.json"))
}

#[test]
fn a_set_that_does_not_fit_is_split_into_sorties_each_within_the_limit() {
    let dir = support::tempdir();
    let out = dir.path().join("split");
    let j = split_plan(&out);
    let sorties = j["sorties"].as_array().expect("sorties listed");
    assert!(sorties.len() >= 2, "{}", j["split"]);
    assert_eq!(j["sortie_count"].as_u64().unwrap() as usize, sorties.len());
    assert!(!out.join("mission.plan").exists(), "no single-tour files");
    assert!(out.join("map.png").exists());
    let usable = j["endurance"]["usable_s"].as_f64().unwrap();
    assert!((usable - 300.0 * 60.0 * 0.8).abs() < 1e-9);
    // Every checkpoint in exactly one sortie.
    let mut seen = vec![0usize; 40];
    for s in sorties {
        for c in s["checkpoints"].as_array().unwrap() {
            seen[c.as_u64().unwrap() as usize] += 1;
        }
    }
    assert!(seen.iter().all(|&k| k == 1), "{seen:?}");
    // The lower bound is stated, and the count is within 1 of it... or reported honestly.
    let lower = j["split"]["lower_bound"].as_u64().unwrap() as usize;
    assert!(lower >= 1 && sorties.len() >= lower, "{}", j["split"]);
    // Issue #16's target on this set: within 1 of the bound (5 sorties, bound 4 at seed 3).
    assert!(
        sorties.len() <= lower + 1,
        "{} sorties, bound {lower}: {}",
        sorties.len(),
        j["split"]
    );
    let parts = &j["split"]["lower_bound_parts"];
    assert!(parts["formula"]
        .as_str()
        .is_some_and(|f| f.contains("Held-Karp")));
    // Within 1 of the straight-line bound: the costly terrain-aware bound is not computed
    // (it could not change the verdict); the straight count is the bound.
    let straight = parts["count_straight"].as_u64().unwrap() as usize;
    if sorties.len() <= straight + 1 {
        assert!(parts["terrain"].is_null(), "{parts}");
        assert_eq!(parts["count"].as_u64(), Some(straight as u64), "{parts}");
    }
    // The bound's tour length is below every planned tour (a valid bound, not an estimate).
    let hk = parts["tour_lower_m"].as_f64().unwrap();
    let flown: f64 = sorties
        .iter()
        .map(|s| s["mission_distance_m"].as_f64().unwrap())
        .sum();
    assert!(
        hk - parts["radius_slack_m"].as_f64().unwrap() <= flown,
        "{hk} vs {flown}"
    );
    // So are the camera-disk bounds (one home, and k copies of home at the bound's k, which is
    // at most the sortie count).
    for k in ["tour_lower_disk_m", "tour_lower_k_m"] {
        let v = parts[k].as_f64().unwrap();
        assert!(v > 0.0 && v <= flown, "{k} {v} vs {flown}");
    }
    // Per-step timings are recorded.
    for k in ["ordering_s", "home_distances_s", "split_s", "total_s"] {
        assert!(
            j["timings"][k].as_f64().is_some_and(|t| t >= 0.0),
            "{k}: {}",
            j["timings"]
        );
    }
    let py = support::python_or_skip("sorties_python_json");
    for (k, s) in sorties.iter().enumerate() {
        let d = out.join(format!("sortie-{:02}", k + 1));
        assert_eq!(s["dir"].as_str().unwrap(), format!("sortie-{:02}", k + 1));
        for f in [
            "mission.plan",
            "mission.waypoints",
            "mission.geojson",
            "mission.kml",
            "profile.png",
        ] {
            assert!(d.join(f).exists(), "{}", d.join(f).display());
        }
        // Within the limit, as written: the project's reader and the estimate.
        let ft = s["flight_time_s"].as_f64().unwrap();
        assert!(ft <= usable, "sortie {}: {ft} > {usable}", k + 1);
        for f in ["mission.plan", "mission.waypoints"] {
            let m = terraplan::mission::io::read_mission(&d.join(f)).unwrap();
            let t = endurance::estimate(&m, &Model::default());
            assert!(t.total_s <= usable, "{f}: {} > {usable}", t.total_s);
            assert_eq!(m.items.len() as u64, s["items"].as_u64().unwrap());
        }
        // Independently: Python's json module reads the .plan and counts the same items.
        if let Some(py) = &py {
            let o = Command::new(py)
                .args([
                    "-c",
                    "import json,sys; d=json.load(open(sys.argv[1])); print(len(d['mission']['items']))",
                ])
                .arg(d.join("mission.plan"))
                .output()
                .unwrap();
            assert!(o.status.success());
            let n: u64 = String::from_utf8_lossy(&o.stdout).trim().parse().unwrap();
            assert_eq!(n, s["items"].as_u64().unwrap());
        }
        // `terraplan check` passes each sortie: safe and within the endurance.
        let o = check_sortie(&d.join("mission.plan"), 300.0);
        assert_eq!(
            o.status.code(),
            Some(0),
            "sortie {}: {}",
            k + 1,
            support::stdout(&o)
        );
    }
    // Same seed, same sorties.
    let again = dir.path().join("again");
    let j2 = split_plan(&again);
    assert_eq!(j2["sorties"].as_array().unwrap().len(), sorties.len());
    for (a, b) in sorties.iter().zip(j2["sorties"].as_array().unwrap()) {
        assert_eq!(a["checkpoints"], b["checkpoints"]);
        assert_eq!(a["seed"], b["seed"]);
    }
    assert_eq!(
        std::fs::read(out.join("sortie-01/mission.plan")).unwrap(),
        std::fs::read(again.join("sortie-01/mission.plan")).unwrap()
    );
    // A later single-tour plan into the same directory removes the sorties.
    let o = plan(&out, &[]);
    assert!(o.status.success(), "{}", support::stderr(&o));
    assert!(out.join("mission.plan").exists());
    assert!(!out.join("sortie-01").exists(), "stale sorties removed");
}

/// rmnp-40 at seed 4 with a 260-minute battery (208 usable): the first split cuts 7 sorties;
/// after planning, the shortest sortie is dissolved into the others by their calibrated
/// estimates, one of the touched sorties comes out over and is repaired (a checkpoint moved
/// into a planned sortie with slack) instead of failing the elimination: 6 sorties (main at
/// a5e05c3 flew 7). Checked on the real output: every checkpoint once, each sortie within the
/// endurance by `terraplan check`. (At seed 3 the same elimination's repair fails and a second
/// elimination is kept instead: the kept repair needs its sub-seed.)
#[test]
fn planning_repairs_an_overrun_and_eliminates_a_sortie() {
    let dir = support::tempdir();
    let out = dir.path().join("learned");
    let o = support::plan_rmnp_fast_seed(&out, 4, &["--endurance", "260"]);
    assert!(o.status.success(), "{}", support::stderr(&o));
    let j = read_json(&out.join("plan.json"));
    let learned = &j["split"]["calibration"]["after_planning"];
    let sorties = j["sorties"].as_array().expect("sorties listed");
    let first = j["split"]["first_split"].as_u64().unwrap() as usize;
    assert!(
        learned["repairs_kept"].as_u64().unwrap() >= 1,
        "no repair kept: {learned}"
    );
    assert!(
        learned["eliminations_kept"].as_u64().unwrap() >= 1,
        "no elimination kept: {learned}"
    );
    assert!(
        sorties.len() < first,
        "{} sorties from a first split of {first}: {learned}",
        sorties.len()
    );
    let mut seen = vec![0usize; 40];
    for s in sorties {
        for c in s["checkpoints"].as_array().unwrap() {
            seen[c.as_u64().unwrap() as usize] += 1;
        }
    }
    assert!(seen.iter().all(|&k| k == 1), "{seen:?}");
    let usable = j["endurance"]["usable_s"].as_f64().unwrap();
    for k in 1..=sorties.len() {
        let f = out.join(format!("sortie-{k:02}/mission.plan"));
        let m = terraplan::mission::io::read_mission(&f).unwrap();
        let t = endurance::estimate(&m, &Model::default());
        assert!(t.total_s <= usable, "sortie {k}: {} > {usable}", t.total_s);
        let o = check_sortie(&f, 260.0);
        assert_eq!(
            o.status.code(),
            Some(0),
            "sortie {k}: {}",
            support::stdout(&o)
        );
    }
    // The split's order against the planner's, measured.
    for k in ["split_order_m", "flown_order_m", "flown_m"] {
        assert!(
            learned[k].as_f64().is_some_and(|v| v > 0.0),
            "{k}: {learned}"
        );
    }
}

/// The calibrated split (cut again with the built sorties' ratio) is planned only when it is
/// expected to save a sortie: rmnp-40 at seed 3 with 300 minutes cuts 4 sorties against the
/// first round's 5, none of them over at the median built ratio, so it is planned and kept (4
/// sorties); with 260 minutes it cuts 6 against 7 but 2 of them are over at that ratio, so it
/// is not planned (planned, it comes out at 7 and is not kept, at seeds 1-5 alike), and
/// the plan is the one the eliminations make from the first round.
#[test]
fn the_calibrated_split_is_planned_only_when_expected_to_save_a_sortie() {
    let dir = support::tempdir();
    let cal = |out: &Path| {
        let j = read_json(&out.join("plan.json"));
        (j["split"]["calibration"].clone(), j)
    };
    let kept = dir.path().join("kept");
    let o = plan(&kept, &["--endurance", "300"]);
    assert!(o.status.success(), "{}", support::stderr(&o));
    let (c, j) = cal(&kept);
    assert_eq!(c["over_at_median"], 0, "{c}");
    assert_eq!(c["not_planned"], false, "{c}");
    assert_eq!(c["planned"], 4, "{c}");
    assert_eq!(c["taken"], true, "{c}");
    assert_eq!(j["sorties"].as_array().unwrap().len(), 4);
    let skipped = dir.path().join("skipped");
    let o = plan(&skipped, &["--endurance", "260"]);
    assert!(o.status.success(), "{}", support::stderr(&o));
    let (c, j) = cal(&skipped);
    let tried = c["tried"].as_array().expect("a calibrated split was cut");
    let cut = tried.last().unwrap()[1].as_u64().unwrap();
    let first = j["split"]["first_split"].as_u64().unwrap();
    let over = c["over_at_median"].as_u64().expect("counted");
    assert!(cut < first, "{c}");
    assert!(over >= first - cut, "{c}");
    assert_eq!(c["not_planned"], true, "{c}");
    assert!(c["planned"].is_null(), "{c}");
    assert_eq!(c["taken"], false, "{c}");
    let usable = j["endurance"]["usable_s"].as_f64().unwrap();
    let sorties = j["sorties"].as_array().unwrap();
    let mut seen = vec![0usize; 40];
    for (k, s) in sorties.iter().enumerate() {
        for c in s["checkpoints"].as_array().unwrap() {
            seen[c.as_u64().unwrap() as usize] += 1;
        }
        let f = skipped.join(format!("sortie-{:02}/mission.plan", k + 1));
        let t = endurance::estimate(
            &terraplan::mission::io::read_mission(&f).unwrap(),
            &Model::default(),
        );
        assert!(
            t.total_s <= usable,
            "sortie {}: {} > {usable}",
            k + 1,
            t.total_s
        );
    }
    assert!(seen.iter().all(|&k| k == 1), "{seen:?}");
}

#[test]
fn forced_sorties_and_impossible_limits() {
    let dir = support::tempdir();
    let out = dir.path().join("forced");
    let o = plan(&out, &["--sorties", "3"]);
    assert!(o.status.success(), "{}", support::stderr(&o));
    let j = read_json(&out.join("plan.json"));
    assert_eq!(j["sorties"].as_array().unwrap().len(), 3);
    assert!(out.join("sortie-03/mission.plan").exists());
    // An endurance no checkpoint can be flown in: exit 4, nothing written.
    let none = dir.path().join("none");
    let o = plan(&none, &["--endurance", "1"]);
    assert_eq!(o.status.code(), Some(4), "{}", support::stderr(&o));
    assert!(!none.exists());
    // Bad flags: exit 2.
    let o = plan(&none, &["--sorties", "0"]);
    assert_eq!(o.status.code(), Some(2));
    let o = plan(&none, &["--endurance", "60", "--reserve", "-5"]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn a_single_checkpoint_sortie_over_the_limits_is_refused() {
    // `--sorties 40` puts every checkpoint of rmnp-40 alone; 10 minutes (8 usable) fit none of
    // them. The split's own refusal does not apply to a forced count, so each single-checkpoint
    // sortie is planned and comes out over the limit: that must be exit 4 naming the checkpoint
    // and its out-and-back against the usable endurance, with nothing written (it used to be
    // accepted, a plan.json with `endurance.fits` false).
    let dir = support::tempdir();
    let out = dir.path().join("alone");
    let o = plan(&out, &["--sorties", "40", "--endurance", "10"]);
    let err = support::stderr(&o);
    assert_eq!(o.status.code(), Some(4), "{err}");
    assert!(
        err.contains("cannot be flown alone within the limits")
            && err.contains("checkpoint #")
            && err.contains("usable 8 min 00 s")
            && err.contains("nothing was written"),
        "{err}"
    );
    assert!(!out.exists(), "nothing may be written");
}

// ------------------------------------------------------------------ several vehicles (#16.3)

/// MAVSDK's MissionRawServer in a child process (killed on drop); as in tests/link_transfer.rs.
struct MavsdkPeer {
    child: Child,
    _stdin: ChildStdin,
    lines: std::sync::mpsc::Receiver<String>,
    port: u16,
    _tmp: tempfile::TempDir,
}

impl MavsdkPeer {
    fn start(test: &str) -> Option<MavsdkPeer> {
        let py = support::python_or_skip(test)?;
        let script = support::root().join("tests/peers/mavsdk_autopilot.py");
        let tmp = tempfile::tempdir().expect("peer temp dir");
        let mut child = Command::new(py)
            .arg(script)
            .env("TMPDIR", tmp.path())
            .args(["--lifetime", "300"])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("start MAVSDK peer");
        let stdin = child.stdin.take().unwrap();
        let out = child.stdout.take().unwrap();
        let (tx, lines) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for l in BufReader::new(out).lines().map_while(Result::ok) {
                if tx.send(l).is_err() {
                    break;
                }
            }
        });
        let first = lines
            .recv_timeout(Duration::from_secs(30))
            .expect("MAVSDK peer did not start");
        let port = first
            .strip_prefix("PORT ")
            .and_then(|p| p.trim().parse().ok())
            .unwrap_or_else(|| panic!("unexpected first line {first:?}"));
        Some(MavsdkPeer {
            child,
            _stdin: stdin,
            lines,
            port,
            _tmp: tmp,
        })
    }

    fn url(&self) -> String {
        format!("udpout:127.0.0.1:{}", self.port)
    }

    fn received(&self, within: Duration) -> Option<Value> {
        self.lines
            .recv_timeout(within)
            .ok()
            .map(|l| serde_json::from_str(&l).expect("peer JSON"))
    }
}

impl Drop for MavsdkPeer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn run_with_deadline(cmd: &mut Command, within: Duration) -> std::process::Output {
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn");
    let start = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            return child.wait_with_output().unwrap();
        }
        if start.elapsed() > within {
            let _ = child.kill();
            panic!("{cmd:?} exceeded {within:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn two_sorties(dir: &Path) -> PathBuf {
    let out = dir.join("two");
    let o = plan(&out, &["--sorties", "2"]);
    assert!(o.status.success(), "{}", support::stderr(&o));
    out
}

#[test]
fn two_sorties_to_two_mavsdk_autopilots_at_once() {
    let Some(a) = MavsdkPeer::start("two_sorties_to_two_mavsdk_a") else {
        return;
    };
    let Some(b) = MavsdkPeer::start("two_sorties_to_two_mavsdk_b") else {
        return;
    };
    let dir = support::tempdir();
    let out = two_sorties(dir.path());
    let o = run_with_deadline(
        Command::new(support::bin()).arg("upload").arg(&out).args([
            "--url",
            &a.url(),
            "--url",
            &b.url(),
        ]),
        Duration::from_secs(120),
    );
    let so = support::stdout(&o);
    assert!(o.status.success(), "{so}\n{}", support::stderr(&o));
    for (k, peer) in [(1, &a), (2, &b)] {
        let m =
            terraplan::mission::io::read_mission(&out.join(format!("sortie-{k:02}/mission.plan")))
                .unwrap();
        let line = so
            .lines()
            .find(|l| l.starts_with(&format!("sortie {k} -> {}", peer.url())))
            .unwrap_or_else(|| panic!("no line for sortie {k}: {so}"));
        assert!(line.contains(": OK: verified"), "{line}");
        let got = peer
            .received(Duration::from_secs(10))
            .expect("MAVSDK got it");
        assert_eq!(
            got["items"].as_array().unwrap().len(),
            m.items.len(),
            "sortie {k} on its own vehicle"
        );
    }
    // `--sortie 2` sends that one alone.
    let o = run_with_deadline(
        Command::new(support::bin()).arg("upload").arg(&out).args([
            "--sortie",
            "2",
            "--url",
            &a.url(),
        ]),
        Duration::from_secs(60),
    );
    assert!(o.status.success(), "{}", support::stderr(&o));
    let m2 = terraplan::mission::io::read_mission(&out.join("sortie-02/mission.plan")).unwrap();
    let got = a.received(Duration::from_secs(10)).expect("MAVSDK got it");
    assert_eq!(got["items"].as_array().unwrap().len(), m2.items.len());
    // One URL for a directory of two sorties without --sortie: exit 2, nothing sent.
    let o = support::run(&["upload", &out.display().to_string(), "--url", &a.url()]);
    assert_eq!(o.status.code(), Some(2), "{}", support::stderr(&o));
}

#[test]
fn one_failing_link_does_not_hide_the_other_vehicle() {
    let Some(a) = MavsdkPeer::start("one_failing_link_a") else {
        return;
    };
    // A UDP port nobody answers on: that vehicle times out (exit 7).
    let silent = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let dead = format!("udpout:127.0.0.1:{}", silent.local_addr().unwrap().port());
    let dir = support::tempdir();
    let out = two_sorties(dir.path());
    let o = run_with_deadline(
        Command::new(support::bin()).arg("upload").arg(&out).args([
            "--url",
            &a.url(),
            "--url",
            &dead,
            "--heartbeat-timeout",
            "2",
        ]),
        Duration::from_secs(120),
    );
    let so = support::stdout(&o);
    assert_eq!(o.status.code(), Some(7), "{so}\n{}", support::stderr(&o));
    assert!(
        so.lines()
            .any(|l| l.starts_with("sortie 1 -> ") && l.contains(": OK: verified")),
        "{so}"
    );
    assert!(
        so.lines()
            .any(|l| l.starts_with("sortie 2 -> ") && l.contains("FAILED (exit 7)")),
        "{so}"
    );
    assert!(a.received(Duration::from_secs(10)).is_some());
}

/// What a MAVSDK peer received is `m`: as many items, the same commands, and each
/// NAV_WAYPOINT at the same place (MAVLink's 1e-7 degree integers).
fn is_mission(got: &Value, m: &terraplan::mission::Mission) -> bool {
    let items = got["items"].as_array().unwrap();
    items.len() == m.items.len()
        && items.iter().zip(&m.items).all(|(g, i)| {
            g["command"].as_u64() == Some(u64::from(i.command))
                && (i.command != 16
                    || (g["x"].as_i64() == Some((i.lat() * 1e7).round() as i64)
                        && g["y"].as_i64() == Some((i.lon() * 1e7).round() as i64)))
        })
}

/// The one rule for a split plan and fewer vehicle URLs than sorties (docs/hostile-sorties.md,
/// "Follow-ups fixed"): `plan --upload URL` and `upload DIR --url ...` send nothing, exit 2,
/// keep the plan on disk and print the commands that send it; the printed `--sortie 1`
/// command then sends sortie 1, and `--sortie K` repeated with as many `--url` sends the
/// chosen sorties, the K-th to the K-th vehicle. On the binary before the fix `plan --upload
/// URL` sent sortie 1 of 4 to the vehicle and exited 0.
#[test]
fn fewer_vehicles_than_sorties_sends_nothing_and_says_how() {
    let Some(a) = MavsdkPeer::start("fewer_vehicles_than_sorties_a") else {
        return;
    };
    let Some(b) = MavsdkPeer::start("fewer_vehicles_than_sorties_b") else {
        return;
    };
    let dir = support::tempdir();
    let out = dir.path().join("split");
    let o = plan(&out, &["--endurance", "300", "--upload", &a.url()]);
    let err = support::stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    let j = read_json(&out.join("plan.json"));
    let n = j["sortie_count"].as_u64().unwrap() as usize;
    assert!(n >= 3, "{}", j["split"]);
    for k in 1..=n {
        assert!(
            out.join(format!("sortie-{k:02}/mission.plan")).exists(),
            "the plan stays on disk"
        );
    }
    let d = out.display().to_string();
    let one = format!("terraplan upload {d} --sortie 1 --url {}", a.url());
    let all = format!("terraplan upload {d} --url {} --url URL2", a.url());
    assert!(
        err.contains(&format!("the plan came out as {n} sorties"))
            && err.contains("nothing was uploaded")
            && err.contains(&one)
            && err.contains(&all),
        "{err}"
    );
    assert!(
        !support::stdout(&o).contains("OK:"),
        "{}",
        support::stdout(&o)
    );
    assert!(
        a.received(Duration::from_secs(3)).is_none(),
        "the vehicle got a mission"
    );
    // `upload DIR` with fewer URLs than sorties: the same rule (it sent the first ones).
    let o = run_with_deadline(
        Command::new(support::bin()).arg("upload").arg(&out).args([
            "--url",
            &a.url(),
            "--url",
            &b.url(),
        ]),
        Duration::from_secs(60),
    );
    let err2 = support::stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err2}");
    assert!(
        err2.contains(&format!("holds {n} sorties and --url gives 2 vehicle URLs"))
            && err2.contains(&format!(
                "--sortie 1 --url {} --sortie 2 --url {}",
                a.url(),
                b.url()
            )),
        "{err2}"
    );
    assert!(a.received(Duration::from_secs(2)).is_none());
    assert!(b.received(Duration::from_secs(1)).is_none());
    // The printed command for sortie 1 works as printed.
    let line = err
        .lines()
        .map(str::trim)
        .find(|l| l.starts_with(&one))
        .unwrap();
    let words: Vec<&str> = line.split_whitespace().collect();
    assert_eq!(words[0], "terraplan");
    let o = run_with_deadline(
        Command::new(support::bin()).args(&words[1..]),
        Duration::from_secs(60),
    );
    assert!(o.status.success(), "{}", support::stderr(&o));
    let sortie = |k: usize| {
        terraplan::mission::io::read_mission(&out.join(format!("sortie-{k:02}/mission.plan")))
            .unwrap()
    };
    let got = a.received(Duration::from_secs(10)).expect("MAVSDK got it");
    assert!(is_mission(&got, &sortie(1)), "sortie 1 on the vehicle");
    // An explicit choice: sortie 3 to the first vehicle, sortie 1 to the second.
    let o = run_with_deadline(
        Command::new(support::bin()).arg("upload").arg(&out).args([
            "--sortie",
            "3",
            "--url",
            &a.url(),
            "--sortie",
            "1",
            "--url",
            &b.url(),
        ]),
        Duration::from_secs(60),
    );
    let so = support::stdout(&o);
    assert!(o.status.success(), "{so}\n{}", support::stderr(&o));
    assert!(
        so.contains(&format!("sortie 3 -> {}: OK: verified", a.url()))
            && so.contains(&format!("sortie 1 -> {}: OK: verified", b.url())),
        "{so}"
    );
    let got_a = a
        .received(Duration::from_secs(10))
        .expect("MAVSDK a got it");
    let got_b = b
        .received(Duration::from_secs(10))
        .expect("MAVSDK b got it");
    assert!(is_mission(&got_a, &sortie(3)) && !is_mission(&got_a, &sortie(1)));
    assert!(is_mission(&got_b, &sortie(1)));
}

/// A plan that is not split, with one `--upload` URL, uploads and verifies as it always did.
#[test]
fn a_single_tour_plan_uploads_to_its_one_vehicle() {
    let Some(a) = MavsdkPeer::start("a_single_tour_plan_uploads") else {
        return;
    };
    let dir = support::tempdir();
    let out = dir.path().join("one");
    let o = plan(&out, &["--upload", &a.url()]);
    assert!(o.status.success(), "{}", support::stderr(&o));
    assert!(
        support::stdout(&o).starts_with("Planned ")
            && support::stdout(&o).contains("\nverified: ")
            && support::stdout(&o).contains("read back and match"),
        "{}\n{}",
        support::stdout(&o),
        support::stderr(&o)
    );
    let m = terraplan::mission::io::read_mission(&out.join("mission.plan")).unwrap();
    let got = a.received(Duration::from_secs(10)).expect("MAVSDK got it");
    assert!(is_mission(&got, &m), "the mission on the vehicle");
}

/// Run a Python peer script on files; its JSON lines.
fn peer_rows(py: &Path, script: &str, files: &[PathBuf]) -> Vec<Value> {
    let tmp = support::tempdir();
    let o = run_with_deadline(
        Command::new(py)
            .arg(support::root().join("tests/peers").join(script))
            .args(files)
            .env("TERRAPLAN_PEER_DEADLINE", "90")
            .env("TMPDIR", tmp.path()),
        Duration::from_secs(120),
    );
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        o.status.success(),
        "{script}: {out}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let rows: Vec<Value> = out
        .lines()
        .filter(|l| l.starts_with('{'))
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(rows.len(), files.len(), "{script}: {out}");
    rows
}

#[test]
fn gimbal_item_once_after_takeoff_loads_everywhere_and_check_skips_it() {
    let dir = support::tempdir();
    for (fw, command) in [("ardupilot", 205u64), ("px4", 1000u64)] {
        let out = dir.path().join(fw);
        let o = plan(&out, &["--gimbal-pitch", "-90", "--firmware", fw]);
        assert!(o.status.success(), "{}", support::stderr(&o));
        let files = [out.join("mission.plan"), out.join("mission.waypoints")];
        // Our readers: the item right after the takeoff, pitch -90, and only once.
        for f in &files {
            let m = terraplan::mission::io::read_mission(f).unwrap();
            assert_eq!(m.items[0].command, terraplan::mission::cmd::NAV_TAKEOFF);
            assert_eq!(m.items[1].command as u64, command, "{}", f.display());
            assert!((m.items[1].params[0] + 90.0).abs() < 1e-6);
            assert_eq!(
                m.items
                    .iter()
                    .filter(|i| i.command as u64 == command)
                    .count(),
                1
            );
        }
        // `check` skips it: the mission is still safe.
        let c = support::run(&[
            "check",
            &files[0].display().to_string(),
            "--dem",
            &support::bundled_tile().display().to_string(),
            "--clearance",
            "50",
        ]);
        assert_eq!(c.status.code(), Some(0), "{}", support::stderr(&c));
        // Independent readers: MAVSDK's importers (both files) and pymavlink's mavwp.
        let Some(py) = support::python_or_skip("gimbal_item_peers") else {
            continue;
        };
        let count = |rows: &[Value]| {
            rows.iter()
                .filter(|r| r[2].as_u64() == Some(command))
                .count()
        };
        for row in peer_rows(&py, "mavsdk_import.py", &files) {
            assert_eq!(row["ok"], true, "{row}");
            assert_eq!(count(row["mission"].as_array().unwrap()), 1, "{row}");
        }
        let rows = peer_rows(&py, "pymavlink_wp.py", &files[1..]);
        assert_eq!(rows[0]["ok"], true, "{}", rows[0]);
        let items = rows[0]["items"].as_array().unwrap();
        assert_eq!(count(items), 1, "{}", rows[0]);
        // Home is pymavlink's item 0, the takeoff 1, the gimbal item 2.
        assert_eq!(items[2][2].as_u64(), Some(command));
    }
}

/// Several homes (`--home` twice, no limit: one closed tour per home) uploaded to two MAVSDK
/// autopilots at once: each vehicle gets its own sortie, verified, and that sortie's takeoff is
/// at its own home as MAVSDK received it.
#[test]
fn two_homes_sorties_to_two_mavsdk_autopilots_each_taking_off_at_its_home() {
    let Some(a) = MavsdkPeer::start("two_homes_to_two_mavsdk_a") else {
        return;
    };
    let Some(b) = MavsdkPeer::start("two_homes_to_two_mavsdk_b") else {
        return;
    };
    let dir = support::tempdir();
    let out = dir.path().join("homes");
    let o = plan(
        &out,
        &["--home", "40.4578,-105.7690", "--home", "40.3035,-105.6285"],
    );
    assert!(o.status.success(), "{}", support::stderr(&o));
    let j = read_json(&out.join("plan.json"));
    let sorties = j["sorties"].as_array().expect("sorties");
    assert_eq!(sorties.len(), 2, "one closed tour per home");
    let o = run_with_deadline(
        Command::new(support::bin()).arg("upload").arg(&out).args([
            "--url",
            &a.url(),
            "--url",
            &b.url(),
        ]),
        Duration::from_secs(120),
    );
    let so = support::stdout(&o);
    assert!(o.status.success(), "{so}\n{}", support::stderr(&o));
    for (k, peer) in [(1usize, &a), (2, &b)] {
        let line = so
            .lines()
            .find(|l| l.starts_with(&format!("sortie {k} -> {}", peer.url())))
            .unwrap_or_else(|| panic!("no line for sortie {k}: {so}"));
        assert!(line.contains(": OK: verified"), "{line}");
        let home = &sorties[k - 1]["home"];
        assert_eq!(
            home["index"].as_u64(),
            Some(k as u64),
            "home {k} flies sortie {k}"
        );
        let got = peer
            .received(Duration::from_secs(10))
            .expect("MAVSDK got it");
        let items = got["items"].as_array().unwrap();
        let m =
            terraplan::mission::io::read_mission(&out.join(format!("sortie-{k:02}/mission.plan")))
                .unwrap();
        assert_eq!(items.len(), m.items.len(), "sortie {k} on its own vehicle");
        // MAV_CMD_NAV_TAKEOFF (22) at the home, in MAVLink's integer 1e-7 degrees.
        let takeoff = items
            .iter()
            .find(|i| i["command"].as_u64() == Some(22))
            .expect("a takeoff item");
        let lat = takeoff["x"].as_f64().unwrap() / 1e7;
        let lon = takeoff["y"].as_f64().unwrap() / 1e7;
        assert!(
            (lat - home["lat"].as_f64().unwrap()).abs() < 1e-6
                && (lon - home["lon"].as_f64().unwrap()).abs() < 1e-6,
            "sortie {k} takes off at ({lat}, {lon}), home {home}"
        );
    }
}

/// Issue #16's bound on the terrain metric (`src/app/sortie_bound.rs`): at a 250-minute battery
/// the Rockies' peaks above the 3,700 m ceiling force detours. The terrain-aware bound is
/// recorded beside the straight-line one, is never below it, never above the planned count,
/// and its Held-Karp tour length on the terrain metric is below the distance the sorties fly.
#[test]
fn terrain_aware_bound_is_valid_on_the_rockies() {
    let dir = support::tempdir();
    let out = dir.path().join("terrain-bound");
    let o = plan(&out, &["--endurance", "250"]);
    assert!(o.status.success(), "{}", support::stderr(&o));
    let j = read_json(&out.join("plan.json"));
    let sorties = j["sorties"].as_array().expect("sorties listed");
    let parts = &j["split"]["lower_bound_parts"];
    let count = parts["count"].as_u64().unwrap() as usize;
    let straight = parts["count_straight"].as_u64().unwrap() as usize;
    let t = &parts["terrain"];
    assert!(t.is_object(), "terrain parts recorded: {parts}");
    assert!(count >= straight, "{parts}");
    assert_eq!(count, j["split"]["lower_bound"].as_u64().unwrap() as usize);
    assert!(
        count <= sorties.len(),
        "bound {count} > {} sorties",
        sorties.len()
    );
    assert!(t["blocks"].as_u64().unwrap() > 1000, "{t}");
    assert!(t["free_blocks"].as_u64().unwrap() < t["blocks"].as_u64().unwrap());
    assert_eq!(t["all_pairs"], true, "40 checkpoints: every pair searched");
    assert!(parts["terrain_metric_s"].as_f64().is_some_and(|s| s > 0.0));
    let flown: f64 = sorties
        .iter()
        .map(|s| s["mission_distance_m"].as_f64().unwrap())
        .sum();
    let hk_t = t["tour_lower_m"].as_f64().unwrap();
    let hk_disk = parts["tour_lower_disk_m"].as_f64().unwrap();
    assert!(hk_t >= hk_disk - 1e-6, "{hk_t} vs straight {hk_disk}");
    assert!(
        hk_t <= flown,
        "terrain tour bound {hk_t} above the flown {flown}"
    );
    // The set-partition bound: on the terrain metric (every pair known), within its caps on
    // 40 checkpoints, proven (a cover of that size exists), at least the terrain clique and
    // never above the planned count.
    let p = &parts["partition"];
    assert_eq!(p["metric"], "terrain", "{p}");
    assert_eq!(p["proven"], true, "{p}");
    assert!(p["capped"].is_null(), "{p}");
    let by_partition = parts["by_partition"].as_u64().unwrap() as usize;
    assert_eq!(by_partition, p["count"].as_u64().unwrap() as usize);
    assert!(
        by_partition <= count && by_partition <= sorties.len(),
        "{p}"
    );
    assert!(by_partition >= t["by_far_points"].as_u64().unwrap() as usize);
    let (sets, maximal) = (
        p["admissible_sets"].as_u64().unwrap(),
        p["maximal_sets"].as_u64().unwrap(),
    );
    assert!(sets > maximal && maximal > 0, "{p}");
    assert!(p["max_set_size"].as_u64().unwrap() >= 2, "{p}");
    // The clique's members pairwise cannot share: they are in different sorties.
    let far: Vec<u64> = t["far_points"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .collect();
    let sortie_of = |c: u64| {
        sorties
            .iter()
            .position(|s| {
                s["checkpoints"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .any(|v| v.as_u64() == Some(c))
            })
            .unwrap()
    };
    let mut homes: Vec<usize> = far.iter().map(|&c| sortie_of(c)).collect();
    homes.sort_unstable();
    homes.dedup();
    assert_eq!(
        homes.len(),
        far.len(),
        "clique members share a sortie: {far:?}"
    );
}

/// Issue #16 at scale: from `SPECULATIVE_BOUND` (200) checkpoints the terrain-aware bound is
/// computed beside the planning (`rayon::join`, src/app/plan.rs). 220 random checkpoints on the
/// bundled tile at a 5-hour battery, planned twice with one seed: the same sorties both times
/// (the concurrent bound does not disturb the planning's sub-seeds), every checkpoint in exactly
/// one sortie, and the recorded bound valid: at least the straight-line one, never above the
/// planned count, its terrain parts present exactly when the count is more than one above the
/// straight-line bound (the rule the sequential path keeps below 200).
#[test]
fn the_bound_beside_the_planning_at_220_checkpoints_is_valid_and_the_plan_repeats() {
    let dir = support::tempdir();
    let d = dir.path();
    let tile = support::bundled_tile().display().to_string();
    let cps = d.join("cps.csv");
    let o = support::run(&[
        "checkpoints",
        "random",
        "--dem",
        &tile,
        "--count",
        "220",
        "--ceiling",
        "3700",
        "--clearance",
        "50",
        "--margin",
        "500",
        "--seed",
        "2",
        "--out",
        &cps.display().to_string(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", support::stderr(&o));
    let run = |name: &str| -> Value {
        let out = d.join(name);
        let mut args = vec![
            "plan",
            "--dem",
            &tile,
            "--checkpoints",
            cps.to_str().unwrap(),
            "--seed",
            "3",
            "--endurance",
            "300",
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(&support::FAST_PLAN);
        let o = support::run(&args);
        assert!(o.status.success(), "{}", support::stderr(&o));
        read_json(&out.join("plan.json"))
    };
    let (a, b) = (run("a"), run("b"));
    let names = |j: &Value| -> Vec<Vec<String>> {
        j["sorties"]
            .as_array()
            .expect("sorties listed")
            .iter()
            .map(|s| {
                s["names"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|n| n.as_str().unwrap().to_string())
                    .collect()
            })
            .collect()
    };
    let (na, nb) = (names(&a), names(&b));
    assert!(na.len() >= 2, "split: {}", a["split"]);
    assert_eq!(na, nb, "the same seed, the same sorties");
    let mut all: Vec<&String> = na.iter().flatten().collect();
    all.sort();
    let len = all.len();
    all.dedup();
    assert_eq!((len, all.len()), (220, 220), "every checkpoint once");
    for j in [&a, &b] {
        let parts = &j["split"]["lower_bound_parts"];
        let count = parts["count"].as_u64().unwrap() as usize;
        let straight = parts["count_straight"].as_u64().unwrap() as usize;
        assert_eq!(count, j["split"]["lower_bound"].as_u64().unwrap() as usize);
        assert!(straight <= count && count <= na.len(), "{parts}");
        assert_eq!(
            parts["terrain"].is_object(),
            na.len() > straight + 1,
            "terrain parts kept exactly when needed: {parts}"
        );
    }
    assert_eq!(
        a["split"]["lower_bound_parts"]["count"],
        b["split"]["lower_bound_parts"]["count"]
    );
}
