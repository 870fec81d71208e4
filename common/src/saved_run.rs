//! A run directory read back: what `learner train` and `learner baseline` leave, for
//! `learner eval`, `learner playback` and the Python package to play and score.
//!
//! | file | content |
//! |---|---|
//! | `config.json` | [`RunConfig`]: the case's name, overrides, preset and every constant (ours) |
//! | `baseline.json` | [`BaselineConfig`]: the method, budget and constants (a baseline's run) |
//! | `case.toml` | the case file as it was read |
//! | `network.safetensors` | the network's weights (ours, and DQN's Q network) |
//! | `policy.json` | [`SavedPolicy`]: the extracted policy, a row per visited product state with a move per time slot (ours), or the greedy move of every product state a run can be in (a baseline's) |
//!
//! The writers live with the learner (they also write its summaries and logs); the format
//! is defined here, once, so that every reader plays the same policy.

use crate::baseline::dqn::QPolicy;
use crate::baseline::{BaselineConfig, Method};
use crate::encoding::Encoder;
use crate::method::config::RunConfig;
use crate::method::policy::{
    ExtractedPolicy, Policy, PolicyRow, PolicyTable, TablePolicy, evaluate_exact, evaluate_sampled,
};
use crate::network::{PolicyValueNet, QNetwork};
use crate::product::{Product, Semantics};
use crate::referee::judge;
use crate::world::{Action, Case, MAX_CASE_BYTES, MAX_HORIZON, horizon_in_range};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The largest file of a run or experiment directory read back (policy.json of a big run
/// is the largest by far): past it a file is refused by name before it is read whole.
pub const MAX_RUN_FILE_BYTES: u64 = 1 << 30;

/// What is wrong with a run directory, named by the file (and the field) at fault.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {message}")]
pub struct RunError {
    pub path: String,
    pub message: String,
}

impl RunError {
    pub(crate) fn at(path: &Path, message: impl std::fmt::Display) -> RunError {
        RunError { path: path.display().to_string(), message: message.to_string() }
    }
}

/// `policy.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SavedPolicy {
    /// The horizon the policy was trained for.
    pub train_horizon: usize,
    /// 1, or the training horizon when remaining moves are part of the state.
    pub time_slots: usize,
    /// A row per product state with a move.
    #[serde(default)]
    pub rows: Vec<PolicyRow>,
    /// Or, where rows would take more room, every product state's moves in one string
    /// ([`PolicyTable::letters`]), and no rows.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub letters: Option<String>,
}

/// Bytes a row of policy.json takes, about (pretty-printed, without movers).
const ROW_BYTES: usize = 100;

impl SavedPolicy {
    /// `table`, trained at `train_horizon`, as policy.json holds it: rows, or letters where
    /// those take less room than its rows would.
    pub fn new(product: &Product, train_horizon: usize, table: &PolicyTable) -> SavedPolicy {
        let time_slots = table.time_slots();
        let by_letters = product.states() * time_slots < table.filled() * ROW_BYTES;
        SavedPolicy {
            train_horizon,
            time_slots,
            rows: if by_letters { Vec::new() } else { table.rows(product) },
            letters: by_letters.then(|| table.letters(product)),
        }
    }

    /// The table it holds, or why it does not fit `product`.
    pub fn table(&self, product: &Product) -> Result<PolicyTable, String> {
        match &self.letters {
            Some(_) if !self.rows.is_empty() => Err("rows and letters: a policy holds one or the other".into()),
            Some(letters) => PolicyTable::from_letters(product, self.time_slots, letters),
            None => PolicyTable::from_rows(product, self.time_slots, &self.rows),
        }
    }
}

/// `dir/name` parsed as JSON, refused past [`MAX_RUN_FILE_BYTES`].
pub fn read_json<T: for<'de> Deserialize<'de>>(dir: &Path, name: &str) -> Result<T, RunError> {
    let path = dir.join(name);
    let text = read_capped(&path, MAX_RUN_FILE_BYTES)?;
    serde_json::from_str(&text).map_err(|e| RunError::at(&path, format!("not a valid {name}: {e}")))
}

/// The text of `path`, refused past `cap` bytes without reading more than that.
fn read_capped(path: &Path, cap: u64) -> Result<String, RunError> {
    String::from_utf8(read_bytes_capped(path, cap)?).map_err(|_| RunError::at(path, "not UTF-8 text"))
}

/// The whole of `path`, refused by name past `cap` bytes.
pub fn read_bytes_capped(path: &Path, cap: u64) -> Result<Vec<u8>, RunError> {
    use std::io::Read;
    let mut bytes = Vec::new();
    std::fs::File::open(path)
        .and_then(|file| file.take(cap + 1).read_to_end(&mut bytes))
        .map_err(|e| RunError::at(path, format!("cannot read: {e}")))?;
    if bytes.len() as u64 > cap {
        return Err(RunError::at(path, format!("longer than {cap} bytes")));
    }
    Ok(bytes)
}

/// A saved policy's success at one horizon, exact and sampled, beside the optimum: what
/// `learner eval` prints.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct HorizonEvaluation {
    pub horizon: usize,
    /// Exact, or (see `scoring`) sampled where the exact evaluation does not fit.
    pub success_exact: f64,
    #[serde(default)]
    pub scoring: crate::method::training::Scoring,
    pub success_sampled: f64,
    pub optimum: f64,
    pub ratio: f64,
    pub valid_starts: usize,
}

/// A saved run's policy, ready to play. One per loaded run, so the size of the network
/// inline in `Ours` costs nothing worth a box.
#[allow(clippy::large_enum_variant)]
pub enum SavedMethod {
    /// Ours: the extracted table with the network as fallback.
    Ours { table: PolicyTable, net: PolicyValueNet, encoder: Encoder, train_horizon: usize },
    /// A tabular baseline's greedy table: stationary, or the planner's time-indexed plan.
    Baseline { method: Method, table: PolicyTable },
    /// DQN: the greedy policy of its Q network (policy.json lists its moves where the
    /// referee's last check went).
    Dqn { net: QNetwork, encoder: Encoder, train_horizon: usize },
}

/// A run directory read back: the case, its product and the policy.
pub struct LoadedRun {
    pub case: Case,
    pub product: Product,
    pub slip: f64,
    pub horizon: usize,
    pub semantics: Semantics,
    pub seed: u64,
    pub method: SavedMethod,
}

impl LoadedRun {
    /// Reads a directory written by `learner train` or `learner baseline`.
    pub fn load(dir: &Path) -> Result<LoadedRun, RunError> {
        let baseline: Option<BaselineConfig> =
            if dir.join("baseline.json").exists() { Some(read_json(dir, "baseline.json")?) } else { None };
        let ours: Option<RunConfig> = if baseline.is_none() { Some(read_json(dir, "config.json")?) } else { None };
        if let Some(config) = &ours {
            config.validate().map_err(|e| RunError::at(&dir.join("config.json"), e))?;
        }
        let (name, slip, horizon, semantics, seed) = match (&baseline, &ours) {
            (Some(b), _) => (&b.case, b.slip, b.horizon, b.semantics, b.settings.seed),
            (None, Some(c)) => (&c.case, c.slip, c.horizon, c.semantics, c.training.seed),
            (None, None) => unreachable!("one of the two was read"),
        };
        horizon_in_range(horizon as i64).map_err(|e| RunError::at(dir, format!("the configuration's horizon {e}")))?;
        let policy_path = dir.join("policy.json");
        let saved: SavedPolicy = read_json(dir, "policy.json")?;
        if !((1..=MAX_HORIZON).contains(&saved.train_horizon)
            && (saved.time_slots == 1 || saved.time_slots == saved.train_horizon))
        {
            return Err(RunError::at(
                &policy_path,
                format!("time_slots must be 1 or train_horizon (from 1 to {MAX_HORIZON})"),
            ));
        }
        if !(0.0..=1.0).contains(&slip) {
            return Err(RunError::at(dir, format!("slip {slip}: not a probability in [0, 1]")));
        }
        let case_path = dir.join("case.toml");
        let text = read_capped(&case_path, MAX_CASE_BYTES as u64)?;
        let case = Case::parse(&text, &case_path.display().to_string(), name)
            .map_err(|e| RunError { path: case_path.display().to_string(), message: e.to_string() })?;
        // Ours keys its table as its search did (`search.mover_sight`).
        let product = Product::new(case.world.clone().with_slip(slip), &case.formula)
            .map_err(|e| RunError::at(&case_path, e))?
            .with_mover_sight(ours.as_ref().and_then(|c| c.training.search.mover_sight));
        if let Err(too_large) = crate::solver::check_layers(&product) {
            return Err(RunError::at(dir, format!("the run's tables: {too_large}")));
        }
        let table = saved.table(&product).map_err(|e| RunError::at(&policy_path, e))?;
        let weights = dir.join("network.safetensors");
        let method = match (baseline, ours) {
            (Some(b), _) => {
                // Time-indexed: the planner's plan and a time-aware network's answers; a
                // blind network's fill one slot (every slot in runs saved before 24 December).
                let slots = match b.method {
                    Method::Model => horizon,
                    Method::Dqn if b.dqn.time_aware => horizon,
                    Method::Dqn if saved.time_slots == horizon => horizon,
                    _ => 1,
                };
                if saved.time_slots != slots {
                    return Err(RunError::at(
                        &policy_path,
                        format!("a {} run's policy.json has time_slots {slots}", b.method.name()),
                    ));
                }
                if b.method == Method::Dqn {
                    let encoder = Encoder::new(&product, b.dqn.time_aware, b.dqn.network.task);
                    let mut net =
                        QNetwork::new(encoder.shape(), &b.dqn.network, 0).map_err(|e| RunError::at(dir, e))?;
                    let bytes = read_bytes_capped(&weights, MAX_RUN_FILE_BYTES)?;
                    net.load_bytes(&bytes).map_err(|e| RunError::at(&weights, e))?;
                    SavedMethod::Dqn { net, encoder, train_horizon: horizon }
                } else {
                    SavedMethod::Baseline { method: b.method, table }
                }
            }
            (None, Some(config)) => {
                let encoder = Encoder::new(&product, config.training.search.time_aware, config.training.network.task);
                let mut net = PolicyValueNet::new(encoder.shape(), &config.training.network, 0)
                    .map_err(|e| RunError::at(dir, e))?;
                let bytes = read_bytes_capped(&weights, MAX_RUN_FILE_BYTES)?;
                net.load_bytes(&bytes).map_err(|e| RunError::at(&weights, e))?;
                SavedMethod::Ours { table, net, encoder, train_horizon: saved.train_horizon }
            }
            (None, None) => unreachable!("one of the two was read"),
        };
        Ok(LoadedRun { case, product, slip, horizon, semantics, seed, method })
    }

    /// A short name of the method: `ours`, `csrl`, ...
    pub fn method_name(&self) -> String {
        match &self.method {
            SavedMethod::Ours { .. } => "ours".to_string(),
            SavedMethod::Baseline { method, .. } => method.name().to_string(),
            SavedMethod::Dqn { .. } => Method::Dqn.name().to_string(),
        }
    }

    /// Scores the saved policy at `horizon` from the starts valid there, as the referee:
    /// exactly, and over `runs` sampled runs.
    pub fn evaluate_at(
        &self,
        horizon: usize,
        runs: usize,
        rng: &mut rand_chacha::ChaCha8Rng,
    ) -> Result<HorizonEvaluation, RunError> {
        let failed = |e: &dyn std::fmt::Display| RunError { path: self.case.name.clone(), message: e.to_string() };
        use crate::method::training::{Scoring, referee_sampled};
        let optimum = judge(|| crate::solver::optimum(&self.product, horizon, self.semantics, &mut |_| {}))
            .map_err(|e| failed(&format!("horizon {horizon}: {e}")))?;
        let valid = optimum.valid();
        let mut policy = self.policy();
        let sampled =
            evaluate_sampled(&mut *policy, horizon, self.semantics, &valid, runs, rng).map_err(|e| failed(&e))?;
        let (exact, scoring) = if crate::solver::check_table(&self.product, horizon).is_ok() {
            let values =
                judge(|| evaluate_exact(&mut *policy, horizon, self.semantics, &valid)).map_err(|e| failed(&e))?;
            (values.mean_over(&valid), Scoring::Exact)
        } else if let SavedMethod::Baseline { table, .. } = &self.method
            && table.time_slots() == 1
        {
            // A stationary table past the whole table: still exact, by two time layers, with
            // the move the saved policy plays in each state.
            let product = &self.product;
            let actions = (0..product.states())
                .map(|i| policy.action(product.state_at(i), 0))
                .collect::<Result<Vec<Action>, _>>()
                .map_err(|e| failed(&e))?;
            let values = judge(|| crate::solver::evaluate_by_layers(product, horizon, self.semantics, &actions))
                .map_err(|e| failed(&format!("horizon {horizon}: {e}")))?;
            (values.mean_over(&valid), Scoring::Exact)
        } else {
            referee_sampled(&mut *policy, horizon, self.semantics, &valid, rng).map_err(|e| failed(&e))?
        };
        let best = optimum.mean_over_valid();
        Ok(HorizonEvaluation {
            horizon,
            success_exact: exact,
            scoring,
            success_sampled: sampled,
            optimum: best,
            ratio: if best > 0.0 { exact / best } else { 0.0 },
            valid_starts: valid.len(),
        })
    }

    /// `learner eval`'s generator of sampled runs for this run.
    pub fn evaluation_rng(&self) -> rand_chacha::ChaCha8Rng {
        rand::SeedableRng::seed_from_u64(self.seed ^ 0xe7a1)
    }

    /// The saved policy, to play or evaluate.
    pub fn policy(&self) -> Box<dyn Policy<'_> + '_> {
        match &self.method {
            SavedMethod::Ours { table, net, encoder, train_horizon } => {
                Box::new(ExtractedPolicy::new(table, net, encoder, &self.product, *train_horizon))
            }
            SavedMethod::Baseline { table, .. } => Box::new(TablePolicy::new(&self.product, table)),
            SavedMethod::Dqn { net, encoder, train_horizon } => {
                Box::new(QPolicy::new(&self.product, encoder, net, *train_horizon))
            }
        }
    }
}
