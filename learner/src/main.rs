//! The `learner` binary: the command line over the `ltlzero` library.
//!
//! `cli` holds the raw flags as clap parses them; each module under `commands` validates
//! them into a request and runs it. Errors reach `main` as `anyhow` errors and are printed
//! to stderr; machine-readable output goes to stdout alone.

mod cli;
mod commands;
mod experiment;
mod hub;
mod run_dir;

use clap::Parser;
use std::io::IsTerminal;
use std::process::ExitCode;

fn main() -> ExitCode {
    let args = cli::Cli::parse();
    // Logs go to stderr, coloured only on a terminal; RUST_LOG=debug (or warn) adjusts them.
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .init();
    match commands::run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("error: {error:#}");
            ExitCode::FAILURE
        }
    }
}
