//! The `actor` binary: the command line of the actor library.

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    actor::settle_thread_count(None);
    let cli = actor::Cli::parse();
    actor::init_logging("info");
    let actor::Command::Run(args) = cli.command;
    match actor::run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("error: {error:#}");
            ExitCode::FAILURE
        }
    }
}
