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
