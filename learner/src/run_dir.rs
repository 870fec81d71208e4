//! The run directory `learner train` writes and `learner eval` reads.
//!
//! | file | content |
//! |---|---|
//! | `config.json` | [`RunConfig`]: the case's name, overrides, preset and every constant |
//! | `case.toml` | the case file as it was read |
//! | `network.safetensors` | the network's weights |
//! | `policy.json` | [`SavedPolicy`]: the extracted policy, one row per visited node |
//! | `metrics.jsonl` | one `EpisodeRecord` per line |
//! | `summary.json` | [`Summary`] |

use anyhow::Context;
use ltlzero::encoding::Encoder;
use ltlzero::method::config::Preset;
pub use ltlzero::method::config::RunConfig;
use ltlzero::method::policy::{ExtractedPolicy, PolicyEntry, PolicyTable, evaluate_online, evaluate_sampled};
use ltlzero::method::search::SearchTree;
use ltlzero::method::training::TrainingOutcome;
use ltlzero::network::PolicyValueNet;
use ltlzero::product::{Product, Semantics};
use ltlzero::world::Case;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Sampled runs for the paper's protocol.
pub const SAMPLED_RUNS: usize = 1000;

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SavedPolicy {
    /// The horizon the policy was trained for.
    pub train_horizon: usize,
    /// 1, or the training horizon when remaining moves are part of the state.
    pub time_slots: usize,
    pub entries: Vec<PolicyEntry>,
}

/// What a run achieved; printed by `learner train --json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Summary {
    pub case: String,
    pub preset: Preset,
    pub slip: f64,
    pub horizon: usize,
    pub semantics: Semantics,
    pub seed: u64,
    /// Exact success of the extracted policy, mean over valid starts.
    pub success_exact: f64,
    /// Success over 1000 sampled runs from uniformly random valid starts.
    pub success_sampled: f64,
    /// The online mode of Alg. 1 over `--online-runs` sampled runs, when asked for.
    pub success_online: Option<f64>,
    /// The exact optimum, mean over valid starts.
    pub optimum: f64,
    /// success_exact / optimum.
    pub ratio: f64,
    pub episodes: usize,
    pub successful_episodes: usize,
    pub train_seconds: f64,
    pub search_steps: u64,
    pub search_steps_per_second: f64,
    /// Seconds spent generating episodes, training the network, and evaluating the policy.
    pub seconds_episodes: f64,
    pub seconds_training: f64,
    pub seconds_evaluation: f64,
    pub stop_reason: ltlzero::method::training::StopReason,
    pub valid_starts: usize,
    /// Actor processes that played the episodes (0: the single-process trainer).
    #[serde(default)]
    pub actors: usize,
    /// Nodes with search statistics (rows of policy.json).
    pub policy_entries: usize,
}

pub fn write_json(dir: &Path, name: &str, value: &impl Serialize) -> anyhow::Result<()> {
    let path = dir.join(name);
    std::fs::write(&path, serde_json::to_string_pretty(value)? + "\n")
        .with_context(|| format!("{}: cannot write", path.display()))
}

pub fn read_json<T: for<'de> Deserialize<'de>>(dir: &Path, name: &str) -> anyhow::Result<T> {
    let path = dir.join(name);
    let text = std::fs::read_to_string(&path).with_context(|| format!("{}: cannot read", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{}: not a valid {name}", path.display()))
}

/// What a finished training leaves behind, whoever played its episodes.
pub struct RunParts<'a> {
    pub case: &'a Case,
    pub config: &'a RunConfig,
    pub product: &'a Product,
    pub tree: &'a SearchTree,
    pub table: &'a PolicyTable,
    pub net: &'a PolicyValueNet,
    pub encoder: &'a Encoder,
    pub outcome: &'a TrainingOutcome,
    /// Actor processes that played the episodes (0: the single-process trainer).
    pub actors: usize,
}

/// Scores the extracted policy by sampled runs (and, with `online_runs`, the online
/// mode) and writes every run file but metrics.jsonl into `dir`.
pub fn write_run(dir: &Path, parts: &RunParts, online_runs: usize) -> anyhow::Result<Summary> {
    let RunParts { case, config, product, tree, table, net, encoder, outcome, actors } = parts;
    let (horizon, semantics, training) = (config.horizon, config.semantics, &config.training);
    std::fs::create_dir_all(dir).with_context(|| format!("{}: cannot create the run directory", dir.display()))?;
    let mut policy = ExtractedPolicy::new(table, net, encoder, product, horizon);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(training.seed ^ 0x5eed);
    let success_sampled = if outcome.valid_starts.is_empty() {
        0.0
    } else {
        evaluate_sampled(&mut policy, horizon, semantics, &outcome.valid_starts, SAMPLED_RUNS, &mut rng)?
    };
    let success_online = if online_runs > 0 && !outcome.valid_starts.is_empty() {
        Some(evaluate_online(
            product,
            horizon,
            semantics,
            &training.search,
            tree,
            net,
            &outcome.valid_starts,
            online_runs,
            training.seed ^ 0x0411,
        )?)
    } else {
        None
    };
    std::fs::write(dir.join("case.toml"), &case.source)
        .with_context(|| format!("{}: cannot write case.toml", dir.display()))?;
    write_json(dir, "config.json", config)?;
    net.save(&dir.join("network.safetensors"))?;
    write_json(
        dir,
        "policy.json",
        &SavedPolicy { train_horizon: horizon, time_slots: table.time_slots(), entries: table.entries(product) },
    )?;
    let summary = Summary {
        case: case.name.clone(),
        preset: config.preset,
        slip: config.slip,
        horizon,
        semantics,
        seed: training.seed,
        success_exact: outcome.success_exact,
        success_sampled,
        success_online,
        optimum: outcome.optimum,
        ratio: if outcome.optimum > 0.0 { outcome.success_exact / outcome.optimum } else { 0.0 },
        episodes: outcome.episodes,
        successful_episodes: outcome.successful_episodes,
        train_seconds: outcome.train_seconds,
        search_steps: outcome.search_steps,
        search_steps_per_second: outcome.search_steps as f64 / outcome.seconds_episodes.max(1e-9),
        seconds_episodes: outcome.seconds_episodes,
        seconds_training: outcome.seconds_training,
        seconds_evaluation: outcome.seconds_evaluation,
        stop_reason: outcome.stop_reason,
        valid_starts: outcome.valid_starts.len(),
        actors: *actors,
        policy_entries: table.len(),
    };
    write_json(dir, "summary.json", &summary)?;
    Ok(summary)
}
