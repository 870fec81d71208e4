//! CSRL-style Q-learning on the product (Bozkurt, Wang, Zavlanos, Pajic: "Control
//! synthesis from linear temporal logic specifications using model-free reinforcement
//! learning", ICRA 2020), with its reward and schedules.
//!
//! - Reward 1 − γB on entering an accepting product state, where the discount is γB = 0.99;
//!   elsewhere reward 0 and discount γ = 0.99999.
//! - Learning rate and ε both max(1 − 1.5 k/K, floor), floors 0.001 and 0.01, over K
//!   episodes of T steps (under a time budget k/K is the fraction of the time used).
//! - ε-greedy with numpy's argmax (the first best action), greedy extraction.
//!
//! Our DFA replaces CSRL's LDBA. On first-acceptance runs an accepting state ends the run,
//! so its reward is paid once, on entry; a rejecting sink ends it with nothing. The LDBA's
//! epsilon moves, which CSRL explores uniformly (and which make the accepting states of
//! sequential delivery almost unreachable), do not exist here.

use super::{QTable, StepLearner, explore};
use crate::product::{Product, ProductState, Semantics, Status};
use crate::world::Action;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// CSRL's constants, with its published values as defaults.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CsrlConfig {
    /// γ, the discount outside accepting states.
    pub discount: f64,
    /// γB, the discount in accepting states; their reward is 1 − γB.
    pub discount_accepting: f64,
    /// The learning rate's and ε's schedules fall as 1 − decay · k/K ...
    pub decay: f64,
    /// ... down to these floors.
    pub rate_floor: f64,
    pub exploration_floor: f64,
}

impl Default for CsrlConfig {
    fn default() -> Self {
        CsrlConfig {
            discount: 0.99999,
            discount_accepting: 0.99,
            decay: 1.5,
            rate_floor: 0.001,
            exploration_floor: 0.01,
        }
    }
}

/// The CSRL learner of one product.
pub struct Csrl<'a> {
    product: &'a Product,
    semantics: Semantics,
    config: CsrlConfig,
    q: QTable,
}

impl<'a> Csrl<'a> {
    pub fn new(product: &'a Product, semantics: Semantics, config: CsrlConfig) -> Csrl<'a> {
        Csrl { product, semantics, config, q: QTable::new(product.states(), 0.0) }
    }

    fn schedule(&self, used: f64, floor: f64) -> f64 {
        (1.0 - self.config.decay * used).max(floor)
    }
}

impl StepLearner for Csrl<'_> {
    fn choose(&mut self, state: ProductState, used: f64, rng: &mut ChaCha8Rng) -> Action {
        let epsilon = self.schedule(used, self.config.exploration_floor);
        explore(&self.q, self.product.index(state), epsilon, false, rng)
    }

    fn learn(&mut self, state: ProductState, action: Action, next: ProductState, used: f64) {
        let accepting = self.product.dfa().is_accepting(next.dfa);
        let (reward, discount) = if accepting {
            (1.0 - self.config.discount_accepting, self.config.discount_accepting)
        } else {
            (0.0, self.config.discount)
        };
        let ends = self.product.status(next, self.semantics) != Status::Running;
        let later = if ends { 0.0 } else { discount * self.q.max(self.product.index(next)) };
        let rate = self.schedule(used, self.config.rate_floor);
        self.q.update(self.product.index(state), action, reward + later, rate);
    }

    fn greedy(&self) -> Vec<Action> {
        self.q.greedy()
    }

    fn learned(&self, index: usize) -> bool {
        self.q.learned(index)
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::corridor;
    use super::super::{Budget, RunSettings, learn};
    use super::*;

    #[test]
    fn csrl_solves_a_corridor_and_stops_at_the_target() {
        let product = corridor(6, 1.0);
        let mut csrl = Csrl::new(&product, Semantics::FirstAcceptance, CsrlConfig::default());
        let settings = RunSettings::new(3, Budget::Episodes(20_000), 1.0);
        let outcome = learn(&product, 8, Semantics::FirstAcceptance, &settings, &mut csrl, &mut |_| {}).unwrap();
        assert_eq!(outcome.success_exact, 1.0);
        assert_eq!(outcome.stop, super::super::BaselineStop::Target);
        assert!(outcome.episodes < 20_000, "stopped at the target, after {} episodes", outcome.episodes);
        assert_eq!(outcome.solved_at.map(|c| c.episodes), Some(outcome.episodes));
        // Every start moves right, towards g.
        for cell in 0..5 {
            assert_eq!(outcome.table.get(&product, product.start(cell), 0), Some(Action::Right), "cell {cell}");
        }
    }

    #[test]
    fn csrl_with_an_episode_budget_is_reproducible_from_its_seed() {
        let product = corridor(8, 0.8);
        let run = |seed| {
            let mut csrl = Csrl::new(&product, Semantics::FirstAcceptance, CsrlConfig::default());
            let settings = RunSettings::new(seed, Budget::Episodes(300), 0.8);
            let outcome = learn(&product, 10, Semantics::FirstAcceptance, &settings, &mut csrl, &mut |_| {}).unwrap();
            (outcome.table, outcome.steps, outcome.checks.iter().map(|c| c.success_exact).collect::<Vec<_>>())
        };
        assert_eq!(run(7), run(7));
        assert_ne!(run(7).1, run(8).1, "another seed simulates other steps");
    }

    #[test]
    fn csrl_values_an_accepting_entry_at_one_minus_its_discount() {
        let product = corridor(2, 1.0);
        let mut csrl = Csrl::new(&product, Semantics::FirstAcceptance, CsrlConfig::default());
        let start = product.start(0);
        let goal = product.advance(start, product.world().initial_state(1));
        for _ in 0..2000 {
            csrl.learn(start, Action::Right, goal, 0.0);
        }
        let q = csrl.q.row(product.index(start))[Action::Right as usize];
        assert!((q - 0.01).abs() < 1e-9, "Q = {q}");
    }
}
