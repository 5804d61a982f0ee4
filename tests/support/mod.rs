//! Shared test helpers: paths to the binary, the repository, `../shared`, temp dirs and the
//! Python venv with the independent peers (MAVSDK, pymavlink).
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The repository root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The built `terraplan` binary.
pub fn bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_terraplan"))
}

/// The bundled tile.
pub fn bundled_tile() -> PathBuf {
    root().join("dem/rmnp-dem.tif")
}

/// `../shared` next to the repository, when present. Tests that need it call
/// [`shared_or_skip`] and return early with a message otherwise.
pub fn shared_dir() -> Option<PathBuf> {
    if let Ok(p) = std::env::var("TERRAPLAN_SHARED") {
        let p = PathBuf::from(p);
        if p.is_dir() {
            return Some(p);
        }
    }
    let p = root().join("../shared");
    p.is_dir().then_some(p)
}

/// `../shared/<rel>`, or print a skip message and return `None`.
/// With `TERRAPLAN_REQUIRE_SHARED=1` (set by `.ci/run`) a missing directory is a failure instead.
pub fn shared_or_skip(test: &str, rel: &str) -> Option<PathBuf> {
    match shared_dir().map(|d| d.join(rel)).filter(|p| p.exists()) {
        Some(p) => Some(p),
        None => {
            if std::env::var("TERRAPLAN_REQUIRE_SHARED").as_deref() == Ok("1") {
                panic!(
                    "{test}: ../shared/{rel} is required (TERRAPLAN_REQUIRE_SHARED=1) but absent"
                );
            }
            eprintln!("SKIPPED {test}: ../shared/{rel} not found");
            None
        }
    }
}

/// The Python interpreter of the peers' venv: `$TERRAPLAN_PYTHON`, else `<root>/.venv/bin/python`.
/// Returns `None` (after printing a skip line) when absent, unless `TERRAPLAN_REQUIRE_PEERS=1`
/// (set by `.ci/run`), in which case a missing venv fails the test.
pub fn python_or_skip(test: &str) -> Option<PathBuf> {
    let candidate = std::env::var("TERRAPLAN_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|_| root().join(".venv/bin/python"));
    if candidate.exists() {
        return Some(candidate);
    }
    if std::env::var("TERRAPLAN_REQUIRE_PEERS").as_deref() == Ok("1") {
        panic!("{test}: Python peers venv required (TERRAPLAN_REQUIRE_PEERS=1) but {candidate:?} is missing");
    }
    eprintln!("SKIPPED {test}: no Python peers venv at {candidate:?} (run .ci/setup-venv)");
    None
}

/// A fresh temporary directory, removed on drop.
pub fn tempdir() -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix("terraplan-test-")
        .tempdir()
        .expect("create temp dir")
}

/// Run the binary with `args` in `cwd`.
pub fn run_in(cwd: &Path, args: &[&str]) -> Output {
    Command::new(bin())
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("run terraplan")
}

/// Run the binary with `args` in the repository root.
pub fn run(args: &[&str]) -> Output {
    run_in(&root(), args)
}

/// Short GA runs, for tests of the machinery around the GA (sorties, homes, checks), not of
/// its convergence.
pub const FAST_PLAN: [&str; 6] = [
    "--generations",
    "40",
    "--local-search",
    "200",
    "--aco-iterations",
    "30",
];

/// `plan` of the bundled tile and missions/rmnp-40.csv at seed 3 with [`FAST_PLAN`] into
/// `out`, plus `extra` flags.
pub fn plan_rmnp_fast(out: &Path, extra: &[&str]) -> Output {
    plan_rmnp_fast_seed(out, 3, extra)
}

/// [`plan_rmnp_fast`] at another `--seed`.
pub fn plan_rmnp_fast_seed(out: &Path, seed: u64, extra: &[&str]) -> Output {
    let seed = seed.to_string();
    let (tile, cps, out) = (
        bundled_tile().display().to_string(),
        root().join("missions/rmnp-40.csv").display().to_string(),
        out.display().to_string(),
    );
    let mut args = vec![
        "plan",
        "--dem",
        &tile,
        "--checkpoints",
        &cps,
        "--seed",
        &seed,
        "--out",
        &out,
    ];
    args.extend_from_slice(&FAST_PLAN);
    args.extend_from_slice(extra);
    run(&args)
}

/// stdout as text.
pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// stderr as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The `order` array of a `plan.json`, sorted: each checkpoint's index once when the tour is
/// whole.
pub fn sorted_order(plan_json: &serde_json::Value) -> Vec<u64> {
    let mut order: Vec<u64> = plan_json["order"]
        .as_array()
        .expect("plan.json order")
        .iter()
        .map(|v| v.as_u64().expect("an index"))
        .collect();
    order.sort_unstable();
    order
}
