//! A run's network on a world and task it was never trained on (zero-shot): `learner eval
//! RUN --case CASE`.
//!
//! What transfers is the network — the extracted policy is a table of the run's own
//! product states. It plays two ways: its greedy move in every state (no search), scored
//! exactly by the referee, and the online mode (a search guided by it at every step, from
//! an empty tree), sampled. Where the table's rows still name states of the new case (the
//! same map size and formula: the paper's office world with more decorations), the saved
//! policy is scored beside them, as the baseline it is: the table where it has a row, the
//! network elsewhere, as the run itself plays. A network whose input does not fit the new
//! case is refused by name: the paper's network is tied to its map's size, and the atom
//! encoding to its formula's atoms and automaton (the effect planes are not).

use crate::confidence::wilson;
use crate::encoding::{Encoder, EncodingShape, TaskEncoding};
use crate::method::config::{RunConfig, TrainingConfig};
use crate::method::policy::{
    ExtractedPolicy, PolicyTable, TablePolicy, evaluate_exact, evaluate_online, network_greedy,
};
use crate::method::search::SearchTree;
use crate::method::training::{Scoring, referee_sampled};
use crate::network::{Architecture, NetworkError, PolicyValueNet};
use crate::product::{Product, Semantics};
use crate::referee::judge;
use crate::saved_run::{LoadedRun, RunError, SavedMethod, read_json};
use crate::solver::{self, StartValues};
use crate::world::Case;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// A run's network, ready to play another case.
pub struct TransferredNetwork {
    pub product: Product,
    pub horizon: usize,
    pub semantics: Semantics,
    /// The run's training constants (its search's, for the online mode).
    pub training: TrainingConfig,
    pub net: PolicyValueNet,
    pub encoder: Encoder,
    /// The run's extracted table rebuilt on this case, where its rows mean the same here.
    pub saved_table: Option<PolicyTable>,
}

/// A network's zero-shot scores on one case, beside the case's optimum.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ZeroShot {
    pub case: String,
    pub slip: f64,
    pub horizon: usize,
    pub optimum: f64,
    /// The greedy policy's exact success over the valid starts; `None` where scoring it
    /// would take too long (the paper's network on a big map).
    pub greedy_exact: Option<f64>,
    pub greedy_ratio: Option<f64>,
    /// Where the exact evaluation does not fit (worlds with movers): the greedy policy over
    /// the referee's 2000 sampled runs, with its 95% Wilson interval, in place of `greedy_exact`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub greedy_sampled: Option<(f64, (f64, f64))>,
    /// The run's saved policy (its table, the network where the table has no row), exactly;
    /// `None` where the table names states of another map or task.
    #[serde(default)]
    pub saved_policy_exact: Option<f64>,
    #[serde(default)]
    pub saved_policy_ratio: Option<f64>,
    /// The online mode over `online_runs` sampled runs from uniformly random valid starts,
    /// with its 95% Wilson interval; `None` without runs.
    pub online: Option<f64>,
    pub online_interval: Option<(f64, f64)>,
    pub online_runs: usize,
}

impl TransferredNetwork {
    /// The network of the run in `dir` on `case` (its slip and horizon, unless given).
    pub fn load(dir: &Path, case: &Case, slip: Option<f64>, horizon: Option<usize>) -> Result<Self, RunError> {
        let run = LoadedRun::load(dir)?;
        let SavedMethod::Ours { net: trained, encoder: trained_encoder, table, .. } = &run.method else {
            return Err(RunError::at(
                dir,
                format!("a {} run: only a run of ours has a network to transfer", run.method_name()),
            ));
        };
        let config: RunConfig = read_json(dir, "config.json")?;
        let training = config.training;
        let at_case = |message: String| RunError { path: case.name.clone(), message };
        let product = Product::new(case.world.clone().with_slip(slip.unwrap_or(case.world.slip())), &case.formula)
            .map_err(|e| at_case(e.to_string()))?;
        let encoder = Encoder::new(&product, training.search.time_aware, training.network.task);
        fits(trained_encoder.shape(), encoder.shape(), training.network.architecture)
            .map_err(|e| RunError::at(&dir.join("network.safetensors"), format!("cannot play {}: {e}", case.name)))?;
        let mut net = PolicyValueNet::new(encoder.shape(), &training.network, 0).map_err(|e| RunError::at(dir, e))?;
        let bytes = trained.to_bytes().map_err(|e| RunError::at(dir, e))?;
        net.load_bytes(&bytes).map_err(|e| RunError::at(&dir.join("network.safetensors"), e))?;
        let horizon = horizon.unwrap_or(case.horizon);
        if let Err(too_large) = solver::check_layers(&product) {
            return Err(at_case(format!("horizon {horizon}: {too_large}")));
        }
        let same_task = run.case.formula == case.formula
            && (run.case.world.rows(), run.case.world.cols()) == (case.world.rows(), case.world.cols())
            && run.product.world().progress_states() == product.world().progress_states();
        let saved_table = same_task
            .then(|| PolicyTable::from_rows(&product, table.time_slots(), &table.rows(&run.product)).ok())
            .flatten();
        Ok(TransferredNetwork { product, horizon, semantics: case.semantics, training, net, encoder, saved_table })
    }

    /// Scores the network as the referee: greedy exactly, online over `online_runs` runs.
    pub fn score(&self, case: &str, online_runs: usize, seed: u64) -> Result<ZeroShot, NetworkError> {
        let (product, horizon, semantics) = (&self.product, self.horizon, self.semantics);
        let optimum = judge(|| solver::optimum(product, horizon, semantics, &mut |_| {}))?;
        let valid = optimum.valid();
        let best = optimum.mean_over_valid();
        let exact_fits = solver::check_table(product, horizon).is_ok();
        let network = (&self.net, &self.encoder, horizon);
        let (greedy_exact, greedy_sampled) = if exact_fits {
            (greedy_success(product, network, horizon, semantics, &optimum)?, None)
        } else {
            let mut rng: rand_chacha::ChaCha8Rng = rand::SeedableRng::seed_from_u64(seed ^ 0x97ee);
            let (success, scoring) = greedy_sampled(product, network, horizon, semantics, &valid, &mut rng)?;
            (None, scoring.interval().map(|interval| (success, interval)))
        };
        let saved_policy_exact = match &self.saved_table {
            Some(table) if exact_fits => {
                let mut policy = ExtractedPolicy::new(table, &self.net, &self.encoder, product, horizon);
                Some(judge(|| evaluate_exact(&mut policy, horizon, semantics, &valid))?.mean_over(&valid))
            }
            _ => None,
        };
        let ratio = |success: Option<f64>| success.map(|g| if best > 0.0 { g / best } else { 0.0 });
        let (online, online_interval) = if online_runs > 0 && !valid.is_empty() {
            let tree = SearchTree::new(product, horizon, self.training.search.time_aware);
            let rate = evaluate_online(
                product,
                horizon,
                semantics,
                &self.training,
                &tree,
                &self.net,
                &valid,
                online_runs,
                seed,
            )?;
            let successes = (rate * online_runs as f64).round() as usize;
            (Some(rate), Some(wilson(successes, online_runs, 1.96)))
        } else {
            (None, None)
        };
        Ok(ZeroShot {
            case: case.to_string(),
            slip: product.world().slip(),
            horizon,
            optimum: best,
            greedy_exact,
            greedy_ratio: ratio(greedy_exact.or(greedy_sampled.map(|(g, _)| g))),
            greedy_sampled,
            saved_policy_exact,
            saved_policy_ratio: ratio(saved_policy_exact),
            online,
            online_interval,
            online_runs: if online.is_some() { online_runs } else { 0 },
        })
    }
}

/// Exact success at `horizon` of a network's greedy move in every state (no search, no
/// table; its clock, if it reads one, runs from `train_horizon`), mean over the starts
/// valid under `optimum`; `None` where asking it every state would take too long
/// (`network_greedy`).
pub fn greedy_success(
    product: &Product,
    (net, encoder, train_horizon): (&PolicyValueNet, &Encoder, usize),
    horizon: usize,
    semantics: Semantics,
    optimum: &StartValues,
) -> Result<Option<f64>, NetworkError> {
    let Some(table) = network_greedy(product, net, encoder, horizon, train_horizon)? else { return Ok(None) };
    let valid = optimum.valid();
    let mut policy = TablePolicy::new(product, &table);
    Ok(Some(judge(|| evaluate_exact(&mut policy, horizon, semantics, &valid))?.mean_over(&valid)))
}

/// A network's greedy move in every state (an empty table: every move is the network's;
/// its clock, if it reads one, runs from `train_horizon`) over the referee's
/// referee's sampled runs from `valid` starts ([`referee_sampled`]), with how it was scored:
/// what stands for [`greedy_success`] where the exact evaluation does not fit.
pub fn greedy_sampled(
    product: &Product,
    (net, encoder, train_horizon): (&PolicyValueNet, &Encoder, usize),
    horizon: usize,
    semantics: Semantics,
    valid: &[crate::world::CellIndex],
    rng: &mut rand_chacha::ChaCha8Rng,
) -> Result<(f64, Scoring), NetworkError> {
    let empty = PolicyTable::from_actions(product, 1, std::iter::empty());
    let mut policy = ExtractedPolicy::new(&empty, net, encoder, product, train_horizon);
    referee_sampled(&mut policy, horizon, semantics, valid, rng)
}

/// Whether a network trained on inputs of shape `trained` can read inputs of shape `new`,
/// and if not, why.
pub fn fits(trained: EncodingShape, new: EncodingShape, architecture: Architecture) -> Result<(), String> {
    if trained.channels != new.channels {
        let why = match new.task {
            TaskEncoding::Atoms => {
                "with network.task = atoms a network reads one plane per atom of its formula and one per automaton \
                 state; train with network.task = effects for a network that reads any formula"
            }
            TaskEncoding::Effects => "one reads the time left and the other does not",
        };
        return Err(format!(
            "the network reads {} input channels, this case has {} ({why})",
            trained.channels, new.channels
        ));
    }
    if architecture == Architecture::Paper && (trained.height, trained.width) != (new.height, new.width) {
        return Err(format!(
            "the paper's network is tied to its map's size ({}×{}), this map is {}×{}; train with \
             network.architecture = value-iteration for a network that fits every map",
            trained.height, trained.width, new.height, new.width
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shape(channels: usize, side: usize, task: TaskEncoding) -> EncodingShape {
        EncodingShape { channels, height: side, width: side, time: false, task }
    }

    #[test]
    fn networks_that_cannot_read_the_case_are_refused_by_what_differs() {
        let atoms = fits(shape(9, 5, TaskEncoding::Atoms), shape(11, 5, TaskEncoding::Atoms), Architecture::Paper);
        assert!(atoms.unwrap_err().contains("network.task = effects"));
        let size = fits(shape(8, 5, TaskEncoding::Effects), shape(8, 7, TaskEncoding::Effects), Architecture::Paper);
        assert!(size.unwrap_err().contains("5×5"));
        let vi =
            fits(shape(8, 5, TaskEncoding::Effects), shape(8, 7, TaskEncoding::Effects), Architecture::ValueIteration);
        assert!(vi.is_ok(), "the value-iteration network fits every map");
    }
}
