//! The `terraplan` command: parse the arguments, run, map the outcome to an exit code.
//!
//! Two process-wide guards are installed first: a panic is reported as an internal error
//! (exit 70, never a Rust panic message and its 101; a closed stdout, `| head`, ends quietly with
//! exit 0), and SIGINT/SIGTERM remove the temporary
//! files and staging directories of an unfinished write before exiting 130/143
//! ([`terraplan::output`]), so an interrupted `plan` leaves its old outputs as they were.

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    std::panic::set_hook(Box::new(|info| {
        let at = info
            .location()
            .map(|l| format!(" at {}:{}", l.file(), l.line()))
            .unwrap_or_default();
        let what = info
            .payload()
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| info.payload().downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "panic".into());
        terraplan::output::cleanup_all();
        // `print!`/`println!` panic when stdout is closed (`terraplan ... | head`): that is
        // the reader's choice, not an internal error, and ends as the fallible writers do
        // (exit 0, nothing on stderr). Every write to disk is committed or rolled back
        // before the summary lines are printed, and the cleanup above removes temporaries.
        if what.starts_with("failed printing to stdout") && what.contains("Broken pipe") {
            std::process::exit(0);
        }
        eprintln!("terraplan: internal error, please report: {what}{at}");
        std::process::exit(terraplan::error::Exit::Internal as i32);
    }));
    if let Err(e) = terraplan::output::install_signal_cleanup() {
        eprintln!("terraplan: warning: no SIGINT/SIGTERM cleanup: {e}");
    }
    let cli = terraplan::cli::Cli::parse();
    // Test hook (docs/reliability.md): a forced internal error, so the panic hook above is
    // tested directly through the binary.
    if std::env::var_os("TERRAPLAN_TEST_FORCE_PANIC").is_some() {
        panic!("forced by TERRAPLAN_TEST_FORCE_PANIC");
    }
    match terraplan::cli::run(cli) {
        Ok(exit) => exit.into(),
        Err(failure) => {
            if failure.is_broken_pipe() {
                return ExitCode::SUCCESS;
            }
            eprintln!("terraplan: error: {:#}", failure.error);
            failure.exit.into()
        }
    }
}
