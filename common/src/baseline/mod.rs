//! The peers ours is compared with, learning on the same product MDP, with the same
//! simulator ([`crate::world::World::sample`]), the same candidate starts and horizons,
//! and scored by the same referee ([`crate::referee`]):
//!
//! - [`csrl`]: Q-learning on the product with CSRL's reward and schedules (Bozkurt et al.).
//! - [`crm`]: tabular Q-learning with counterfactual experiences for every automaton state
//!   (Toro Icarte et al.'s CRM).
//! - [`dqn`]: deep Q-learning with our encoding and trunk, the deep model-free peer.
//! - [`model`]: certainty-equivalence planning on a model estimated from samples, the
//!   strongest peer where the world can be enumerated.
//!
//! Our minimal DFA stands in for CSRL's limit-deterministic Büchi automaton and for CRM's
//! reward machine: on finite traces a DFA is the exact automaton, and it has no epsilon
//! moves. The two Q-learners learn a stationary policy — one move per product state, read
//! off greedily — which [`crate::method::policy::StationaryPolicy`] plays; the planner a
//! time-indexed one. Either is saved as a [`PolicyTable`].
//!
//! The loop around the Q-learners ([`learn`]) is shared: uniformly random candidate starts
//! (a learner cannot know which starts can succeed without the model), episodes of at most
//! T states that end where the run ends, a budget of episodes, steps or seconds, and a
//! check of the greedy policy by the referee at growing intervals (`checks.rs`), which
//! records when it first met the same target as ours and, if asked, ends the run there.

mod checks;
pub mod crm;
pub mod csrl;
pub mod dqn;
pub mod model;

use crate::method::policy::{PolicyTable, StationaryPolicy};
use crate::method::training::Scoring;
use crate::network::NetworkError;
use crate::product::{Product, ProductState, Semantics, Status};
use crate::solver;
use crate::world::{Action, CellIndex};
use checks::Referee;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::time::{Duration, Instant};

/// Which baseline.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    Csrl,
    Crm,
    /// Certainty-equivalence planning ([`model`]).
    Model,
    /// Deep Q-learning ([`dqn`]).
    Dqn,
}

impl Method {
    pub fn name(self) -> &'static str {
        match self {
            Method::Csrl => "csrl",
            Method::Crm => "crm",
            Method::Model => "model",
            Method::Dqn => "dqn",
        }
    }

    /// The budget behind the published numbers: CSRL 3 million episodes, CRM 100,000 steps;
    /// the planner, unpublished, 10 million simulator calls (its own rule stops it sooner);
    /// DQN, unpublished here, 200,000 steps (Mnih et al. used 50 million frames on Atari).
    pub fn published_budget(self) -> Budget {
        match self {
            Method::Csrl => Budget::Episodes(3_000_000),
            Method::Crm => Budget::Steps(100_000),
            Method::Model => Budget::Steps(10_000_000),
            Method::Dqn => Budget::Steps(200_000),
        }
    }
}

/// Everything that defines a baseline run besides the case file: what a baseline run
/// directory's baseline.json holds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaselineConfig {
    /// The case's name.
    pub case: String,
    pub method: Method,
    pub slip: f64,
    pub horizon: usize,
    pub semantics: Semantics,
    pub settings: RunSettings,
    #[serde(default)]
    pub csrl: csrl::CsrlConfig,
    #[serde(default)]
    pub crm: crm::CrmConfig,
    #[serde(default)]
    pub model: model::ModelConfig,
    #[serde(default)]
    pub dqn: dqn::DqnConfig,
}

impl BaselineConfig {
    /// `method` on `case` at intended-move probability `slip` and `horizon`, with the
    /// case's semantics, the method's published constants, and `target_fraction` of the
    /// optimum as the stochastic target.
    pub fn new(
        case: &crate::world::Case,
        method: Method,
        slip: f64,
        horizon: usize,
        settings: RunSettings,
        target_fraction: f64,
    ) -> BaselineConfig {
        BaselineConfig {
            case: case.name.clone(),
            method,
            slip,
            horizon,
            semantics: case.semantics,
            settings: RunSettings { target_fraction, ..settings },
            csrl: csrl::CsrlConfig::default(),
            crm: crm::CrmConfig::default(),
            model: model::ModelConfig::default(),
            dqn: dqn::DqnConfig::default(),
        }
    }

    /// The configuration with one of a peer's constants replaced, named by its dotted path
    /// as in baseline.json (`dqn.discount`, `crm.learning_rate`, `model.tolerance`); the
    /// value is read as JSON. Only the constants are settable: the task and the budget have
    /// flags of their own.
    pub fn with(&self, path: &str, value: &str) -> Result<BaselineConfig, String> {
        let names = "those under csrl, crm, model and dqn in a baseline run's baseline.json";
        if !["csrl.", "crm.", "model.", "dqn."].iter().any(|peer| path.starts_with(peer)) {
            return Err(format!("`{path}`: no such setting (the names are {names})"));
        }
        crate::setting::replaced(self, path, value, names)
    }

    /// Refuses constants a peer cannot learn with, naming the setting.
    pub fn validate(&self) -> Result<(), String> {
        let unit = |name: &str, v: f64, zero: bool| {
            let ok = if zero { (0.0..=1.0).contains(&v) } else { v > 0.0 && v <= 1.0 };
            if ok { Ok(()) } else { Err(format!("{name} {v}: must be in {}, 1]", if zero { "[0" } else { "(0" })) }
        };
        let (c, r, m) = (&self.csrl, &self.crm, &self.model);
        unit("csrl.discount", c.discount, false)?;
        unit("csrl.discount_accepting", c.discount_accepting, false)?;
        unit("csrl.rate_floor", c.rate_floor, false)?;
        unit("csrl.exploration_floor", c.exploration_floor, true)?;
        if !(c.decay.is_finite() && c.decay >= 0.0) {
            return Err(format!("csrl.decay {}: must be finite and at least 0", c.decay));
        }
        unit("crm.learning_rate", r.learning_rate, false)?;
        unit("crm.exploration", r.exploration, true)?;
        unit("crm.discount", r.discount, false)?;
        if !r.initial_value.is_finite() {
            return Err(format!("crm.initial_value {}: must be finite", r.initial_value));
        }
        if !(1..=model::MAX_INITIAL_SAMPLES).contains(&m.initial_samples) {
            return Err(format!(
                "model.initial_samples {}: must be in 1..={}",
                m.initial_samples,
                model::MAX_INITIAL_SAMPLES
            ));
        }
        if !(m.tolerance > 0.0 && m.tolerance < 1.0) {
            return Err(format!("model.tolerance {}: must be in (0, 1)", m.tolerance));
        }
        if !(m.confidence > 0.0 && m.confidence < 1.0) {
            return Err(format!("model.confidence {}: must be in (0, 1)", m.confidence));
        }
        self.dqn.validate()
    }

    /// Learns on `product` (built with this configuration's slip), calling `on_check`
    /// after every check of the greedy policy. DQN's network can fail, and a product too
    /// large for the referee's layers (whose tables the Q-learners could not hold either:
    /// 32 bytes a state) is refused before anything is allocated.
    pub fn run(&self, product: &Product, on_check: &mut dyn FnMut(&Check)) -> Result<BaselineOutcome, NetworkError> {
        let (horizon, semantics) = (self.horizon, self.semantics);
        solver::check_layers(product)?;
        match self.method {
            Method::Csrl => {
                let mut learner = csrl::Csrl::new(product, semantics, self.csrl.clone());
                Ok(learn(product, horizon, semantics, &self.settings, &mut learner, on_check)?)
            }
            Method::Crm => {
                let mut learner = crm::Crm::new(product, semantics, self.crm.clone());
                Ok(learn(product, horizon, semantics, &self.settings, &mut learner, on_check)?)
            }
            Method::Model => Ok(model::plan(product, horizon, semantics, &self.settings, &self.model, on_check)),
            Method::Dqn => dqn::learn(product, horizon, semantics, &self.settings, &self.dqn, on_check),
        }
    }
}

/// How long a baseline learns.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Budget {
    /// This many episodes (CSRL's K; its published runs use 3 million).
    Episodes(u64),
    /// This many simulated steps, i.e. simulator calls (CRM's published runs use 100,000).
    Steps(u64),
    /// This many seconds of learning (checks of the policy excluded). The schedules then
    /// run on the fraction of the time used, and the run depends on the machine's speed.
    Seconds(f64),
}

impl Budget {
    /// The fraction of the budget used, in [0, 1] (1: spent).
    fn used(&self, episodes: u64, steps: u64, seconds: f64) -> f64 {
        let fraction = match *self {
            Budget::Episodes(k) => episodes as f64 / k.max(1) as f64,
            Budget::Steps(n) => steps as f64 / n.max(1) as f64,
            Budget::Seconds(s) => seconds / s,
        };
        fraction.min(1.0)
    }
}

impl std::fmt::Display for Budget {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Budget::Episodes(k) => write!(f, "{k} episodes"),
            Budget::Steps(n) => write!(f, "{n} steps"),
            Budget::Seconds(s) => write!(f, "{s:.2} s"),
        }
    }
}

/// What every baseline run shares.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunSettings {
    pub seed: u64,
    pub budget: Budget,
    /// Stochastic worlds: stop once the greedy policy reaches this fraction of the optimum
    /// (ours uses the same). Deterministic worlds stop when every valid start is solved.
    pub target_fraction: f64,
    /// Whether the world is deterministic (then the target is every valid start solved).
    pub deterministic: bool,
    /// Stop once the target is met (as ours does), or spend the whole budget (as the
    /// published baselines do) and report the first time it was met.
    #[serde(default = "yes")]
    pub stop_at_target: bool,
    /// Check the policy after episode `e` when `e` reaches the next check, which then grows
    /// by this factor (at least one episode).
    pub check_growth: f64,
}

impl RunSettings {
    pub fn new(seed: u64, budget: Budget, slip: f64) -> RunSettings {
        RunSettings {
            seed,
            budget,
            target_fraction: 0.98,
            deterministic: slip >= 1.0,
            stop_at_target: true,
            check_growth: 1.2,
        }
    }
}

impl RunSettings {
    /// Whether `success` meets the target, given the optimum (the referee's test). A task
    /// no start can succeed at (optimum 0) has no target to meet.
    pub fn target_met(&self, success: f64, optimum: f64) -> bool {
        if optimum <= 0.0 {
            false
        } else if self.deterministic {
            success >= 1.0 - 1e-12
        } else {
            success >= self.target_fraction * optimum
        }
    }
}

fn yes() -> bool {
    true
}

/// One check of the greedy policy.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Check {
    pub episodes: u64,
    pub steps: u64,
    /// Seconds of learning so far.
    pub seconds: f64,
    /// Success probability, averaged over the valid starts: exact, or sampled where the
    /// policy is a network's and the table does not fit (`scoring` says which).
    pub success_exact: f64,
    #[serde(default)]
    pub scoring: Scoring,
}

/// Why a baseline run ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BaselineStop {
    /// The greedy policy reached the target.
    Target,
    /// The budget ran out first.
    Budget,
    /// The learner's own rule: its estimate stopped moving (the planner).
    Converged,
    /// No start can succeed at this horizon: nothing to learn.
    NoValidStart,
}

impl BaselineStop {
    /// Why the learner stopped, in words (for the terminal).
    pub fn describe(self) -> &'static str {
        match self {
            BaselineStop::Target => "the target was reached",
            BaselineStop::Budget => "the budget ran out",
            BaselineStop::Converged => "its estimate stopped moving",
            BaselineStop::NoValidStart => "no start can succeed at this horizon",
        }
    }
}

/// The result of a baseline run.
#[derive(Clone, Debug, PartialEq)]
pub struct BaselineOutcome {
    /// The learned policy: stationary (time slots 1) or time-indexed.
    pub table: PolicyTable,
    pub episodes: u64,
    pub steps: u64,
    /// Seconds of learning (checks excluded).
    pub seconds: f64,
    /// Seconds spent checking the policy.
    pub seconds_checking: f64,
    pub success_exact: f64,
    /// How the last check found `success_exact`.
    pub scoring: Scoring,
    pub optimum: f64,
    pub valid_starts: Vec<CellIndex>,
    pub stop: BaselineStop,
    /// The first check that met the target.
    pub solved_at: Option<Check>,
    /// Every check, in order; the last one is the final policy's.
    pub checks: Vec<Check>,
    /// The planner's own estimate of its policy's success (mean over the starts it
    /// believes can succeed); `None` for learners without a model.
    pub estimated_value: Option<f64>,
    /// A deep learner's network; `None` for the tabular ones.
    pub network: Option<TrainedNetwork>,
}

/// A deep learner's network at the end of its run.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainedNetwork {
    /// The weights, as safetensors bytes.
    pub weights: Vec<u8>,
    /// Adam steps taken.
    pub training_steps: u64,
}

/// A tabular learner: how it picks a move and what it learns from one simulated step. The
/// loop in [`learn`] does the rest.
pub trait StepLearner {
    /// The move in `state` (exploring), with `used` of the budget spent.
    fn choose(&mut self, state: ProductState, used: f64, rng: &mut ChaCha8Rng) -> Action;
    /// Learns from the step `state --action--> next`.
    fn learn(&mut self, state: ProductState, action: Action, next: ProductState, used: f64);
    /// The greedy move of every product state, by index.
    fn greedy(&self) -> Vec<Action>;
    /// Whether the learner has values of its own for the state of dense index `index`
    /// (elsewhere its greedy move is `Up`, the first among equals, which a saved table
    /// gives where it has no row): the saved table keeps only these rows.
    fn learned(&self, index: usize) -> bool;
}

/// Action values of every product state, `[index * 4 + action]`.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct QTable {
    values: Vec<f64>,
    initial: f64,
}

impl QTable {
    pub(crate) fn new(states: usize, initial: f64) -> QTable {
        QTable { values: vec![initial; states * 4], initial }
    }

    /// Whether any of the state's values moved from the initial one.
    pub(crate) fn learned(&self, index: usize) -> bool {
        self.row(index).iter().any(|&v| v != self.initial)
    }

    #[inline]
    pub(crate) fn row(&self, index: usize) -> &[f64] {
        &self.values[index * 4..index * 4 + 4]
    }

    #[inline]
    pub(crate) fn max(&self, index: usize) -> f64 {
        self.row(index).iter().copied().fold(f64::NEG_INFINITY, f64::max)
    }

    /// The first action of highest value (numpy's argmax).
    #[inline]
    pub(crate) fn argmax(&self, index: usize) -> Action {
        Action::first_best(self.row(index))
    }

    /// An action of highest value, ties broken uniformly at random.
    #[inline]
    pub(crate) fn argmax_random(&self, index: usize, rng: &mut ChaCha8Rng) -> Action {
        let row = self.row(index);
        let best = self.max(index);
        let ties = row.iter().filter(|&&v| v == best).count();
        let pick = if ties == 1 { 0 } else { rng.random_range(0..ties) };
        let a = (0..4).filter(|&a| row[a] == best).nth(pick).expect("pick < ties");
        Action::ALL[a]
    }

    #[inline]
    pub(crate) fn update(&mut self, index: usize, action: Action, target: f64, rate: f64) {
        let q = &mut self.values[index * 4 + action as usize];
        *q += rate * (target - *q);
    }

    pub(crate) fn greedy(&self) -> Vec<Action> {
        (0..self.values.len() / 4).map(|i| self.argmax(i)).collect()
    }
}

/// ε-greedy exploration over a Q-table.
#[inline]
pub(crate) fn explore(q: &QTable, index: usize, epsilon: f64, random_ties: bool, rng: &mut ChaCha8Rng) -> Action {
    if rng.random::<f64>() < epsilon {
        Action::ALL[rng.random_range(0..4)]
    } else if random_ties {
        q.argmax_random(index, rng)
    } else {
        q.argmax(index)
    }
}

/// The automaton states a run can be in, i.e. not ended (a status depends on the automaton
/// state alone): where counterfactual experiences replay a world step from.
pub(crate) fn live_automaton_states(product: &Product, semantics: Semantics) -> Vec<u32> {
    (0..product.dfa().states() as u32)
        .filter(|&q| product.status(ProductState { world: 0, dfa: q }, semantics) == Status::Running)
        .collect()
}

/// Runs `learner` on `product` at `horizon` until the target or the budget, calling
/// `on_check` after every check of the greedy policy.
pub fn learn(
    product: &Product,
    horizon: usize,
    semantics: Semantics,
    settings: &RunSettings,
    learner: &mut dyn StepLearner,
    on_check: &mut dyn FnMut(&Check),
) -> Result<BaselineOutcome, solver::LayersTooLarge> {
    assert!(horizon >= 1, "a trajectory has at least one state");
    let mut referee = Referee::new(product, horizon, semantics, settings.seed)?;
    let best = referee.optimum;
    let met = |success: f64| settings.target_met(success, best);
    let candidates = product.world().starts();
    let mut rng = ChaCha8Rng::seed_from_u64(settings.seed);
    let (mut episodes, mut steps) = (0u64, 0u64);
    let mut learning = Duration::ZERO;
    let mut next_check = 1u64;
    let stop = loop {
        if referee.valid.is_empty() {
            // Nothing can succeed: the referee ends the benchmark run before it starts.
            break BaselineStop::NoValidStart;
        }
        let started = Instant::now();
        let used = settings.budget.used(episodes, steps, learning.as_secs_f64());
        if used >= 1.0 {
            break BaselineStop::Budget;
        }
        let start = candidates[rng.random_range(0..candidates.len())];
        let mut state = product.sample_start(start, &mut rng);
        for _ in 1..horizon {
            if product.status(state, semantics) != Status::Running {
                break;
            }
            let action = learner.choose(state, used, &mut rng);
            let next = product.advance(state, product.world().sample(state.world, action, &mut rng));
            learner.learn(state, action, next, used);
            state = next;
            steps += 1;
            if matches!(settings.budget, Budget::Steps(n) if steps >= n) {
                break;
            }
        }
        episodes += 1;
        learning += started.elapsed();
        if episodes >= next_check {
            next_check = (episodes as f64 * settings.check_growth).ceil().max(episodes as f64 + 1.0) as u64;
            let actions = learner.greedy();
            let check = referee
                .check_table(&actions, Check { episodes, steps, seconds: learning.as_secs_f64(), ..Check::default() });
            on_check(&check);
            if settings.stop_at_target && met(check.success_exact) {
                break BaselineStop::Target;
            }
        }
    };
    let actions = learner.greedy();
    let last = Check { episodes, steps, seconds: learning.as_secs_f64(), ..Check::default() };
    if let Some(check) = referee.final_table_check(&actions, last) {
        on_check(&check);
    }
    let table = StationaryPolicy::new(product, actions).table(semantics, |i| learner.learned(i));
    Ok(referee.outcome(table, (episodes, steps, learning), stop, &met, None))
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::ltlf::parse;
    use crate::world::{CellSpec, World};

    /// A 1×n corridor with `g` at the right end and starts everywhere else.
    pub(crate) fn corridor(n: usize, slip: f64) -> Product {
        let mut cells = vec![CellSpec::default(); n];
        cells[n - 1].labels = vec![0];
        let world = World::new(1, n, cells, vec!["g".into()], vec![], slip, (0..n - 1).collect());
        Product::new(world, &parse("F g").unwrap()).unwrap()
    }

    /// A 1×3 row with `a` in the middle, `b` at the right end, the start at the left, and
    /// the task `F (a & F b)`: three live automaton states on one walk to the right.
    pub(crate) fn a_then_b() -> Product {
        let mut cells = vec![CellSpec::default(); 3];
        cells[1].labels = vec![0];
        cells[2].labels = vec![1];
        let world = World::new(1, 3, cells, vec!["a".into(), "b".into()], vec![], 1.0, vec![0]);
        Product::new(world, &parse("F (a & F b)").unwrap()).unwrap()
    }

    #[test]
    fn peer_constants_are_replaced_by_name_and_checked() {
        let case = crate::world::Case::parse(CORRIDOR_CASE, "c.toml", "c").unwrap();
        let settings = RunSettings::new(0, Budget::Steps(10), 1.0);
        let config = BaselineConfig::new(&case, Method::Dqn, 1.0, 5, settings, 0.98);
        assert!(config.validate().is_ok());
        let changed = config.with("dqn.discount", "0.9").unwrap();
        assert_eq!(changed.dqn.discount, 0.9);
        assert_eq!(config.with("crm.learning_rate", "0.25").unwrap().crm.learning_rate, 0.25);
        assert!(config.with("dqn.discont", "0.9").unwrap_err().contains("no such setting"));
        assert!(config.with("horizon", "9").unwrap_err().contains("no such setting"), "the task has flags");
        assert!(config.with("dqn.batch", "many").unwrap_err().contains("dqn.batch"));
        let refused = |path, value| config.with(path, value).unwrap().validate().unwrap_err();
        assert!(refused("dqn.discount", "1.5").contains("dqn.discount"));
        assert!(refused("crm.discount", "0").contains("crm.discount"));
        assert!(refused("csrl.exploration_floor", "-1").contains("csrl.exploration_floor"));
        assert!(refused("model.initial_samples", "0").contains("model.initial_samples"));
        assert!(refused("model.tolerance", "1").contains("model.tolerance"));
    }

    const CORRIDOR_CASE: &str =
        "name = \"c\"\nformula = \"F g\"\nhorizon = 5\nslip = 1.0\nmap = \". g\"\n[legend]\ng = \"g\"\n";

    #[test]
    fn budgets_report_the_fraction_used() {
        assert_eq!(Budget::Episodes(10).used(5, 999, 9.0), 0.5);
        assert_eq!(Budget::Steps(100).used(5, 25, 9.0), 0.25);
        assert_eq!(Budget::Seconds(2.0).used(5, 25, 3.0), 1.0);
    }

    #[test]
    fn argmax_takes_the_first_best_and_random_ties_reach_every_best() {
        let mut q = QTable::new(1, 0.0);
        q.update(0, Action::Down, 1.0, 1.0);
        q.update(0, Action::Left, 1.0, 1.0);
        assert_eq!(q.argmax(0), Action::Down);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let picks: std::collections::HashSet<Action> = (0..64).map(|_| q.argmax_random(0, &mut rng)).collect();
        assert_eq!(picks, [Action::Down, Action::Left].into_iter().collect());
    }
}
