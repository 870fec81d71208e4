//! What samples of the world's dynamics saw: per (world state, move), the next states and
//! how often each came. The certainty-equivalence planner plans on it; our search draws
//! from it once a pair has been asked often enough (`method::simulator`).

use super::{Action, World, WorldState};
use rand::Rng;
// Integer keys: Fx hashing is several times cheaper than SipHash.
use rustc_hash::FxHashMap as HashMap;

/// What the samples of one (world state, action) pair saw: (next state, times seen), and
/// the samples taken.
pub(crate) type Outcomes = (Vec<(WorldState, u32)>, u32);

/// Outcome counts of the sampled (world state, action) pairs: the estimated world.
#[derive(Clone, Debug, Default)]
pub(crate) struct SampledModel {
    /// World state → its row in `outcomes`, for the states met so far.
    pub(crate) slot: HashMap<WorldState, usize>,
    /// Per met state and action, what its samples saw.
    pub(crate) outcomes: Vec<[Outcomes; 4]>,
    /// Simulator calls made through [`draw`](Self::draw).
    pub(crate) calls: u64,
}

impl SampledModel {
    /// Simulator calls made.
    pub(crate) fn calls(&self) -> u64 {
        self.calls
    }

    /// World states met (and sampled).
    pub(crate) fn states(&self) -> usize {
        self.outcomes.len()
    }

    /// The met states, each at its row in `outcomes`.
    pub(crate) fn states_by_row(&self) -> Vec<WorldState> {
        let mut worlds = vec![0 as WorldState; self.states()];
        for (&world, &row) in &self.slot {
            worlds[row] = world;
        }
        worlds
    }

    /// Whether `state` has been met.
    pub(crate) fn knows(&self, state: WorldState) -> bool {
        self.slot.contains_key(&state)
    }

    /// Samples taken of (`state`, `action`).
    pub(crate) fn samples(&self, state: WorldState, action: Action) -> u32 {
        self.slot.get(&state).map_or(0, |&row| self.outcomes[row][action as usize].1)
    }

    /// The row of `state` in `outcomes`, added if it was not met yet.
    pub(crate) fn row(&mut self, state: WorldState) -> usize {
        *self.slot.entry(state).or_insert_with(|| {
            self.outcomes.push(Default::default());
            self.outcomes.len() - 1
        })
    }

    /// Counts `count` more outcomes `next` of (`state`, `action`).
    fn count(&mut self, state: WorldState, action: Action, next: WorldState, count: u32) {
        let row = self.row(state);
        self.count_in(row, action, next, count);
    }

    /// Counts `count` more outcomes `next` of (the state in `row`, `action`).
    pub(crate) fn count_in(&mut self, row: usize, action: Action, next: WorldState, count: u32) {
        let (seen, taken) = &mut self.outcomes[row][action as usize];
        match seen.iter_mut().find(|(s, _)| *s == next) {
            Some((_, c)) => *c += count,
            None => seen.push((next, count)),
        }
        *taken += count;
    }

    /// Takes `n` more samples of (`state`, `action`) from the simulator.
    pub(crate) fn draw(&mut self, world: &World, state: WorldState, action: Action, n: u32, rng: &mut impl Rng) {
        self.row(state);
        for _ in 0..n {
            self.count(state, action, world.sample(state, action, rng), 1);
        }
        self.calls += u64::from(n);
    }

    /// A next state of the pair (the state in `row`, `action`) drawn in proportion to how
    /// often the samples saw it, without asking the simulator; `None` where it has no
    /// sample.
    pub(crate) fn draw_in(&self, row: usize, action: Action, rng: &mut impl Rng) -> Option<WorldState> {
        let (seen, taken) = &self.outcomes[row][action as usize];
        if *taken == 0 {
            return None;
        }
        let mut pick = rng.random_range(0..*taken);
        for &(next, count) in seen {
            if pick < count {
                return Some(next);
            }
            pick -= count;
        }
        seen.last().map(|&(next, _)| next) // not reached: the counts add up to `taken`
    }

    /// Adds another model's samples (and calls) to this one's.
    pub(crate) fn absorb(&mut self, other: SampledModel) {
        for (state, row) in other.slot {
            for action in Action::ALL {
                for &(next, count) in &other.outcomes[row][action as usize].0 {
                    self.count(state, action, next, count);
                }
            }
        }
        self.calls += other.calls;
    }
}
