//! Every constant of the method, with the paper's value as the default, and the presets.
//!
//! `paper` is the published method as faithfully as its text and code allow; `best` is
//! ours. The differences, and why, are listed on [`Preset::Best`].

use crate::dfa::TranslateError;
use crate::network::{ACTIONS, NetworkConfig};
use crate::product::Product;
use serde::{Deserialize, Serialize};

/// MCTS constants (paper Sec. 4.2–4.4 and its code).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SearchConfig {
    /// c in PUCT's `Q + c·P·sqrt(ΣN)/(1+N)`.
    pub c_puct: f64,
    /// Factor applied to c after every smart-start episode (the paper's code: 1.02).
    pub c_growth: f64,
    /// Simulations per step.
    pub simulations: usize,
    /// Once a step's policy and the root's value both exceed this, the paper's code uses a
    /// single simulation for that step (it does so in the deterministic case only).
    pub confident_threshold: Option<f32>,
    /// Once an episode has satisfied the task, a step whose root already has this many
    /// visits runs a single simulation: effort goes where the statistics are thin, and on
    /// a big map the episodes then cover more starts in the same time. Before the first
    /// success every step searches in full: capped, a long task's exploration starved
    /// (docs/measurements.md, "A visit cap on well-searched steps").
    pub visit_cap: Option<u32>,
    /// The value of a new leaf until the first satisfying episode.
    pub unknown_leaf_value: f32,
    /// Until the first satisfying episode, value a new leaf by how near it is, on the
    /// simulator's answers so far, to an accepting automaton state or to a world state or
    /// move not tried yet, at this factor per move, and play the move those values rank
    /// best (`method::exploration`); after it, by its chance of success on the answers'
    /// frequencies, discounted by this factor per move (`method::calibration`). The
    /// network is asked only with `network_before_success` (and after the first success
    /// it then values the leaves instead). `None`: the network's value, and
    /// `unknown_leaf_value` before the first success, as on worlds with movers, which get
    /// no frontier (`Frontier::new`). It reads the answers `answers_per_move` keeps. The
    /// best preset's in stochastic worlds ([`FRONTIER_DISCOUNT`]): on six generated 50×50
    /// worlds in 120 s it ended at 0.85–0.98 of the optimum against 0.00–0.90 without
    /// (docs/measurements.md, "The luckiest move beside a frontier").
    pub frontier_discount: Option<f32>,
    /// Whether leaves are evaluated by the network before the first satisfying episode
    /// too (the paper's method). Until then the value is `unknown_leaf_value` whatever the
    /// network says, and off, the prior is uniform: no forward pass, which on a 50×50 map is
    /// most of an episode's cost.
    pub network_before_success: bool,
    /// The value backed up by an accepted trace (≥ 1).
    pub success_reward: f32,
    /// The value backed up at the depth limit unaccepted or at the rejecting sink.
    pub failure_value: f32,
    /// τ in the step's policy `π ∝ N^(1/τ)`.
    pub temperature: f64,
    /// Whether the remaining steps are part of a node's identity (and of the encoding).
    pub time_aware: bool,
    /// Whether PUCT rescales each node's Q values to [0, 1] before adding the exploration
    /// term (so that `c_puct` does not depend on how likely success is).
    pub normalize_q: bool,
    /// How simulated values reach the nodes on the path.
    pub backup: Backup,
    /// How the policy is read off the statistics.
    pub extraction: Extraction,
    /// Bellman backups: after every episode, recompute every node's values from the
    /// successors observed so far, deepest first (see `SearchTree::sweep`).
    pub sweep: bool,
    /// Simulator answers kept per (world state, move) before the search draws that move's
    /// outcome from them instead of asking again (certainty equivalence inside the search,
    /// see `method::simulator`); `None` asks the simulator at every simulated move (the
    /// paper).
    pub answers_per_move: Option<u32>,
    /// Movers farther than this many moves from the robot are one and the same in the
    /// search's node keys (`world::MoverSight`): statistics gathered with people far away
    /// serve again. `None` keeps every state apart (the paper: it has no movers). No effect
    /// on worlds without movers. The best and map presets' is [`MOVER_SIGHT`].
    pub mover_sight: Option<u32>,
}

/// How a simulation's value is backed up.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Backup {
    /// Q is the mean of the values backed up through the edge (AlphaGo Zero; the paper).
    Mean,
    /// Q is the mean over the successors observed so far of their best value.
    Bellman,
}

/// How the policy is read off the search statistics.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Extraction {
    /// `argmax_a N(s*, a)` (Eq. 4.2).
    Visits,
    /// The tried action with the highest Q.
    Value,
    /// The action with the highest Q among those visited at least half as often as the
    /// most visited.
    WellVisitedValue,
}

impl Default for SearchConfig {
    fn default() -> Self {
        SearchConfig {
            c_puct: 0.5,
            c_growth: 1.0,
            simulations: 100,
            confident_threshold: None,
            visit_cap: None,
            unknown_leaf_value: 0.6,
            frontier_discount: None,
            network_before_success: true,
            success_reward: 1.0,
            failure_value: -0.5,
            temperature: 0.2,
            time_aware: false,
            normalize_q: false,
            backup: Backup::Mean,
            extraction: Extraction::Visits,
            sweep: false,
            answers_per_move: None,
            mover_sight: None,
        }
    }
}

/// The training loop's settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainingConfig {
    pub seed: u64,
    /// Stop after this many episodes.
    pub max_episodes: usize,
    /// Stop after this many seconds of training. A run that stops on this budget depends on
    /// the machine's speed; one that stops on the target or the episode budget does not.
    pub max_seconds: f64,
    /// Stochastic worlds: stop once the extracted policy reaches this fraction of the
    /// optimum. Deterministic worlds stop when every valid start is solved.
    pub target_fraction: f64,
    /// Examples kept for training (oldest dropped first).
    pub replay_capacity: usize,
    pub batch_size: usize,
    /// Minibatch steps per episode; a fraction trains every few episodes (0.25: one step
    /// every fourth episode).
    pub train_steps_per_episode: f64,
    /// When set, replaces `train_steps_per_episode`: training samples drawn per sample
    /// inserted into the buffer (minibatch steps = ratio × steps inserted / batch size).
    pub samples_per_insert: Option<f64>,
    /// Episodes played with weights more than this many versions old are counted and
    /// dropped from training (their search statistics still count). Learner service only.
    pub max_policy_lag: u64,
    /// Actors send the search statistics they gained with every `statistics_every`-th
    /// episode, or with the first episode that ends `statistics_max_seconds` after their
    /// previous report. Deltas add up, so nothing is lost, and consecutive episodes touch
    /// many of the same nodes (on the office world eight episodes touch a third of the
    /// nodes of eight reports): the learner merges, logs and forwards less, and each actor
    /// absorbs less (beside two actors, eight cut the learner's CPU time per episode by a
    /// fifth against four; README, "The service: measured"). The delay bounds how late
    /// the learner's policy and the other actors see a gain. An actor's first 16 episodes
    /// each carry their statistics, and its batch grows by one every 16 episodes up to
    /// `statistics_every`: evaluations early in a run are only a few episodes apart.
    /// Learner service only.
    pub statistics_every: usize,
    pub statistics_max_seconds: f64,
    /// The learner forwards each actor's statistics to the other actors as soon as it has
    /// merged them, so that every actor's tree holds what all of them found (as one
    /// process's tree does) instead of searching alone. Each actor then receives every
    /// report: turn it off when hundreds of actors make that traffic too much. Learner
    /// service only.
    pub share_statistics: bool,
    /// Evaluate the extracted policy (exactly) at least this many episodes apart, and a
    /// tenth of the episodes so far apart; in deterministic worlds also whenever every
    /// smart start's last episode succeeded. The learner service also evaluates in its
    /// spare time. 0: none of these (only at the end).
    pub evaluate_every: usize,
    pub search: SearchConfig,
    pub network: NetworkConfig,
}

impl Default for TrainingConfig {
    fn default() -> Self {
        TrainingConfig {
            seed: 0,
            max_episodes: 20_000,
            max_seconds: 60.0,
            target_fraction: 0.98,
            replay_capacity: 20_000,
            batch_size: 32,
            train_steps_per_episode: 1.0,
            samples_per_insert: None,
            max_policy_lag: 50,
            statistics_every: 8,
            statistics_max_seconds: 0.5,
            share_statistics: true,
            evaluate_every: 10,
            search: SearchConfig::default(),
            network: NetworkConfig::default(),
        }
    }
}

/// Everything that defines an experiment besides the case file: what config.json holds,
/// and what a learner sends its actors.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunConfig {
    /// The case's name.
    pub case: String,
    pub slip: f64,
    pub horizon: usize,
    pub semantics: crate::product::Semantics,
    pub preset: Preset,
    pub training: TrainingConfig,
    /// The run whose network this one started from (`learner train --init`), as given;
    /// a record only (no `--set` reaches it, nothing reads the path back).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub started_from: Option<String>,
}

impl RunConfig {
    /// The configuration of an experiment on `case`: the file's slip, horizon and
    /// semantics and the `best` preset, with `settings` applied in order. Besides every
    /// name of [`TrainingConfig`] (`search.simulations`, `max_seconds`, ...) the settings
    /// take `slip`, `horizon`, `semantics` (first-acceptance, end-of-horizon) and `preset`
    /// (paper, best; applied first, whatever its position, since it sets the defaults).
    pub fn build(case: &crate::world::Case, settings: &[(String, String)]) -> Result<RunConfig, String> {
        let mut preset = Preset::Best;
        let (mut slip, mut horizon, mut semantics) = (case.world.slip(), case.horizon, case.semantics);
        for (key, value) in settings {
            let number = || value.parse::<f64>().map_err(|_| format!("`{key} = {value}`: not a number"));
            match key.as_str() {
                "preset" => {
                    preset = serde_json::from_value(serde_json::Value::String(value.clone()))
                        .map_err(|_| format!("`preset = {value}`: expected paper or best"))?
                }
                "slip" => {
                    slip = number()?;
                    if !(0.0..=1.0).contains(&slip) {
                        return Err(format!("`slip = {value}`: not a probability in [0, 1]"));
                    }
                }
                "horizon" => {
                    horizon = value
                        .parse()
                        .map_err(|_| format!("`horizon = {value}`: not a whole number of states"))
                        .and_then(|t| crate::world::horizon_in_range(t).map_err(|e| format!("`horizon = {e}`")))?
                }
                "semantics" => {
                    semantics = serde_json::from_value(serde_json::Value::String(value.clone()))
                        .map_err(|_| format!("`semantics = {value}`: expected first-acceptance or end-of-horizon"))?
                }
                _ => {}
            }
        }
        let mut training = preset.config(slip);
        for (key, value) in settings {
            if !matches!(key.as_str(), "preset" | "slip" | "horizon" | "semantics") {
                training = training.with(key, value)?;
            }
        }
        training.validate()?;
        Ok(RunConfig { case: case.name.clone(), slip, horizon, semantics, preset, training, started_from: None })
    }

    /// Refuses a configuration read back (spec.json, config.json, a welcome) that
    /// [`RunConfig::build`] would not have made, naming the setting.
    pub fn validate(&self) -> Result<(), String> {
        if !(0.0..=1.0).contains(&self.slip) {
            return Err(format!("slip {}: not a probability in [0, 1]", self.slip));
        }
        crate::world::horizon_in_range(i64::try_from(self.horizon).unwrap_or(i64::MAX))
            .map_err(|e| format!("horizon {e}"))?;
        self.training.validate()
    }

    /// The product this run searches: the case's world at this slip, with its formula;
    /// refused when the referee could not even find its optimum. Past the whole-table limit
    /// (movers) the search keeps its statistics in a hash map and the referee samples.
    pub fn product(&self, case: &crate::world::Case) -> Result<Product, ProductBuildError> {
        let product = Product::new(case.world.clone().with_slip(self.slip), &case.formula)?
            .with_mover_sight(self.training.search.mover_sight);
        if crate::solver::check_table(&product, self.horizon).is_err() {
            crate::solver::check_layers(&product)?;
        }
        Ok(product)
    }
}

/// Why a run's product cannot be built.
#[derive(Debug, thiserror::Error)]
pub enum ProductBuildError {
    #[error(transparent)]
    Formula(#[from] TranslateError),
    #[error(transparent)]
    TooLarge(#[from] crate::solver::LayersTooLarge),
}

/// The best and map presets' `search.answers_per_move`.
pub const ANSWERS_PER_MOVE: u32 = 8;

/// The best preset's `search.frontier_discount` in stochastic worlds: nearer 1, the
/// calibrated chances of success favour short ways too little (0.999: a 50×50 warehouse at
/// 0.765 of the optimum in 120 s, 0.93 with 0.99); 1 values nearly every state as certain,
/// a slip into a wall costing only time.
pub const FRONTIER_DISCOUNT: f32 = 0.99;

/// The best and map presets' `search.visit_cap` in stochastic worlds: four steps' worth of
/// the default 100 simulations.
pub const VISIT_CAP: u32 = 400;

/// The best and map presets' `search.mover_sight`: a mover two moves away can meet the
/// robot on its next move (both move at once), one farther cannot.
pub const MOVER_SIGHT: u32 = 2;

/// The largest `search.mover_sight`; past a map's size it forgets nothing anyway.
pub const MAX_MOVER_SIGHT: u32 = 1 << 16;

/// Named configurations.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Preset {
    /// The published method: the constants above, c growing 2% per smart-start episode,
    /// one simulation per confident step in deterministic worlds, no notion of time.
    Paper,
    /// Ours: the paper's constants, without the growth of c; time-aware nodes (a finite
    /// horizon makes the best move depend on the time left); one simulation per confident
    /// step in deterministic worlds, as the paper's code does; a network training step every
    /// 32nd episode (a step at batch 32 costs about 20 ms on a CPU core, while the search
    /// statistics carry most of the learning). In stochastic worlds, Bellman backups over
    /// the observed successors with failure worth 0 (values are then success probabilities,
    /// the network's scale), a sweep of those backups over the whole tree after every
    /// episode, the policy read off by value (among the moves visited at least half as
    /// often as the most visited), more exploration: c = 2 on Q values rescaled to [0, 1]
    /// per node, and the frontier (`search.frontier_discount` = [`FRONTIER_DISCOUNT`]):
    /// toward what the simulator has not answered until a first success, leaves worth their
    /// calibrated chances after it. A (world state, move) pair asked of the simulator
    /// [`ANSWERS_PER_MOVE`] times has its later simulated outcomes drawn from those answers
    /// (`search.answers_per_move`): the search plans on what it has seen, as the
    /// certainty-equivalence planner does, instead of asking again. Once an episode has
    /// succeeded, a stochastic world's step whose root has [`VISIT_CAP`] visits runs one
    /// simulation (`search.visit_cap`).
    Best,
    /// For big maps: `best` with the value-iteration network (`network.architecture`) on
    /// the effect planes (`network.task`: it starts out planning toward what the automaton
    /// needs) and the training it needs to learn on its own: Adam at 0.001 (0.01 unlearns
    /// that start in the first episodes), minibatches of 512 (a step's cost is its sweeps,
    /// one per distinct context, whatever the batch) and four steps an episode.
    Map,
}

impl Preset {
    /// The training configuration of this preset for a world with intended-move
    /// probability `slip`.
    pub fn config(self, slip: f64) -> TrainingConfig {
        let deterministic = slip >= 1.0;
        let mut config = TrainingConfig::default();
        match self {
            Preset::Paper => {
                config.search.c_growth = 1.02;
                config.search.confident_threshold = deterministic.then_some(0.99);
            }
            Preset::Best | Preset::Map => {
                config.search.time_aware = true;
                config.search.answers_per_move = Some(ANSWERS_PER_MOVE);
                config.search.mover_sight = Some(MOVER_SIGHT);
                config.search.confident_threshold = deterministic.then_some(0.99);
                config.train_steps_per_episode = 1.0 / 32.0;
                if !deterministic {
                    config.search.backup = Backup::Bellman;
                    // Why the best preset's differs: with its frontier, below.
                    config.search.extraction = match self {
                        Preset::Best => Extraction::WellVisitedValue,
                        _ => Extraction::Value,
                    };
                    config.search.failure_value = 0.0;
                    config.search.normalize_q = true;
                    config.search.c_puct = 2.0;
                    config.search.sweep = true;
                    config.search.visit_cap = Some(VISIT_CAP);
                }
            }
        }
        // Before the first success the paper's network, trained on failures alone, has
        // nothing to say, and asking it is most of an episode's cost on a big map (50×50
        // warehouse in 120 s: 0.0% with it, 0.946 of the optimum without; the paper's cases
        // all still reach their target, in 0.72× the time). The map preset's network
        // plans toward the task before any training, so it is asked from the start.
        config.search.network_before_success = self != Preset::Best;
        // In slippery worlds the best preset explores toward its frontier and values leaves
        // by their calibrated chances; its policy is then the best valued move among the
        // well visited: the highest Q of all trusted the few answers of rarely tried moves
        // (a 20×20 hazard maze: 0.13–0.92 of the optimum in six runs, 0.98 among the well
        // visited; docs/measurements.md, "The luckiest move beside a frontier").
        if self == Preset::Best && !deterministic {
            config.search.frontier_discount = Some(FRONTIER_DISCOUNT);
        }
        if self == Preset::Map {
            config.network.architecture = crate::network::Architecture::ValueIteration;
            config.network.task = crate::encoding::TaskEncoding::Effects;
            config.network.learning_rate = 0.001;
            config.batch_size = 512;
            config.train_steps_per_episode = 4.0;
        }
        config
    }

    pub fn name(self) -> &'static str {
        match self {
            Preset::Paper => "paper",
            Preset::Best => "best",
            Preset::Map => "map",
        }
    }
}

/// Upper bounds of the settings whose size a peer could otherwise choose to exhaust the
/// memory or the time of the process that runs them (documented in docs/formats.md).
pub const MAX_REPLAY_CAPACITY: usize = 1 << 22;
pub const MAX_BATCH_SIZE: usize = 4096;
pub const MAX_TRAIN_STEPS: f64 = 64.0;
pub const MAX_SAMPLES_PER_INSERT: f64 = 1024.0;
pub const MAX_SIMULATIONS: usize = 100_000;
pub const MAX_FILTERS: usize = 256;
pub const MAX_DENSE: usize = 4096;
pub const MAX_VI_ITERATIONS: usize = 10_000;

impl TrainingConfig {
    /// Refuses settings the training loop cannot run with, naming the setting.
    pub fn validate(&self) -> Result<(), String> {
        let s = &self.search;
        let n = &self.network;
        let checks: [(bool, &str); 22] = [
            (self.max_episodes >= 1, "max_episodes must be at least 1"),
            (self.max_seconds > 0.0, "max_seconds must be positive"),
            (self.target_fraction > 0.0 && self.target_fraction <= 1.0, "target_fraction must be in (0, 1]"),
            (
                (1..=MAX_REPLAY_CAPACITY).contains(&self.replay_capacity),
                "replay_capacity must be at least 1 and at most 2^22",
            ),
            ((1..=MAX_BATCH_SIZE).contains(&self.batch_size), "batch_size must be at least 1 and at most 4096"),
            (
                (0.0..=MAX_TRAIN_STEPS).contains(&self.train_steps_per_episode),
                "train_steps_per_episode must be a number from 0 to 64",
            ),
            (
                self.samples_per_insert.is_none_or(|r| (0.0..=MAX_SAMPLES_PER_INSERT).contains(&r)),
                "samples_per_insert must be a number from 0 to 1024",
            ),
            (self.statistics_every >= 1, "statistics_every must be at least 1"),
            (
                (0.0..=3600.0).contains(&self.statistics_max_seconds),
                "statistics_max_seconds must be a number of seconds from 0 to 3600",
            ),
            (s.c_puct.is_finite() && s.c_puct >= 0.0, "search.c_puct must be a finite number ≥ 0"),
            (s.c_growth > 0.0 && s.c_growth <= 2.0, "search.c_growth must be positive and at most 2"),
            (
                (1..=MAX_SIMULATIONS).contains(&s.simulations),
                "search.simulations must be at least 1 and at most 100000",
            ),
            (s.temperature.is_finite() && s.temperature > 0.0, "search.temperature must be positive"),
            (s.answers_per_move != Some(0), "search.answers_per_move must be at least 1 (or null: always ask)"),
            (
                s.mover_sight.is_none_or(|d| d <= MAX_MOVER_SIGHT),
                "search.mover_sight must be from 0 to 65536 (or null: every mover seen)",
            ),
            (
                s.frontier_discount.is_none_or(|d| d > 0.0 && d <= 1.0),
                "search.frontier_discount must be in (0, 1] (or null: no frontier)",
            ),
            (
                s.success_reward.is_finite() && s.failure_value.is_finite() && s.unknown_leaf_value.is_finite(),
                "search values must be finite",
            ),
            (
                n.learning_rate > 0.0 && n.learning_rate <= 10.0 && (0.0..=10.0).contains(&n.l2),
                "network.learning_rate must be positive and network.l2 ≥ 0, both at most 10",
            ),
            (
                n.conv_filters.iter().all(|f| (1..=MAX_FILTERS).contains(f)),
                "network.conv_filters must each be from 1 to 256",
            ),
            (n.dense.iter().all(|d| (1..=MAX_DENSE).contains(d)), "network.dense widths must each be from 1 to 4096"),
            (
                (1..=MAX_DENSE).contains(&n.vi_hidden)
                    && (ACTIONS..=MAX_FILTERS).contains(&n.vi_channels)
                    && n.vi_iterations <= MAX_VI_ITERATIONS,
                "network.vi_hidden must be from 1 to 4096, network.vi_channels from 4 to 256 and \
                 network.vi_iterations from 0 (rows + columns) to 10000",
            ),
            (n.vi_discount > 0.0 && n.vi_discount < 1.0, "network.vi_discount must be in (0, 1)"),
        ];
        match checks.iter().find(|(ok, _)| !ok) {
            Some((_, message)) => Err(message.to_string()),
            None => Ok(()),
        }
    }

    /// The configuration with one field replaced, named by its dotted path as in
    /// config.json (`search.simulations`, `network.learning_rate`, `batch_size`); the value
    /// is read as JSON, or as a string if it is not JSON.
    pub fn with(&self, path: &str, value: &str) -> Result<TrainingConfig, String> {
        // config.json nests these under `training`: its full names are taken too.
        let names = "those under `training` in a run's config.json";
        crate::setting::replaced(self, path.strip_prefix("training.").unwrap_or(path), value, names)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_are_replaced_by_dotted_path_and_checked() {
        let config = TrainingConfig::default();
        let changed = config.with("search.simulations", "400").unwrap();
        assert_eq!(changed.search.simulations, 400);
        assert!(config.with("search.time_aware", "true").unwrap().search.time_aware);
        assert_eq!(config.with("training.search.simulations", "400").unwrap(), changed, "config.json's full name");
        assert!(config.with("search.simulatons", "4").unwrap_err().contains("no such setting"));
        assert!(config.with("batch_size", "many").unwrap_err().contains("batch_size"));
        assert!(config.validate().is_ok());
        assert!(config.with("batch_size", "0").unwrap().validate().unwrap_err().contains("batch_size"));
        assert!(config.with("search.temperature", "0").unwrap().validate().unwrap_err().contains("temperature"));
        let vi = config.with("network.architecture", "value-iteration").unwrap();
        assert_eq!(vi.network.architecture, crate::network::Architecture::ValueIteration);
        assert!(config.with("network.architecture", "transformer").unwrap_err().contains("network.architecture"));
        for (name, bad) in [("vi_discount", "1"), ("vi_channels", "3"), ("vi_iterations", "10001"), ("vi_hidden", "0")]
        {
            let refused = vi.with(&format!("network.{name}"), bad).unwrap().validate().unwrap_err();
            assert!(refused.contains(&format!("network.{name}")), "{name} = {bad}: {refused}");
        }
    }

    #[test]
    fn presets_differ_as_documented() {
        let paper = Preset::Paper.config(1.0);
        assert_eq!(paper.search.c_growth, 1.02);
        assert_eq!(paper.search.confident_threshold, Some(0.99));
        assert!(!paper.search.time_aware);
        assert_eq!(Preset::Paper.config(0.8).search.confident_threshold, None);
        assert_eq!((paper.search.c_puct, paper.search.simulations, paper.search.temperature), (0.5, 100, 0.2));
        assert_eq!((paper.search.unknown_leaf_value, paper.search.failure_value), (0.6, -0.5));
        let best = Preset::Best.config(0.8);
        assert!(best.search.time_aware && best.search.normalize_q && best.search.sweep);
        assert_eq!((best.search.backup, best.search.extraction), (Backup::Bellman, Extraction::WellVisitedValue));
        assert_eq!(best.search.frontier_discount, Some(FRONTIER_DISCOUNT));
        let deterministic = Preset::Best.config(1.0).search;
        assert_eq!((deterministic.backup, deterministic.frontier_discount), (Backup::Mean, None));
        let map = Preset::Map.config(0.8);
        assert_eq!((map.search.extraction, map.search.frontier_discount), (Extraction::Value, None));
        assert_eq!(map.network.architecture, crate::network::Architecture::ValueIteration);
        assert_eq!((map.network.learning_rate, map.batch_size, map.train_steps_per_episode), (0.001, 512, 4.0));
        assert_eq!(map.network.task, crate::encoding::TaskEncoding::Effects);
        assert_eq!(
            map.search,
            SearchConfig {
                network_before_success: true,
                frontier_discount: None,
                extraction: Extraction::Value,
                ..best.search.clone()
            },
            "the search is best's, but for asking the network from the start, without a frontier"
        );
        assert!(paper.search.network_before_success, "the paper's method asks the network at every leaf");
        assert!(!best.search.network_before_success && !Preset::Best.config(1.0).search.network_before_success);
    }
}
