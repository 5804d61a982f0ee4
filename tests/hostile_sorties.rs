//! Issue #16, attacked as a hostile or careless user would (docs/hostile-sorties.md): bad
//! homes, forced sortie counts, vehicle URLs and sortie numbers, output directories that are
//! in the way, and mission files that use ArduPilot's 0,0 "here". Real runs of the binary on
//! the bundled RMNP tile and ../shared/dem/S16E166.hgt (which has voids); each test failed
//! before its fix (the commit is named in the doc).

use std::collections::BTreeMap;
use std::path::Path;

use crate::support;

fn plan(out: &Path, extra: &[&str]) -> std::process::Output {
    support::plan_rmnp_fast(out, extra)
}

/// Every file under `dir` (relative path -> bytes).
fn snapshot(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    fn walk(base: &Path, d: &Path, out: &mut BTreeMap<String, Vec<u8>>) {
        for e in std::fs::read_dir(d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(base, &p, out);
            } else {
                let rel = p.strip_prefix(base).unwrap().display().to_string();
                out.insert(rel, std::fs::read(&p).unwrap());
            }
        }
    }
    let mut m = BTreeMap::new();
    walk(dir, dir, &mut m);
    m
}

/// A plan that fails while publishing (a directory where the new set writes a sortie's
/// profile.png) leaves the earlier sortie plan exactly as it was and says so. Before the fix
/// (e536407) the renames stopped half-way: exit 5 with the new plan's sortie-01 beside the old
/// plan's sortie-03 and plan.json, a set no split ever made.
#[test]
fn a_failed_publish_leaves_the_earlier_sortie_plan_whole() {
    let dir = support::tempdir();
    let out = dir.path().join("fleet");
    let o = plan(&out, &["--sorties", "3"]);
    assert!(o.status.success(), "{}", support::stderr(&o));
    std::fs::remove_file(out.join("sortie-02/profile.png")).unwrap();
    std::fs::create_dir_all(out.join("sortie-02/profile.png/mine")).unwrap();
    let before = snapshot(&out);
    assert!(
        before.contains_key("sortie-03/mission.plan"),
        "{:?}",
        before.keys()
    );
    // Another split (2 sorties) into the same directory.
    let o = plan(&out, &["--sorties", "2"]);
    assert_eq!(o.status.code(), Some(5), "{}", support::stderr(&o));
    let err = support::stderr(&o);
    assert!(
        err.contains("sortie-02/profile.png") && err.contains("as it was"),
        "{err}"
    );
    assert!(
        !err.contains("(os error 21): Is a directory"),
        "said twice: {err}"
    );
    assert_eq!(snapshot(&out), before, "the earlier set changed");
    let left: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.'))
        .collect();
    assert!(left.is_empty(), "staging left behind: {left:?}");
}

/// One `--home` over a void (S16E166.hgt) or on a peak above the ceiling less the clearance
/// is refused naming the home, before planning, as several homes are. Before the fix
/// (7290537) the void home was found after the GA, and the peak home with `--endurance` was
/// reported as "checkpoint #34 cannot be reached ... climb and descent 0 min 00 s".
#[test]
fn one_home_on_a_void_or_a_peak_is_refused_naming_the_home() {
    let dir = support::tempdir();
    // The peak: Longs Peak, 4227 m on the DEM, above 3700 - 50.
    let out = dir.path().join("peak");
    let o = plan(&out, &["--home", "40.2549,-105.6160", "--endurance", "300"]);
    assert_eq!(o.status.code(), Some(4), "{}", support::stderr(&o));
    let err = support::stderr(&o);
    assert!(
        err.contains("--home #1 (40.254900,-105.616000)") && err.contains("ceiling"),
        "{err}"
    );
    assert!(!err.contains("checkpoint #"), "{err}");
    assert!(!out.exists(), "nothing written");
    // The void.
    let Some(tile) = support::shared_or_skip("one_home_on_a_void", "dem/S16E166.hgt") else {
        return;
    };
    let tile = tile.display().to_string();
    let void = "-15.358333,166.766667";
    let s = support::run(&["dem", "sample", &tile, "--at", void]);
    assert!(
        support::stdout(&s).contains("none"),
        "not a void: {}",
        support::stdout(&s)
    );
    let cps = dir.path().join("s16.csv").display().to_string();
    let c = support::run(&[
        "checkpoints",
        "random",
        "--dem",
        &tile,
        "--count",
        "5",
        "--ceiling",
        "1500",
        "--clearance",
        "50",
        "--seed",
        "5",
        "--out",
        &cps,
    ]);
    assert!(c.status.success(), "{}", support::stderr(&c));
    let out = dir.path().join("void");
    let (c, o) = (cps.clone(), out.display().to_string());
    let mut a = vec![
        "plan",
        "--dem",
        &tile,
        "--checkpoints",
        &c,
        "--ceiling",
        "1500",
        "--out",
        &o,
        "--home",
        void,
    ];
    a.extend_from_slice(&support::FAST_PLAN);
    let o = support::run(&a);
    assert_eq!(o.status.code(), Some(3), "{}", support::stderr(&o));
    let err = support::stderr(&o);
    assert!(
        err.contains("--home #1") && err.contains("outside the DEM or over a void"),
        "{err}"
    );
    assert!(!out.exists(), "nothing written");
}

/// The same vehicle twice (`upload DIR --url X --url X`, `plan --upload X,X`) is exit 2
/// before anything is read, planned or sent; `--sortie K` that the directory does not hold
/// is exit 2 saying what it holds. Before the fix (4bca756) three sorties went to one vehicle
/// at once, and `--sortie 0`/`99`/`1` (on a single tour) were exit 3 "does not exist".
#[test]
fn vehicle_urls_and_sortie_numbers_are_checked_before_anything_is_sent() {
    let dir = support::tempdir();
    let two = dir.path().join("two");
    let o = plan(&two, &["--sorties", "2"]);
    assert!(o.status.success(), "{}", support::stderr(&o));
    // A port nobody answers on: a refusal must come before any heartbeat wait.
    let silent = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let url = format!("udpout:127.0.0.1:{}", silent.local_addr().unwrap().port());
    let d = two.display().to_string();
    let o = support::run(&["upload", &d, "--url", &url, "--url", &url]);
    assert_eq!(o.status.code(), Some(2), "{}", support::stderr(&o));
    assert!(
        support::stderr(&o).contains("--url #2") && support::stdout(&o).is_empty(),
        "{}",
        support::stderr(&o)
    );
    let fresh = dir.path().join("fresh");
    let o = plan(
        &fresh,
        &["--sorties", "2", "--upload", &format!("{url},{url}")],
    );
    assert_eq!(o.status.code(), Some(2), "{}", support::stderr(&o));
    assert!(!fresh.exists(), "refused before planning");
    // More vehicles than a forced count of sorties: refused before planning too (it planned
    // and wrote the set, then said exit 2).
    let urls3 = format!("{url},udpout:127.0.0.1:9,udpout:127.0.0.1:10");
    let o = plan(&fresh, &["--sorties", "2", "--upload", &urls3]);
    assert_eq!(o.status.code(), Some(2), "{}", support::stderr(&o));
    assert!(
        support::stderr(&o).contains("3 vehicle URLs for at most 2"),
        "{}",
        support::stderr(&o)
    );
    assert!(!fresh.exists(), "refused before planning");
    for (k, want) in [("0", "holds sorties 1 to 2"), ("3", "holds sorties 1 to 2")] {
        let o = support::run(&["upload", &d, "--sortie", k, "--url", &url]);
        assert_eq!(
            o.status.code(),
            Some(2),
            "--sortie {k}: {}",
            support::stderr(&o)
        );
        assert!(
            support::stderr(&o).contains(want),
            "{}",
            support::stderr(&o)
        );
    }
    // A single tour has no sorties.
    let one = dir.path().join("one");
    let o = plan(&one, &[]);
    assert!(o.status.success(), "{}", support::stderr(&o));
    let o = support::run(&[
        "upload",
        &one.display().to_string(),
        "--sortie",
        "1",
        "--url",
        &url,
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", support::stderr(&o));
    assert!(
        support::stderr(&o).contains("one mission (mission.plan), no sorties"),
        "{}",
        support::stderr(&o)
    );
    // A sortie directory without its mission is a damaged output: still exit 3.
    std::fs::remove_file(two.join("sortie-02/mission.plan")).unwrap();
    let o = support::run(&["upload", &d, "--sortie", "2", "--url", &url]);
    assert_eq!(o.status.code(), Some(3), "{}", support::stderr(&o));
}

/// Fewer vehicle URLs than sorties, without `--sortie`, sends nothing (not even a heartbeat)
/// and is exit 2, for `plan --upload` (the plan is written) and `upload DIR` alike; with a
/// forced `--sorties N` it is refused before planning. `--sortie` repeated must match the
/// `--url` count, and a sortie may not be chosen twice. Before the fix `plan --upload URL`
/// sent sortie 1 of 4 (exit 0 on a vehicle), `upload DIR --url A --url B` sent sorties 1 and
/// 2 of 4, and `--sortie` could not be repeated.
#[test]
fn fewer_vehicle_urls_than_sorties_send_nothing() {
    let listen = || {
        let s = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        s.set_nonblocking(true).unwrap();
        let url = format!("udpout:127.0.0.1:{}", s.local_addr().unwrap().port());
        (s, url)
    };
    let ((s1, u1), (s2, u2)) = (listen(), listen());
    let dir = support::tempdir();
    let out = dir.path().join("split");
    let o = plan(
        &out,
        &[
            "--endurance",
            "300",
            "--upload",
            &u1,
            "--heartbeat-timeout",
            "1",
        ],
    );
    let err = support::stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(out.join("plan.json").exists() && out.join("sortie-01/mission.plan").exists());
    let d = out.display().to_string();
    assert!(
        err.contains("nothing was uploaded; the plan is written in")
            && err.contains(&format!("terraplan upload {d} --sortie 1 --url {u1}\n")),
        "{err}"
    );
    let runs: [(&[&str], &str); 5] = [
        (
            &["--url", &u1, "--url", &u2],
            "--url gives 2 vehicle URLs: nothing was uploaded",
        ),
        (
            &["--url", &u1],
            "--url gives 1 vehicle URL: nothing was uploaded",
        ),
        (
            &["--sortie", "1", "--url", &u1, "--url", &u2],
            "1 --sortie for 2 --url",
        ),
        (
            &["--sortie", "2", "--sortie", "1", "--url", &u1],
            "2 --sortie for 1 --url",
        ),
        (
            &["--sortie", "2", "--sortie", "2", "--url", &u1, "--url", &u2],
            "--sortie 2 is given twice",
        ),
    ];
    for (args, want) in runs {
        let mut a = vec!["upload", d.as_str(), "--heartbeat-timeout", "1"];
        a.extend_from_slice(args);
        let o = support::run(&a);
        assert_eq!(
            o.status.code(),
            Some(2),
            "{args:?}: {}",
            support::stderr(&o)
        );
        assert!(
            support::stderr(&o).contains(want) && support::stdout(&o).is_empty(),
            "{args:?}: {}",
            support::stderr(&o)
        );
    }
    // A forced count above the URLs: refused before planning, nothing written.
    let fresh = dir.path().join("fresh");
    let o = plan(
        &fresh,
        &["--sorties", "3", "--upload", &format!("{u1},{u2}")],
    );
    let err = support::stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("--sorties 3 plans 3 sorties and --upload gives 2 vehicle URLs")
            && err.contains("refused before planning"),
        "{err}"
    );
    assert!(!fresh.exists(), "refused before planning");
    let mut buf = [0u8; 512];
    for (s, u) in [(&s1, &u1), (&s2, &u2)] {
        let r = s.recv(&mut buf);
        assert!(
            matches!(&r, Err(e) if e.kind() == std::io::ErrorKind::WouldBlock),
            "something was sent to {u}: {r:?}"
        );
    }
}

/// Every checkpoint number `#N` in `err` (but `--home #N`) is followed by its file name,
/// ` (mast-NN)`; returns how many were seen.
fn every_checkpoint_named(err: &str) -> usize {
    let mut seen = 0;
    for (i, _) in err.match_indices('#') {
        if err[..i].ends_with("--home ") {
            continue;
        }
        let digits: String = err[i + 1..]
            .chars()
            .take_while(char::is_ascii_digit)
            .collect();
        let Ok(n) = digits.parse::<usize>() else {
            continue;
        };
        let want = format!("#{n} (mast-{n:02})");
        assert!(err[i..].starts_with(&want), "{want} at {i}: {err}");
        seen += 1;
    }
    seen
}

/// The split's refusals name checkpoints by the file's name as well as their number
/// (`#26 (mast-26)`): the "even alone" refusal (which says that a `--hover` hold is counted
/// and suggests a shorter one), the several-homes "fits from no home" list, and a sortie that
/// fails its planning. A file without names keeps the bare numbers. Before the fix they said
/// "checkpoint #26", "#8 3 h 58 min ...", "the sortie of checkpoints #12, #13, ...".
#[test]
fn split_refusals_name_checkpoints_by_their_file_names() {
    let dir = support::tempdir();
    let text = std::fs::read_to_string(support::root().join("missions/rmnp-40.csv")).unwrap();
    let masts: String = text.replace(",cp", ",mast-");
    let f = dir.path().join("masts.csv");
    std::fs::write(&f, masts).unwrap();
    let f = f.display().to_string();
    let tile = support::bundled_tile().display().to_string();
    let run = |name: &str, extra: &[&str]| {
        let out = dir.path().join(name);
        let o_s = out.display().to_string();
        let mut a = vec![
            "plan",
            "--dem",
            &tile,
            "--checkpoints",
            &f,
            "--seed",
            "3",
            "--out",
            &o_s,
        ];
        // The tests' short GA, unless `extra` sets it.
        if !extra.contains(&"--generations") {
            a.extend_from_slice(&support::FAST_PLAN);
        }
        a.extend_from_slice(extra);
        let o = support::run(&a);
        let err = support::stderr(&o);
        assert_eq!(o.status.code(), Some(4), "{name}: {err}");
        assert!(!out.exists(), "{name}: nothing written");
        err
    };
    // A one-hour hold at every checkpoint on a one-hour battery: the hold is counted.
    let err = run("hover", &["--hover", "3600", "--endurance", "60"]);
    assert!(
        err.contains("even alone")
            && err.contains("counting the --hover hold of 3600 s at it")
            && err.contains("a shorter --hover"),
        "{err}"
    );
    assert!(every_checkpoint_named(&err) >= 2, "{err}");
    // One home at a corner: the farthest and the five others that do not fit alone either.
    let corner = "40.1714113,-105.5671584";
    let err = run("far", &["--home", corner, "--endurance", "380"]);
    assert!(
        err.contains("5 others cannot either: #2 (mast-02)") && !err.contains("--hover"),
        "{err}"
    );
    assert_eq!(every_checkpoint_named(&err), 6, "{err}");
    // Two homes: the checkpoints that fit from no home, named.
    let err = run(
        "homes",
        &[
            "--home",
            corner,
            "--home",
            "40.5414978,-105.8592339",
            "--endurance",
            "250",
        ],
    );
    assert!(err.contains("13 checkpoints fit from no home"), "{err}");
    assert!(every_checkpoint_named(&err) >= 13, "{err}");
    // A sortie whose planning fails (one generation, no detour repair) names its checkpoints.
    let err = run(
        "planning",
        &[
            "--sorties",
            "3",
            "--generations",
            "1",
            "--no-detour",
            "--local-search",
            "0",
            "--stall",
            "0",
            "--aco-iterations",
            "1",
        ],
    );
    assert!(err.contains("the sortie of checkpoints #"), "{err}");
    assert!(every_checkpoint_named(&err) >= 3, "{err}");
    // The bundled file's names (cp01, ...) say no more than the numbers: not repeated.
    let o = plan(
        &dir.path().join("bare"),
        &["--home", corner, "--endurance", "380"],
    );
    let err = support::stderr(&o);
    assert!(
        err.contains("checkpoint #34 cannot be reached")
            && err.contains("5 others cannot either: #2, #6, #14, #20, #38;"),
        "{err}"
    );
}

/// `--sorties` above the checkpoint count plans one sortie per checkpoint and says so (it was
/// silent), as does a `--reserve` without a limit; a sortie directory an older set left because it holds the user's own file is named
/// with a warning (check and upload of the directory refuse it until it is moved).
#[test]
fn what_a_plan_could_not_do_as_asked_is_said() {
    let dir = support::tempdir();
    let cps = dir.path().join("three.csv");
    let all = std::fs::read_to_string(support::root().join("missions/rmnp-40.csv")).unwrap();
    let head: Vec<&str> = all.lines().take(4).collect();
    std::fs::write(&cps, head.join("\n") + "\n").unwrap();
    let out = dir.path().join("out");
    let tile = support::bundled_tile().display().to_string();
    let run = |extra: &[&str]| {
        let (c, o) = (cps.display().to_string(), out.display().to_string());
        let mut a = vec!["plan", "--dem", &tile, "--checkpoints", &c, "--out", &o];
        a.extend_from_slice(&support::FAST_PLAN);
        a.extend_from_slice(extra);
        support::run(&a)
    };
    let o = run(&["--sorties", "5", "--reserve", "50"]);
    assert!(o.status.success(), "{}", support::stderr(&o));
    assert!(out.join("sortie-03/mission.plan").exists());
    assert!(!out.join("sortie-04").exists());
    assert!(
        support::stderr(&o).contains("--sorties 5: there are only 3 checkpoints"),
        "{}",
        support::stderr(&o)
    );
    // The summary: one sortie of one checkpoint reads "1 checkpoint", and without a limit no
    // "lower bound 1 sorties ... over the usable (no time limit)".
    let so = support::stdout(&o);
    assert!(
        support::stderr(&o).contains("sortie 1: 1 checkpoint, "),
        "{}",
        support::stderr(&o)
    );
    assert!(so.contains("no endurance or distance limit"), "{so}");
    assert!(!so.contains("(no time limit)"), "{so}");
    // A reserve without a limit to keep it from did nothing, silently.
    assert!(
        support::stderr(&o).contains("--reserve 50 has no effect without --endurance"),
        "{}",
        support::stderr(&o)
    );
    std::fs::write(out.join("sortie-03/notes.txt"), "mine").unwrap();
    // A bad build flag names the flag first (it read "invalid input: --hover ...").
    let o = run(&["--hover=-1"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        support::stderr(&o).starts_with("terraplan: error: --hover"),
        "{}",
        support::stderr(&o)
    );
    let o = run(&["--sorties", "2"]);
    assert!(o.status.success(), "{}", support::stderr(&o));
    let err = support::stderr(&o);
    assert!(
        err.contains("sortie-03 was kept") && err.contains("notes.txt"),
        "{err}"
    );
    assert_eq!(
        std::fs::read_to_string(out.join("sortie-03/notes.txt")).unwrap(),
        "mine"
    );
    assert!(!out.join("sortie-03/mission.plan").exists());
}

/// A hand-written ArduPilot mission far from 0,0 whose takeoff and land are at 0,0 ("here",
/// as ArduPilot writes them) and which loiters 60 s: `check --endurance` estimates the 3 km
/// it flies, not a trip to latitude 0, longitude 0 (1888 h before 3376f78).
#[test]
fn check_endurance_reads_zero_zero_as_here() {
    let dir = support::tempdir();
    let f = dir.path().join("hand.waypoints");
    let rows = [
        "0\t1\t0\t16\t0\t0\t0\t0\t40.35\t-105.68\t3000\t1",
        "1\t0\t3\t22\t0\t0\t0\t0\t0\t0\t800\t1",
        "2\t0\t3\t16\t0\t0\t0\t0\t40.36\t-105.68\t800\t1",
        "3\t0\t3\t2000\t0\t0\t1\t1\t0\t0\t0\t1",
        "4\t0\t3\t19\t60\t0\t0\t0\t40.36\t-105.67\t800\t1",
        "5\t0\t3\t21\t0\t0\t0\t0\t0\t0\t0\t1",
    ];
    std::fs::write(&f, format!("QGC WPL 110\n{}\n", rows.join("\n"))).unwrap();
    let o = support::run(&[
        "check",
        &f.display().to_string(),
        "--dem",
        &support::bundled_tile().display().to_string(),
        "--clearance",
        "50",
        "--endurance",
        "30",
        "--json",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", support::stdout(&o));
    let j: serde_json::Value = serde_json::from_str(&support::stdout(&o)).unwrap();
    let t = &j["endurance"]["flight_time"];
    let d = t["distance_m"].as_f64().unwrap();
    // 0.01 deg north then 0.01 deg east: about 1.11 + 0.85 km, landing at the loiter.
    assert!((1_900.0..2_000.0).contains(&d), "{d} m: {t}");
    assert!((t["hover_s"].as_f64().unwrap() - 60.0).abs() < 1e-9, "{t}");
    assert_eq!(t["implied_return"], false, "{t}");
}

/// A plan directory whose last sortie was deleted (or never copied) is damaged: `check DIR`
/// and `upload DIR` refuse it (exit 3) by its plan.json's `sortie_count`, before any link is
/// opened. Before the fix `check DIR` said ALL OK for the rest and `upload DIR` sent a
/// shorter fleet: that sortie's checkpoints were never flown and nothing said so (94a3096).
#[test]
fn a_directory_missing_its_last_sortie_is_damaged() {
    let dir = support::tempdir();
    let out = dir.path().join("fleet");
    let o = plan(&out, &["--sorties", "3"]);
    assert!(o.status.success(), "{}", support::stderr(&o));
    let d = out.display().to_string();
    let tile = support::bundled_tile().display().to_string();
    let check = || support::run(&["check", &d, "--dem", &tile, "--clearance", "50"]);
    assert_eq!(check().status.code(), Some(0));
    std::fs::remove_dir_all(out.join("sortie-03")).unwrap();
    let o = check();
    assert_eq!(o.status.code(), Some(3), "{}", support::stdout(&o));
    assert!(
        support::stderr(&o).contains("plan.json lists 3 sorties but the directory holds 2"),
        "{}",
        support::stderr(&o)
    );
    let silent = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let port = silent.local_addr().unwrap().port();
    let (a, b) = (
        format!("udpout:127.0.0.1:{port}"),
        format!("udpout:127.0.0.1:{}", port.wrapping_add(1).max(1024)),
    );
    let o = support::run(&["upload", &d, "--url", &a, "--url", &b]);
    assert_eq!(o.status.code(), Some(3), "{}", support::stderr(&o));
    assert!(
        support::stdout(&o).is_empty(),
        "nothing sent: {}",
        support::stdout(&o)
    );
}

/// A mission that loops with DO_JUMP: `check` follows the jump once, so its leg back (here
/// from the east side of Longs Peak, descending, back to the west side at 4500 m) is checked
/// and found to cross the peak; `--endurance` counts every repeat. Before the fix `check` said
/// SAFE ("DO_JUMP is not followed") and the estimate counted the loop once, so a loop of 20
/// repeats "fit" a battery it could fly a twentieth of.
#[test]
fn check_follows_do_jump_for_clearance_and_endurance() {
    let dir = support::tempdir();
    let write = |name: &str, repeat: u32, jump_alt: f64| {
        let f = dir.path().join(name);
        let rows = [
            "0\t1\t0\t16\t0\t0\t0\t0\t40.33\t-105.615\t2786\t1".to_string(),
            "1\t0\t0\t22\t0\t0\t0\t0\t0\t0\t4500\t1".to_string(),
            "2\t0\t0\t16\t0\t0\t0\t0\t40.2549\t-105.70\t4500\t1".to_string(),
            "3\t0\t0\t16\t0\t0\t0\t0\t40.33\t-105.615\t4500\t1".to_string(),
            format!("4\t0\t0\t16\t0\t0\t0\t0\t40.2549\t-105.53\t{jump_alt}\t1"),
            format!("5\t0\t0\t177\t2\t{repeat}\t0\t0\t0\t0\t0\t1"),
            "6\t0\t0\t16\t0\t0\t0\t0\t40.33\t-105.615\t4500\t1".to_string(),
            "7\t0\t0\t21\t0\t0\t0\t0\t40.33\t-105.615\t0\t1".to_string(),
        ];
        std::fs::write(&f, format!("QGC WPL 110\n{}\n", rows.join("\n"))).unwrap();
        f
    };
    let tile = support::bundled_tile().display().to_string();
    let check = |f: &Path, extra: &[&str]| {
        let f = f.display().to_string();
        let mut a = vec!["check", &f, "--dem", &tile, "--clearance", "50", "--json"];
        a.extend_from_slice(extra);
        let o = support::run(&a);
        let j: serde_json::Value = serde_json::from_str(&support::stdout(&o))
            .unwrap_or_else(|e| panic!("{e}: {}", support::stderr(&o)));
        (o.status.code(), j)
    };
    // Descending to 3500 m at the east end: the leg back to 4500 m in the west crosses Longs
    // Peak (4227 m) at about 4000 m.
    let low = write("low.waypoints", 1, 3500.0);
    let (code, j) = check(&low, &[]);
    assert_eq!(code, Some(1), "{j}");
    assert_eq!(j["safe"], false, "{j}");
    // The same loop at 4500 m throughout is safe, and its repeats are flown.
    let once = write("once.waypoints", 0, 4500.0);
    let (code, j0) = check(&once, &[]);
    assert_eq!(code, Some(0), "{j0}");
    let twenty = write("twenty.waypoints", 20, 4500.0);
    let (code, j20) = check(&twenty, &[]);
    assert_eq!(code, Some(0), "{j20}");
    let d0 = j0["endurance"]["flight_time"]["distance_m"]
        .as_f64()
        .unwrap();
    let d20 = j20["endurance"]["flight_time"]["distance_m"]
        .as_f64()
        .unwrap();
    // Each repeat flies back west, north-east and south-east again: 20 more loops.
    assert!(d20 > 15.0 * d0, "{d20} vs {d0}");
    // And an endurance the single pass fits is exceeded by the 20 repeats.
    let t0 = j0["endurance"]["flight_time"]["total_s"].as_f64().unwrap();
    let minutes = format!("{}", (t0 / 60.0 * 2.0).ceil());
    let (code, _) = check(&once, &["--endurance", &minutes, "--reserve", "0"]);
    assert_eq!(code, Some(0));
    let (code, j) = check(&twenty, &["--endurance", &minutes, "--reserve", "0"]);
    assert_eq!(code, Some(1), "{}", j["endurance"]);
}

/// A duplicate checkpoint is refused naming where both are in the file, counted as an editor
/// counts lines: comment and empty lines before the header and between the rows, CRLF endings
/// and a quoted name over two lines all count. `checkpoints check`, `plan` and `plan` with
/// several `--home`s (refused before any planning) give the same lines. Before the fix main's
/// binary said only `checkpoints "c" and "c-again" are duplicates (0.000 m apart)`, no line.
#[test]
fn a_duplicate_checkpoint_is_refused_with_both_lines_in_the_file() {
    let dir = support::tempdir();
    let f = dir.path().join("survey.csv");
    let text = [
        "# survey 12, flown 2026-12-01", // 1
        "# columns: lat, lon, name",     // 2
        "",                              // 3
        "lat,lon,name",                  // 4
        "40.1714113,-105.5671584,a",     // 5
        "# the north ridge",             // 6
        "40.3471289,-105.5472902,\"b",   // 7
        "north\"",                       // 8
        "40.35,-105.65,c",               // 9
        "# re-shot after the storm",     // 10
        "",                              // 11
        "40.35,-105.65,c-again",         // 12
        "40.2,-105.6,d",                 // 13
    ]
    .join("\r\n");
    std::fs::write(&f, text).unwrap();
    let (fs, tile) = (f.display().to_string(), support::bundled_tile());
    let t = tile.to_str().unwrap();
    let want = format!(
        "{fs}: checkpoints \"c\" and \"c-again\" (line 9 and line 12) are duplicates (0.000 m apart)"
    );
    let out = dir.path().join("out");
    let o = out.display().to_string();
    let homes = ["--home", "40.4578,-105.7690", "--home", "40.3035,-105.6285"];
    let plan = ["plan", "--dem", t, "--checkpoints", &fs, "--out", &o];
    let runs = [
        (
            "checkpoints check",
            support::run(&["checkpoints", "check", &fs, "--dem", t]),
        ),
        ("plan", support::run(&plan)),
        (
            "plan, 2 homes",
            support::run(&[&plan[..], &homes[..]].concat()),
        ),
    ];
    for (what, r) in runs {
        let err = support::stderr(&r);
        assert_eq!(r.status.code(), Some(3), "{what}: {err}");
        assert!(err.contains(&want), "{what}: want {want:?} in {err}");
    }
    assert!(!out.exists(), "nothing written on refusal");
}
