//! The `learner` binary: the command line over the `ltlzero` library.
//!
//! `cli` holds the raw flags as clap parses them; each module under `commands` validates
//! them into a request and runs it. Errors reach `main` as `anyhow` errors and are printed
//! to stderr; machine-readable output goes to stdout alone.

mod chaos;
mod children;
mod cli;
mod commands;
mod experiment;
mod http;
mod hub;
mod jobs;
mod memory;
mod pictures;
mod run_dir;
mod signals;
mod stats;
mod suite;
mod telemetry;

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    let args = cli::Cli::parse();
    // Beside local actors, which keep every core busy, the learner's own network work runs
    // on one thread: a parallel kernel would wait at its barrier for a descheduled thread.
    actor::settle_thread_count(args.command.runs_beside_local_actors().then_some(1));
    // A suite shows its own progress; its runs' info lines would only scroll it away.
    let quiet = matches!(args.command, cli::Command::Experiment(_));
    actor::init_logging(if quiet { "warn" } else { "info" });
    match commands::run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("error: {error:#}");
            ExitCode::FAILURE
        }
    }
}
