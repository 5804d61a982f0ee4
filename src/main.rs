//! The `terraplan` command: parse the arguments, run, map the outcome to an exit code.

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = terraplan::cli::Cli::parse();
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
