//! The referee's judgement of an extracted policy, apart from the learning that made it.
//!
//! Scoring a policy exactly asks it about every state a run can reach; where the table has
//! no move the network answers. With a forward pass on the whole map per state, a 100×100
//! map's check took about 80 s (now one pass per context, `network::RobotSweep`, and some
//! 9 s beside two actors). The single-process trainer judges in place
//! ([`super::training::Learning::evaluate`]). The experiment loop must not stop for that
//! long: its actors wait for their acknowledgements and give up. It takes a
//! [`PolicySnapshot`] (the table and a copy of the network) and has it judged on a thread
//! of its own while it goes on. Both ways end in the same [`Judged`].

use super::policy::{ExtractedPolicy, PolicyTable, Rollout, evaluate_exact, rollout};
use super::training::{Scoring, referee_sampled};
use crate::encoding::Encoder;
use crate::network::{NetworkError, PolicyValueNet};
use crate::product::{Product, Semantics};
use crate::referee::judge;
use crate::world::CellIndex;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use std::sync::Arc;
use std::time::Instant;

/// How the referee scores this run's policies: the same for every evaluation.
#[derive(Clone, Debug)]
pub struct Scorer {
    pub horizon: usize,
    pub semantics: Semantics,
    /// The starts from which success is possible.
    pub valid: Arc<[CellIndex]>,
    /// Whether the solver's evaluation table fits (else the referee samples).
    pub exact_fits: bool,
}

/// The referee's verdict on one policy.
#[derive(Clone, Debug)]
pub struct Judged {
    /// Mean success over the valid starts.
    pub success: f64,
    pub scoring: Scoring,
    /// Whether every valid start surely succeeds (known only when scored exactly).
    pub every_start_solved: bool,
    /// One sampled run of the policy from a random valid start, for watching.
    pub playback: Option<Rollout>,
    pub seconds: f64,
}

impl Scorer {
    /// Scores `policy`, then plays it once for the playback with `rng` (which sampled
    /// scoring draws from too).
    pub fn judge<'a>(&self, policy: &mut ExtractedPolicy<'a>, rng: &mut ChaCha8Rng) -> Result<Judged, NetworkError> {
        let clock = Instant::now();
        let (horizon, semantics, valid) = (self.horizon, self.semantics, &self.valid[..]);
        let (success, scoring, every_start_solved) = if self.exact_fits {
            let values = judge(|| evaluate_exact(policy, horizon, semantics, valid))?;
            let solved = values.values.iter().all(|(_, v)| *v >= 1.0 - 1e-9);
            (values.mean_over(valid), Scoring::Exact, solved)
        } else {
            let (success, scoring) = judge(|| referee_sampled(policy, horizon, semantics, valid, rng))?;
            (success, scoring, false)
        };
        // The exact evaluation asked the policy about every state a run can reach: this run
        // asks nothing new of the network.
        let playback = if valid.is_empty() {
            None
        } else {
            let start = valid[rng.random_range(0..valid.len())];
            Some(rollout(policy, horizon, semantics, start, rng)?)
        };
        Ok(Judged { success, scoring, every_start_solved, playback, seconds: clock.elapsed().as_secs_f64() })
    }
}

/// The learner's counts when a policy was taken: whether it is still the learner's, and
/// the search and simulator calls a run that its verdict ends reports.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Counts {
    pub episodes: usize,
    pub search_steps: u64,
    pub simulator_calls: u64,
    pub training_steps: u64,
}

/// A policy as it was when taken, owned, so that another thread can judge it.
pub struct PolicySnapshot {
    pub table: PolicyTable,
    /// A copy of the network: training goes on changing the learner's own.
    pub net: PolicyValueNet,
    pub counts: Counts,
    encoder: Encoder,
    product: Arc<Product>,
    scorer: Scorer,
    /// The playback's generator, handed back with the verdict.
    pub rng: ChaCha8Rng,
}

impl PolicySnapshot {
    pub(super) fn new(
        table: PolicyTable,
        net: PolicyValueNet,
        counts: Counts,
        encoder: Encoder,
        product: Arc<Product>,
        scorer: Scorer,
        rng: ChaCha8Rng,
    ) -> PolicySnapshot {
        PolicySnapshot { table, net, counts, encoder, product, scorer, rng }
    }

    /// The referee's verdict on the snapshot's policy.
    pub fn judge(&mut self) -> Result<Judged, NetworkError> {
        let PolicySnapshot { table, net, encoder, product, scorer, rng, .. } = self;
        let mut policy = ExtractedPolicy::new(table, net, encoder, product, scorer.horizon);
        scorer.judge(&mut policy, rng)
    }
}
