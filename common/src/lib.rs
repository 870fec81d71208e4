//! LTLZero's domain: LTLf tasks on grid worlds.
//!
//! A map of the pieces, in the order data flows through them:
//!
//! - [`ltlf`]: formulas — parser (Spot/LTLf2DFA syntax), tree, reference semantics.
//! - [`dfa`]: the minimal DFA of a formula, its accepting and rejecting sinks, and its
//!   JSON/Graphviz exports.
//! - [`world`]: grid worlds and the case files that describe them (map, legend, traps,
//!   slip, horizon, unlocks such as the craft world's bridge).
//! - [`generate`]: warehouses, rooms and mazes of any size, written as case files.
//! - [`product`]: the product MDP of a world and a DFA, and the success semantics.
//! - [`solver`]: exact finite-horizon backward induction: the optimum, valid starts, and
//!   exact evaluation of any policy.
//! - [`encoding`]: the network's tensor view of a product state.
//! - [`network`]: the candle policy/value network.
//! - [`method`]: MCTS, episodes, training, policy extraction (the paper's Sec. 4).
//! - [`baseline`]: the paper's baselines, CSRL-style and CRM Q-learning, on the same
//!   product, simulator and evaluator.
//! - [`transport`]: what travels between actors and learners (protobuf, checked).
//!
//! - [`confidence`]: Wilson intervals for sampled success rates.
//! - [`saved_run`]: a run directory read back, to play and score its policy.
//! - [`transfer`]: a run's network on a world and task it never saw (zero-shot).
//! - [`setting`]: a configuration's field replaced by its dotted name (`--set`).
//! - [`referee`]: who may read the world's true model (the solver, judging), counted.
//!
//! Invariant: only [`solver`] (and evaluation built on it) reads the world's
//! probabilities through [`world::World::transition`], and only inside
//! [`referee::judge`]; learning code samples with [`world::World::sample`] (a planner on
//! an estimated model hands the solver its estimate, a [`solver::Dynamics`]).

pub mod baseline;
pub mod confidence;
pub mod dfa;
pub mod encoding;
pub mod generate;
pub mod letter;
pub mod ltlf;
pub mod method;
pub mod network;
pub mod product;
pub mod referee;
pub mod saved_run;
pub mod setting;
pub mod solver;
pub mod transfer;
pub mod transport;
pub mod world;

pub use letter::Letter;
