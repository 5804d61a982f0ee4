//! Integration tests: the command line as a whole (help, version, usage errors).

use crate::support;

#[test]
fn help_lists_every_command() {
    let out = support::run(&["--help"]);
    assert!(out.status.success());
    let text = support::stdout(&out);
    for cmd in [
        "dem",
        "checkpoints",
        "plan",
        "check",
        "convert",
        "upload",
        "download",
        "clear",
        "experiment",
    ] {
        assert!(text.contains(cmd), "--help lacks {cmd}:\n{text}");
    }
}

#[test]
fn unknown_command_is_a_usage_error() {
    let out = support::run(&["fly-to-the-moon"]);
    assert_eq!(out.status.code(), Some(2));
}

/// `terraplan experiment ... | head`: stdout closed before the summary is printed ends quietly
/// (exit 0, no "internal error") and the study's files are still written.
#[test]
fn closed_stdout_is_not_an_internal_error() {
    use std::process::{Command, Stdio};
    let dir = support::tempdir();
    let out = dir.path().join("e");
    let mut child = Command::new(support::bin())
        .args([
            "experiment",
            "--env",
            "rural-1",
            "--runs",
            "1",
            "--best",
            "1",
        ])
        .args(["--methods", "ga2", "--generations", "3", "--out"])
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn terraplan");
    // Close the read end at once: the child's first line to stdout then meets EPIPE.
    drop(child.stdout.take());
    let o = child.wait_with_output().expect("wait for terraplan");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "stderr: {err}");
    assert!(!err.contains("internal error"), "stderr: {err}");
    assert!(out.join("summary.json").is_file(), "summary.json missing");
}
