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

/// A result line that cannot be written (stdout is `/dev/full`) is an output error naming
/// stdout with a non-zero exit, not a panic; a closed pipe is still exit 0.
#[test]
fn unwritable_stdout_is_an_output_error_and_a_closed_pipe_is_not() {
    use std::process::{Command, Stdio};
    let root = support::root();
    let args = [
        "checkpoints",
        "check",
        "missions/rmnp-40.csv",
        "--dem",
        "dem/rmnp-dem.tif",
        "--ceiling",
        "3700",
        "--clearance",
        "50",
    ];
    if std::path::Path::new("/dev/full").exists() {
        let full = std::fs::OpenOptions::new()
            .write(true)
            .open("/dev/full")
            .expect("open /dev/full");
        let o = Command::new(support::bin())
            .current_dir(&root)
            .args(args)
            .stdout(full)
            .output()
            .expect("run terraplan");
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(5), "stderr: {err}");
        assert!(err.contains("writing to stdout"), "stderr: {err}");
        assert!(!err.contains("internal error"), "stderr: {err}");
    } else {
        eprintln!("skipped the /dev/full half: no /dev/full on this machine");
    }
    let mut child = Command::new(support::bin())
        .current_dir(&root)
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn terraplan");
    drop(child.stdout.take());
    let o = child.wait_with_output().expect("wait for terraplan");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "stderr: {err}");
    assert!(err.is_empty(), "stderr: {err}");
}
