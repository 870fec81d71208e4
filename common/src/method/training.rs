//! Training: smart starts, the replay buffer and the network's training, exact evaluation
//! of the extracted policy, and the stopping rule.
//!
//! [`Learning`] is the learner's side of it, whoever plays the episodes: the
//! single-process [`train`] loop below plays them itself, the learner service receives
//! them from actor processes (with their search statistics, merged into one tree).
//!
//! The learner never reads the world's probabilities. It plays from the case's candidate
//! starts; which of them can succeed at all (the valid starts), the optimum and the exact
//! score of the extracted policy come from the referee ([`crate::referee::judge`]), which
//! ends a benchmark run at its target but never picks a start.

use super::config::TrainingConfig;
use super::episode::{Episode, EpisodeGenerator, Sample};
use super::judging::{Counts, Judged, PolicySnapshot, Scorer};
use super::policy::{ExtractedPolicy, PolicyTable, Rollout, evaluate_sampled};
use super::search::SearchTree;
use crate::encoding::Encoder;
use crate::network::{Example, NetworkError, PolicyValueNet};
use crate::product::{Product, Semantics};
use crate::referee::judge;
use crate::solver;
use crate::world::CellIndex;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::sync::Arc;
use std::time::Instant;

/// The replay buffer and the network's training.
pub struct Trainer {
    pub net: PolicyValueNet,
    buffer: VecDeque<Sample>,
    capacity: usize,
    batch_size: usize,
}

impl Trainer {
    pub fn new(net: PolicyValueNet, capacity: usize, batch_size: usize) -> Self {
        Trainer { net, buffer: VecDeque::new(), capacity, batch_size }
    }

    pub fn add(&mut self, samples: impl IntoIterator<Item = Sample>) {
        for sample in samples {
            if self.buffer.len() == self.capacity {
                self.buffer.pop_front();
            }
            self.buffer.push_back(sample);
        }
    }

    /// Samples held, and the most it holds.
    pub fn fill(&self) -> (usize, usize) {
        (self.buffer.len(), self.capacity)
    }

    /// One minibatch step on samples drawn uniformly from the buffer; `None` if empty.
    pub fn step(
        &mut self,
        rng: &mut impl Rng,
        product: &Product,
        encoder: &Encoder,
        horizon: usize,
    ) -> Result<Option<f32>, NetworkError> {
        if self.buffer.is_empty() {
            return Ok(None);
        }
        let batch: Vec<Example> = (0..self.batch_size)
            .map(|_| self.buffer[rng.random_range(0..self.buffer.len())].example(product, encoder, horizon))
            .collect();
        self.net.train_step(&batch.iter().collect::<Vec<_>>()).map(Some)
    }
}

/// Why training stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum StopReason {
    /// Deterministic world: the extracted policy succeeds from every valid start.
    Solved,
    /// The extracted policy reached the target fraction of the optimum.
    TargetReached,
    EpisodeBudget,
    TimeBudget,
    /// No start can succeed at this horizon: there is nothing to learn.
    Impossible,
    /// Someone stopped it (`learner ctl stop`, Ctrl-C or SIGTERM): the learner service only.
    Stopped,
}

impl StopReason {
    /// Why training stopped, in words (for the terminal).
    pub fn describe(self) -> &'static str {
        match self {
            StopReason::Solved => "solved (every valid start succeeds)",
            StopReason::TargetReached => "the target was reached",
            StopReason::EpisodeBudget => "the episode budget ran out",
            StopReason::TimeBudget => "the time budget ran out",
            StopReason::Impossible => "no start can succeed at this horizon",
            StopReason::Stopped => "stopped by request",
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            StopReason::Solved => "solved",
            StopReason::TargetReached => "target-reached",
            StopReason::EpisodeBudget => "episode-budget",
            StopReason::TimeBudget => "time-budget",
            StopReason::Impossible => "impossible",
            StopReason::Stopped => "stopped",
        }
    }

    pub fn from_name(name: &str) -> Option<StopReason> {
        [Self::Solved, Self::TargetReached, Self::EpisodeBudget, Self::TimeBudget, Self::Impossible, Self::Stopped]
            .into_iter()
            .find(|r| r.name() == name)
    }

    /// Whether the goal was met (rather than a budget spent).
    pub fn met(self) -> bool {
        matches!(self, StopReason::Solved | StopReason::TargetReached)
    }
}

/// One line of the metrics log.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct EpisodeRecord {
    pub episode: usize,
    pub start: CellIndex,
    pub success: bool,
    pub steps: usize,
    pub search_steps: u64,
    /// Calls to the simulator (see [`Episode::simulator_calls`]); absent in older logs.
    #[serde(default)]
    pub simulator_calls: u64,
    /// Nodes the episode's search expanded (network evaluations); absent in older logs.
    #[serde(default)]
    pub expansions: u64,
    pub loss: Option<f32>,
    /// The extracted policy's exact success at the training horizon, when evaluated.
    pub success_exact: Option<f64>,
    /// The learner's seconds so far (without the referee's in place; see [`Learning::learning_seconds`]).
    pub seconds: f64,
}

/// What a training run produced: the extracted policy table, the network behind its
/// fallback, and the search statistics.
pub struct TrainedModel {
    pub tree: SearchTree,
    pub table: PolicyTable,
    pub net: PolicyValueNet,
    pub encoder: Encoder,
    pub horizon: usize,
}

impl TrainedModel {
    pub fn policy<'a>(&'a self, product: &'a Product) -> ExtractedPolicy<'a> {
        ExtractedPolicy::new(&self.table, &self.net, &self.encoder, product, self.horizon)
    }
}

/// A training run's result.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TrainingOutcome {
    pub episodes: usize,
    pub successful_episodes: usize,
    /// The learner's seconds: the run's, less what the referee did in place (its optimum,
    /// and the evaluations of a run without actors; with actors they run beside the loop
    /// and count).
    pub train_seconds: f64,
    pub search_steps: u64,
    /// Calls to the simulator: every episode's (see [`Episode::simulator_calls`]).
    pub simulator_calls: u64,
    /// Where the time went: generating episodes, training the network, the referee's
    /// evaluations (in `train_seconds` only where they ran beside the loop).
    pub seconds_episodes: f64,
    pub seconds_training: f64,
    pub seconds_evaluation: f64,
    pub stop_reason: StopReason,
    /// Exact success of the extracted policy at the training horizon, over valid starts
    /// (sampled where it cannot be exact: see `scoring`).
    pub success_exact: f64,
    #[serde(default)]
    pub scoring: Scoring,
    pub optimum: f64,
    pub valid_starts: Vec<CellIndex>,
}

/// How the referee scored the extracted policy.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", tag = "by")]
pub enum Scoring {
    /// By the solver's policy evaluation, without sampling noise.
    #[default]
    Exact,
    /// Where the evaluation's table does not fit (movers): the fraction of `runs` sampled
    /// runs from uniformly random valid starts, with its 95% Wilson interval.
    Sampled { runs: usize, low: f64, high: f64 },
}

impl Scoring {
    /// A sampled score's 95% interval; `None` for an exact one.
    pub fn interval(&self) -> Option<(f64, f64)> {
        match *self {
            Scoring::Exact => None,
            Scoring::Sampled { low, high, .. } => Some((low, high)),
        }
    }

    /// How a score of `success` was found, for a report line: "exact", or the sample and
    /// its interval.
    pub fn describe(&self) -> String {
        match self {
            Scoring::Exact => "exact".into(),
            Scoring::Sampled { runs, low, high } => {
                format!("over {runs} sampled runs (95% CI {:.1}–{:.1}%)", 100.0 * low, 100.0 * high)
            }
        }
    }
}

/// Sampled runs behind a [`Scoring::Sampled`] score (the issue on movers asks for 2000).
pub const REFEREE_SAMPLED_RUNS: usize = 2000;

/// The referee's score of `policy` where it cannot be exact: the fraction of
/// [`REFEREE_SAMPLED_RUNS`] sampled runs from uniformly random `valid` starts that succeed,
/// with the [`Scoring::Sampled`] that says so.
pub fn referee_sampled<'a>(
    policy: &mut (impl super::policy::Policy<'a> + ?Sized),
    horizon: usize,
    semantics: Semantics,
    valid: &[CellIndex],
    rng: &mut impl Rng,
) -> Result<(f64, Scoring), NetworkError> {
    let runs = REFEREE_SAMPLED_RUNS;
    let success = evaluate_sampled(policy, horizon, semantics, valid, runs, rng)?;
    let (low, high) = crate::confidence::wilson((success * runs as f64).round() as usize, runs, 1.96);
    Ok((success, Scoring::Sampled { runs, low, high }))
}

/// The counters and generators of a [`Learning`] that a checkpoint keeps.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct LearningState {
    pub episodes: usize,
    pub successful_episodes: usize,
    pub search_steps: u64,
    /// Absent in checkpoints older than the count.
    #[serde(default)]
    pub simulator_calls: u64,
    pub training_steps: u64,
    pub success_exact: f64,
    /// How `success_exact` was found: exactly, or by sampled runs where that cannot be.
    #[serde(default)]
    pub scoring: Scoring,
    /// Per candidate start, whether its last episode succeeded.
    pub solved: Vec<bool>,
    /// Episodes at the last evaluation.
    pub last_evaluation: usize,
    training_credit: f64,
    starts_rng: ChaCha8Rng,
    buffer_rng: ChaCha8Rng,
    /// Seconds spent in training steps and in evaluations (the learner loop's, with actors).
    #[serde(default)]
    pub seconds_training: f64,
    #[serde(default)]
    pub seconds_evaluation: f64,
}

/// The most training steps owed that a checkpoint may hold (the loop keeps far fewer).
const MAX_RESTORED_TRAINING_CREDIT: f64 = 1024.0;

impl LearningState {
    /// Whether the counters agree with each other (see [`Learning::restore`]).
    fn check(&self) -> Result<(), String> {
        let fractions = [("success_exact", self.success_exact)];
        let seconds = [("seconds_training", self.seconds_training), ("seconds_evaluation", self.seconds_evaluation)];
        if self.successful_episodes > self.episodes {
            return Err(format!("{} successful of {} episodes", self.successful_episodes, self.episodes));
        }
        if self.last_evaluation > self.episodes {
            return Err(format!("last evaluated at episode {} of {}", self.last_evaluation, self.episodes));
        }
        for (name, value) in fractions {
            if !(0.0..=1.0).contains(&value) {
                return Err(format!("{name} {value} is not a probability"));
            }
        }
        for (name, value) in seconds.into_iter().chain([("training_credit", self.training_credit)]) {
            if !(value.is_finite() && value >= 0.0) {
                return Err(format!("{name} {value} is not a finite count"));
            }
        }
        // Training owed is paid before more episodes are taken: a huge debt would keep the
        // loop training for hours without reading its inbox.
        if self.training_credit > MAX_RESTORED_TRAINING_CREDIT {
            return Err(format!(
                "{} training steps owed, more than the {MAX_RESTORED_TRAINING_CREDIT} a checkpoint may hold",
                self.training_credit
            ));
        }
        Ok(())
    }
}

/// The learner's side of training: which start to play next, what to train on, when to
/// evaluate and when to stop.
pub struct Learning {
    horizon: usize,
    config: TrainingConfig,
    encoder: Encoder,
    /// The case's candidate starts: where episodes start.
    starts: Vec<CellIndex>,
    /// The referee's: its valid starts (from which success is possible) are for scoring only.
    scorer: Scorer,
    optimum: f64,
    deterministic: bool,
    /// Per candidate start, episodes handed out and not yet back (several actors at once).
    in_flight: Vec<u32>,
    /// The seed of the one-process trainer's search (see [`Learning::new`]).
    search_seed: u64,
    /// Seconds the referee took in this process (the optimum at the start, every exact
    /// evaluation): not the learner's time, so no budget or time to the target counts
    /// them, as no peer's does.
    referee_seconds: f64,
    /// One sampled run of the policy at the last evaluation, for watching (the dashboard);
    /// its generator is its own, so watching changes nothing of the run.
    playback: Option<Rollout>,
    playback_rng: ChaCha8Rng,
    pub trainer: Trainer,
    pub state: LearningState,
}

impl Learning {
    /// Has the referee solve the task for its valid starts and optimum, and builds a fresh
    /// network.
    ///
    /// Every seed of a run is drawn here from `config.seed`, in one order, so that a run
    /// with actors starts from the same network and hands out the same starts as the
    /// one-process trainer with that seed: the two compare run by run.
    pub fn new(
        product: &Product,
        horizon: usize,
        semantics: Semantics,
        config: &TrainingConfig,
    ) -> Result<Learning, NetworkError> {
        let mut seeds = ChaCha8Rng::seed_from_u64(config.seed);
        let search_seed = seeds.random();
        let clock = Instant::now();
        let optimum = judge(|| solver::optimum(product, horizon, semantics, &mut |_| {}))?;
        let referee_seconds = clock.elapsed().as_secs_f64();
        let starts = product.world().starts().to_vec();
        let valid = optimum.valid();
        let encoder = Encoder::new(product, config.search.time_aware, config.network.task);
        let net = PolicyValueNet::new(encoder.shape(), &config.network, seeds.random())?;
        let trainer = Trainer::new(net, config.replay_capacity, config.batch_size);
        let state = LearningState {
            episodes: 0,
            successful_episodes: 0,
            search_steps: 0,
            simulator_calls: 0,
            training_steps: 0,
            success_exact: 0.0,
            scoring: Scoring::Exact,
            solved: vec![false; starts.len()],
            last_evaluation: 0,
            training_credit: 0.0,
            starts_rng: ChaCha8Rng::seed_from_u64(seeds.random()),
            buffer_rng: ChaCha8Rng::seed_from_u64(seeds.random()),
            seconds_training: 0.0,
            seconds_evaluation: 0.0,
        };
        // Drawn last, so that every other seed is what it was before playbacks existed.
        let playback_rng = ChaCha8Rng::seed_from_u64(seeds.random());
        let scorer = Scorer {
            horizon,
            semantics,
            valid: valid.into(),
            exact_fits: solver::check_table(product, horizon).is_ok(),
        };
        Ok(Learning {
            horizon,
            config: config.clone(),
            encoder,
            in_flight: vec![0; starts.len()],
            search_seed,
            referee_seconds,
            optimum: optimum.mean_over_valid(),
            deterministic: product.world().slip() >= 1.0,
            starts,
            scorer,
            playback: None,
            playback_rng,
            trainer,
            state,
        })
    }

    /// The seed of the one-process trainer's search; actors seed their own.
    pub fn search_seed(&self) -> u64 {
        self.search_seed
    }

    /// The referee's valid starts (where success is possible), for scoring and reports.
    pub fn valid_starts(&self) -> &[CellIndex] {
        &self.scorer.valid
    }

    /// The candidate starts episodes start from.
    pub fn starts(&self) -> &[CellIndex] {
        &self.starts
    }

    /// The exact optimum, mean over valid starts.
    pub fn optimum(&self) -> f64 {
        self.optimum
    }

    pub fn encoder(&self) -> &Encoder {
        &self.encoder
    }

    pub fn config(&self) -> &TrainingConfig {
        &self.config
    }

    /// The start of the next episode (smart starts): a candidate start whose last episode
    /// failed, preferring those with the fewest episodes under way; any start once all are
    /// solved. `None` when the referee finds that no start can succeed.
    pub fn next_start(&mut self) -> Option<CellIndex> {
        if self.scorer.valid.is_empty() {
            return None;
        }
        let unsolved: Vec<usize> = (0..self.starts.len()).filter(|&i| !self.state.solved[i]).collect();
        let pick = if unsolved.is_empty() {
            self.state.starts_rng.random_range(0..self.starts.len())
        } else {
            let least = unsolved.iter().map(|&i| self.in_flight[i]).min().expect("not empty");
            let candidates: Vec<usize> = unsolved.into_iter().filter(|&i| self.in_flight[i] == least).collect();
            candidates[self.state.starts_rng.random_range(0..candidates.len())]
        };
        self.in_flight[pick] += 1;
        Some(self.starts[pick])
    }

    /// Takes back a start handed out whose episode will never arrive (its actor left).
    pub fn release(&mut self, start: CellIndex) {
        if let Some(i) = self.starts.iter().position(|&s| s == start) {
            self.in_flight[i] = self.in_flight[i].saturating_sub(1);
        }
    }

    /// Counts a finished episode; its samples join the buffer when `train_on` (an episode
    /// played with weights too old is counted but not trained on).
    pub fn record(&mut self, episode: &Episode, train_on: bool) {
        self.release(episode.start);
        if let Some(i) = self.starts.iter().position(|&s| s == episode.start) {
            self.state.solved[i] = episode.success;
        }
        // Saturating: the counts come from checkpoints and from actors.
        self.state.episodes = self.state.episodes.saturating_add(1);
        self.state.successful_episodes = self.state.successful_episodes.saturating_add(usize::from(episode.success));
        self.state.search_steps = self.state.search_steps.saturating_add(episode.search_steps);
        self.state.simulator_calls = self.state.simulator_calls.saturating_add(episode.simulator_calls);
        if train_on {
            let steps = episode.steps.len() as f64;
            self.state.training_credit += match self.config.samples_per_insert {
                Some(ratio) => ratio * steps / self.config.batch_size as f64,
                None => self.config.train_steps_per_episode,
            };
            self.trainer.add(episode.samples());
        }
    }

    /// Runs the training steps due (see [`TrainingConfig::train_steps_per_episode`] and
    /// `samples_per_insert`), at most `limit`; returns the last loss.
    pub fn train_due(&mut self, product: &Product, limit: usize) -> Result<Option<f32>, NetworkError> {
        if self.state.training_credit < 1.0 {
            return Ok(None);
        }
        let clock = Instant::now();
        let mut loss = None;
        let mut done = 0;
        while self.state.training_credit >= 1.0 && done < limit {
            self.state.training_credit -= 1.0;
            done += 1;
            if let Some(l) = self.trainer.step(&mut self.state.buffer_rng, product, &self.encoder, self.horizon)? {
                loss = Some(l);
                self.state.training_steps += 1;
            }
        }
        self.state.seconds_training += clock.elapsed().as_secs_f64();
        Ok(loss)
    }

    /// Whether training steps are due.
    pub fn training_due(&self) -> bool {
        self.state.training_credit >= 1.0
    }

    /// Training steps due and not yet run.
    pub fn training_backlog(&self) -> f64 {
        self.state.training_credit
    }

    /// Whether to evaluate now. Evaluating costs a pass over every start: periodic
    /// evaluations are at least `evaluate_every`, and a tenth of the episodes so far,
    /// apart (a bounded share of the time, decided by episode counts only: the same seed,
    /// the same run); in deterministic worlds also as soon as every smart start has just
    /// been solved (the likely moment to stop).
    pub fn evaluation_due(&self) -> bool {
        let s = &self.state;
        let all_solved = self.deterministic && s.solved.iter().all(|&x| x);
        let since = s.episodes - s.last_evaluation;
        let periodic = self.config.evaluate_every > 0 && since >= self.config.evaluate_every.max(s.episodes / 10);
        since > 0 && (all_solved || periodic)
    }

    /// Whether an evaluation beyond the schedule could tell something new: episodes have
    /// come in since the last one, and evaluations are on (`evaluate_every` > 0).
    pub fn unevaluated(&self) -> bool {
        self.config.evaluate_every > 0 && self.state.episodes > self.state.last_evaluation
    }

    /// Evaluates the policy extracted from `tree` in place (exactly where the solver's
    /// table fits); returns why to stop, if the goal is met. The referee's seconds are
    /// not the learner's.
    pub fn evaluate(&mut self, product: &Product, tree: &SearchTree) -> Result<Option<StopReason>, NetworkError> {
        self.state.last_evaluation = self.state.episodes;
        let table = PolicyTable::from_tree(tree, self.config.search.extraction);
        let mut policy = ExtractedPolicy::new(&table, &self.trainer.net, &self.encoder, product, self.horizon);
        let judged = self.scorer.judge(&mut policy, &mut self.playback_rng)?;
        self.referee_seconds += judged.seconds;
        Ok(self.conclude(judged))
    }

    /// The policy extracted from `tree` with a copy of the network, for judging elsewhere
    /// ([`PolicySnapshot::judge`], then [`Self::conclude_snapshot`]); counts as the
    /// evaluation of the episodes so far.
    pub fn snapshot(&self, product: Arc<Product>, tree: &SearchTree) -> Result<PolicySnapshot, NetworkError> {
        let table = PolicyTable::from_tree(tree, self.config.search.extraction);
        let mut net = PolicyValueNet::new(self.encoder.shape(), &self.config.network, 0)?;
        net.load_bytes(&self.trainer.net.to_bytes()?)?;
        let (encoder, scorer, rng) = (self.encoder.clone(), self.scorer.clone(), self.playback_rng.clone());
        Ok(PolicySnapshot::new(table, net, self.counts(), encoder, product, scorer, rng))
    }

    /// The counts a policy is judged at.
    pub fn counts(&self) -> Counts {
        let s = &self.state;
        Counts {
            episodes: s.episodes,
            search_steps: s.search_steps,
            simulator_calls: s.simulator_calls,
            training_steps: s.training_steps,
        }
    }

    /// Takes in the verdict on a snapshot judged beside the learning, as the evaluation of
    /// the episodes it had (a checkpoint taken while it was judged still owes one): its
    /// seconds ran alongside the learner's, so they are not taken out of the learner's time.
    pub fn conclude_snapshot(&mut self, snapshot: &PolicySnapshot, judged: Judged) -> Option<StopReason> {
        self.state.last_evaluation = snapshot.counts.episodes;
        self.playback_rng = snapshot.rng.clone();
        self.conclude(judged)
    }

    /// Records a verdict; returns why to stop, if the goal is met.
    fn conclude(&mut self, judged: Judged) -> Option<StopReason> {
        self.state.seconds_evaluation += judged.seconds;
        (self.state.success_exact, self.state.scoring) = (judged.success, judged.scoring);
        self.playback = judged.playback;
        if self.deterministic && judged.every_start_solved {
            Some(StopReason::Solved)
        } else if !self.deterministic && self.state.success_exact >= self.config.target_fraction * self.optimum {
            Some(StopReason::TargetReached)
        } else {
            None
        }
    }

    /// One sampled run of the policy as it was at the last evaluation.
    pub fn playback(&self) -> Option<&Rollout> {
        self.playback.as_ref()
    }

    /// The learner's seconds out of `elapsed` seconds of this process: without the
    /// referee's.
    pub fn learning_seconds(&self, elapsed: f64) -> f64 {
        (elapsed - self.referee_seconds).max(0.0)
    }

    /// Why to stop before the next episode, if a budget is spent (or nothing can be learned).
    pub fn exhausted(&self, seconds: f64) -> Option<StopReason> {
        if self.scorer.valid.is_empty() {
            Some(StopReason::Impossible)
        } else if self.state.episodes >= self.config.max_episodes {
            Some(StopReason::EpisodeBudget)
        } else if seconds >= self.config.max_seconds {
            Some(StopReason::TimeBudget)
        } else {
            None
        }
    }

    /// Restores counters, generators and the buffer's samples from a checkpoint.
    ///
    /// What a checkpoint holds is read back from disk, so it is checked like anything a
    /// peer sends: counters that agree with each other, and samples whose states, times and
    /// policies fit this product and horizon (an out-of-range sample would index past the
    /// encoder's planes at the first training step).
    pub fn restore(&mut self, product: &Product, state: LearningState, buffer: Vec<Sample>) -> Result<(), String> {
        if state.solved.len() != self.starts.len() {
            return Err(format!(
                "{} starts in the checkpoint, {} candidate starts here",
                state.solved.len(),
                self.starts.len()
            ));
        }
        state.check()?;
        if buffer.len() > self.trainer.capacity {
            return Err(format!("{} buffered samples, more than the capacity {}", buffer.len(), self.trainer.capacity));
        }
        for (i, sample) in buffer.iter().enumerate() {
            sample.check(product, self.horizon).map_err(|e| format!("buffered sample {i}: {e}"))?;
        }
        self.trainer.buffer = buffer.into();
        self.state = state;
        Ok(())
    }

    /// The buffer's samples, oldest first, for a checkpoint.
    pub fn buffer(&self) -> impl Iterator<Item = &Sample> {
        self.trainer.buffer.iter()
    }
}

/// Trains on `product` for trajectories of `horizon` states. `observe` sees every episode.
pub fn train(
    product: &Product,
    horizon: usize,
    semantics: Semantics,
    config: &TrainingConfig,
    observe: &mut dyn FnMut(&EpisodeRecord),
) -> Result<(TrainedModel, TrainingOutcome), NetworkError> {
    train_from(product, horizon, semantics, config, None, observe)
}

/// [`train`], its network starting from `initial` weights (safetensors bytes of a network
/// of this configuration, e.g. one trained on other worlds) rather than drawn afresh.
pub fn train_from(
    product: &Product,
    horizon: usize,
    semantics: Semantics,
    config: &TrainingConfig,
    initial: Option<&[u8]>,
    observe: &mut dyn FnMut(&EpisodeRecord),
) -> Result<(TrainedModel, TrainingOutcome), NetworkError> {
    let started = Instant::now();
    let mut learning = Learning::new(product, horizon, semantics, config)?;
    if let Some(weights) = initial {
        learning.trainer.net.load_bytes(weights)?;
    }
    let mut generator = EpisodeGenerator::new(
        product,
        horizon,
        semantics,
        config.search.clone(),
        config.network.task,
        learning.search_seed(),
    );
    let mut seconds_episodes = 0.0;
    let mut evaluated_last = false;
    let seconds = |learning: &Learning| learning.learning_seconds(started.elapsed().as_secs_f64());
    let stop_reason = loop {
        if let Some(reason) = learning.exhausted(seconds(&learning)) {
            break reason;
        }
        let start = learning.next_start().expect("valid starts exist");
        let clock = Instant::now();
        let episode: Episode = generator.run(start, &learning.trainer.net)?;
        seconds_episodes += clock.elapsed().as_secs_f64();
        generator.grow_exploration();
        learning.record(&episode, true);
        let loss = learning.train_due(product, usize::MAX)?;

        let mut record_exact = None;
        let mut done = None;
        evaluated_last = learning.evaluation_due();
        if evaluated_last {
            done = learning.evaluate(product, generator.tree())?;
            record_exact = Some(learning.state.success_exact);
        }
        observe(&EpisodeRecord {
            episode: learning.state.episodes,
            start: episode.start,
            success: episode.success,
            steps: episode.steps.len(),
            search_steps: episode.search_steps,
            simulator_calls: episode.simulator_calls,
            expansions: episode.expansions,
            loss,
            success_exact: record_exact,
            seconds: seconds(&learning),
        });
        if let Some(reason) = done {
            break reason;
        }
    };
    if !evaluated_last && !learning.valid_starts().is_empty() {
        learning.evaluate(product, generator.tree())?;
    }
    let s = &learning.state;
    let outcome = TrainingOutcome {
        episodes: s.episodes,
        successful_episodes: s.successful_episodes,
        train_seconds: seconds(&learning),
        search_steps: s.search_steps,
        simulator_calls: s.simulator_calls,
        seconds_episodes,
        seconds_training: s.seconds_training,
        seconds_evaluation: s.seconds_evaluation,
        stop_reason,
        success_exact: s.success_exact,
        scoring: s.scoring,
        optimum: learning.optimum(),
        valid_starts: learning.valid_starts().to_vec(),
    };
    let (tree, encoder) = generator.into_parts();
    let table = PolicyTable::from_tree(&tree, config.search.extraction);
    Ok((TrainedModel { tree, table, net: learning.trainer.net, encoder, horizon }, outcome))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ltlf::parse;
    use crate::method::config::Preset;
    use crate::product::Status;
    use crate::world::{CellSpec, World};

    /// Each evaluation plays the policy once from a valid start with a generator of its own:
    /// the same seed gives the same run, and the learner's own draws are untouched by it.
    #[test]
    fn an_evaluation_plays_the_policy_once_from_a_valid_start() {
        let mut cells = vec![CellSpec::default(); 12];
        cells[11].labels = vec![0];
        let world = World::new(3, 4, cells, vec!["g".into()], vec![], 0.8, (0..11).collect());
        let product = Product::new(world, &parse("F g").unwrap()).unwrap();
        let config = Preset::Best.config(0.8);
        let tree = SearchTree::new(&product, 10, config.search.time_aware);
        let played = || {
            let mut learning = Learning::new(&product, 10, Semantics::FirstAcceptance, &config).unwrap();
            assert!(learning.playback().is_none(), "nothing played before an evaluation");
            learning.evaluate(&product, &tree).unwrap();
            let run = learning.playback().expect("a run at the evaluation").clone();
            (run, learning.next_start())
        };
        let ((run, start), (again, same_start)) = (played(), played());
        assert_eq!(run, again, "the same seed, the same playback");
        assert_eq!(start, same_start);
        let first = product.world().cell_of(run.states[0].world);
        assert!(product.world().starts().contains(&first), "it starts at a candidate start");
        assert!(run.states.len() <= 10 && run.actions.len() + 1 == run.states.len());
        let last = *run.states.last().unwrap();
        assert_eq!(run.success, product.status(last, Semantics::FirstAcceptance) == Status::Succeeded);
    }

    /// A snapshot judged on its own gets the verdict the policy got in place, and keeps it
    /// while the learner's network changes: the snapshot's network is a copy.
    #[test]
    fn a_snapshot_keeps_its_verdict_while_the_learners_network_changes() {
        let mut cells = vec![CellSpec::default(); 20];
        cells[19].labels = vec![0];
        cells[6].trap = true;
        let world = World::new(4, 5, cells, vec!["g".into()], vec![], 0.8, (0..6).collect());
        let product = Product::new(world, &parse("F g").unwrap()).unwrap();
        let config = Preset::Best.config(0.8);
        // An empty tree: the network answers for every state.
        let tree = SearchTree::new(&product, 12, config.search.time_aware);
        let mut learning = Learning::new(&product, 12, Semantics::FirstAcceptance, &config).unwrap();
        learning.evaluate(&product, &tree).unwrap();
        let in_place = learning.state.success_exact;
        let mut snapshot = learning.snapshot(Arc::new(product.clone()), &tree).unwrap();
        let other = PolicyValueNet::new(learning.encoder().shape(), &config.network, 99).unwrap();
        learning.trainer.net.load_bytes(&other.to_bytes().unwrap()).unwrap();
        let judged = snapshot.judge().unwrap();
        assert_eq!(judged.success, in_place, "the snapshot's network did not change");
        learning.conclude_snapshot(&snapshot, judged);
        assert_eq!(learning.state.success_exact, in_place);
        learning.evaluate(&product, &tree).unwrap();
        assert_ne!(learning.state.success_exact, in_place, "another network, another policy");
    }

    /// Where the exact evaluation does not fit, the referee samples: its score and interval
    /// agree with the exact score of the same policy, and the run says how it was scored.
    #[test]
    fn a_sampled_referee_agrees_with_the_exact_one() {
        let text = "formula = \"F g & G ! person\"\nhorizon = 12\nslip = 0.8\nmap = \"\"\"\n. . . .\n. # . .\n. . . g\n\"\"\"\n\
                    [legend]\ng = \"g\"\n\n[[mover]]\nlabel = \"person\"\nstart = [[2, 0], [0, 3]]\n";
        let case = crate::world::Case::parse(text, "people.toml", "people").unwrap();
        let product = Product::of_case(&case).unwrap();
        let config = TrainingConfig { max_episodes: 30, ..Preset::Best.config(0.8) };
        let (model, outcome) = train(&product, 12, Semantics::FirstAcceptance, &config, &mut |_| {}).unwrap();
        assert_eq!(outcome.scoring, Scoring::Exact, "this table fits");
        let mut learning = Learning::new(&product, 12, Semantics::FirstAcceptance, &config).unwrap();
        learning.evaluate(&product, &model.tree).unwrap();
        let exact = learning.state.success_exact;
        assert!(exact > 0.2, "30 episodes learn something: {exact}");
        learning.scorer.exact_fits = false;
        learning.evaluate(&product, &model.tree).unwrap();
        let Scoring::Sampled { runs, low, high } = learning.state.scoring else { panic!("sampled") };
        assert_eq!(runs, REFEREE_SAMPLED_RUNS);
        assert!(low <= exact && exact <= high, "exact {exact} in the sampled interval [{low}, {high}]");
        assert!(low <= learning.state.success_exact && learning.state.success_exact <= high);
    }
}
