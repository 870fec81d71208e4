//! Episode generation (Alg. 1): from a start, search at every step, record the step's
//! policy, sample the move from it, until acceptance, the rejecting sink or the horizon.
//!
//! An [`EpisodeGenerator`] needs only the product (the world as a simulator and the
//! automaton), the current network and its own search statistics: what an actor process
//! holds.

use super::config::{Backup, SearchConfig};
use super::exploration::Frontier;
use super::predictor::Predictor;
use super::search::{LeafEvaluator, SWEEP_PASSES, Search, SearchTree, visit_policy};
use super::simulator::Simulator;
use crate::encoding::{Encoder, TaskEncoding};
use crate::network::{ACTIONS, Example, NetworkError, PolicyValueNet};
use crate::product::{Product, ProductState, Semantics};
use crate::world::{Action, CellIndex};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// One step of an episode: where the robot was, how many moves were left, and the
/// search's policy there (the network's policy target).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeStep {
    pub state: ProductState,
    pub remaining: u32,
    pub policy: [f32; ACTIONS],
}

impl EpisodeStep {
    /// Whether the step fits `product` at `horizon`: its state inside the product, fewer
    /// moves left than the horizon, and a policy of probabilities. Steps arrive from actors
    /// and from files; one out of range would index past the encoder's planes.
    pub fn check(&self, product: &Product, horizon: usize) -> Result<(), String> {
        let (worlds, dfas) = (product.world().states(), product.dfa().states());
        if self.state.world as usize >= worlds || self.state.dfa as usize >= dfas {
            return Err(format!("state {:?} is outside the product", self.state));
        }
        if self.remaining as usize >= horizon {
            return Err(format!("{} moves left at horizon {horizon}", self.remaining));
        }
        if !self.policy.iter().all(|p| (0.0..=1.0).contains(p)) {
            return Err(format!("policy {:?} is not a distribution", self.policy));
        }
        Ok(())
    }
}

/// A finished episode and its LTLf reward.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Episode {
    pub start: CellIndex,
    pub steps: Vec<EpisodeStep>,
    /// Whether the trace satisfied the formula (the reward r of Eq. 4.1 is 1 or 0).
    pub success: bool,
    /// Search steps (simulated moves) spent on it.
    pub search_steps: u64,
    /// Calls to the simulator: its played moves and the simulated moves not drawn from
    /// past answers (see `method::simulator`); absent in older logs.
    #[serde(default)]
    pub simulator_calls: u64,
    /// Nodes its search expanded (leaf evaluations by the network).
    #[serde(default)]
    pub expansions: u64,
}

impl Episode {
    /// Training samples: every step with the episode's reward.
    pub fn samples(&self) -> impl Iterator<Item = Sample> + '_ {
        let reward = f32::from(u8::from(self.success));
        self.steps.iter().map(move |step| Sample { step: step.clone(), reward })
    }
}

/// A training example before encoding: a step and its episode's reward. The replay buffer
/// keeps these (a few bytes each) and encodes a minibatch only when it trains.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Sample {
    pub step: EpisodeStep,
    pub reward: f32,
}

impl Sample {
    /// Whether the sample fits `product` at `horizon` (see [`EpisodeStep::check`]), with
    /// a reward of 0 or 1.
    pub fn check(&self, product: &Product, horizon: usize) -> Result<(), String> {
        self.step.check(product, horizon)?;
        if self.reward != 0.0 && self.reward != 1.0 {
            return Err(format!("reward {} is neither 0 nor 1", self.reward));
        }
        Ok(())
    }

    pub fn example(&self, product: &Product, encoder: &Encoder, horizon: usize) -> Example {
        let mut input = vec![0.0; encoder.shape().len()];
        encoder.encode(product, self.step.state, (self.step.remaining as usize, horizon), &mut input);
        Example { input, policy: self.step.policy, reward: self.reward }
    }
}

/// The network as the search's leaf evaluator.
impl LeafEvaluator for Predictor<'_> {
    fn evaluate(&mut self, state: ProductState, remaining: usize) -> Result<([f32; ACTIONS], f32), NetworkError> {
        let prediction = self.predict(state, remaining)?;
        Ok((prediction.policy, prediction.value))
    }
}

/// Generates episodes with persistent search statistics.
pub struct EpisodeGenerator<'a> {
    product: &'a Product,
    horizon: usize,
    semantics: Semantics,
    config: SearchConfig,
    tree: SearchTree,
    simulator: Simulator,
    /// Until a first success, what new leaves are worth and where episodes go
    /// (`search.frontier_discount`).
    frontier: Option<Frontier>,
    encoder: Encoder,
    c_puct: f64,
    seen_success: bool,
    rng: ChaCha8Rng,
}

impl<'a> EpisodeGenerator<'a> {
    /// A generator whose network reads the task as `task` says.
    pub fn new(
        product: &'a Product,
        horizon: usize,
        semantics: Semantics,
        config: SearchConfig,
        task: TaskEncoding,
        seed: u64,
    ) -> Self {
        let tree = SearchTree::new(product, horizon, config.time_aware);
        let encoder = Encoder::new(product, config.time_aware, task);
        let c_puct = config.c_puct;
        let frontier = config.frontier_discount.and_then(|discount| {
            let s = &config;
            Frontier::new(product, semantics, discount, s.unknown_leaf_value, s.success_reward, s.failure_value)
        });
        EpisodeGenerator {
            frontier,
            product,
            horizon,
            semantics,
            simulator: Simulator::new(config.answers_per_move),
            config,
            tree,
            encoder,
            c_puct,
            seen_success: false,
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    /// A generator that goes on from existing statistics (after training: the online
    /// mode of Alg. 1, which searches at every step of a deployed run). It holds no
    /// frontier: one begun afresh knows none of training's answers, and its new leaves
    /// would be worth its optimism where the network's value is known.
    pub fn resume(
        product: &'a Product,
        horizon: usize,
        semantics: Semantics,
        config: SearchConfig,
        task: TaskEncoding,
        tree: SearchTree,
        seed: u64,
    ) -> Self {
        let config = SearchConfig { frontier_discount: None, ..config };
        EpisodeGenerator {
            tree,
            seen_success: true,
            ..EpisodeGenerator::new(product, horizon, semantics, config, task, seed)
        }
    }

    pub fn tree(&self) -> &SearchTree {
        &self.tree
    }

    /// The statistics, for reporting what they learned (see `SearchTree::take_deltas`).
    pub fn tree_mut(&mut self) -> &mut SearchTree {
        &mut self.tree
    }

    pub fn product(&self) -> &'a Product {
        self.product
    }

    pub fn horizon(&self) -> usize {
        self.horizon
    }

    pub fn semantics(&self) -> Semantics {
        self.semantics
    }

    /// The statistics and the encoder, once no more episodes are wanted.
    pub fn into_parts(self) -> (SearchTree, Encoder) {
        (self.tree, self.encoder)
    }

    pub fn encoder(&self) -> &Encoder {
        &self.encoder
    }

    /// Multiplies c by the configured growth (after a smart-start episode).
    pub fn grow_exploration(&mut self) {
        self.c_puct *= self.config.c_growth;
    }

    /// Whether the root is already confidently solved: one simulation will do.
    fn confident(&self, state: ProductState, remaining: usize) -> bool {
        let Some(threshold) = self.config.confident_threshold else {
            return false;
        };
        let Some(stats) = self.tree.get(self.tree.key(self.product, state, remaining)) else {
            return false;
        };
        let policy = visit_policy(stats, self.config.temperature);
        let best = (0..ACTIONS).max_by(|&a, &b| policy[a].total_cmp(&policy[b])).expect("four actions");
        policy[best] > threshold && stats.q(best) > threshold
    }

    /// Plays one episode from `start` with `net` guiding the search.
    pub fn run(&mut self, start: CellIndex, net: &PolicyValueNet) -> Result<Episode, NetworkError> {
        let played = self.run_unless(start, net, &mut |_| false)?;
        Ok(played.expect("an episode nothing abandons ends"))
    }

    /// [`run`](Self::run) with `between_moves` called before every move: it may merge
    /// other statistics into the tree (an actor absorbs what other actors found as soon
    /// as it arrives, not after the episode), and the episode is abandoned (`None`) at the
    /// first move for which it says so (an actor told its experiment has ended).
    pub fn run_unless(
        &mut self,
        start: CellIndex,
        net: &PolicyValueNet,
        between_moves: &mut dyn FnMut(&mut SearchTree) -> bool,
    ) -> Result<Option<Episode>, NetworkError> {
        let mut leaf = Predictor::new(net, &self.encoder, self.product, self.horizon);
        let (mut search_steps, mut expansions) = (0, 0);
        let mut state = self.product.sample_start(start, &mut self.rng);
        let calls_before = self.simulator.calls();
        let mut steps = Vec::new();
        let mut t = 0;
        let success = loop {
            if let Some(success) = self.product.run_outcome(state, self.semantics, self.horizon.saturating_sub(t + 1)) {
                break success;
            }
            if between_moves(&mut self.tree) {
                return Ok(None);
            }
            let remaining = self.horizon - 1 - t;
            let key = self.tree.key(self.product, state, remaining);
            let well_visited = match (self.tree.get(key), self.config.visit_cap) {
                (Some(stats), Some(cap)) => self.seen_success && stats.total_visits() >= cap,
                _ => false,
            };
            let confident = self.confident(state, remaining);
            let simulations = if confident || well_visited { 1 } else { self.config.simulations };
            if let (false, Some(frontier)) = (self.seen_success, &mut self.frontier) {
                frontier.update(self.product, self.semantics, self.simulator.answers());
            }
            let mut search = Search {
                c_puct: self.c_puct,
                seen_success: self.seen_success,
                frontier: self.frontier.as_ref(),
                ..Search::new(self.product, self.semantics, &self.config)
            };
            let policy = search.policy(
                &mut self.tree,
                &mut self.simulator,
                state,
                remaining,
                simulations,
                &mut leaf,
                &mut self.rng,
            )?;
            (search_steps, expansions) = (search_steps + search.steps, expansions + search.expansions);
            steps.push(EpisodeStep { state, remaining: remaining as u32, policy });
            // Before a first success the frontier's optimism is the exploration, and its
            // best move is played (see `Frontier::best_move`).
            let action = match (self.seen_success, &self.frontier) {
                (false, Some(frontier)) => {
                    frontier.best_move(self.product, self.semantics, self.simulator.answers(), state, remaining)
                }
                _ => sample(&policy, &mut self.rng),
            };
            let next = self.simulator.play(self.product.world(), state.world, action, &mut self.rng);
            state = self.product.advance(state, next);
            t += 1;
        };
        self.seen_success |= success;
        if self.seen_success && self.config.network_before_success {
            self.frontier = None; // the network is asked from now on
        }
        // Leaves valued by an older frontier are valued again by the current one: before a
        // first success by its distances, after it by its calibrated chances of success.
        if let Some(frontier) = &mut self.frontier {
            let (product, answers) = (self.product, self.simulator.answers());
            match self.seen_success {
                false => frontier.update(product, self.semantics, answers),
                true => frontier.calibrate(product, self.semantics, answers),
            }
            self.tree.revalue_leaves(product, |s, left| frontier.value(product, s, left));
        }
        if self.config.backup == Backup::Bellman && self.config.sweep {
            self.tree.sweep(self.config.success_reward, self.config.failure_value, SWEEP_PASSES);
        }
        Ok(Some(Episode {
            start,
            steps,
            success,
            search_steps,
            simulator_calls: self.simulator.calls() - calls_before,
            expansions,
        }))
    }
}

/// Samples an action from a distribution over the four moves.
fn sample(policy: &[f32; ACTIONS], rng: &mut impl Rng) -> Action {
    let u: f32 = rng.random::<f32>() * policy.iter().sum::<f32>();
    let mut acc = 0.0;
    for (a, &p) in policy.iter().enumerate() {
        acc += p;
        if u < acc {
            return Action::ALL[a];
        }
    }
    let last = (0..ACTIONS).rev().find(|&a| policy[a] > 0.0).unwrap_or(0);
    Action::ALL[last]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::network::NetworkConfig;
    use crate::world::Case;

    /// The hook is asked before every move, with the live tree (which an actor merges
    /// other actors' statistics into); one that never refuses leaves the episode `run`
    /// plays, and the episode is abandoned at the first move it refuses.
    #[test]
    fn an_episode_stops_at_the_first_move_its_hook_refuses() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../cases/sequential_delivery_0.toml");
        let case = Case::load(&path).unwrap();
        let product = Product::new(case.world.clone(), &case.formula).unwrap();
        let generator = || {
            EpisodeGenerator::new(&product, 30, Semantics::default(), SearchConfig::default(), TaskEncoding::Atoms, 5)
        };
        let net = PolicyValueNet::new(generator().encoder().shape(), &NetworkConfig::default(), 5).unwrap();
        let whole = generator().run(0, &net).unwrap();
        assert!(whole.steps.len() > 3, "a start some moves from the goal");
        let mut sizes = Vec::new();
        let played = generator().run_unless(0, &net, &mut |tree| {
            sizes.push(tree.len());
            false
        });
        assert_eq!(played.unwrap(), Some(whole.clone()));
        assert_eq!(sizes.len(), whole.steps.len(), "asked before every move");
        assert!(sizes[0] == 0 && sizes.windows(2).all(|w| w[0] <= w[1]) && sizes[1] > 0, "the live tree: {sizes:?}");
        let mut asked = 0;
        let abandoned = generator().run_unless(0, &net, &mut |_| {
            asked += 1;
            asked == 3
        });
        assert_eq!(abandoned.unwrap(), None);
        assert_eq!(asked, 3, "not asked again once refused");
    }

    /// Sequential delivery 0 with p = 0.8.
    fn slippery_sequential_delivery() -> Product {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../cases/sequential_delivery_0.toml");
        let case = Case::load(&path).unwrap();
        Product::new(case.world.clone().with_slip(0.8), &case.formula).unwrap()
    }

    /// `count` episodes (T = 30) from the first three starts in turn, by one generator.
    fn episodes(product: &Product, config: SearchConfig, count: usize, seed: u64) -> Vec<Episode> {
        let mut generator = EpisodeGenerator::new(product, 30, Semantics::default(), config, TaskEncoding::Atoms, seed);
        let net = PolicyValueNet::new(generator.encoder().shape(), &NetworkConfig::default(), seed).unwrap();
        (0..count).map(|i| generator.run(i % 3, &net).unwrap()).collect()
    }

    /// Every move played is a call; every simulated move is one too unless the search
    /// draws it from past answers (`answers_per_move`), which then saves most of them.
    #[test]
    fn an_episodes_simulator_calls_are_its_moves_and_the_searchs_asks() {
        let product = slippery_sequential_delivery();
        let played = |answers_per_move| {
            let config = SearchConfig { answers_per_move, ..SearchConfig::default() };
            episodes(&product, config, 6, 3)
        };
        for episode in played(None) {
            assert_eq!(episode.simulator_calls, episode.search_steps + episode.steps.len() as u64);
        }
        let reusing = played(Some(4));
        let (calls, steps): (u64, u64) =
            reusing.iter().map(|e| (e.simulator_calls, e.search_steps)).fold((0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
        assert!(reusing.iter().all(|e| e.simulator_calls >= e.steps.len() as u64), "played moves are calls");
        assert!(calls * 5 < steps, "most simulated moves reuse answers: {calls} calls for {steps} search steps");
    }

    /// The visit cap (one simulation where a step's root is well searched) waits for the
    /// first satisfying episode: before it every step searches in full, since capped, a
    /// long task's exploration starved.
    #[test]
    fn a_visit_cap_applies_only_after_a_satisfying_episode() {
        let product = slippery_sequential_delivery();
        let played = |visit_cap| {
            let config = SearchConfig { visit_cap, ..crate::method::config::Preset::Best.config(0.8).search };
            episodes(&product, config, 12, 7)
        };
        let (capped, free) = (played(Some(1)), played(None));
        let first = free.iter().position(|e| e.success).expect("an episode satisfies the task");
        assert!(first < 11, "episodes after the first success to compare");
        assert_eq!(capped[..=first], free[..=first], "the same episodes up to the first success");
        let steps = |episodes: &[Episode]| episodes.iter().map(|e| e.search_steps).sum::<u64>();
        let (after_capped, after_free) = (steps(&capped[first + 1..]), steps(&free[first + 1..]));
        assert!(
            after_capped * 2 < after_free,
            "after it, capped steps search less: {after_capped} against {after_free}"
        );
    }

    /// The frontier (`search.frontier_discount`) brings the first satisfying episode of a
    /// generated maze with three targets sooner than a constant optimism does: before it,
    /// episodes from far starts wandered until the horizon.
    #[test]
    fn a_frontier_brings_the_first_success_sooner_on_a_generated_maze() {
        use crate::generate::{Family, GenerateSpec, generate};
        let spec = GenerateSpec { targets: Some(3), ..GenerateSpec::new(Family::Maze, 20, 5) };
        let case = generate(&spec).unwrap().case;
        let product = Product::new(case.world.clone(), &case.formula).unwrap();
        let starts = product.world().starts();
        const EPISODES: usize = 30;
        let first_success = |frontier_discount| {
            let config = SearchConfig { frontier_discount, ..crate::method::config::Preset::Best.config(0.8).search };
            let mut generator =
                EpisodeGenerator::new(&product, case.horizon, case.semantics, config, TaskEncoding::Atoms, 11);
            let net = PolicyValueNet::new(generator.encoder().shape(), &NetworkConfig::default(), 11).unwrap();
            (0..EPISODES).position(|i| generator.run(starts[i * 7919 % starts.len()], &net).unwrap().success)
        };
        let with = first_success(Some(0.99)).expect("an episode with the frontier satisfies the task");
        let without = first_success(None);
        assert!(without.is_none_or(|without| with < without), "first success {with} with it, {without:?} without");
    }
}
