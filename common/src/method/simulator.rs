//! Where the search's simulated moves come from: the simulator, or what it has already
//! answered.
//!
//! Every simulated move is a draw of the world's next state. The paper asks the simulator
//! for each; on a world of a few thousand states the same (world state, move) pairs are
//! then asked millions of times (in the scale suite ours made 117–5,500 times the
//! certainty-equivalence planner's calls to reach the same target). With
//! `search.answers_per_move = K`, a pair asked K times has its later simulated outcomes
//! drawn from its answers, in proportion: certainty equivalence inside the search, as the
//! planner's estimate is. A fixed K is not enough where it matters: the search favours
//! the moves whose answers happened to be lucky (the optimizer's curse), and the pairs it
//! draws most are those on the paths it plans. So a pair gets K more answers each time
//! its draws double (after n draws, K·(1 + ⌊log₂(1 + n/K)⌋) answers): the most used pairs
//! are known best, at a cost logarithmic in their use. The moves an episode plays are
//! always the simulator's (they are what happened) and join the answers. Only counts of
//! what the simulator said are kept: the true model is never read.

use crate::world::{Action, SampledModel, World, WorldState};
use rand::Rng;

/// The most world states whose answers a simulator keeps (about 350 bytes each): past it
/// (worlds with movers, whose states are too many to meet twice), a state not met yet is
/// asked every time.
pub const MAX_ANSWERED_STATES: usize = 1 << 18;

/// The simulator as the search and the episodes see it, counting its calls.
#[derive(Clone, Debug, Default)]
pub struct Simulator {
    /// Answers per pair before the search reuses them; `None`: always ask.
    answers_per_move: Option<u32>,
    answers: SampledModel,
    /// Per row of `answers` and move, the simulated moves drawn for the pair.
    draws: Vec<[u64; 4]>,
    calls: u64,
}

impl Simulator {
    /// A simulator that reuses a pair's answers once it has `answers_per_move` of them.
    pub fn new(answers_per_move: Option<u32>) -> Simulator {
        Simulator { answers_per_move, ..Simulator::default() }
    }

    /// A move the search simulates: the simulator's answer, or one drawn from its past
    /// answers once the pair has enough.
    pub fn simulate(&mut self, world: &World, state: WorldState, action: Action, rng: &mut impl Rng) -> WorldState {
        let Some(k) = self.answers_per_move else { return self.ask(world, state, action, rng) };
        // One hash lookup per simulated move: it is the search's innermost step.
        let row = match self.answers.slot.get(&state) {
            Some(&row) => row,
            None => return self.play(world, state, action, rng),
        };
        let draws = &mut self.draws[row][action as usize];
        *draws += 1;
        let k = u64::from(k);
        let wanted = k * u64::from(1 + (1 + *draws / k).ilog2());
        if u64::from(self.answers.outcomes[row][action as usize].1) >= wanted
            && let Some(next) = self.answers.draw_in(row, action, rng)
        {
            return next;
        }
        let next = self.ask(world, state, action, rng);
        self.answers.count_in(row, action, next, 1);
        next
    }

    /// A move an episode plays: always the simulator's, kept among the answers.
    pub fn play(&mut self, world: &World, state: WorldState, action: Action, rng: &mut impl Rng) -> WorldState {
        let next = self.ask(world, state, action, rng);
        let room = self.answers.knows(state) || self.answers.states() < MAX_ANSWERED_STATES;
        if self.answers_per_move.is_some() && room {
            let row = self.answers.row(state);
            self.answers.count_in(row, action, next, 1);
            self.draws.resize(self.answers.states(), [0; 4]);
        }
        next
    }

    fn ask(&mut self, world: &World, state: WorldState, action: Action, rng: &mut impl Rng) -> WorldState {
        self.calls += 1;
        world.sample(state, action, rng)
    }

    /// What the simulator has answered so far.
    pub(crate) fn answers(&self) -> &SampledModel {
        &self.answers
    }

    /// Calls to the simulator so far.
    pub fn calls(&self) -> u64 {
        self.calls
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::Case;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn slippery_world() -> World {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../cases/sequential_delivery_0.toml");
        Case::load(&path).unwrap().world.with_slip(0.8)
    }

    #[test]
    fn a_pair_is_asked_k_more_times_each_time_its_draws_double() {
        let world = slippery_world();
        let state = world.sample_initial_state(world.starts()[0], &mut ChaCha8Rng::seed_from_u64(0));
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut simulator = Simulator::new(Some(8));
        let mut seen = std::collections::BTreeSet::new();
        let mut calls = Vec::new();
        for draw in 1..=8 * 1023u64 {
            let before = simulator.calls();
            let next = simulator.simulate(&world, state, Action::Up, &mut rng);
            if simulator.calls() == before {
                assert!(seen.contains(&next), "a reused draw is one of the simulator's answers");
            }
            seen.insert(next);
            if draw.is_power_of_two() {
                calls.push(simulator.calls());
            }
        }
        // After n draws, 8·(1 + ⌊log₂(1 + n/8)⌋) answers (give or take the draw that
        // crosses a doubling): 8 at first, 8 more each time the draws double.
        assert_eq!(simulator.calls(), 8 * 10, "8 · (1 + log₂ 1024) answers after 8 · 1023 draws");
        assert!(calls.windows(2).all(|w| w[0] <= w[1]) && calls[3] == 8, "the first 8 draws are all asked: {calls:?}");
        assert!(seen.len() >= 2, "a slippery move has more than one outcome");
        simulator.simulate(&world, state, Action::Down, &mut rng);
        simulator.play(&world, state, Action::Up, &mut rng);
        assert_eq!(simulator.calls(), 82, "another move is asked, and a played move always is");
    }

    #[test]
    fn without_reuse_every_simulated_move_is_a_call() {
        let world = slippery_world();
        let state = world.sample_initial_state(world.starts()[0], &mut ChaCha8Rng::seed_from_u64(0));
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut simulator = Simulator::new(None);
        for _ in 0..100 {
            simulator.simulate(&world, state, Action::Right, &mut rng);
        }
        assert_eq!(simulator.calls(), 100);
        assert_eq!(simulator.answers.states(), 0, "nothing kept");
    }
}
