//! Issue #16: several launch points (`--home` repeated).
//!
//! Real runs of the binary on the bundled RMNP tile (dem/rmnp-dem.tif, a real USGS DEM) with
//! two homes about 20 km apart: every checkpoint in exactly one sortie, each sortie from the
//! home the rule assigns (the nearest by safe distance, or a kept boundary move), its mission file
//! starting and ending there (read by Python's own JSON parser and by our reader), each passing
//! `terraplan check --endurance` with its checkpoints covered; bad homes are clear errors with
//! a non-zero exit and nothing written; the same seed gives the same plan.

use std::path::Path;
use std::process::Command;

use serde_json::Value;

use crate::support;

/// Two homes on low ground about 20 km apart (north-west and south-east of the set's centre).
const HOMES: [(f64, f64); 2] = [(40.4578, -105.7690), (40.3035, -105.6285)];

fn inputs_or_skip(test: &str) -> bool {
    let ok =
        support::root().join("missions/rmnp-40.csv").exists() && support::bundled_tile().exists();
    if !ok {
        eprintln!(
            "SKIPPED {test}: the bundled tile dem/rmnp-dem.tif or missions/rmnp-40.csv is missing"
        );
    }
    ok
}

fn home_args(homes: &[&str]) -> Vec<String> {
    homes
        .iter()
        .flat_map(|h| ["--home".to_string(), h.to_string()])
        .collect()
}

/// The rmnp-40 plan with short GA runs (the multi-home machinery is under test, not the GA)
/// from `homes`, plus `extra`.
fn plan(out: &Path, homes: &[&str], extra: &[&str]) -> std::process::Output {
    let mut args = home_args(homes);
    args.extend(extra.iter().map(|s| s.to_string()));
    let a: Vec<&str> = args.iter().map(String::as_str).collect();
    support::plan_rmnp_fast(out, &a)
}

fn two_homes() -> Vec<String> {
    HOMES.iter().map(|(a, b)| format!("{a},{b}")).collect()
}

fn read_json(p: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(p).expect("read")).expect("JSON")
}

/// The checkpoints of the bundled set: (name, lat, lon).
fn checkpoints() -> Vec<(String, f64, f64)> {
    let text = std::fs::read_to_string(support::root().join("missions/rmnp-40.csv")).unwrap();
    text.lines()
        .skip(1)
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (
                f[2].to_string(),
                f[0].parse().unwrap(),
                f[1].parse().unwrap(),
            )
        })
        .collect()
}

/// Metres between two (lat, lon) points (equirectangular; enough to tell clear cases).
fn metres(a: (f64, f64), b: (f64, f64)) -> f64 {
    let r = 6_371_000.0;
    let x = (b.1 - a.1).to_radians() * (0.5 * (a.0 + b.0)).to_radians().cos();
    let y = (b.0 - a.0).to_radians();
    r * x.hypot(y)
}

/// Seconds of a duration as the summary prints it (`7 h 29 min 10 s`, `12 min 05 s`).
fn seconds(text: &str) -> u64 {
    let t: Vec<&str> = text.split_whitespace().collect();
    assert!(t.len() % 2 == 0 && !t.is_empty(), "duration {text:?}");
    t.chunks(2)
        .map(|p| {
            let n: u64 = p[0].parse().unwrap_or_else(|_| panic!("duration {text:?}"));
            n * match p[1] {
                "h" => 3600,
                "min" => 60,
                "s" => 1,
                u => panic!("unit {u:?} in {text:?}"),
            }
        })
        .sum()
}

/// One home's share as the several-homes summary states it.
#[derive(Debug)]
struct Share {
    index: usize,
    lat: f64,
    lon: f64,
    checkpoints: usize,
    sorties: usize,
    /// The sortie numbers it flies, first and last.
    numbers: Option<(usize, usize)>,
    flight_s: u64,
}

/// The several-homes summary read back: (checkpoints, sorties, total seconds) of its head and
/// each home's share, in the order printed. The wording is the single-home one: "Planned N
/// checkpoints in K sorties from H homes ...: total estimated flight time T; ... Home 1 (lat,
/// lon): C checkpoints in S sorties (a-b), estimated flight time T; home 2 ...".
fn read_summary(summary: &str) -> ((usize, usize, u64), Vec<Share>) {
    let num = |s: &str| -> usize { s.parse().unwrap_or_else(|_| panic!("{s:?} in {summary}")) };
    let head = summary.strip_prefix("Planned ").expect(summary);
    let (n, rest) = head.split_once(" checkpoints in ").expect(summary);
    let (k, rest) = rest.split_once(" sorties from ").expect(summary);
    let (_, rest) = rest
        .split_once(": total estimated flight time ")
        .expect(summary);
    let (total, rest) = rest.split_once("; ").expect(summary);
    let (_, homes) = rest.split_once(". Home ").expect(summary);
    let (homes, _) = homes.split_once(". Wrote ").expect(summary);
    let shares = homes
        .split("; home ")
        .map(|h| {
            let (index, rest) = h.split_once(" (").expect(h);
            let (pos, rest) = rest.split_once("): ").expect(h);
            let (lat, lon) = pos.split_once(", ").expect(h);
            let (c, rest) = rest.split_once(" checkpoint").expect(h);
            let (_, rest) = rest.split_once(" in ").expect(h);
            let (what, time) = rest.split_once(", estimated flight time ").expect(h);
            let (count, numbers) = what.split_once(' ').expect(h);
            let numbers = match numbers {
                "sorties" => None,
                _ => {
                    let r = numbers
                        .split_once('(')
                        .and_then(|(_, r)| r.strip_suffix(')'))
                        .expect(h);
                    let (a, b) = r.split_once('-').unwrap_or((r, r));
                    Some((num(a), num(b)))
                }
            };
            Share {
                index: num(index),
                lat: lat.parse().expect(h),
                lon: lon.parse().expect(h),
                checkpoints: num(c),
                sorties: num(count),
                numbers,
                flight_s: seconds(time),
            }
        })
        .collect();
    ((num(n), num(k), seconds(total)), shares)
}

/// The summary's facts against plan.json: each home's position, checkpoints, sorties (count
/// and numbers) and flight time (its sorties' times as each `sortie K (home H)` line prints
/// them, whole seconds), and that the homes' shares add up to the totals it states.
fn assert_summary_adds_up(summary: &str, j: &Value) {
    let ((n, k, total), shares) = read_summary(summary);
    let sorties = j["sorties"].as_array().unwrap();
    assert_eq!(n, j["checkpoints"].as_array().unwrap().len(), "{summary}");
    assert_eq!(k, sorties.len(), "{summary}");
    let listed = j["homes"].as_array().unwrap();
    assert_eq!(shares.len(), listed.len(), "{summary}");
    for (s, h) in shares.iter().zip(listed) {
        assert_eq!(s.index, h["index"].as_u64().unwrap() as usize, "{s:?}");
        assert_eq!((s.lat, s.lon), (HOMES[s.index - 1].0, HOMES[s.index - 1].1));
        assert_eq!(
            s.checkpoints,
            h["checkpoints"].as_array().unwrap().len(),
            "{s:?}"
        );
        let own: Vec<usize> = h["sorties"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap() as usize)
            .collect();
        assert_eq!(s.sorties, own.len(), "{s:?}");
        assert_eq!(
            s.numbers,
            own.first().map(|&a| (a, *own.last().unwrap())),
            "{s:?}"
        );
        // Its sorties fly from it, carry its checkpoints, and their times make its time.
        let mut cps = 0;
        let mut time = 0;
        for &q in &own {
            let row = &sorties[q - 1];
            assert_eq!(row["home"]["index"], s.index, "sortie {q}");
            cps += row["checkpoints"].as_array().unwrap().len();
            time += row["flight_time_s"].as_f64().unwrap().round() as u64;
        }
        assert_eq!(s.checkpoints, cps, "{s:?}");
        assert_eq!(s.flight_s, time, "{s:?}");
        let json_s = h["flight_time_s"].as_f64().unwrap();
        assert!(
            (json_s - s.flight_s as f64).abs() <= own.len() as f64,
            "{json_s} {s:?}"
        );
    }
    assert_eq!(
        shares.iter().map(|s| s.checkpoints).sum::<usize>(),
        n,
        "{summary}"
    );
    assert_eq!(
        shares.iter().map(|s| s.sorties).sum::<usize>(),
        k,
        "{summary}"
    );
    assert_eq!(
        shares.iter().map(|s| s.flight_s).sum::<u64>(),
        total,
        "{summary}"
    );
}

/// Home, first and last NAV item of a `.plan`, read by Python's `json` module (independent of
/// our reader): `[home_lat, home_lon, first_cmd, first_lat, first_lon, last_cmd, last_lat,
/// last_lon]`.
fn python_ends(py: &Path, plan: &Path) -> Vec<f64> {
    let o = Command::new(py)
        .args([
            "-c",
            "import json,sys\n\
             m=json.load(open(sys.argv[1]))['mission']\n\
             h=m['plannedHomePosition']\n\
             nav=[i for i in m['items'] if i['command'] in (16,21,22)]\n\
             f,l=nav[0],nav[-1]\n\
             print(json.dumps([h[0],h[1],f['command'],f['params'][4],f['params'][5],l['command'],l['params'][4],l['params'][5]]))",
        ])
        .arg(plan)
        .output()
        .expect("run python");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).expect("python's JSON")
}

#[test]
fn two_far_apart_homes_each_sortie_from_its_home_each_passing_check() {
    if !inputs_or_skip("two_far_apart_homes") {
        return;
    }
    let dir = support::tempdir();
    let out = dir.path().join("homes");
    let homes = two_homes();
    let h: Vec<&str> = homes.iter().map(String::as_str).collect();
    // 5 hours: the one tour (about 12 h at 5 m/s) does not fit; both homes fly sorties.
    let o = plan(&out, &h, &["--endurance", "300"]);
    assert!(o.status.success(), "{}", support::stderr(&o));
    let summary = support::stdout(&o);
    assert!(summary.contains("from 2 homes"), "{summary}");
    for (lat, lon) in HOMES {
        assert!(
            summary.contains(&format!("({lat:.6}, {lon:.6})")),
            "{summary}"
        );
    }
    assert!(!out.join("mission.plan").exists(), "no single-tour files");
    assert!(std::fs::read(out.join("map.png"))
        .unwrap()
        .starts_with(b"\x89PNG"));
    let j = read_json(&out.join("plan.json"));
    // The summary's per-home facts (checkpoints, sorties, flight time) add up to its totals.
    assert_summary_adds_up(&summary, &j);
    assert!(summary.contains("; lower bound "), "{summary}");
    let sorties = j["sorties"].as_array().expect("sorties listed");
    assert_eq!(j["sortie_count"].as_u64().unwrap() as usize, sorties.len());
    let cps = checkpoints();
    let home_of: Vec<usize> = j["home_of"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap() as usize)
        .collect();
    assert_eq!(home_of.len(), cps.len());
    // Both homes are used, and the plan lists them in the order given, with their sorties.
    let listed = j["homes"].as_array().unwrap();
    assert_eq!(listed.len(), 2);
    for (k, (lat, lon)) in HOMES.iter().enumerate() {
        assert_eq!(listed[k]["index"], k + 1);
        assert_eq!(listed[k]["lat"].as_f64().unwrap(), *lat);
        assert_eq!(listed[k]["lon"].as_f64().unwrap(), *lon);
        assert!(home_of.contains(&(k + 1)), "home {} flies nothing", k + 1);
        assert!(!listed[k]["sorties"].as_array().unwrap().is_empty());
    }
    assert_eq!(j["split"]["assignment_metric"], "safe");
    // Boundary moves are kept only when they planned into no more sorties (then less time).
    let a = &j["split"]["assignment"];
    if a["kept"] == "moved" {
        let (n, m) = (&a["planned_nearest"], &a["planned_moved"]);
        assert!(m[0].as_u64().unwrap() <= n[0].as_u64().unwrap(), "{a}");
        assert_eq!(m[0].as_u64().unwrap() as usize, sorties.len(), "{a}");
    } else {
        assert_eq!(a["kept"], "nearest", "{a}");
    }
    // The rule, checked independently where the answer is clear: a checkpoint less than 0.4
    // times as far (straight line) from one home as from the other flies from that home (the
    // safe distance is at least the straight one, and these are not behind a ridge).
    let mut clear = 0;
    for (c, (_, lat, lon)) in cps.iter().enumerate() {
        let d: Vec<f64> = HOMES.iter().map(|&hm| metres(hm, (*lat, *lon))).collect();
        for k in 0..2 {
            if d[k] < 0.4 * d[1 - k] {
                clear += 1;
                assert_eq!(
                    home_of[c],
                    k + 1,
                    "{} is clearly nearest home {}",
                    cps[c].0,
                    k + 1
                );
            }
        }
    }
    assert!(clear >= 10, "{clear}");
    // Every checkpoint in exactly one sortie, and that sortie flies from its assigned home.
    let usable = j["endurance"]["usable_s"].as_f64().unwrap();
    let mut seen = vec![0usize; cps.len()];
    let py = support::python_or_skip("homes_python_json");
    for (k, s) in sorties.iter().enumerate() {
        let hi = s["home"]["index"].as_u64().unwrap() as usize;
        let (hlat, hlon) = HOMES[hi - 1];
        assert_eq!(s["home"]["lat"].as_f64().unwrap(), hlat);
        let names: Vec<&str> = s["names"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_str().unwrap())
            .collect();
        for (c, name) in s["checkpoints"].as_array().unwrap().iter().zip(&names) {
            let c = c.as_u64().unwrap() as usize;
            seen[c] += 1;
            assert_eq!(cps[c].0, *name);
            assert_eq!(
                home_of[c],
                hi,
                "sortie {}: {name} is home {}'s",
                k + 1,
                home_of[c]
            );
        }
        let d = out.join(format!("sortie-{:02}", k + 1));
        // The mission starts and ends at its own home: our reader...
        let m = terraplan::mission::io::read_mission(&d.join("mission.plan")).unwrap();
        let home = m.home.expect("a home");
        assert!((home.lat - hlat).abs() < 1e-7 && (home.lon - hlon).abs() < 1e-7);
        // ...and Python's json module.
        if let Some(py) = &py {
            let e = python_ends(py, &d.join("mission.plan"));
            assert!(
                (e[0] - hlat).abs() < 1e-7 && (e[1] - hlon).abs() < 1e-7,
                "{e:?}"
            );
            assert_eq!(e[2], 22.0, "first NAV item is the takeoff: {e:?}");
            assert!(
                (e[3] - hlat).abs() < 1e-7 && (e[4] - hlon).abs() < 1e-7,
                "{e:?}"
            );
            assert_eq!(e[5], 21.0, "last NAV item is the landing: {e:?}");
            assert!(
                (e[6] - hlat).abs() < 1e-7 && (e[7] - hlon).abs() < 1e-7,
                "{e:?}"
            );
        }
        assert!(s["flight_time_s"].as_f64().unwrap() <= usable);
        // `terraplan check` (the real binary): safe, within the endurance, and every one of the
        // sortie's checkpoints covered, using the mission's own home.
        let csv = d.join("own-checkpoints.csv");
        let mut text = String::from("lat,lon,name\n");
        for c in s["checkpoints"].as_array().unwrap() {
            let (n, la, lo) = &cps[c.as_u64().unwrap() as usize];
            text.push_str(&format!("{la},{lo},{n}\n"));
        }
        std::fs::write(&csv, text).unwrap();
        let o = support::run(&[
            "check",
            &d.join("mission.plan").display().to_string(),
            "--dem",
            &support::bundled_tile().display().to_string(),
            "--clearance",
            "50",
            "--endurance",
            "300",
            "--checkpoints",
            &csv.display().to_string(),
            "--radius",
            "250",
        ]);
        assert_eq!(
            o.status.code(),
            Some(0),
            "sortie {}: {}{}",
            k + 1,
            support::stdout(&o),
            support::stderr(&o)
        );
    }
    assert!(seen.iter().all(|&k| k == 1), "{seen:?}");
    // The bound from any of the homes is at most the count (and stated with its formula).
    let lower = j["split"]["lower_bound"].as_u64().unwrap() as usize;
    assert!(lower >= 1 && lower <= sorties.len(), "{}", j["split"]);
    assert!(j["split"]["lower_bound_parts"]["formula"]
        .as_str()
        .unwrap()
        .contains("contracted"));
    // `upload --sortie K` finds each sortie (the reader of a plan directory).
    let v = terraplan::cli::plan::missions_of(&out, Some(sorties.len())).unwrap();
    assert_eq!(v.len(), 1);

    // Same seed, same plan: the same sorties and byte-identical mission files.
    let again = dir.path().join("again");
    let o = plan(&again, &h, &["--endurance", "300"]);
    assert!(o.status.success(), "{}", support::stderr(&o));
    let j2 = read_json(&again.join("plan.json"));
    assert_eq!(j2["home_of"], j["home_of"]);
    assert_eq!(j2["sortie_count"], j["sortie_count"]);
    for (a, b) in sorties.iter().zip(j2["sorties"].as_array().unwrap()) {
        assert_eq!(a["checkpoints"], b["checkpoints"]);
        assert_eq!(a["seed"], b["seed"]);
        assert_eq!(a["home"], b["home"]);
    }
    for k in 1..=sorties.len() {
        for f in ["mission.plan", "mission.waypoints"] {
            let p = format!("sortie-{k:02}/{f}");
            assert_eq!(
                std::fs::read(out.join(&p)).unwrap(),
                std::fs::read(again.join(&p)).unwrap(),
                "{p}"
            );
        }
    }
}

#[test]
fn several_homes_without_limits_fly_one_closed_tour_per_home() {
    if !inputs_or_skip("several_homes_without_limits") {
        return;
    }
    let dir = support::tempdir();
    let out = dir.path().join("tours");
    let homes = two_homes();
    let h: Vec<&str> = homes.iter().map(String::as_str).collect();
    let o = plan(&out, &h, &[]);
    assert!(o.status.success(), "{}", support::stderr(&o));
    let summary = support::stdout(&o);
    assert!(
        summary.contains("no endurance or distance limit: one closed tour per home"),
        "{summary}"
    );
    let j = read_json(&out.join("plan.json"));
    assert_summary_adds_up(&summary, &j);
    assert_eq!(j["sortie_count"], 2, "{}", j["split"]);
    assert!(!out.join("mission.plan").exists());
    for k in 0..2 {
        let s = &j["sorties"][k];
        assert_eq!(s["home"]["index"], k + 1);
        let d = out.join(format!("sortie-{:02}", k + 1));
        let m = terraplan::mission::io::read_mission(&d.join("mission.plan")).unwrap();
        let home = m.home.unwrap();
        assert!((home.lat - HOMES[k].0).abs() < 1e-7 && (home.lon - HOMES[k].1).abs() < 1e-7);
        let o = support::run(&[
            "check",
            &d.join("mission.plan").display().to_string(),
            "--dem",
            &support::bundled_tile().display().to_string(),
            "--clearance",
            "50",
        ]);
        assert_eq!(o.status.code(), Some(0), "{}", support::stdout(&o));
    }
    let total: usize = (0..2)
        .map(|k| j["sorties"][k]["checkpoints"].as_array().unwrap().len())
        .sum();
    assert_eq!(total, 40);
}

/// A bad-home case: name, the homes, other flags, the exit code, a part of the message.
type BadHome<'a> = (&'a str, Vec<String>, &'a [&'a str], i32, &'a str);

#[test]
fn a_bad_home_is_a_clear_error_and_nothing_is_written() {
    if !inputs_or_skip("a_bad_home") {
        return;
    }
    let dir = support::tempdir();
    let good = format!("{},{}", HOMES[0].0, HOMES[0].1);
    let cases: [BadHome; 8] = [
        // North of the tile.
        (
            "outside",
            vec![good.clone(), "41.5,-105.7".into()],
            &["--endurance", "300"],
            3,
            "--home #2 (41.500000,-105.700000) is outside the DEM",
        ),
        // High ground (3983 m) above the ceiling less the clearance (3650 m).
        (
            "unsafe",
            vec![good.clone(), "40.26,-105.62".into()],
            &["--endurance", "300"],
            4,
            "above the ceiling less the clearance",
        ),
        (
            "nan",
            vec![good.clone(), "nan,-105.6".into()],
            &[],
            2,
            "--home \"nan,-105.6\"",
        ),
        (
            "duplicated",
            vec![good.clone(), good.clone()],
            &["--endurance", "300"],
            2,
            "is the same place as --home #1",
        ),
        (
            "forced",
            two_homes(),
            &["--sorties", "3"],
            2,
            "--sorties 3 with 2 --home",
        ),
        // Two homes at the set's corners (cp01, cp02) at 250 min: checkpoint #36 and 12 others
        // fit from neither (their safe out-and-back is longer than the usable 3 h 20 min), and
        // the error names them all with each one's least estimate, not only home 1's #36.
        (
            "unreachable",
            vec![
                "40.1714113,-105.5671584".into(),
                "40.5414978,-105.8592339".into(),
            ],
            &["--endurance", "250"],
            4,
            "13 checkpoints fit from no home (the least out-and-back estimate on safe distances, \
             and its home): #8 ",
        ),
        // One home at cp01 at 380 min: the farthest checkpoint is named with its estimate,
        // and the five others that do not fit alone either.
        (
            "one home, far checkpoints",
            vec!["40.1714113,-105.5671584".into()],
            &["--endurance", "380"],
            4,
            "checkpoint #34 cannot be reached and flown back to home within the limits even \
             alone",
        ),
        (
            "malformed",
            vec![good.clone(), "40.3".into()],
            &[],
            2,
            "expected LAT,LON",
        ),
    ];
    for (name, homes, extra, code, msg) in cases {
        let out = dir.path().join(name);
        let h: Vec<&str> = homes.iter().map(String::as_str).collect();
        let o = plan(&out, &h, extra);
        let err = support::stderr(&o);
        assert_eq!(o.status.code(), Some(code), "{name}: {err}");
        assert!(err.contains(msg), "{name}: {err}");
        assert!(!err.contains("panicked"), "{name}: {err}");
        assert!(!out.exists(), "{name}: nothing written");
    }
}

/// One tour (no limits) from a `--home` behind high ground: on Kauai (SRTM3 N22W160) a home
/// east of Waialeale (1,569 m) and five checkpoints round Waimea Canyon at a 700 m ceiling.
/// Every straight leg from home to the first tour crosses ground above the ceiling or a void,
/// where the plan used to refuse ("the leg from home to the tour start runs outside the DEM or
/// over a void"); the tour is now planned through home, so its way there is planned and checked.
#[test]
fn a_home_behind_high_ground_gets_its_tour_planned_through_it() {
    let Some(tile) = support::shared_or_skip("home_behind_high_ground", "dem/N22W160.hgt") else {
        return;
    };
    let dir = support::tempdir();
    let csv = dir.path().join("canyon.csv");
    std::fs::write(
        &csv,
        "lat,lon,name\n22.0653888,-159.7665046,k0073\n22.0800659,-159.6554023,k0287\n\
         22.0779888,-159.7541125,k0419\n22.0323566,-159.6347488,k0934\n\
         22.1804638,-159.6411421,k0133\n",
    )
    .unwrap();
    let home = (22.07, -159.40);
    let (t, c) = (tile.to_str().unwrap(), csv.to_str().unwrap());
    let out = dir.path().join("out");
    let home_arg = format!("{},{}", home.0, home.1);
    let args = [
        "plan",
        "--dem",
        t,
        "--checkpoints",
        c,
        "--ceiling",
        "700",
        "--clearance",
        "30",
        "--radius",
        "150",
        "--hover-speed",
        "15",
        "--home",
        &home_arg,
        "--seed",
        "1",
        "--out",
        out.to_str().unwrap(),
    ];
    let o = support::run(&args);
    assert!(o.status.success(), "{}", support::stderr(&o));
    assert!(
        support::stderr(&o).contains("the tour was planned through home"),
        "{}",
        support::stderr(&o)
    );
    let j = read_json(&out.join("plan.json"));
    assert_eq!(j["through_home"], true);
    // The order lists the five checkpoints only, each once.
    assert_eq!(support::sorted_order(&j), vec![0, 1, 2, 3, 4]);
    // The mission starts and ends at home, photographs the five checkpoints (not home), and
    // passes the independent check with every checkpoint covered.
    let plan = out.join("mission.plan");
    let m = read_json(&plan);
    let h = &m["mission"]["plannedHomePosition"];
    let at = (h[0].as_f64().unwrap(), h[1].as_f64().unwrap());
    assert!(metres(at, home) < 1.0, "home {at:?}");
    let photos = m["mission"]["items"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|i| i["command"] == 2000 || i["command"] == 203)
        .count();
    assert_eq!(photos, 5, "one photo per checkpoint");
    let check = support::run(&[
        "check",
        plan.to_str().unwrap(),
        "--dem",
        t,
        "--clearance",
        "30",
        "--checkpoints",
        c,
        "--radius",
        "150",
    ]);
    let text = support::stdout(&check);
    assert!(check.status.success(), "{text}{}", support::stderr(&check));
    assert!(
        text.contains("SAFE") && text.contains("checkpoints: 5 of 5 within 150.0 m"),
        "{text}"
    );
}
