//! The single-process training loop: episodes from smart starts, minibatch training after
//! each, exact evaluation of the extracted policy, and the stopping rule.
//!
//! The learner never reads the world's probabilities. The valid starts (where success is
//! possible at all) are part of the task, as in the paper; the solver supplies them and
//! the optimum, and scores the extracted policy for the stopping rule and the report.

use super::config::TrainingConfig;
use super::episode::{Episode, EpisodeGenerator};
use super::policy::{ExtractedPolicy, PolicyTable, evaluate_exact};
use super::search::SearchTree;
use crate::encoding::Encoder;
use crate::network::{Example, NetworkError, PolicyValueNet};
use crate::product::{Product, Semantics};
use crate::solver;
use crate::world::CellIndex;
use rand::seq::IndexedRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::time::Instant;

/// The replay buffer and the network's training.
pub struct Trainer {
    pub net: PolicyValueNet,
    buffer: VecDeque<Example>,
    capacity: usize,
    batch_size: usize,
    rng: ChaCha8Rng,
}

impl Trainer {
    pub fn new(net: PolicyValueNet, capacity: usize, batch_size: usize, seed: u64) -> Self {
        Trainer { net, buffer: VecDeque::new(), capacity, batch_size, rng: ChaCha8Rng::seed_from_u64(seed) }
    }

    pub fn add(&mut self, examples: impl IntoIterator<Item = Example>) {
        for example in examples {
            if self.buffer.len() == self.capacity {
                self.buffer.pop_front();
            }
            self.buffer.push_back(example);
        }
    }

    /// One minibatch step on examples drawn uniformly from the buffer; `None` if empty.
    pub fn step(&mut self) -> Result<Option<f32>, NetworkError> {
        if self.buffer.is_empty() {
            return Ok(None);
        }
        let batch: Vec<&Example> =
            (0..self.batch_size).map(|_| &self.buffer[self.rng.random_range(0..self.buffer.len())]).collect();
        self.net.train_step(&batch).map(Some)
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
}

/// One line of the metrics log.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct EpisodeRecord {
    pub episode: usize,
    pub start: CellIndex,
    pub success: bool,
    pub steps: usize,
    pub search_steps: u64,
    pub loss: Option<f32>,
    /// The extracted policy's exact success at the training horizon, when evaluated.
    pub success_exact: Option<f64>,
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
    pub train_seconds: f64,
    pub search_steps: u64,
    /// Where the time went: generating episodes, training the network, evaluating.
    pub seconds_episodes: f64,
    pub seconds_training: f64,
    pub seconds_evaluation: f64,
    pub stop_reason: StopReason,
    /// Exact success of the extracted policy at the training horizon, over valid starts.
    pub success_exact: f64,
    pub optimum: f64,
    pub valid_starts: Vec<CellIndex>,
}

/// Trains on `product` for trajectories of `horizon` states. `observe` sees every episode.
pub fn train(
    product: &Product,
    horizon: usize,
    semantics: Semantics,
    config: &TrainingConfig,
    observe: &mut dyn FnMut(&EpisodeRecord),
) -> Result<(TrainedModel, TrainingOutcome), NetworkError> {
    let started = Instant::now();
    let optimum = solver::solve(product, horizon, semantics).start_values(product);
    let valid = optimum.valid();
    let optimum_mean = optimum.mean_over_valid();
    let deterministic = product.world().slip() >= 1.0;

    let mut seeds = ChaCha8Rng::seed_from_u64(config.seed);
    let mut generator = EpisodeGenerator::new(product, horizon, semantics, config.search.clone(), seeds.random());
    let net = PolicyValueNet::new(generator.encoder().shape(), &config.network, seeds.random())?;
    let mut trainer = Trainer::new(net, config.replay_capacity, config.batch_size, seeds.random());
    let mut starts_rng = ChaCha8Rng::seed_from_u64(seeds.random());

    // Smart starts: a start counts as solved while its last episode succeeded.
    let mut solved = vec![false; valid.len()];
    let mut episodes = 0;
    let mut successful = 0;
    let mut search_steps = 0;
    let mut success_exact = 0.0;
    let (mut seconds_episodes, mut seconds_training, mut seconds_evaluation) = (0.0, 0.0, 0.0);
    let mut evaluated_last = false;
    let mut last_evaluation = 0;
    let mut training_credit = 0.0;
    let stop_reason = loop {
        if valid.is_empty() {
            break StopReason::Impossible;
        }
        if episodes >= config.max_episodes {
            break StopReason::EpisodeBudget;
        }
        if started.elapsed().as_secs_f64() >= config.max_seconds {
            break StopReason::TimeBudget;
        }
        let unsolved: Vec<usize> = (0..valid.len()).filter(|&i| !solved[i]).collect();
        let pick = if unsolved.is_empty() {
            starts_rng.random_range(0..valid.len())
        } else {
            *unsolved.choose(&mut starts_rng).expect("not empty")
        };
        let clock = Instant::now();
        let episode: Episode = generator.run(valid[pick], &trainer.net)?;
        seconds_episodes += clock.elapsed().as_secs_f64();
        generator.grow_exploration();
        solved[pick] = episode.success;
        episodes += 1;
        successful += usize::from(episode.success);
        search_steps += episode.search_steps;
        trainer.add(episode.examples(product, generator.encoder(), horizon));
        let clock = Instant::now();
        let mut loss = None;
        training_credit += config.train_steps_per_episode;
        while training_credit >= 1.0 {
            training_credit -= 1.0;
            loss = trainer.step()?;
        }
        seconds_training += clock.elapsed().as_secs_f64();

        // Evaluating costs a pass over every start: do it every `evaluate_every` episodes, and
        // in deterministic worlds as soon as every smart start has just been solved (the
        // likely moment to stop).
        let all_solved = deterministic && solved.iter().all(|&s| s);
        // Periodic evaluations grow sparser as training goes on (at least `evaluate_every`
        // and a tenth of the episodes so far apart), so that they cost a bounded share of
        // the time while depending on episode counts only: the same seed, the same run.
        let periodic =
            config.evaluate_every > 0 && episodes - last_evaluation >= config.evaluate_every.max(episodes / 10);
        let evaluate = all_solved || periodic;
        let mut record_exact = None;
        let mut done = None;
        evaluated_last = evaluate;
        if evaluate {
            last_evaluation = episodes;
            let clock = Instant::now();
            let values = exact_values(&generator, &trainer.net, config, &valid)?;
            success_exact = values.mean_over(&valid);
            record_exact = Some(success_exact);
            if deterministic && values.values.iter().all(|(_, v)| *v >= 1.0 - 1e-9) {
                done = Some(StopReason::Solved);
            } else if !deterministic && success_exact >= config.target_fraction * optimum_mean {
                done = Some(StopReason::TargetReached);
            }
            seconds_evaluation += clock.elapsed().as_secs_f64();
        }
        observe(&EpisodeRecord {
            episode: episodes,
            start: episode.start,
            success: episode.success,
            steps: episode.steps.len(),
            search_steps: episode.search_steps,
            loss,
            success_exact: record_exact,
            seconds: started.elapsed().as_secs_f64(),
        });
        if let Some(reason) = done {
            break reason;
        }
    };
    if !evaluated_last && !valid.is_empty() {
        success_exact = exact_values(&generator, &trainer.net, config, &valid)?.mean_over(&valid);
    }
    let outcome = TrainingOutcome {
        episodes,
        successful_episodes: successful,
        train_seconds: started.elapsed().as_secs_f64(),
        search_steps,
        seconds_episodes,
        seconds_training,
        seconds_evaluation,
        stop_reason,
        success_exact,
        optimum: optimum_mean,
        valid_starts: valid,
    };
    let (tree, encoder) = generator.into_parts();
    let table = PolicyTable::from_tree(&tree, config.search.extraction);
    Ok((TrainedModel { tree, table, net: trainer.net, encoder, horizon }, outcome))
}

/// The exact success of the policy extracted from the generator's statistics now, from
/// each valid start.
fn exact_values(
    generator: &EpisodeGenerator,
    net: &PolicyValueNet,
    config: &TrainingConfig,
    valid: &[CellIndex],
) -> Result<solver::StartValues, NetworkError> {
    let table = PolicyTable::from_tree(generator.tree(), config.search.extraction);
    let mut policy = ExtractedPolicy::new(&table, net, generator.encoder(), generator.product(), generator.horizon());
    evaluate_exact(&mut policy, generator.horizon(), generator.semantics(), valid)
}
