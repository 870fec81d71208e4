//! One module per subcommand: each validates its raw flags and runs.

pub(crate) mod baseline;
mod bench;
mod check;
mod ctl;
mod dfa;
pub(crate) mod eval;
mod playback;
mod serve;
mod solve;
pub(crate) mod train;

use crate::cli::{BenchCommand, Cli, Command, ExperimentCommand};
use anyhow::Context;
use ltlzero::world::{Case, horizon_in_range};
use std::path::Path;

/// Resolves on Ctrl-C or SIGTERM (what a terminal, a service manager and Kubernetes send
/// to stop a process).
pub(crate) async fn stop_signal() {
    let terminated = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut terminate) => {
                terminate.recv().await;
            }
            Err(_) => std::future::pending().await,
        }
    };
    let interrupted = async {
        if tokio::signal::ctrl_c().await.is_err() {
            std::future::pending::<()>().await
        }
    };
    tokio::select! {
        _ = interrupted => {}
        _ = terminated => {}
    }
}

pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Dfa { formula, format } => dfa::run(&formula, format),
        Command::Solve { cases, slip, horizon, paper_horizons, semantics, json } => {
            let request = solve::SolveRequest::new(&cases, slip, &horizon, paper_horizons, semantics)?;
            solve::run(&request, json)
        }
        Command::Train(args) => train::run(&train::TrainRequest::new(&args)?),
        Command::Eval { run, horizon, runs, json } => eval::run(&run, &horizon, runs, json),
        Command::Check { cases } => check::run(&cases),
        Command::Baseline(args) => baseline::run(&baseline::BaselineRequest::new(&args)?),
        Command::Playback(args) => playback::run(&args),
        Command::Experiment(ExperimentCommand::Paper(args)) => crate::suite::run(&args),
        Command::Bench(BenchCommand::Episodes { case, episodes, parallel, repeat, settings }) => {
            bench::episodes(&case, episodes, parallel, repeat, &settings)
        }
        Command::Bench(BenchCommand::Translate { cases, repeat }) => bench::translate(&cases, repeat),
        Command::Bench(BenchCommand::Chaos {
            minutes,
            seed,
            case,
            remote_actors,
            local_actors,
            settings,
            disk_mib,
            settle_seconds,
            max_resident_mib,
            work_dir,
        }) => crate::chaos::run(&crate::chaos::ChaosOptions {
            minutes,
            seed,
            case,
            remote_actors: remote_actors as usize,
            local_actors: local_actors as usize,
            settings,
            disk_mib,
            settle_seconds,
            max_resident_mib,
            work_dir,
        }),
        Command::Bench(BenchCommand::Search { cases, simulations, repeat }) => {
            bench::search(&cases, simulations, repeat)
        }
        Command::Bench(BenchCommand::Network { case, repeat }) => bench::network(&case, repeat),
        Command::Bench(BenchCommand::Transport { repeat, json }) => bench::transport(repeat, json),
        Command::Bench(BenchCommand::Ingest { episodes, actors, repeat }) => bench::ingest(episodes, actors, repeat),
        Command::Bench(BenchCommand::Scaling { case, warm_up, seconds, repeat, settings }) => {
            bench::scaling(&case, warm_up, seconds, repeat, &settings)
        }
        Command::Serve(args) => serve::run(&args),
        Command::Actor(args) => actor::run(&args),
        Command::Ctl(args) => ctl::run(&args),
        Command::Bench(BenchCommand::Train { cases, slip, horizon, preset, seeds, max_seconds, actors, fresh }) => {
            let trainers: Vec<bench::Trainer> = actors
                .iter()
                .map(|&actors| match actors {
                    0 if !fresh => bench::Trainer::Here,
                    _ => bench::Trainer::OwnProcess { actors },
                })
                .collect();
            bench::train(&cases, slip, horizon, preset, seeds, max_seconds, &trainers)
        }
    }
}

/// A `--horizon` value, if it is one (see [`horizon_in_range`]).
pub(crate) fn horizon_flag(horizon: i64) -> anyhow::Result<usize> {
    horizon_in_range(horizon).map_err(|e| anyhow::anyhow!("--horizon {e}"))
}

/// Loads a case file; its error already names the file, line and column.
pub(crate) fn load_case(path: &Path) -> anyhow::Result<Case> {
    Case::load(path).map_err(anyhow::Error::new)
}

/// The `*.toml` files of a directory, sorted by name.
pub(crate) fn case_paths(dir: &Path) -> anyhow::Result<Vec<std::path::PathBuf>> {
    let mut paths: Vec<_> = std::fs::read_dir(dir)
        .with_context(|| format!("{}: cannot list case files", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    paths.sort();
    anyhow::ensure!(!paths.is_empty(), "{}: no *.toml case files", dir.display());
    Ok(paths)
}

/// Loads every `*.toml` in a directory, sorted by name.
fn load_case_dir(dir: &Path) -> anyhow::Result<Vec<Case>> {
    case_paths(dir)?.iter().map(|p| load_case(p)).collect()
}
