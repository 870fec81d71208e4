//! The run directories `learner train` and `learner baseline` write; `learner eval`,
//! `learner playback` and the Python package read them back through
//! [`ltlzero::saved_run::LoadedRun`], which defines the format.
//!
//! Beside the files that module lists, a run holds:
//!
//! | file | content |
//! |---|---|
//! | `metrics.jsonl` | one `EpisodeRecord` per line (ours) |
//! | `summary.json` | [`Summary`] (ours) or [`BaselineSummary`] |

use anyhow::Context;
use ltlzero::baseline::{BaselineConfig, BaselineOutcome, BaselineStop, Budget, Check, Method};
use ltlzero::encoding::Encoder;
use ltlzero::method::config::Preset;
pub use ltlzero::method::config::RunConfig;
use ltlzero::method::policy::{ExtractedPolicy, PolicyTable, TablePolicy, evaluate_online, evaluate_sampled};
use ltlzero::method::search::SearchTree;
use ltlzero::method::training::{Scoring, TrainingOutcome};
use ltlzero::network::PolicyValueNet;
use ltlzero::product::{Product, Semantics};
use ltlzero::world::Case;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};
use std::path::Path;

pub use ltlzero::saved_run::{LoadedRun, SavedMethod, SavedPolicy};

/// Sampled runs for the paper's protocol.
pub const SAMPLED_RUNS: usize = 1000;

/// A run's success as its report prints it, found by `scoring`: exact, with the sampled
/// figure beside it, the optimum and their ratio; a sampled score (worlds whose exact
/// evaluation does not fit) with its interval, and the separate sample not.
pub fn success_line_scored(success: f64, scoring: Scoring, sampled: f64, optimum: f64, ratio: f64) -> String {
    if let Scoring::Sampled { .. } = scoring {
        return format!(
            "success: {:.1}% {} (the exact evaluation does not fit); optimum {:.2}% (exact); ratio {ratio:.3}",
            100.0 * success,
            scoring.describe(),
            100.0 * optimum
        );
    }
    let exact = success;
    format!(
        "success: {:.2}% exact, {:.1}% over {SAMPLED_RUNS} sampled runs; optimum {:.2}%; ratio {ratio:.3}",
        100.0 * exact,
        100.0 * sampled,
        100.0 * optimum
    )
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
    /// Exact success of the extracted policy, mean over valid starts (sampled where it
    /// cannot be: see `scoring`).
    pub success_exact: f64,
    /// How `success_exact` was found: `{"by": "exact"}`, or `{"by": "sampled", "runs",
    /// "low", "high"}` with the 95% Wilson interval.
    #[serde(default)]
    pub scoring: Scoring,
    /// Success over 1000 sampled runs from uniformly random valid starts (with a sampled
    /// `scoring`, its figure again).
    pub success_sampled: f64,
    /// The online mode of Alg. 1 over `--online-runs` sampled runs, when asked for.
    pub success_online: Option<f64>,
    /// The exact optimum, mean over valid starts.
    pub optimum: f64,
    /// success_exact / optimum.
    pub ratio: f64,
    pub episodes: usize,
    pub successful_episodes: usize,
    /// From the learning's setup (network, optimum) to the end, the final evaluation
    /// included and writing the run files not, with or without actors: the time to solve.
    pub train_seconds: f64,
    pub search_steps: u64,
    pub search_steps_per_second: f64,
    /// Seconds spent generating episodes, training the network, and evaluating the policy.
    /// With actors, `seconds_episodes` is the whole run (the actors play throughout, so
    /// `search_steps_per_second` is theirs together) and the other two are the learner loop's.
    pub seconds_episodes: f64,
    pub seconds_training: f64,
    pub seconds_evaluation: f64,
    pub stop_reason: ltlzero::method::training::StopReason,
    pub valid_starts: usize,
    /// Actor processes that played the episodes (0: the single-process trainer).
    #[serde(default)]
    pub actors: usize,
    /// The run whose network this one started from (`--init`); absent: a fresh network.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub started_from: Option<String>,
    /// Nodes with search statistics (rows of policy.json).
    pub policy_entries: usize,
    /// Calls to the simulator while learning: the moves played, and the search's simulated
    /// moves not drawn from its past answers (`search.answers_per_move`).
    #[serde(default)]
    pub simulator_calls: u64,
    /// The training process's peak resident memory when the run was saved (with actors,
    /// the learner's alone).
    #[serde(default)]
    pub peak_memory_bytes: u64,
}

/// Removes the files or directories `names` of `dir` that are there.
pub fn remove_present(dir: &Path, names: &[&str]) -> anyhow::Result<()> {
    for name in names {
        let path = dir.join(name);
        let removed = if path.is_dir() { std::fs::remove_dir_all(&path) } else { std::fs::remove_file(&path) };
        match removed {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                return Err(e).with_context(|| format!("{}: cannot remove", path.display()));
            }
            _ => {}
        }
    }
    Ok(())
}

pub fn write_json(dir: &Path, name: &str, value: &impl Serialize) -> anyhow::Result<()> {
    let path = dir.join(name);
    std::fs::write(&path, serde_json::to_string_pretty(value)? + "\n")
        .with_context(|| format!("{}: cannot write", path.display()))
}

/// `dir/name` parsed as JSON, for the learner's own files beside the run's (specs,
/// summaries): the format's reader with the binary's error type.
pub fn read_json<T: for<'de> Deserialize<'de>>(dir: &Path, name: &str) -> anyhow::Result<T> {
    Ok(ltlzero::saved_run::read_json(dir, name)?)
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

impl<'a> RunParts<'a> {
    /// The parts of a run trained in this process, by [`ltlzero::method::training::train`].
    pub fn trained_here(
        case: &'a Case,
        config: &'a RunConfig,
        product: &'a Product,
        model: &'a ltlzero::method::training::TrainedModel,
        outcome: &'a TrainingOutcome,
    ) -> RunParts<'a> {
        let (tree, table, net, encoder) = (&model.tree, &model.table, &model.net, &model.encoder);
        RunParts { case, config, product, tree, table, net, encoder, outcome, actors: 0 }
    }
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
    } else if outcome.scoring != Scoring::Exact {
        outcome.success_exact
    } else {
        evaluate_sampled(&mut policy, horizon, semantics, &outcome.valid_starts, SAMPLED_RUNS, &mut rng)?
    };
    let success_online = if online_runs > 0 && !outcome.valid_starts.is_empty() {
        Some(evaluate_online(
            product,
            horizon,
            semantics,
            training,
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
    write_json(dir, "policy.json", &SavedPolicy::new(product, horizon, table))?;
    let summary = Summary {
        case: case.name.clone(),
        preset: config.preset,
        slip: config.slip,
        horizon,
        semantics,
        seed: training.seed,
        success_exact: outcome.success_exact,
        scoring: outcome.scoring,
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
        started_from: config.started_from.clone(),
        policy_entries: table.len(),
        simulator_calls: outcome.simulator_calls,
        peak_memory_bytes: crate::memory::peak_resident_bytes(),
    };
    write_json(dir, "summary.json", &summary)?;
    Ok(summary)
}

/// What a baseline run achieved; its summary.json.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct BaselineSummary {
    pub case: String,
    pub method: Method,
    pub slip: f64,
    pub horizon: usize,
    pub semantics: Semantics,
    pub seed: u64,
    pub budget: Budget,
    /// Success probability of the final greedy policy over the valid starts: exact, or
    /// sampled where a network's policy is past the table (see `scoring`).
    pub success_exact: f64,
    /// How `success_exact` was found, as in a training run's summary.
    #[serde(default)]
    pub scoring: Scoring,
    /// The same over sampled runs from uniformly random valid starts.
    pub success_sampled: f64,
    pub optimum: f64,
    pub ratio: f64,
    pub episodes: u64,
    pub steps: u64,
    /// Seconds of learning (checks of the policy excluded).
    pub train_seconds: f64,
    pub steps_per_second: f64,
    pub seconds_checking: f64,
    /// Seconds of learning until the greedy policy first met the target, if it did.
    pub seconds_to_target: Option<f64>,
    /// Simulator calls until then.
    #[serde(default)]
    pub calls_to_target: Option<u64>,
    pub stop: BaselineStop,
    pub valid_starts: usize,
    /// Calls of the simulator (`World::sample`) while learning: its steps.
    #[serde(default)]
    pub simulator_calls: u64,
    /// The process's peak resident memory when the run was saved.
    #[serde(default)]
    pub peak_memory_bytes: u64,
    /// The planner's own estimate of its success (mean over the starts it believes can
    /// succeed), beside the referee's exact `success_exact`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub estimated_value: Option<f64>,
    /// A deep learner's Adam steps (DQN).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub training_steps: Option<u64>,
    /// Every check of the greedy policy, in order.
    pub checks: Vec<Check>,
}

/// Scores a baseline's final policy by sampled runs and writes its run directory.
pub fn write_baseline_run(
    dir: &Path,
    case: &Case,
    config: &BaselineConfig,
    product: &Product,
    outcome: &BaselineOutcome,
) -> anyhow::Result<BaselineSummary> {
    std::fs::create_dir_all(dir).with_context(|| format!("{}: cannot create the run directory", dir.display()))?;
    let mut policy = TablePolicy::new(product, &outcome.table);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(config.settings.seed ^ 0x5eed);
    let success_sampled =
        evaluate_sampled(&mut policy, config.horizon, config.semantics, &outcome.valid_starts, SAMPLED_RUNS, &mut rng)?;
    std::fs::write(dir.join("case.toml"), &case.source)
        .with_context(|| format!("{}: cannot write case.toml", dir.display()))?;
    write_json(dir, "baseline.json", config)?;
    if let Some(network) = &outcome.network {
        std::fs::write(dir.join("network.safetensors"), &network.weights)
            .with_context(|| format!("{}: cannot write network.safetensors", dir.display()))?;
    }
    let table = &outcome.table;
    write_json(dir, "policy.json", &SavedPolicy::new(product, config.horizon, table))?;
    let summary = BaselineSummary {
        case: case.name.clone(),
        method: config.method,
        slip: config.slip,
        horizon: config.horizon,
        semantics: config.semantics,
        seed: config.settings.seed,
        budget: config.settings.budget,
        success_exact: outcome.success_exact,
        scoring: outcome.scoring,
        success_sampled,
        optimum: outcome.optimum,
        ratio: if outcome.optimum > 0.0 { outcome.success_exact / outcome.optimum } else { 0.0 },
        episodes: outcome.episodes,
        steps: outcome.steps,
        train_seconds: outcome.seconds,
        steps_per_second: outcome.steps as f64 / outcome.seconds.max(1e-9),
        seconds_checking: outcome.seconds_checking,
        seconds_to_target: outcome.solved_at.map(|c| c.seconds),
        calls_to_target: outcome.solved_at.map(|c| c.steps),
        stop: outcome.stop,
        valid_starts: outcome.valid_starts.len(),
        simulator_calls: outcome.steps,
        peak_memory_bytes: crate::memory::peak_resident_bytes(),
        estimated_value: outcome.estimated_value,
        training_steps: outcome.network.as_ref().map(|n| n.training_steps),
        checks: outcome.checks.clone(),
    };
    write_json(dir, "summary.json", &summary)?;
    Ok(summary)
}
