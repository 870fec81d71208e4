//! The exact finite-horizon solver: backward induction over the product MDP with the
//! world's true probabilities. It gives the optimal probability of success within T states
//! from every start — the ceiling no learner can beat — and scores any given policy
//! exactly, without sampling noise.
//!
//! Time index `t` is the position in the trajectory `s0 … s_{T-1}`: at `t` the run has
//! made `t` moves and may make `T − 1 − t` more.

use crate::product::{Product, ProductState, Semantics, Status};
use crate::world::{Action, CellIndex, World, WorldState};

mod layered;

pub use layered::{LayersTooLarge, MAX_LAYERED_STATES, check_layers, evaluate_by_layers, optimum_by_layers};

const NO_ACTION: u8 = u8::MAX;

/// The most (product state, time) entries a solution, an evaluation or a run's tables may
/// hold: the solver allocates 9 bytes for each and a time-aware search tree about 13, so
/// this stays under a gigabyte. Callers check it with [`check_table`] before they allocate.
pub const MAX_TABLE_ENTRIES: usize = 1 << 26;

/// A horizon and product too large to tabulate.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error(
    "horizon {horizon} × {states} product states needs more than {MAX_TABLE_ENTRIES} table entries \
     (a value per state and time): lower the horizon"
)]
pub struct TableTooLarge {
    pub horizon: usize,
    pub states: usize,
}

/// Whether a table of a value per product state and time index fits [`MAX_TABLE_ENTRIES`].
pub fn check_table(product: &Product, horizon: usize) -> Result<(), TableTooLarge> {
    let states = product.states();
    match states.checked_mul(horizon) {
        Some(entries) if entries <= MAX_TABLE_ENTRIES => Ok(()),
        _ => Err(TableTooLarge { horizon, states }),
    }
}

/// Success probabilities (and the actions behind them) at every time index and product state.
#[derive(Clone, Debug)]
pub struct Solution {
    horizon: usize,
    semantics: Semantics,
    states: usize,
    /// `[t * states + index]`.
    values: Vec<f64>,
    actions: Vec<u8>,
}

/// Every start's success probability under one solution.
#[derive(Clone, Debug, PartialEq)]
pub struct StartValues {
    /// (start cell, probability of success), for every candidate start.
    pub values: Vec<(CellIndex, f64)>,
}

impl StartValues {
    /// Starts from which success is possible (probability > 0).
    pub fn valid(&self) -> Vec<CellIndex> {
        self.values.iter().filter(|(_, v)| *v > 0.0).map(|(c, _)| *c).collect()
    }

    /// The mean over the given starts (0 when there are none).
    pub fn mean_over(&self, starts: &[CellIndex]) -> f64 {
        let picked: Vec<f64> = self.values.iter().filter(|(c, _)| starts.contains(c)).map(|(_, v)| *v).collect();
        if picked.is_empty() { 0.0 } else { picked.iter().sum::<f64>() / picked.len() as f64 }
    }

    /// The mean over the valid starts: the paper's success rate from uniformly random
    /// valid starts.
    pub fn mean_over_valid(&self) -> f64 {
        self.mean_over(&self.valid())
    }
}

/// Where a move leads and with what probability: the world's true model (for the referee),
/// or a model estimated from samples (for a planner that learns it).
pub trait Dynamics {
    /// The distribution of the next world state; empty where nothing is known, which the
    /// solver values as failure.
    fn outcomes(&self, state: WorldState, action: Action) -> Vec<(WorldState, f64)>;
}

impl Dynamics for World {
    fn outcomes(&self, state: WorldState, action: Action) -> Vec<(WorldState, f64)> {
        self.transition(state, action)
    }
}

/// The optimal success probability from every candidate start: from the whole table where
/// it fits [`MAX_TABLE_ENTRIES`], else by two layers of values ([`optimum_by_layers`]).
pub fn optimum(
    product: &Product,
    horizon: usize,
    semantics: Semantics,
    on_layer: &mut dyn FnMut(usize),
) -> Result<StartValues, LayersTooLarge> {
    match check_table(product, horizon) {
        Ok(()) => Ok(solve(product, horizon, semantics).start_values(product)),
        Err(_) => optimum_by_layers(product, horizon, semantics, on_layer),
    }
}

/// The optimal success probabilities and a time-indexed optimal policy.
pub fn solve(product: &Product, horizon: usize, semantics: Semantics) -> Solution {
    solve_on(product, product.world(), horizon, semantics)
}

/// The same on `dynamics` in place of the world's own: the product's automaton, labels and
/// walls with another model of the moves.
pub fn solve_on(product: &Product, dynamics: &dyn Dynamics, horizon: usize, semantics: Semantics) -> Solution {
    backward(product, dynamics, horizon, semantics)
}

/// The exact success probability of `policy` from each of `starts`. `policy` picks the
/// action at time index `t` in a product state (stationary policies ignore `t`); it is
/// asked only about the (t, state) pairs the policy can actually reach, once each.
pub fn evaluate(
    product: &Product,
    horizon: usize,
    semantics: Semantics,
    starts: &[CellIndex],
    policy: &mut dyn FnMut(usize, ProductState) -> Action,
) -> StartValues {
    evaluate_on(product, product.world(), horizon, semantics, starts, policy)
}

/// The same on `dynamics` in place of the world's own model.
pub fn evaluate_on(
    product: &Product,
    dynamics: &dyn Dynamics,
    horizon: usize,
    semantics: Semantics,
    starts: &[CellIndex],
    policy: &mut dyn FnMut(usize, ProductState) -> Action,
) -> StartValues {
    assert!(horizon >= 1, "a trajectory has at least one state");
    let mut memo = vec![f64::NAN; horizon * product.states()];
    let walk = Walk { product, dynamics, horizon, semantics };
    let values = starts
        .iter()
        .map(|&cell| {
            let firsts = product.starts_from(cell);
            (cell, firsts.into_iter().map(|(state, p)| p * walk.value(0, state, policy, &mut memo)).sum())
        })
        .collect();
    StartValues { values }
}

/// What a policy evaluation walks: the product, the model of its moves, the horizon.
struct Walk<'a> {
    product: &'a Product,
    dynamics: &'a dyn Dynamics,
    horizon: usize,
    semantics: Semantics,
}

/// One (t, state) whose value is being summed over its successors.
struct Pending {
    t: usize,
    state: ProductState,
    key: usize,
    successors: Vec<(WorldState, f64)>,
    next: usize,
    value: f64,
}

impl Walk<'_> {
    /// The value of `state` at time index `t` under `policy`, depth first over what it can
    /// reach, by an explicit stack: the depth is the horizon, which a user sets.
    fn value(
        &self,
        t: usize,
        state: ProductState,
        policy: &mut dyn FnMut(usize, ProductState) -> Action,
        memo: &mut [f64],
    ) -> f64 {
        let Walk { product, dynamics, horizon, semantics } = *self;
        // `[t * states + index]`, NaN until computed: the learner evaluates often, and a dense
        // table is cheaper than hashing every (t, state), which took a fifth of an evaluation.
        let known = |t: usize, state: ProductState, memo: &[f64]| -> Result<f64, usize> {
            if t == horizon - 1 {
                return Ok(f64::from(u8::from(product.succeeds_at_horizon(state))));
            }
            match product.status(state, semantics) {
                Status::Succeeded => return Ok(1.0),
                Status::Failed => return Ok(0.0),
                Status::Running => {}
            }
            let key = t * product.states() + product.index(state);
            if memo[key].is_nan() { Err(key) } else { Ok(memo[key]) }
        };
        let mut open = |t: usize, state: ProductState, key: usize| Pending {
            t,
            state,
            key,
            successors: dynamics.outcomes(state.world, policy(t, state)),
            next: 0,
            value: 0.0,
        };
        let mut stack = match known(t, state, memo) {
            Ok(value) => return value,
            Err(key) => vec![open(t, state, key)],
        };
        let mut returned: Option<f64> = None;
        loop {
            let top = stack.last_mut().expect("the stack ends when its root returns");
            if let Some(value) = returned.take() {
                top.value += top.successors[top.next].1 * value;
                top.next += 1;
            }
            if top.next == top.successors.len() {
                let (key, value) = (top.key, top.value);
                memo[key] = value;
                stack.pop();
                if stack.is_empty() {
                    return value;
                }
                returned = Some(value);
                continue;
            }
            let (t, next) = (top.t + 1, product.advance(top.state, top.successors[top.next].0));
            match known(t, next, memo) {
                Ok(value) => returned = Some(value),
                Err(key) => stack.push(open(t, next, key)),
            }
        }
    }
}

fn backward(product: &Product, dynamics: &dyn Dynamics, horizon: usize, semantics: Semantics) -> Solution {
    assert!(horizon >= 1, "a trajectory has at least one state");
    let world = product.world();
    let states = product.states();
    // The next-state distribution of every (world state, action), once.
    let transitions: Vec<[Vec<(WorldState, f64)>; 4]> = (0..world.states() as WorldState)
        .map(|w| {
            if world.is_wall(world.cell_of(w)) {
                Default::default()
            } else {
                Action::ALL.map(|a| dynamics.outcomes(w, a))
            }
        })
        .collect();
    let mut values = vec![0.0; horizon * states];
    let mut actions = vec![NO_ACTION; horizon * states];
    for t in (0..horizon).rev() {
        let (now, later) = values.split_at_mut((t + 1) * states);
        let now = &mut now[t * states..];
        for index in 0..states {
            let state = product.state_at(index);
            if world.is_wall(world.cell_of(state.world)) {
                continue;
            }
            if t == horizon - 1 {
                now[index] = f64::from(u8::from(product.succeeds_at_horizon(state)));
                continue;
            }
            match product.status(state, semantics) {
                Status::Succeeded => now[index] = 1.0,
                Status::Failed => {}
                Status::Running => {
                    let next = &later[..states];
                    let worth = |a: Action| -> f64 {
                        transitions[state.world as usize][a as usize]
                            .iter()
                            .map(|&(w, p)| p * next[product.index(product.advance(state, w))])
                            .sum()
                    };
                    let (action, value) = Action::ALL.iter().map(|&a| (a, worth(a))).fold(
                        (Action::Up, f64::NEG_INFINITY),
                        |best, (a, v)| {
                            if v > best.1 { (a, v) } else { best }
                        },
                    );
                    now[index] = value;
                    actions[t * states + index] = action as u8;
                }
            }
        }
    }
    Solution { horizon, semantics, states, values, actions }
}

impl Solution {
    pub fn horizon(&self) -> usize {
        self.horizon
    }

    pub fn semantics(&self) -> Semantics {
        self.semantics
    }

    /// The success probability from `state` at time index `t`.
    pub fn value(&self, product: &Product, t: usize, state: ProductState) -> f64 {
        self.values[t * self.states + product.index(state)]
    }

    /// The action taken at time index `t` in `state`, or `None` where the run has ended.
    pub fn action(&self, product: &Product, t: usize, state: ProductState) -> Option<Action> {
        Action::from_index(self.actions[t * self.states + product.index(state)] as usize)
    }

    /// The success probability from every candidate start of the world.
    pub fn start_values(&self, product: &Product) -> StartValues {
        let value = |cell| product.starts_from(cell).into_iter().map(|(s, p)| p * self.value(product, 0, s)).sum();
        StartValues { values: product.world().starts().iter().map(|&cell| (cell, value(cell))).collect() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ltlf::parse;
    use crate::world::{CellSpec, World};

    /// A 1×n corridor with label `g` at the right end; start at the left end.
    fn corridor(n: usize, slip: f64) -> Product {
        let mut cells = vec![CellSpec::default(); n];
        cells[n - 1].labels = vec![0];
        let world = World::new(1, n, cells, vec!["g".into()], vec![], slip, vec![0]);
        Product::new(world, &parse("F g").unwrap()).unwrap()
    }

    #[test]
    fn horizon_counts_states_not_moves() {
        // Reaching the end of a 4-cell corridor takes 3 moves, so 4 states.
        let p = corridor(4, 1.0);
        assert_eq!(solve(&p, 3, Semantics::FirstAcceptance).start_values(&p).values, vec![(0, 0.0)]);
        assert_eq!(solve(&p, 4, Semantics::FirstAcceptance).start_values(&p).values, vec![(0, 1.0)]);
    }

    #[test]
    fn slippery_corridor_matches_hand_computation() {
        // Moving right in a 1×2 corridor: a slip goes up or down, into the border, so stays.
        // Success within T states = 1 - 0.2^(T-1).
        let p = corridor(2, 0.8);
        for t in 1..6 {
            let v = solve(&p, t, Semantics::FirstAcceptance).start_values(&p).values[0].1;
            assert!((v - (1.0 - 0.2f64.powi(t as i32 - 1))).abs() < 1e-12, "T={t}: {v}");
        }
    }

    #[test]
    fn end_of_horizon_needs_the_last_state_accepted() {
        // G F-style task on finite traces: "F g" accepts once g seen; "g at the end" differs.
        let mut cells = vec![CellSpec::default(); 3];
        cells[2].labels = vec![0];
        let world = World::new(1, 3, cells, vec!["g".into()], vec![], 1.0, vec![0]);
        let p = Product::new(world, &parse("F G g").unwrap()).unwrap();
        // Staying on g is possible (push right into the border), so both semantics reach it.
        assert_eq!(solve(&p, 3, Semantics::EndOfHorizon).start_values(&p).values[0].1, 1.0);
        let p2 = Product::new(p.world().clone(), &parse("F g & F !g & G (g -> X !g)").unwrap()).unwrap();
        // Under end-of-horizon the trace must end off g after visiting it; 4 states suffice.
        assert_eq!(solve(&p2, 3, Semantics::EndOfHorizon).start_values(&p2).values[0].1, 0.0);
        assert_eq!(solve(&p2, 4, Semantics::EndOfHorizon).start_values(&p2).values[0].1, 1.0);
    }

    #[test]
    fn evaluating_the_optimal_policy_gives_the_optimum() {
        let p = corridor(5, 0.8);
        let best = solve(&p, 9, Semantics::FirstAcceptance);
        let mut asked = 0;
        let mut policy = |t: usize, s: ProductState| {
            asked += 1;
            best.action(&p, t, s).expect("asked only where the run goes on")
        };
        let scored = evaluate(&p, 9, Semantics::FirstAcceptance, p.world().starts(), &mut policy);
        assert_eq!(scored, best.start_values(&p));
        // Only reachable pairs are asked about: at most 5 cells at each of 8 time indices.
        assert!(asked <= 5 * 8, "{asked}");
        // Always going left never succeeds.
        let left = evaluate(&p, 9, Semantics::FirstAcceptance, &[0], &mut |_, _| Action::Left);
        assert_eq!(left.values[0].1, 0.0);
    }
}
