//! Pretraining one network over many worlds and tasks (`learner pretrain`): the worlds
//! are trained one after another in this process, each run starting from the network the
//! previous one left, and the last run's directory is written with a record of them all.
//!
//! One world at a time keeps every piece as `learner train` has it (search, smart starts,
//! replay, the referee's stopping rule); what carries over between worlds is the network
//! alone (Adam's moments and the replay buffer start afresh with each world).

use super::cases::{load_case, load_case_dir};
use crate::cli::{PretrainArgs, preset_name};
use crate::run_dir::{RunConfig, RunParts, Summary, write_json, write_run};
use anyhow::{Context, ensure};
use indicatif::ProgressBar;
use ltlzero::encoding::Encoder;
use ltlzero::generate::{GenerateSpec, generate};
use ltlzero::method::training::{StopReason, train_from};
use ltlzero::transfer::fits;
use ltlzero::world::Case;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use std::time::Instant;

/// One world's turn in pretraining.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct WorldTurn {
    pub round: usize,
    pub case: String,
    pub episodes: usize,
    pub train_seconds: f64,
    pub stop_reason: StopReason,
    /// The extracted policy's exact success over the optimum when the turn ended.
    pub ratio: f64,
}

/// `pretrained.json`: what the network was trained on, in order.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Pretraining {
    pub preset: String,
    pub settings: Vec<(String, String)>,
    pub episodes_per_world: usize,
    pub rounds: usize,
    pub worlds: Vec<String>,
    pub turns: Vec<WorldTurn>,
    /// Wall-clock seconds of the whole pretraining, the referee's work included.
    pub seconds: f64,
}

/// The worlds the flags name: case files, directories' case files, generated worlds.
fn worlds(args: &PretrainArgs) -> anyhow::Result<Vec<Case>> {
    let mut cases = Vec::new();
    for path in &args.cases {
        if path.is_dir() {
            cases.extend(load_case_dir(path)?);
        } else {
            cases.push(load_case(path)?);
        }
    }
    for spec in &args.generate {
        for &seed in &spec.seeds {
            let generated = generate(&GenerateSpec::new(spec.family, spec.size, seed))
                .map_err(|e| anyhow::anyhow!("--generate {}:{}:{seed}: {e}", spec.family.name(), spec.size))?;
            cases.push(generated.case);
        }
    }
    ensure!(!cases.is_empty(), "no worlds to train on: give --case or --generate");
    Ok(cases)
}

/// Pretrains as asked, writes the run directory and returns where it is and the record.
pub fn pretrain(args: &PretrainArgs) -> anyhow::Result<(PathBuf, Summary, Pretraining)> {
    ensure!(args.episodes > 0, "--episodes 0: every world needs at least one episode");
    ensure!(args.rounds > 0, "--rounds 0: at least one pass over the worlds");
    let cases = worlds(args)?;
    let mut settings = vec![
        ("preset".to_string(), preset_name(args.preset).to_string()),
        ("seed".to_string(), args.seed.to_string()),
        ("max_episodes".to_string(), args.episodes.to_string()),
    ];
    settings.extend(args.settings.iter().cloned());
    let configs = cases
        .iter()
        .map(|case| {
            RunConfig::build(case, &settings).map_err(|e| anyhow::anyhow!("{}: invalid settings: {e}", case.name))
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let products =
        cases.iter().zip(&configs).map(|(case, config)| config.product(case)).collect::<Result<Vec<_>, _>>()?;
    // Every world's input must be one the network reads: check them all before training.
    let shape = |i: usize| {
        let training = &configs[i].training;
        Encoder::new(&products[i], training.search.time_aware, training.network.task).shape()
    };
    for i in 1..cases.len() {
        fits(shape(0), shape(i), configs[0].training.network.architecture).map_err(|e| {
            anyhow::anyhow!("{} after {}: one network cannot read both: {e}", cases[i].name, cases[0].name)
        })?;
    }
    let out = args.out.clone().unwrap_or_else(|| {
        PathBuf::from("runs").join(format!("pretrained-{}-s{}", preset_name(args.preset), args.seed))
    });
    std::fs::create_dir_all(&out).with_context(|| format!("{}: cannot create the run directory", out.display()))?;
    let bar = progress(cases.len() * args.rounds);
    let started = Instant::now();
    let mut weights: Option<Vec<u8>> = None;
    let mut turns = Vec::new();
    let mut last = None;
    for round in 0..args.rounds {
        for (i, case) in cases.iter().enumerate() {
            let config = &configs[i];
            bar.set_message(format!("round {}, {}", round + 1, case.name));
            let (model, outcome) = train_from(
                &products[i],
                config.horizon,
                config.semantics,
                &config.training,
                weights.as_deref(),
                &mut |_| {},
            )?;
            weights = Some(model.net.to_bytes()?);
            let ratio = if outcome.optimum > 0.0 { outcome.success_exact / outcome.optimum } else { 0.0 };
            turns.push(WorldTurn {
                round,
                case: case.name.clone(),
                episodes: outcome.episodes,
                train_seconds: outcome.train_seconds,
                stop_reason: outcome.stop_reason,
                ratio,
            });
            bar.inc(1);
            last = Some((i, model, outcome));
        }
    }
    bar.finish_and_clear();
    let (i, model, outcome) = last.expect("at least one world and one round");
    let summary = write_run(&out, &RunParts::trained_here(&cases[i], &configs[i], &products[i], &model, &outcome), 0)?;
    let record = Pretraining {
        preset: preset_name(args.preset).to_string(),
        settings: args.settings.clone(),
        episodes_per_world: args.episodes,
        rounds: args.rounds,
        worlds: cases.iter().map(|c| c.name.clone()).collect(),
        turns,
        seconds: started.elapsed().as_secs_f64(),
    };
    write_json(&out, "pretrained.json", &record)?;
    Ok((out, summary, record))
}

fn progress(turns: usize) -> ProgressBar {
    super::progress::bar(turns as u64, "{spinner} world {pos}/{len} {elapsed_precise} {msg}")
}
