//! The learning method (paper Sec. 4, Alg. 1, Eq. 4.1–4.2).
//!
//! - [`config`]: every constant, with the paper's values as defaults, and the presets.
//! - [`search`]: MCTS over product states with a persistent transposition table.
//! - [`episode`]: Alg. 1 — one episode from a start, the actor's job.
//! - [`training`]: smart starts, the replay buffer and training, the stopping rule.
//! - [`judging`]: the referee's verdict on a policy, in place or on a thread of its own.
//! - [`policy`]: policy extraction (Eq. 4.2) and its exact and sampled evaluation.
//! - [`predictor`]: the network's answers about states, once per context where it can.
//! - [`node_index`]: node key → slot, dense or (past a size) a hash map.
//! - [`exploration`]: what the search explores toward before the first success.
//! - [`calibration`]: what a state is worth after it, on the simulator's answers.
//! - [`simulator`]: the simulator as the search sees it, reusing a move's answers once it
//!   has enough of them.

pub mod calibration;
pub mod config;
pub mod episode;
pub mod exploration;
pub mod judging;
pub mod node_index;
pub mod policy;
pub mod predictor;
pub mod search;
pub mod simulator;
pub mod training;
