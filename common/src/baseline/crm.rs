//! CRM: tabular Q-learning with counterfactual experiences for reward machines (Toro
//! Icarte, Klassen, Valenzano, McIlraith: "Reward Machines: Exploiting Reward Function
//! Structure in Reinforcement Learning", JAIR 2022).
//!
//! Every simulated world step `w --a--> w'` is replayed from every automaton state `q` a
//! run can be in: the experience `(w, q) --a--> (w', δ(q, L(w')))` with reward 1 when it
//! reaches acceptance, ending where the run would end. Learning rate 0.5, ε = 0.1, γ = 0.9,
//! values initialised optimistically at 2.0, ties broken at random (as its code does).
//!
//! Our DFA is the reward machine. Entering a forbidden cell leads to the rejecting sink,
//! which ends the run with reward 0 in every automaton state — unlike the published office
//! tasks, which pay the goal reward when the agent touches a decoration in the last
//! machine state (so CRM learns to end on a decoration).

use super::{QTable, StepLearner, explore};
use crate::product::{Product, ProductState, Semantics, Status};
use crate::world::Action;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// CRM's constants, with its published values as defaults.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CrmConfig {
    pub learning_rate: f64,
    pub exploration: f64,
    pub discount: f64,
    /// Every action value starts here (optimism drives exploration).
    pub initial_value: f64,
}

impl Default for CrmConfig {
    fn default() -> Self {
        CrmConfig { learning_rate: 0.5, exploration: 0.1, discount: 0.9, initial_value: 2.0 }
    }
}

/// The CRM learner of one product.
pub struct Crm<'a> {
    product: &'a Product,
    semantics: Semantics,
    config: CrmConfig,
    q: QTable,
    /// The automaton states a run can be in, i.e. not ended (a status depends on the
    /// automaton state alone).
    live: Vec<u32>,
}

impl<'a> Crm<'a> {
    pub fn new(product: &'a Product, semantics: Semantics, config: CrmConfig) -> Crm<'a> {
        let live = super::live_automaton_states(product, semantics);
        let q = QTable::new(product.states(), config.initial_value);
        Crm { product, semantics, config, q, live }
    }
}

impl StepLearner for Crm<'_> {
    fn choose(&mut self, state: ProductState, _used: f64, rng: &mut ChaCha8Rng) -> Action {
        explore(&self.q, self.product.index(state), self.config.exploration, true, rng)
    }

    fn learn(&mut self, state: ProductState, action: Action, next: ProductState, _used: f64) {
        let dfa = self.product.dfa();
        for &q in &self.live {
            let from = ProductState { world: state.world, dfa: q };
            let to = self.product.advance(from, next.world);
            let reward = f64::from(u8::from(dfa.is_accepting(to.dfa) && !dfa.is_accepting(q)));
            let ends = self.product.status(to, self.semantics) != Status::Running;
            let later = if ends { 0.0 } else { self.config.discount * self.q.max(self.product.index(to)) };
            self.q.update(self.product.index(from), action, reward + later, self.config.learning_rate);
        }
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
    use super::super::{BaselineStop, Budget, RunSettings, learn};
    use super::*;
    use crate::ltlf::parse;
    use crate::world::{CellSpec, World};

    /// `s . g` on top of `. d .`: the direct way down from the start's neighbour is a
    /// decoration.
    fn office_corner() -> Product {
        let mut cells = vec![CellSpec::default(); 6];
        cells[2].labels = vec![0]; // g
        cells[4].labels = vec![1]; // d
        let world = World::new(2, 3, cells, vec!["g".into(), "d".into()], vec![], 1.0, vec![0, 1, 3, 5]);
        Product::new(world, &parse("G !d & F g").unwrap()).unwrap()
    }

    #[test]
    fn crm_replays_each_step_from_every_live_automaton_state() {
        // F (a & F b): three live DFA states before acceptance (start, a seen, ...).
        let product = crate::baseline::tests::a_then_b();
        let mut crm = Crm::new(&product, Semantics::FirstAcceptance, CrmConfig::default());
        assert!(crm.live.len() >= 2, "live states {:?}", crm.live);
        let start = product.start(0);
        let next = product.advance(start, product.world().initial_state(0));
        crm.learn(start, Action::Left, next, 0.0);
        for &q in &crm.live.clone() {
            let index = product.index(ProductState { world: start.world, dfa: q });
            assert_ne!(crm.q.row(index)[Action::Left as usize], 2.0, "dfa state {q} learned nothing");
            assert_eq!(crm.q.row(index)[Action::Right as usize], 2.0, "only the action taken is updated");
        }
    }

    #[test]
    fn crm_pays_nothing_for_entering_a_forbidden_cell() {
        let product = office_corner();
        let mut crm = Crm::new(&product, Semantics::FirstAcceptance, CrmConfig::default());
        // One step from above the decoration into it: the target is 0 (the run fails), so
        // the optimistic 2.0 halves to exactly 1.0 in every live automaton state.
        let above = product.start(1);
        let into = product.advance(above, product.world().initial_state(4));
        crm.learn(above, Action::Down, into, 0.0);
        for &q in &crm.live.clone() {
            let index = product.index(ProductState { world: above.world, dfa: q });
            assert_eq!(crm.q.row(index)[Action::Down as usize], 1.0, "dfa state {q}");
        }
        let mut crm = Crm::new(&product, Semantics::FirstAcceptance, CrmConfig::default());
        let settings = RunSettings::new(5, Budget::Steps(20_000), 1.0);
        let outcome = learn(&product, 6, Semantics::FirstAcceptance, &settings, &mut crm, &mut |_| {}).unwrap();
        assert_eq!(outcome.stop, BaselineStop::Target);
        assert_eq!(outcome.success_exact, 1.0, "the greedy policy never ends on the decoration");
        let q = crm.q.row(product.index(above));
        assert!(q[Action::Down as usize] < q[Action::Right as usize], "Q(down into d) ≥ Q(right to g): {q:?}");
    }
}
