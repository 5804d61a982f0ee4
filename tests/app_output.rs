//! Integration tests: the application layer's promises about the output directory (issue 14.4)
//! and the CLI's reliability (14.5-14.7): a failed or interrupted `plan --out D` leaves D as it
//! was, bad numbers are usage errors naming the flag, and `plan` refuses the checkpoint sets
//! `checkpoints check` refuses.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use crate::support;

/// Every file of a directory with its contents; `plan.json` without its timing field.
fn snapshot(d: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut m = BTreeMap::new();
    let Ok(rd) = std::fs::read_dir(d) else {
        return m;
    };
    for e in rd {
        let e = e.unwrap();
        let name = e.file_name().to_string_lossy().into_owned();
        let mut bytes = std::fs::read(e.path()).unwrap_or_default();
        if name == "plan.json" {
            let mut j: serde_json::Value =
                serde_json::from_slice(&bytes).expect("plan.json parses");
            j.as_object_mut().unwrap().remove("elapsed_s");
            j.as_object_mut().unwrap().remove("step_seconds");
            bytes = serde_json::to_vec(&j).unwrap();
        }
        m.insert(name, bytes);
    }
    m
}

/// Names of temporary or staging entries in `d`.
fn leftovers(d: &Path) -> Vec<String> {
    std::fs::read_dir(d)
        .map(|rd| {
            rd.filter_map(|e| e.ok())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| {
                    n.starts_with(".tmp") || n.starts_with(".staging") || n.contains(".tmp")
                })
                .collect()
        })
        .unwrap_or_default()
}

const SET: [&str; 8] = [
    "convergence.csv",
    "map.png",
    "mission.geojson",
    "mission.kml",
    "mission.plan",
    "mission.waypoints",
    "plan.json",
    "profile.png",
];

fn have_bundled_inputs(test: &str) -> bool {
    let ok =
        support::root().join("missions/rmnp-40.csv").exists() && support::bundled_tile().exists();
    if !ok {
        eprintln!("SKIPPED {test}: the bundled tile or missions/rmnp-40.csv is missing");
    }
    ok
}

fn plan_ok(out: &Path, seed: &str) {
    let o = support::run(&["plan", "--seed", seed, "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", support::stderr(&o));
    let names: Vec<String> = snapshot(out).into_keys().collect();
    assert_eq!(names, SET, "the complete set");
}

// See issue 14.4: a failed plan used to leave plan.json of the failed run next to the old
// mission.plan.
#[test]
fn a_failed_plan_leaves_the_output_directory_as_it_was() {
    if !have_bundled_inputs("a_failed_plan_leaves_the_output_directory_as_it_was") {
        return;
    }
    let dir = support::tempdir();
    let out = dir.path().join("D");
    plan_ok(&out, "1");
    std::fs::write(out.join("notes.txt"), "the user's own file").unwrap();
    let before = snapshot(&out);
    let missing = dir.path().join("missing.csv");
    let dup = dir.path().join("dup.csv");
    std::fs::write(
        &dup,
        "lat,lon,name\n40.1714113,-105.5671584,a\n40.3471289,-105.5472902,b\n40.35,-105.65,c\n40.3500007,-105.6500007,c2\n",
    )
    .unwrap();
    let o = out.to_str().unwrap();
    let cases: Vec<(Vec<&str>, i32)> = vec![
        // Bad flags (exit 2), before or after planning.
        (
            vec!["plan", "--out", o, "--seed", "9", "--spline-waypoints"],
            2,
        ),
        (
            vec!["plan", "--out", o, "--seed", "9", "--ceiling", "NaN"],
            2,
        ),
        (vec!["plan", "--out", o, "--population", "1000000"], 2),
        // Bad input (exit 3).
        (
            vec![
                "plan",
                "--out",
                o,
                "--checkpoints",
                missing.to_str().unwrap(),
            ],
            3,
        ),
        (
            vec!["plan", "--out", o, "--checkpoints", dup.to_str().unwrap()],
            3,
        ),
        // Infeasible (exit 4): the checkpoints' ground is above ceiling - clearance.
        (vec!["plan", "--out", o, "--ceiling", "2000"], 4),
    ];
    for (args, code) in cases {
        let r = support::run(&args);
        let err = support::stderr(&r);
        assert_eq!(r.status.code(), Some(code), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        assert!(
            before == snapshot(&out),
            "{args:?} changed {}",
            out.display()
        );
        assert!(
            leftovers(&out).is_empty(),
            "{args:?}: {:?}",
            leftovers(&out)
        );
        assert!(
            leftovers(dir.path()).is_empty(),
            "{args:?}: {:?}",
            leftovers(dir.path())
        );
    }
    // A failure into a directory that does not exist creates nothing.
    let fresh = dir.path().join("fresh");
    let r = support::run(&[
        "plan",
        "--out",
        fresh.to_str().unwrap(),
        "--spline-waypoints",
    ]);
    assert_eq!(r.status.code(), Some(2), "{}", support::stderr(&r));
    assert!(!fresh.exists());
    assert!(
        leftovers(dir.path()).is_empty(),
        "{:?}",
        leftovers(dir.path())
    );
}

fn sigint(pid: u32) {
    let st = Command::new("kill")
        .args(["-INT", &pid.to_string()])
        .status()
        .expect("run kill");
    assert!(st.success());
}

// See issue 14.4: SIGINT 1.0-1.3 s into a plan left mixed sets and .tmp-*/.staging-* files.
#[test]
fn sigint_during_plan_leaves_the_old_set_or_the_new_one_and_no_temporaries() {
    if !have_bundled_inputs("sigint_during_plan_leaves_the_old_set_or_the_new_one") {
        return;
    }
    let dir = support::tempdir();
    let old_ref = dir.path().join("old");
    let new_ref = dir.path().join("new");
    plan_ok(&old_ref, "1");
    let t0 = Instant::now();
    plan_ok(&new_ref, "2");
    let took = t0.elapsed().as_secs_f64();
    let (old, new) = (snapshot(&old_ref), snapshot(&new_ref));
    assert!(old != new, "test premise: two seeds, two sets");
    let (mut kept_old, mut got_new) = (0, 0);
    // Delays spread over the run, densest near its end where the files are written.
    for (k, f) in [0.05, 0.3, 0.6, 0.8, 0.9, 0.95, 1.0, 1.05, 1.15]
        .into_iter()
        .enumerate()
    {
        let parent = dir.path().join(format!("run{k}"));
        std::fs::create_dir(&parent).unwrap();
        let out = parent.join("D");
        // Half the runs replace an existing set, half write a new directory.
        if k % 2 == 0 {
            let o = support::run(&["plan", "--seed", "1", "--out", out.to_str().unwrap()]);
            assert_eq!(o.status.code(), Some(0));
        }
        let mut child = Command::new(support::bin())
            .args(["plan", "--seed", "2", "--out", out.to_str().unwrap()])
            .current_dir(support::root())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_secs_f64(took * f));
        sigint(child.id());
        let deadline = Instant::now() + Duration::from_secs(60);
        let status = loop {
            if let Some(s) = child.try_wait().unwrap() {
                break s;
            }
            assert!(Instant::now() < deadline, "plan did not stop after SIGINT");
            std::thread::sleep(Duration::from_millis(20));
        };
        // 130 from the handler; killed by the signal itself only if it came before main ran.
        use std::os::unix::process::ExitStatusExt;
        assert!(
            matches!(status.code(), Some(0) | Some(130)) || status.signal() == Some(2),
            "delay {f}: exit {status:?}"
        );
        let now = snapshot(&out);
        let had_old = k % 2 == 0;
        if now == new {
            got_new += 1;
        } else if had_old && now == old {
            kept_old += 1;
        } else if !had_old && now.is_empty() {
            assert!(!out.exists(), "delay {f}: an empty D was created");
            kept_old += 1;
        } else {
            panic!(
                "delay {f}: a mixed set in {}: {:?}",
                out.display(),
                now.keys().collect::<Vec<_>>()
            );
        }
        assert!(
            leftovers(&out).is_empty(),
            "delay {f}: {:?}",
            leftovers(&out)
        );
        assert!(
            leftovers(&parent).is_empty(),
            "delay {f}: {:?}",
            leftovers(&parent)
        );
    }
    eprintln!(
        "SIGINT at 9 delays over {took:.2} s: {kept_old} kept the old state, {got_new} the new set"
    );
}

// See issue 14.5 and 14.6: NaN flags are usage errors; limits are checked before allocating.
#[test]
fn bad_numbers_are_usage_errors_naming_the_flag() {
    let dir = support::tempdir();
    let out = dir.path().join("o");
    let o = out.to_str().unwrap();
    for (args, flag) in [
        (vec!["plan", "--out", o, "--ceiling", "nan"], "--ceiling"),
        (vec!["plan", "--out", o, "--ceiling", "1e308"], "--ceiling"),
        (vec!["plan", "--out", o, "--clearance=-1"], "--clearance"),
        (vec!["plan", "--out", o, "--radius", "1e7"], "--radius"),
        (
            vec!["plan", "--out", o, "--samples", "1000000000"],
            "--samples",
        ),
        (
            vec!["plan", "--out", o, "--population", "1000000"],
            "--population",
        ),
        (
            vec!["plan", "--out", o, "--weights", "1,nan,1,1,1"],
            "--weights",
        ),
        (
            vec!["plan", "--out", o, "--length-unit", "0"],
            "--length-unit",
        ),
        (
            vec!["plan", "--out", o, "--cruise-speed", "inf"],
            "--cruise-speed",
        ),
        (
            vec!["plan", "--out", o, "--terrain-follow", "nan"],
            "--terrain-follow",
        ),
        (
            vec![
                "plan",
                "--out",
                o,
                "--upload",
                "udpin:127.0.0.1:0",
                "--heartbeat-timeout",
                "1e20",
            ],
            "--heartbeat-timeout",
        ),
        (
            vec![
                "check",
                "missions/none.plan",
                "--dem",
                "dem",
                "--clearance",
                "nan",
            ],
            "--clearance",
        ),
        (
            vec![
                "checkpoints",
                "check",
                "x.csv",
                "--dem",
                "dem",
                "--ceiling",
                "inf",
            ],
            "--ceiling",
        ),
        (
            vec![
                "experiment",
                "--env",
                "rural-1",
                "--out",
                o,
                "--runs",
                "100000000",
            ],
            "--runs",
        ),
    ] {
        let t0 = Instant::now();
        let r = support::run(&args);
        let err = support::stderr(&r);
        assert_eq!(r.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(flag), "{args:?} should name {flag}: {err}");
        assert!(!err.contains("panicked"), "{err}");
        // Refused before any work (generous bound: a refusal reads no file).
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "{args:?} took {:?}",
            t0.elapsed()
        );
    }
    assert!(!out.exists(), "nothing written on refusal");
}

// See issue 14.7: plan accepted duplicate checkpoints (and points 0.085 m apart) that
// `checkpoints check` refused.
#[test]
fn plan_and_checkpoints_check_refuse_the_same_checkpoint_sets() {
    if !have_bundled_inputs("plan_and_checkpoints_check_refuse_the_same_checkpoint_sets") {
        return;
    }
    let dir = support::tempdir();
    let tile = support::bundled_tile();
    let t = tile.to_str().unwrap();
    let base =
        "lat,lon,name\n40.1714113,-105.5671584,a\n40.3471289,-105.5472902,b\n40.35,-105.65,c\n";
    for (name, extra) in [
        ("dup", "40.35,-105.65,c-again\n"),
        // 0.085 m north of c.
        ("near", "40.3500007646,-105.65,c-near\n"),
    ] {
        let f = dir.path().join(format!("{name}.csv"));
        std::fs::write(&f, format!("{base}{extra}")).unwrap();
        let fs = f.to_str().unwrap();
        let chk = support::run(&["checkpoints", "check", fs, "--dem", t]);
        let out = dir.path().join(name);
        let plan = support::run(&[
            "plan",
            "--dem",
            t,
            "--checkpoints",
            fs,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(
            chk.status.code(),
            Some(3),
            "{name}: {}",
            support::stderr(&chk)
        );
        assert_eq!(
            plan.status.code(),
            Some(3),
            "{name}: {}",
            support::stderr(&plan)
        );
        for o in [&chk, &plan] {
            assert!(
                support::stderr(o).contains("duplicates"),
                "{name}: {}",
                support::stderr(o)
            );
        }
        assert!(!out.exists());
    }
}

// Issue 12.1: the application layer is callable without clap (as a GUI or server would), and
// writes the same complete set as the command line.
#[test]
fn plan_mission_runs_without_the_cli_and_publishes_the_whole_set() {
    use terraplan::app::plan::{plan_mission, PlanConfig, PLAN_FILES};
    if !have_bundled_inputs("plan_mission_runs_without_the_cli") {
        return;
    }
    let dir = support::tempdir();
    let out = dir.path().join("lib");
    let cfg = PlanConfig {
        dem: vec![support::bundled_tile()],
        checkpoints: support::root().join("missions/rmnp-40.csv"),
        method: "ga5".parse().unwrap(),
        seed: 4,
        out: out.clone(),
        settings: terraplan::plan::Settings::table2()
            .with_ceiling(3700.0)
            .with_clearance(50.0)
            .with_radius(250.0)
            .with_generations(60),
        length_unit_from_dem: true,
        build: terraplan::mission::build::BuildOptions::default(),
        sorties: Default::default(),
        homes: Vec::new(),
    };
    let outcome = plan_mission(&cfg).expect("plans");
    let mut names: Vec<String> = snapshot(&out).into_keys().collect();
    names.sort();
    let mut want: Vec<String> = PLAN_FILES.iter().map(|s| s.to_string()).collect();
    want.sort();
    match &outcome.refused {
        None => {
            assert_eq!(names, want);
            let m = outcome.mission.as_ref().expect("a mission");
            let back = terraplan::mission::io::read_mission(&out.join("mission.plan")).unwrap();
            assert_eq!(back.items.len(), m.items.len());
        }
        // A refusal into a fresh directory publishes the plan files and the map only.
        Some(e) => {
            assert_eq!(e.exit, terraplan::error::Exit::Infeasible, "{:#}", e.error);
            assert_eq!(names, ["convergence.csv", "map.png", "plan.json"]);
        }
    }
    assert!(outcome.summary.contains("seed 4"), "{}", outcome.summary);
    assert!(leftovers(dir.path()).is_empty());
    // A bad config is refused by the app layer itself (exit 2), before reading anything.
    let bad = PlanConfig {
        settings: cfg.settings.clone().with_population(1),
        out: dir.path().join("bad"),
        ..cfg
    };
    let e = plan_mission(&bad).unwrap_err();
    assert_eq!(e.exit, terraplan::error::Exit::Usage);
    assert!(!dir.path().join("bad").exists());
}

// Issue 12.1: the layering rule. Nothing in src/app knows clap or the CLI, and nothing below
// the CLI reaches up into it.
#[test]
fn the_app_layer_and_the_library_below_it_know_no_clap() {
    fn sources(d: &Path, out: &mut Vec<std::path::PathBuf>) {
        for e in std::fs::read_dir(d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                sources(&p, out);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }
    let src = support::root().join("src");
    let mut files = Vec::new();
    sources(&src, &mut files);
    let mut offenders = Vec::new();
    for f in files {
        let rel = f
            .strip_prefix(&src)
            .unwrap()
            .to_string_lossy()
            .replace('\\', "/");
        if rel.starts_with("cli/") || rel == "main.rs" || rel == "lib.rs" {
            continue;
        }
        let text = std::fs::read_to_string(&f).unwrap();
        for (n, line) in text.lines().enumerate() {
            let code = line.split("//").next().unwrap_or("");
            if code.contains("clap::") || code.contains("crate::cli") || code.contains("use clap") {
                offenders.push(format!("src/{rel}:{}: {}", n + 1, line.trim()));
            }
        }
    }
    assert!(
        offenders.is_empty(),
        "below the CLI:\n{}",
        offenders.join("\n")
    );
}

// Issue 14.5: a panic is an internal error (exit 70 with a request to report it), never a Rust
// panic message and exit 101. `download --heartbeat-timeout 1e20` panicked converting to a
// Duration at 0650afe; once the link flags are range-checked it is a usage error (2) instead.
#[test]
fn a_panic_is_reported_as_an_internal_error_never_as_a_rust_panic() {
    let dir = support::tempdir();
    let out = dir.path().join("x.plan");
    let r = support::run(&[
        "download",
        "--url",
        "udpin:127.0.0.1:0",
        "--out",
        out.to_str().unwrap(),
        "--heartbeat-timeout",
        "1e20",
    ]);
    let err = support::stderr(&r);
    assert!(!err.contains("panicked at"), "{err}");
    match r.status.code() {
        Some(70) => assert!(err.contains("internal error, please report"), "{err}"),
        Some(2) => assert!(err.contains("--heartbeat-timeout"), "{err}"),
        other => panic!("exit {other:?}: {err}"),
    }
    assert!(!out.exists());
}

/// The RGB pixels of a PNG (8-bit RGB or RGBA), with its width and height.
fn rgb_pixels(p: &Path) -> (u32, u32, Vec<[u8; 3]>) {
    let dec = png::Decoder::new(std::fs::File::open(p).unwrap());
    let mut r = dec.read_info().unwrap();
    let mut buf = vec![0; r.output_buffer_size()];
    let info = r.next_frame(&mut buf).unwrap();
    assert_eq!(info.bit_depth, png::BitDepth::Eight, "{p:?}");
    let step = match info.color_type {
        png::ColorType::Rgb => 3,
        png::ColorType::Rgba => 4,
        c => panic!("{p:?}: colour type {c:?}"),
    };
    let px = buf[..info.buffer_size()]
        .chunks(step)
        .map(|c| [c[0], c[1], c[2]])
        .collect();
    (info.width, info.height, px)
}

/// On the bundled tile the view is the whole DEM and every corner has some of the mission, so
/// the legend goes in a column right of the map, not over a strip east of the DEM drawn as "no
/// elevation data" (the tile has no voids: not one pixel may have that colour), and the
/// column holds the legend's box (its black border) beside the map.
#[test]
fn the_bundled_map_has_its_legend_beside_it_and_no_no_data_strip() {
    if !have_bundled_inputs("the_bundled_map_has_its_legend_beside_it_and_no_no_data_strip") {
        return;
    }
    let dir = support::tempdir();
    let out = dir.path().join("out");
    let o = support::plan_rmnp_fast(&out, &[]);
    assert_eq!(o.status.code(), Some(0), "{}", support::stderr(&o));
    let (w, h, px) = rgb_pixels(&out.join("map.png"));
    let c = terraplan::render::map::NO_DATA;
    let no_data_rgb = [c.0, c.1, c.2];
    let no_data = px.iter().filter(|&&p| p == no_data_rgb).count();
    assert_eq!(
        no_data, 0,
        "{no_data} no-data pixels on a tile without voids"
    );
    // The plot is 900 px wide plus its axes (1040 px); the column adds the legend's width.
    assert!(w > 1200, "{w}x{h}: no legend column");
    let border = (1040..w as usize)
        .filter(|&x| (0..h as usize).any(|y| px[y * w as usize + x] == [0, 0, 0]))
        .count();
    assert!(
        border > 200,
        "{border} columns with the legend's border right of the map"
    );
}

/// Ground with a void: a plain at 100 m over a 10 km square with no data within 1.5 km of the
/// centre.
struct Holey;

impl terraplan::terrain::Terrain for Holey {
    fn bounds(&self) -> terraplan::terrain::Rect {
        terraplan::terrain::Rect {
            x_min: -5000.0,
            x_max: 5000.0,
            y_min: -5000.0,
            y_max: 5000.0,
        }
    }
    fn height(&self, x: f64, y: f64) -> Option<f64> {
        let inside = x.abs() <= 5000.0 && y.abs() <= 5000.0;
        (inside && x.hypot(y) > 1500.0).then_some(100.0 + 0.01 * x)
    }
    fn cell_size(&self) -> f64 {
        30.0
    }
    fn height_range(&self) -> (f64, f64) {
        (50.0, 150.0)
    }
}

/// A map whose legend goes in the column beside it (checkpoints in every corner of the whole
/// DEM's view) and that has void pixels: the column is wide enough for the no-data entry, the
/// longest label (it was cut off at the image's right edge, seen on Kauai's land): the
/// legend's box closes inside the image (a black vertical border right of the map, then white
/// to the edge) and no text reaches the last columns.
#[test]
fn the_legend_column_holds_its_longest_label() {
    use terraplan::render::map;
    let dir = support::tempdir();
    let p = dir.path().join("map.png");
    let cps = [
        [-4500.0, -4500.0],
        [4500.0, -4500.0],
        [4500.0, 4500.0],
        [-4500.0, 4500.0],
    ];
    let legs = [cps[0], cps[1], cps[2], cps[3], cps[0]];
    map::map_png(
        &p,
        &map::MapInput {
            terrain: &Holey,
            ceiling: 400.0,
            clearance: 50.0,
            radius: 200.0,
            checkpoints: &cps,
            spline: &[],
            legs: &legs,
            home: Some(cps[0]),
            violations: &[],
            title: "legend column".into(),
        },
    )
    .unwrap();
    let (w, h, px) = rgb_pixels(&p);
    let (w, h) = (w as usize, h as usize);
    let c = map::NO_DATA;
    assert!(
        px.contains(&[c.0, c.1, c.2]),
        "no void pixels: the no-data entry is not in the legend"
    );
    assert!(w > 1200, "{w}x{h}: no legend column");
    let dark = |x: usize| (0..h).filter(|&y| px[y * w + x] == [0, 0, 0]).count();
    // The box's right border: the rightmost column with a long black run.
    let right = (1040..w)
        .rev()
        .find(|&x| dark(x) > 60)
        .expect("the legend's box border");
    assert!(right + 3 < w, "the box closes at the edge ({right} of {w})");
    for x in right + 1..w {
        let ink = (0..h).filter(|&y| px[y * w + x] != [255, 255, 255]).count();
        assert_eq!(
            ink, 0,
            "column {x} of {w}: {ink} non-white pixels right of the box"
        );
    }
}
