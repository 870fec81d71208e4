//! One module per subcommand: each validates its raw flags and runs.

//! The work they share with each other and with the paper suite lives in
//! [`crate::jobs`], so that the suite needs no command.

mod baseline;
mod bench;
mod check;
mod ctl;
mod decorate;
mod dfa;
mod eval;
mod generate;
mod playback;
mod pretrain;
mod serve;
mod solve;
mod train;

use crate::cli::{BenchCommand, Cli, Command, ExperimentCommand};

pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Dfa { formula, format } => dfa::run(&formula, format),
        Command::Solve { cases, slip, horizon, paper_horizons, semantics, json } => {
            let request = solve::SolveRequest::new(&cases, slip, &horizon, paper_horizons, semantics)?;
            solve::run(&request, json)
        }
        Command::Train(args) => train::run(&crate::jobs::train::TrainRequest::new(&args)?),
        Command::Eval {
            run,
            horizon,
            json,
            network_alone,
            case: Some(case),
            slip,
            online_runs,
            online_simulations,
            ..
        } => {
            anyhow::ensure!(!network_alone, "--network-alone: with --case the network is all that is scored");
            let flags = eval::ZeroShotFlags { slip, horizon: &horizon, online_runs, online_simulations, json };
            eval::zero_shot(&run, &case, flags)
        }
        Command::Eval { run, horizon, runs, json, network_alone, case: None, .. } => {
            eval::run(&run, &horizon, runs, json, network_alone)
        }
        Command::Check { cases } => check::run(&cases),
        Command::Generate(args) => generate::run(&args),
        Command::Decorate(args) => decorate::run(&args),
        Command::Pretrain(args) => pretrain::run(&args),
        Command::Baseline(args) => baseline::run(&crate::jobs::peer::BaselineRequest::new(&args)?),
        Command::Playback(args) => playback::run(&args),
        Command::Experiment(ExperimentCommand::Paper(args)) => crate::suite::paper::run(&args),
        Command::Experiment(ExperimentCommand::Scale(args)) => crate::suite::scale::run(&args),
        Command::Experiment(ExperimentCommand::Generalize(args)) => crate::suite::generalize::run(&args),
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
        Command::Bench(BenchCommand::Dqn { case, steps, seeds }) => bench::dqn::run(&case, steps, seeds),
        Command::Bench(BenchCommand::Transport { repeat, json }) => bench::service::transport(repeat, json),
        Command::Bench(BenchCommand::Ingest { episodes, actors, repeat, scrape_hz }) => {
            bench::service::ingest(episodes, actors, repeat, scrape_hz)
        }
        Command::Bench(BenchCommand::Scaling { case, warm_up, seconds, repeat, settings }) => {
            bench::service::scaling(&case, warm_up, seconds, repeat, &settings)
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
