//! Issue #16.4: camera items are where the checkpoints are, in every sortie, checked by an
//! independent reader (pymavlink's `MAVWPLoader` in `bench/verify-sorties.py`): each sortie
//! photographs exactly the checkpoints plan.json assigns it, nothing at home or at the
//! planner's helper points, and every checkpoint is within Rc of a flown path.

use std::process::Command;

use crate::support;

#[test]
fn every_sortie_photographs_exactly_its_own_checkpoints() {
    let Some(py) = support::python_or_skip("every_sortie_photographs_exactly_its_own_checkpoints")
    else {
        return;
    };
    let dir = support::tempdir();
    let out = dir.path().join("s");
    let cps = support::root().join("missions/rmnp-40.csv");
    let o = support::plan_rmnp_fast(&out, &["--endurance", "300"]);
    assert!(o.status.success(), "{}", support::stderr(&o));
    let j: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("plan.json")).unwrap()).unwrap();
    let n = j["sorties"].as_array().map_or(0, Vec::len);
    assert!(n >= 2, "expected a split, got {n} sorties");
    let radius = j["settings"]["radius"].as_f64().expect("settings.radius");
    let v = Command::new(py)
        .arg(support::root().join("bench/verify-sorties.py"))
        .arg(&out)
        .arg(&cps)
        .arg(format!("{radius}"))
        .output()
        .expect("run verify-sorties.py");
    let text = String::from_utf8_lossy(&v.stdout);
    assert!(
        v.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&v.stderr)
    );
    assert!(
        text.contains("40 checkpoints") && text.contains("covered 40"),
        "{text}"
    );
    assert!(text.contains("0 twice, 0 unassigned"), "{text}");
    assert!(!text.contains("MISMATCH"), "{text}");
}
