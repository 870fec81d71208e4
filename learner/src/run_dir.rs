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
use ltlzero::method::config::{Preset, TrainingConfig};
use ltlzero::method::policy::PolicyEntry;
use ltlzero::product::Semantics;
use serde::{Deserialize, Serialize};
use std::path::Path;

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunConfig {
    pub case: String,
    pub slip: f64,
    pub horizon: usize,
    pub semantics: Semantics,
    pub preset: Preset,
    pub training: TrainingConfig,
}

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
