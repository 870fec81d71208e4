//! Deep Q-learning on the product (Mnih et al. 2015, with van Hasselt et al.'s double Q
//! targets): the deep model-free peer, the one that can follow us to worlds no table holds.
//!
//! It sees what ours sees: the same encoding of a product state and the same kind of trunk
//! ([`QNetwork`]: the paper's convolutions, wider dense layers, see
//! [`DqnConfig::network`]), with a Q head in place of the policy and value heads. A move's value is
//! the discounted chance of success from there: reward 1 on acceptance, 0 on failure, γ per
//! move. By default its input does not hold the moves left and γ = 0.9 (CRM's): with the
//! time as an input and no discount — a move valued by its success probability alone, as
//! ours values it — it never learned the office world at p = 1 (0% after 100,000 steps in
//! every variant tried); blind to time with γ = 0.9 it learned it on one seed of three
//! (docs/measurements.md, "DQN, third pass"), and with today's wider dense layers on each
//! of three ("fifth pass"). Blind to time, a run cut by the horizon is
//! not a failure but bootstraps from where it was cut, since to such a network that state is
//! the same with time to spare (docs/measurements.md, "DQN, fourth pass").
//!
//! The loop: episodes from uniformly random candidate starts, moves ε-greedy with ε falling
//! linearly from 1 to `epsilon_end` over the first `exploration` of the budget; every step
//! enters a replay buffer as an n-step transition (the outcome when the run ends within n
//! moves, else the state n moves later); after `warmup` transitions, one Adam step on a
//! uniform minibatch every `train_every` moves, towards `target = Q_target(s', argmax_a
//! Q(s', a))`; the target network copies the online one every `target_every` training steps.
//! The referee scores the greedy policy at growing intervals, as for the tabular peers:
//! exactly where the whole table fits, else (worlds with movers) by sampled runs.

use super::{BaselineOutcome, BaselineStop, Check, Referee, RunSettings, TrainedNetwork};
use crate::encoding::Encoder;
use crate::method::policy::{Policy, PolicyTable};
use crate::network::{ACTIONS, NetworkConfig, NetworkError, QNetwork, success_probability};
use crate::product::{Product, ProductState, Semantics, Status};
use crate::world::{Action, WorldState};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rustc_hash::FxHashMap as HashMap;
use serde::{Deserialize, Serialize};
use std::time::{Duration, Instant};

/// DQN's constants: the usual ones (Mnih et al., scaled to these worlds) where they worked,
/// else what was measured to work on deterministic sequential delivery (docs/measurements.md).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DqnConfig {
    /// The trunk and Adam's settings: the paper's two convolutions, dense layers of 128
    /// and 64 (the paper's 32 and 16 are too few for one network to hold every automaton
    /// state's values: on the office world, seed 2, they collapsed to one value for most
    /// states, 0% of the starts after 200,000 steps in every variant tried, against 92.7%
    /// with 128 and 64 and 95.5% with 64 and 32), a learning rate of 3·10⁻³ and no L2
    /// penalty (with ours, 10⁻³ and 10⁻⁴, every action value sank towards 0 and the greedy
    /// policy solved no start).
    pub network: NetworkConfig,
    pub batch: usize,
    /// Transitions the replay buffer keeps (the oldest go first).
    pub replay: usize,
    /// Transitions collected before the first training step.
    pub warmup: usize,
    /// Moves between training steps.
    pub train_every: usize,
    /// Training steps between copies of the online network into the target network.
    pub target_every: usize,
    /// Moves summed before bootstrapping along the run (1: one-step Q-learning).
    pub n_step: usize,
    /// Whether the moves left are an input plane, as in ours (see [`crate::encoding`]).
    /// Without them the network values a state for any time left, and `discount` should be
    /// below 1.
    pub time_aware: bool,
    /// γ: a success k moves away is worth γ^(k−1). At 1 moves are valued by their success
    /// probability alone, so that, with time to spare, a move into a wall ties with one that
    /// makes progress.
    pub discount: f64,
    /// Also replay every world step from every other automaton state a run can be in
    /// (CRM's counterfactual experiences, Toro Icarte et al. 2022, one-step): without them
    /// ε-greedy runs almost never meet a sparse task's reward (none in 400 random episodes of
    /// deterministic sequential delivery).
    pub counterfactual: bool,
    /// β in a prior on every value: a state whose automaton is d letters from acceptance
    /// starts at β^d, a fixed logit the network learns the rest on top of (0: none). It is
    /// Wiewiora's (2003) form of potential-based shaping (Ng et al. 1999), which leaves the
    /// best policy unchanged: with β below γ, a move that advances the task is valued above
    /// one that waits, before any run has succeeded. Reward machines use the same shaping
    /// (Toro Icarte et al. 2022). With it, ε over a tenth and the horizon bootstrapped,
    /// twelve deterministic paper cases learned 1.1 to 7 times sooner (median 2.9) and craft
    /// task 9 reached 88.5% (0% without the prior; docs/measurements.md, "DQN, fourth
    /// pass"). With the paper's narrow dense layers it seemed to cost on the office world at
    /// p = 0.8 (0% after 100,000 steps against 42.9%); with today's wider ones it scores 49.8%
    /// there ("fifth pass"). Refused unless below γ.
    pub progress_prior: f64,
    /// The fraction of the budget over which ε falls from 1 to `epsilon_end`: a tenth, since
    /// with the prior the greedy moves already head for the task's next letter (β = 0.7 on
    /// craft task 9: over half the budget 0% for 200,000 steps, over a tenth 79.5%).
    pub exploration: f64,
    pub epsilon_end: f64,
    /// The fraction of Adam's learning rate left at the end of the budget, reached
    /// linearly from the start (1: constant). At a constant 3·10⁻³ the greedy policy swung
    /// between checks long after ε had settled (the office world, seed 2, dense layers of
    /// 128 and 64: 80%, 99.1%, 86.4%, 92.7% of the starts from 73 k to 200 k steps).
    pub final_learning_rate: f64,
    /// Checks of the greedy policy: after episode e the next is at e × this.
    pub check_growth: f64,
}

impl Default for DqnConfig {
    fn default() -> Self {
        DqnConfig {
            network: NetworkConfig { learning_rate: 3e-3, l2: 0.0, dense: [128, 64], ..NetworkConfig::default() },
            batch: 32,
            replay: 50_000,
            warmup: 1_000,
            train_every: 4,
            target_every: 250,
            n_step: 5,
            time_aware: false,
            discount: 0.9,
            counterfactual: true,
            progress_prior: 0.4,
            exploration: 0.1,
            epsilon_end: 0.05,
            final_learning_rate: 0.1,
            check_growth: 1.5,
        }
    }
}

impl DqnConfig {
    /// Refuses constants the loop cannot run with, naming the field.
    pub fn validate(&self) -> Result<(), String> {
        let positive = [
            ("batch", self.batch),
            ("replay", self.replay),
            ("train_every", self.train_every),
            ("target_every", self.target_every),
            ("n_step", self.n_step),
        ];
        if let Some((name, _)) = positive.iter().find(|(_, v)| *v == 0) {
            return Err(format!("dqn.{name} must be at least 1"));
        }
        if self.batch > 4096 || self.replay > 10_000_000 {
            return Err("dqn.batch is at most 4096 and dqn.replay at most 10,000,000".into());
        }
        if !(self.exploration > 0.0 && self.exploration <= 1.0) {
            return Err(format!("dqn.exploration {}: a fraction of the budget in (0, 1]", self.exploration));
        }
        if !(self.discount > 0.0 && self.discount <= 1.0) {
            return Err(format!("dqn.discount {}: must be in (0, 1]", self.discount));
        }
        if !(0.0..1.0).contains(&self.progress_prior) {
            return Err(format!("dqn.progress_prior {}: must be in [0, 1) (0: no prior)", self.progress_prior));
        }
        if self.progress_prior >= self.discount {
            return Err(format!(
                "dqn.progress_prior {} must be below dqn.discount {}: else waiting is worth as much as advancing",
                self.progress_prior, self.discount
            ));
        }
        if !(self.final_learning_rate > 0.0 && self.final_learning_rate <= 1.0) {
            return Err(format!("dqn.final_learning_rate {}: a fraction in (0, 1]", self.final_learning_rate));
        }
        if !(0.0..=1.0).contains(&self.epsilon_end) {
            return Err(format!("dqn.epsilon_end {}: a probability", self.epsilon_end));
        }
        if !(self.check_growth > 1.0 && self.check_growth.is_finite()) {
            return Err(format!("dqn.check_growth {}: must be above 1", self.check_growth));
        }
        Ok(())
    }

    /// ε with `used` of the budget spent.
    fn epsilon(&self, used: f64) -> f64 {
        let fraction = (used / self.exploration).min(1.0);
        1.0 - (1.0 - self.epsilon_end) * fraction
    }

    /// Adam's learning rate with `used` of the budget spent.
    fn learning_rate(&self, used: f64) -> f64 {
        self.network.learning_rate * (1.0 - (1.0 - self.final_learning_rate) * used.min(1.0))
    }
}

/// One replayed n-step transition: from `state` with `remaining` moves left, `action`, then
/// either the run's outcome (`next` is `None`) or the state it was in n moves later; the
/// target is `scale` times that outcome or that state's value (the discount of the moves).
#[derive(Clone, Copy, Debug)]
struct Transition {
    state: ProductState,
    remaining: u32,
    action: u8,
    outcome: f32,
    next: Option<(ProductState, u32)>,
    scale: f32,
}

/// Where following the automaton along a run's world states led (see [`Dqn::walk`]).
struct Walked {
    /// The run's outcome, if it ended on the way.
    outcome: f32,
    /// Else the state to bootstrap from, with the moves left there.
    next: Option<(ProductState, u32)>,
    /// Moves taken.
    moves: u32,
}

/// The greedy policy of a Q network: the move of highest value (the first among equals),
/// with the moves left on the network's time scale, each answer computed once.
pub struct QPolicy<'a> {
    product: &'a Product,
    encoder: &'a Encoder,
    net: &'a QNetwork,
    /// The horizon the network learned at; more moves left than that read as its full horizon.
    train_horizon: usize,
    memo: HashMap<(usize, u32), Action>,
    input: Vec<f32>,
}

impl<'a> QPolicy<'a> {
    pub fn new(product: &'a Product, encoder: &'a Encoder, net: &'a QNetwork, train_horizon: usize) -> QPolicy<'a> {
        let input = vec![0.0; encoder.shape().len()];
        QPolicy { product, encoder, net, train_horizon, memo: HashMap::default(), input }
    }

    /// Every answer given so far, as a table (what a run saves): time-indexed, or
    /// stationary (one slot) for a network blind to time, whose answer holds at every time.
    pub fn table(&self) -> PolicyTable {
        let slots = if self.encoder.time_aware() { self.train_horizon } else { 1 };
        let rows =
            self.memo.iter().map(|(&(index, remaining), &a)| (self.product.state_at(index), remaining as usize, a));
        PolicyTable::from_actions(self.product, slots, rows)
    }
}

impl QPolicy<'_> {
    /// Where an answer is kept: the state's index and the moves left on the network's time
    /// scale (blind to time, one answer serves every time left).
    fn key(&self, state: ProductState, remaining: usize) -> (usize, u32) {
        let remaining = if self.encoder.time_aware() { remaining.min(self.train_horizon.saturating_sub(1)) } else { 0 };
        (self.product.index(state), remaining as u32)
    }
}

impl<'a> Policy<'a> for QPolicy<'a> {
    fn product(&self) -> &'a Product {
        self.product
    }

    fn action(&mut self, state: ProductState, remaining: usize) -> Result<Action, NetworkError> {
        // The exact evaluation asks one state at a time, often one answered before.
        match self.memo.get(&self.key(state, remaining)) {
            Some(&action) => Ok(action),
            None => Ok(self.actions(&[(state, remaining)])?[0]),
        }
    }

    fn actions(&mut self, queries: &[(ProductState, usize)]) -> Result<Vec<Action>, NetworkError> {
        let keys: Vec<(usize, u32)> = queries.iter().map(|&(state, remaining)| self.key(state, remaining)).collect();
        let mut asked: Vec<(usize, u32)> = keys.iter().copied().filter(|k| !self.memo.contains_key(k)).collect();
        asked.sort_unstable();
        asked.dedup();
        if !asked.is_empty() {
            let len = self.encoder.shape().len();
            self.input.resize(asked.len() * len, 0.0);
            for (chunk, &(index, remaining)) in self.input.chunks_mut(len).zip(&asked) {
                let state = self.product.state_at(index);
                self.encoder.encode(self.product, state, (remaining as usize, self.train_horizon), chunk);
            }
            for (key, logits) in asked.iter().zip(self.net.q_logits(&self.input, asked.len())?) {
                self.memo.insert(*key, Action::first_best(&logits));
            }
        }
        Ok(keys.iter().map(|k| self.memo[k]).collect())
    }
}

/// The learner's state: the two networks, the replay buffer and the counters.
struct Dqn<'a> {
    product: &'a Product,
    horizon: usize,
    semantics: Semantics,
    config: &'a DqnConfig,
    encoder: Encoder,
    online: QNetwork,
    target: QNetwork,
    replay: Vec<Transition>,
    /// The automaton states a run can be in (not ended), for counterfactual experiences.
    live: Vec<u32>,
    /// The prior's logit for each automaton state (see [`DqnConfig::progress_prior`]).
    prior: Vec<f32>,
    /// Where the next transition goes once the buffer is full.
    replay_next: usize,
    training_steps: u64,
    /// Input buffers for one state and for a minibatch.
    input: Vec<f32>,
    batch_inputs: Vec<f32>,
}

impl<'a> Dqn<'a> {
    fn new(
        product: &'a Product,
        horizon: usize,
        semantics: Semantics,
        config: &'a DqnConfig,
        seed: u64,
    ) -> Result<Dqn<'a>, NetworkError> {
        let encoder = Encoder::new(product, config.time_aware, config.network.task);
        let shape = encoder.shape();
        let online = QNetwork::new(shape, &config.network, seed)?;
        let target = QNetwork::new(shape, &config.network, seed)?;
        Ok(Dqn {
            product,
            horizon,
            semantics,
            config,
            input: vec![0.0; shape.len()],
            batch_inputs: Vec::new(),
            encoder,
            online,
            target,
            replay: Vec::new(),
            live: super::live_automaton_states(product, semantics),
            prior: prior_logits(product, config.progress_prior),
            replay_next: 0,
            training_steps: 0,
        })
    }

    /// The ε-greedy move in `state` with `remaining` moves left.
    fn choose(
        &mut self,
        state: ProductState,
        remaining: usize,
        epsilon: f64,
        rng: &mut ChaCha8Rng,
    ) -> Result<Action, NetworkError> {
        if rng.random::<f64>() < epsilon {
            return Ok(Action::ALL[rng.random_range(0..ACTIONS)]);
        }
        self.encoder.encode(self.product, state, (remaining, self.horizon), &mut self.input);
        Ok(Action::first_best(&self.online.q_logits(&self.input, 1)?[0]))
    }

    /// Enters a finished (or budget-cut) episode: `states[t]` with `horizon − 1 − t` moves
    /// left, `actions[t]` taken there; every step as an n-step transition along the run's
    /// world states and, if configured, the same from every other live automaton state.
    fn remember(&mut self, states: &[ProductState], actions: &[Action]) {
        let worlds: Vec<_> = states.iter().map(|s| s.world).collect();
        let others = if self.config.counterfactual { self.live.clone() } else { Vec::new() };
        for (t, &action) in actions.iter().enumerate() {
            let real = states[t].dfa;
            for q in std::iter::once(real).chain(others.iter().copied().filter(|&q| q != real)) {
                let from = ProductState { world: worlds[t], dfa: q };
                let remaining = (self.horizon - 1 - t) as u32;
                // Counterfactual runs bootstrap after one move: their moves were chosen for
                // another automaton state, and n of them would value a worse policy than the
                // greedy one (n-step counterfactuals: 0% on sequential delivery 4 at 60k steps).
                let n = if q == real { self.config.n_step } else { 1 };
                let ahead = &worlds[t + 1..(t + 1 + n).min(worlds.len())];
                let Walked { outcome, next, moves } = self.walk(from, remaining, ahead);
                // A success on the k-th move is worth γ^(k−1); a state k moves on, γ^k of its value.
                let scale = self.config.discount.powi(moves as i32 - i32::from(next.is_none())) as f32;
                self.push(Transition { state: from, remaining, action: action as u8, outcome, next, scale });
            }
        }
    }

    /// Follows the automaton from `from` (with `remaining` moves left) along the world states
    /// `ahead`: the outcome if the run ends on the way (acceptance, rejection, a success at
    /// the horizon, or — for a network that sees the time — its failure there), else the
    /// state to bootstrap from. For the
    /// run's own automaton state this retraces the run; for another it is a counterfactual run.
    fn walk(&self, from: ProductState, remaining: u32, ahead: &[WorldState]) -> Walked {
        let mut state = from;
        let mut left = remaining;
        for (moved, &world) in (1..).zip(ahead) {
            state = self.product.advance(state, world);
            left -= 1;
            let ended = |outcome: bool| Walked { outcome: f32::from(u8::from(outcome)), next: None, moves: moved };
            match self.status(state) {
                Status::Succeeded => return ended(true),
                Status::Failed => return ended(false),
                Status::Running if left == 0 && self.product.succeeds_at_horizon(state) => return ended(true),
                // Out of time: a failure to a network that sees the time left; to one blind
                // to it the state is what it was with time to spare, and a target of 0 there
                // would contradict the same state's other targets (Pardo et al. 2018, "Time
                // limits in reinforcement learning"): it bootstraps instead.
                Status::Running if left == 0 && self.config.time_aware => return ended(false),
                Status::Running if left == 0 => break,
                Status::Running => {}
            }
        }
        Walked { outcome: 0.0, next: Some((state, left)), moves: remaining - left }
    }

    fn push(&mut self, transition: Transition) {
        if self.replay.len() < self.config.replay {
            self.replay.push(transition);
        } else {
            self.replay[self.replay_next] = transition;
            self.replay_next = (self.replay_next + 1) % self.config.replay;
        }
    }

    /// One training step on a uniform minibatch, with double-Q targets.
    fn train(&mut self, rng: &mut ChaCha8Rng) -> Result<(), NetworkError> {
        let n = self.config.batch;
        let len = self.encoder.shape().len();
        let picked: Vec<Transition> = (0..n).map(|_| self.replay[rng.random_range(0..self.replay.len())]).collect();
        let bootstrapped: Vec<(ProductState, u32)> = picked.iter().filter_map(|t| t.next).collect();
        let mut next_values = Vec::with_capacity(bootstrapped.len());
        if !bootstrapped.is_empty() {
            self.batch_inputs.resize(bootstrapped.len() * len, 0.0);
            for (chunk, &(state, remaining)) in self.batch_inputs.chunks_mut(len).zip(&bootstrapped) {
                self.encoder.encode(self.product, state, (remaining as usize, self.horizon), chunk);
            }
            let chosen = self.online.q_logits(&self.batch_inputs, bootstrapped.len())?;
            let valued = self.target.q_logits(&self.batch_inputs, bootstrapped.len())?;
            // The prior is one logit for every move of a state: it changes values, not choices.
            next_values.extend(chosen.iter().zip(&valued).zip(&bootstrapped).map(|((c, v), (state, _))| {
                success_probability(v[Action::first_best(c) as usize] + self.prior[state.dfa as usize])
            }));
        }
        let mut next_values = next_values.into_iter();
        let targets: Vec<f32> = picked
            .iter()
            .map(|t| t.scale * if t.next.is_some() { next_values.next().unwrap_or(0.0) } else { t.outcome })
            .collect();
        self.batch_inputs.resize(n * len, 0.0);
        for (chunk, t) in self.batch_inputs.chunks_mut(len).zip(&picked) {
            self.encoder.encode(self.product, t.state, (t.remaining as usize, self.horizon), chunk);
        }
        let actions: Vec<usize> = picked.iter().map(|t| t.action as usize).collect();
        let offsets: Vec<f32> = picked.iter().map(|t| self.prior[t.state.dfa as usize]).collect();
        self.online.train_step(&self.batch_inputs, &actions, &targets, &offsets)?;
        self.training_steps += 1;
        if self.training_steps % self.config.target_every as u64 == 0 {
            self.target.copy_weights_from(&self.online)?;
        }
        Ok(())
    }

    fn status(&self, state: ProductState) -> Status {
        self.product.status(state, self.semantics)
    }
}

/// The prior's logit for each automaton state: logit(β^d) with d its letters from
/// acceptance, kept off the sigmoid's flat ends (states no word accepts have ended, and are
/// never valued); all 0 without a prior.
fn prior_logits(product: &Product, beta: f64) -> Vec<f32> {
    let logit = |p: f64| (p / (1.0 - p)).ln() as f32;
    let steps = product.dfa().steps_to_acceptance();
    if beta == 0.0 {
        return vec![0.0; steps.len()];
    }
    steps.iter().map(|d| logit(d.map_or(0.0, |d| beta.powi(d as i32)).clamp(1e-4, 1.0 - 1e-4))).collect()
}

/// Runs DQN on `product` at `horizon` until the target or the budget, calling `on_check`
/// after every check of the greedy policy.
pub fn learn(
    product: &Product,
    horizon: usize,
    semantics: Semantics,
    settings: &RunSettings,
    config: &DqnConfig,
    on_check: &mut dyn FnMut(&Check),
) -> Result<BaselineOutcome, NetworkError> {
    assert!(horizon >= 1, "a trajectory has at least one state");
    config.validate().map_err(NetworkError::Incompatible)?;
    let mut referee = Referee::new(product, horizon, semantics, settings.seed)?;
    let best = referee.optimum;
    let met = |success: f64| settings.target_met(success, best);
    let mut dqn = Dqn::new(product, horizon, semantics, config, settings.seed)?;
    let candidates = product.world().starts();
    let mut rng = ChaCha8Rng::seed_from_u64(settings.seed);
    let (mut episodes, mut steps) = (0u64, 0u64);
    let mut learning = Duration::ZERO;
    let mut next_check = 1u64;
    let mut last_table = None;
    let (mut states, mut actions) = (Vec::with_capacity(horizon), Vec::with_capacity(horizon));
    let mut check = |dqn: &Dqn, episodes, steps, learning: Duration, referee: &mut Referee| {
        let mut policy = QPolicy::new(product, &dqn.encoder, &dqn.online, horizon);
        let at = Check { episodes, steps, seconds: learning.as_secs_f64(), ..Check::default() };
        let check = referee.check(&mut policy, at)?;
        on_check(&check);
        Ok::<_, NetworkError>((check, policy.table()))
    };
    let stop = loop {
        if referee.valid.is_empty() {
            break BaselineStop::NoValidStart;
        }
        let started = Instant::now();
        let used = settings.budget.used(episodes, steps, learning.as_secs_f64());
        if used >= 1.0 {
            break BaselineStop::Budget;
        }
        let epsilon = config.epsilon(used);
        dqn.online.set_learning_rate(config.learning_rate(used));
        let start = candidates[rng.random_range(0..candidates.len())];
        let mut state = product.sample_start(start, &mut rng);
        states.clear();
        actions.clear();
        states.push(state);
        while states.len() < horizon && dqn.status(state) == Status::Running {
            let remaining = horizon - states.len();
            let action = dqn.choose(state, remaining, epsilon, &mut rng)?;
            state = product.advance(state, product.world().sample(state.world, action, &mut rng));
            states.push(state);
            actions.push(action);
            steps += 1;
            if dqn.replay.len() >= config.warmup.max(1) && steps % config.train_every as u64 == 0 {
                dqn.train(&mut rng)?;
            }
            // Budgets end a run between two moves, not at the episode's end: an episode of
            // a long horizon with its training steps can take longer than a short budget.
            if settings.budget.used(episodes, steps, (learning + started.elapsed()).as_secs_f64()) >= 1.0 {
                break;
            }
        }
        dqn.remember(&states, &actions);
        episodes += 1;
        learning += started.elapsed();
        if episodes >= next_check {
            next_check = (episodes as f64 * config.check_growth).ceil().max(episodes as f64 + 1.0) as u64;
            let (done, table) = check(&dqn, episodes, steps, learning, &mut referee)?;
            last_table = Some(table);
            if settings.stop_at_target && met(done.success_exact) {
                break BaselineStop::Target;
            }
        }
    };
    if referee.checks.last().is_none_or(|c| c.episodes != episodes) {
        let (_, table) = check(&dqn, episodes, steps, learning, &mut referee)?;
        last_table = Some(table);
    }
    let network = TrainedNetwork { weights: dqn.online.to_bytes()?, training_steps: dqn.training_steps };
    let table = last_table.expect("checked at least once");
    Ok(referee.outcome(table, (episodes, steps, learning), stop, &met, Some(network)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::baseline::Budget;
    use crate::baseline::tests::corridor;
    use crate::ltlf::parse;
    use crate::world::{CellSpec, World};

    #[test]
    fn dqn_learns_a_deterministic_corridor_and_repeats_from_its_seed() {
        let product = corridor(6, 1.0);
        let settings = RunSettings { stop_at_target: false, ..RunSettings::new(3, Budget::Steps(4_000), 1.0) };
        let config = DqnConfig { warmup: 200, ..DqnConfig::default() };
        let run = || learn(&product, 8, Semantics::FirstAcceptance, &settings, &config, &mut |_| {}).unwrap();
        let (a, b) = (run(), run());
        assert_eq!(a.success_exact, 1.0, "{:?}", a.checks);
        assert!(a.network.as_ref().is_some_and(|n| n.training_steps > 500));
        let table = a.table.clone();
        assert_eq!(table.get(&product, product.start(0), 7), Some(Action::Right), "the greedy move, saved");
        let seen = |checks: &[Check]| checks.iter().map(|c| (c.episodes, c.steps, c.success_exact)).collect::<Vec<_>>();
        assert_eq!(seen(&a.checks), seen(&b.checks), "the same seed, the same run");
        assert_eq!(a.network, b.network, "the same seed, the same weights");
    }

    /// A seconds budget ends the run between two moves: an episode of a long horizon with
    /// its training steps may take longer than the whole budget (the scale suite's cells
    /// overran theirs by a second so).
    #[test]
    fn a_spent_seconds_budget_stops_the_run_inside_an_episode() {
        let product = corridor(30, 0.8);
        let settings = RunSettings { stop_at_target: false, ..RunSettings::new(0, Budget::Seconds(1e-9), 1.0) };
        let outcome =
            learn(&product, 200, Semantics::FirstAcceptance, &settings, &DqnConfig::default(), &mut |_| {}).unwrap();
        assert_eq!((outcome.episodes, outcome.steps), (1, 1), "one move, then the budget is seen spent");
    }

    #[test]
    fn n_step_transitions_bootstrap_only_inside_the_episode() {
        let product = corridor(4, 1.0);
        let config = DqnConfig { n_step: 2, counterfactual: false, ..DqnConfig::default() };
        let mut dqn = Dqn::new(&product, 6, Semantics::FirstAcceptance, &config, 0).unwrap();
        let states: Vec<ProductState> = (0..4).map(|c| product.start(c)).collect();
        dqn.remember(&states, &[Action::Right; 3]);
        let nexts: Vec<Option<u32>> = dqn.replay.iter().map(|t| t.next.map(|(_, r)| r)).collect();
        // From t = 0 the state two moves on (t = 2, 3 left); later ones end with the outcome.
        assert_eq!(nexts, vec![Some(3), None, None]);
        assert_eq!(dqn.replay.iter().map(|t| t.outcome).collect::<Vec<_>>(), vec![0.0, 1.0, 1.0]);
        assert_eq!(dqn.replay.iter().map(|t| t.remaining).collect::<Vec<_>>(), vec![5, 4, 3]);
    }

    #[test]
    fn the_horizon_is_a_failure_only_to_a_network_that_sees_the_time() {
        // A corridor run that runs out of moves before the goal, with one move per transition.
        let product = corridor(6, 1.0);
        let states: Vec<ProductState> = (0..3).map(|c| product.start(c)).collect();
        let last = |time_aware: bool| {
            let config = DqnConfig { n_step: 1, counterfactual: false, time_aware, ..DqnConfig::default() };
            let mut dqn = Dqn::new(&product, 3, Semantics::FirstAcceptance, &config, 0).unwrap();
            dqn.remember(&states, &[Action::Right; 2]);
            let t = dqn.replay[1];
            (t.outcome, t.next.map(|(state, left)| (state.world, left)))
        };
        assert_eq!(last(true), (0.0, None), "time-aware: out of time is a failure");
        assert_eq!(last(false), (0.0, Some((states[2].world, 0))), "blind: the cut bootstraps");
    }

    #[test]
    fn a_discount_values_a_success_by_the_moves_it_takes() {
        let product = corridor(4, 1.0);
        let config = DqnConfig { n_step: 2, counterfactual: false, discount: 0.5, ..DqnConfig::default() };
        let mut dqn = Dqn::new(&product, 6, Semantics::FirstAcceptance, &config, 0).unwrap();
        let states: Vec<ProductState> = (0..4).map(|c| product.start(c)).collect();
        dqn.remember(&states, &[Action::Right; 3]);
        // t = 0: two moves, then the state's value (γ²); t = 1: success on the second move
        // (γ); t = 2: on the first (1).
        assert_eq!(dqn.replay.iter().map(|t| t.scale).collect::<Vec<_>>(), vec![0.25, 0.5, 1.0]);
        let bad = DqnConfig { discount: 0.0, ..DqnConfig::default() };
        assert!(bad.validate().unwrap_err().contains("discount"));
    }

    #[test]
    fn counterfactual_runs_bootstrap_after_one_move_and_the_run_itself_after_n() {
        // 1×5: `a` at cell 1, `b` at cell 4; a run from cell 2 walks right to 4 without `a`.
        let mut cells = vec![CellSpec::default(); 5];
        cells[1].labels = vec![0];
        cells[4].labels = vec![1];
        let world = World::new(1, 5, cells, vec!["a".into(), "b".into()], vec![], 1.0, vec![2]);
        let product = Product::new(world, &parse("F (a & F b)").unwrap()).unwrap();
        let config = DqnConfig { n_step: 5, ..DqnConfig::default() };
        let mut dqn = Dqn::new(&product, 10, Semantics::FirstAcceptance, &config, 0).unwrap();
        let start = product.start(2);
        let states = [start, product.advance(start, 3), product.advance(product.advance(start, 3), 4)];
        dqn.remember(&states, &[Action::Right; 2]);
        let entered: Vec<(u32, u32, f32, Option<u32>)> =
            dqn.replay.iter().map(|t| (t.remaining, t.state.dfa, t.outcome, t.next.map(|(_, r)| r))).collect();
        let seen_a = product.advance(start, 1).dfa;
        assert_ne!(seen_a, start.dfa);
        // The run is cut off still running: it bootstraps from its last state, two moves on.
        assert!(entered.contains(&(9, start.dfa, 0.0, Some(7))), "{entered:?}");
        // Having seen `a`, one move, then `b` on the next.
        assert!(entered.contains(&(9, seen_a, 0.0, Some(8))), "{entered:?}");
        assert!(entered.contains(&(8, seen_a, 1.0, None)), "{entered:?}");
    }

    #[test]
    fn the_prior_values_a_state_by_the_letters_it_lacks() {
        let product = crate::baseline::tests::a_then_b();
        let start = product.start(0);
        let seen_a = product.advance(start, 1);
        let prior = prior_logits(&product, 0.7);
        let value = |q: u32| success_probability(prior[q as usize]);
        assert!((value(start.dfa) - 0.49).abs() < 1e-6, "two letters left: β²");
        assert!((value(seen_a.dfa) - 0.7).abs() < 1e-6, "one left: β");
        assert!(value(product.advance(seen_a, 2).dfa) > 0.999, "accepted");
        assert!(prior_logits(&product, 0.0).iter().all(|&l| l == 0.0), "no prior");
    }

    #[test]
    fn the_learning_rate_falls_linearly_to_its_final_fraction_over_the_budget() {
        let config = DqnConfig::default();
        let rate = config.network.learning_rate;
        assert_eq!(config.learning_rate(0.0), rate);
        assert!((config.learning_rate(0.5) - 0.55 * rate).abs() < 1e-12);
        assert!((config.learning_rate(1.0) - 0.1 * rate).abs() < 1e-12);
        assert_eq!(config.learning_rate(1.0), config.learning_rate(7.0), "no lower past the budget");
    }

    #[test]
    fn bad_constants_are_refused_by_name() {
        let bad = DqnConfig { progress_prior: 1.0, ..DqnConfig::default() };
        assert!(bad.validate().unwrap_err().contains("progress_prior"));
        let bad = DqnConfig { discount: 0.3, ..DqnConfig::default() };
        assert!(bad.validate().unwrap_err().contains("below dqn.discount"));
        let bad = DqnConfig { train_every: 0, ..DqnConfig::default() };
        assert!(bad.validate().unwrap_err().contains("train_every"));
        let bad = DqnConfig { final_learning_rate: 0.0, ..DqnConfig::default() };
        assert!(bad.validate().unwrap_err().contains("final_learning_rate"));
        let bad = DqnConfig { exploration: 0.0, ..DqnConfig::default() };
        assert!(bad.validate().unwrap_err().contains("exploration"));
    }
}
