//! A case made playable and scorable: the product MDP at a slip, horizon and semantics,
//! the network's encoding of its states, the valid starts, the exact optimum, and the
//! exact and sampled score of any policy.
//!
//! The solver is the referee here, as in the learner: it finds the valid starts (the
//! paper's protocol draws starts uniformly among them) and scores policies; nothing it
//! computes reaches a policy.

use crate::case::Case;
use crate::error;
use ltlzero::encoding::{Encoder, TaskEncoding};
use ltlzero::method::policy::{Policy, evaluate_exact, evaluate_sampled};
use ltlzero::network::NetworkError;
use ltlzero::product::{Product, ProductState, Semantics, Status};
use ltlzero::referee::judge;
use ltlzero::solver;
use ltlzero::world::{Action, CellIndex};
use pyo3::prelude::*;
use pyo3::types::PyBytes;
use rand::SeedableRng;
use std::sync::Arc;

/// What every episode and score of one task shares.
pub(crate) struct TaskData {
    pub product: Product,
    pub encoder: Encoder,
    pub horizon: usize,
    pub semantics: Semantics,
    /// (start, optimal success probability) for every candidate start.
    pub optimum: solver::StartValues,
    pub valid: Vec<CellIndex>,
}

impl TaskData {
    /// Moves a run may make: a trajectory has `horizon` states.
    pub fn moves(&self) -> usize {
        self.horizon - 1
    }

    /// `(row, col)` of a product state's cell.
    pub fn position(&self, state: ProductState) -> (usize, usize) {
        let world = self.product.world();
        let p = world.position(world.cell_of(state.world));
        (p.row, p.col)
    }

    /// Writes the network's encoding of `state` with `remaining` moves left into `out`, as
    /// native-endian f32 bytes (channel-major, C × H × W; `out` is 4 × `buffer`'s length).
    pub fn encode_into(&self, state: ProductState, remaining: usize, buffer: &mut [f32], out: &mut [u8]) {
        self.encoder.encode(&self.product, state, (remaining, self.horizon), buffer);
        for (bytes, v) in out.chunks_exact_mut(4).zip(buffer.iter()) {
            bytes.copy_from_slice(&v.to_ne_bytes());
        }
    }

    /// The encoding of `state` as a Python `bytes`, written in place.
    pub fn grid<'py>(
        &self,
        py: Python<'py>,
        state: ProductState,
        remaining: usize,
        buffer: &mut [f32],
    ) -> PyResult<Bound<'py, PyBytes>> {
        PyBytes::new_with(py, 4 * buffer.len(), |out| {
            self.encode_into(state, remaining, buffer, out);
            Ok(())
        })
    }

    /// The names of the formula's atoms that hold in `state`.
    pub fn letter(&self, state: ProductState) -> Vec<String> {
        let letter = self.product.letter(state.world);
        let atoms = self.product.dfa().atoms();
        (0..atoms.len()).filter(|&a| letter.contains(a)).map(|a| atoms[a].clone()).collect()
    }

    /// Where a run in `state` with `remaining` moves left stands: `Some(reward)` when it
    /// is over (1 for success), `None` while it goes on.
    pub fn outcome(&self, state: ProductState, remaining: usize) -> Option<f64> {
        self.product.run_outcome(state, self.semantics, remaining).map(|success| f64::from(u8::from(success)))
    }

    /// Whether a run's end in `state` is the task's verdict (terminated) rather than the
    /// horizon cutting it (truncated).
    pub fn decided(&self, state: ProductState) -> bool {
        self.product.status(state, self.semantics) != Status::Running
    }
}

/// A case at a slip, horizon and semantics: playable (`Episode`, `Episodes`) and scorable.
#[pyclass(module = "ltlzero._native", frozen)]
pub struct Task {
    pub(crate) data: Arc<TaskData>,
}

#[pymethods]
impl Task {
    /// `slip`, `horizon` and `semantics` default to the case's own.
    #[new]
    #[pyo3(signature = (case, slip=None, horizon=None, semantics=None))]
    fn new(case: &Case, slip: Option<f64>, horizon: Option<i64>, semantics: Option<&str>) -> PyResult<Task> {
        let case = &case.case;
        let slip = slip.unwrap_or(case.world.slip());
        if !(0.0..=1.0).contains(&slip) {
            return Err(error(format!("slip {slip}: not a probability in [0, 1]")));
        }
        let horizon = match horizon {
            Some(t) => ltlzero::world::horizon_in_range(t).map_err(|e| error(format!("horizon {e}")))?,
            None => case.horizon,
        };
        let semantics = match semantics {
            Some(s) => s.parse::<Semantics>().map_err(error)?,
            None => case.semantics,
        };
        let product = Product::new(case.world.clone().with_slip(slip), &case.formula).map_err(error)?;
        let optimum = judge(|| solver::optimum(&product, horizon, semantics, &mut |_| {})).map_err(error)?;
        let valid = optimum.valid();
        let encoder = Encoder::new(&product, true, TaskEncoding::Atoms);
        Ok(Task { data: Arc::new(TaskData { product, encoder, horizon, semantics, optimum, valid }) })
    }

    #[getter]
    fn horizon(&self) -> usize {
        self.data.horizon
    }
    #[getter]
    fn semantics(&self) -> &'static str {
        self.data.semantics.name()
    }
    #[getter]
    fn slip(&self) -> f64 {
        self.data.product.world().slip()
    }
    /// (channels, rows, columns) of the network's encoding.
    #[getter]
    fn grid_shape(&self) -> (usize, usize, usize) {
        let s = self.data.encoder.shape();
        (s.channels, s.height, s.width)
    }
    /// Product states: world states × automaton states (the `state` observation's range).
    #[getter]
    fn states(&self) -> usize {
        self.data.product.states()
    }
    #[getter]
    fn automaton_states(&self) -> usize {
        self.data.product.dfa().states()
    }
    /// The formula's atoms, in the order of the encoding's planes.
    #[getter]
    fn atoms(&self) -> Vec<String> {
        self.data.product.dfa().atoms().to_vec()
    }
    /// The starts from which success is possible within the horizon, as (row, column).
    #[getter]
    fn valid_starts(&self) -> Vec<(usize, usize)> {
        let world = self.data.product.world();
        self.data.valid.iter().map(|&c| (world.position(c).row, world.position(c).col)).collect()
    }

    /// The automaton as tables, for tabular agents and Python-side models: (the letter index
    /// every world state emits, the next automaton state by [state][letter], the accepting
    /// states, the rejecting sink if any).
    fn automaton_tables(&self) -> (Vec<usize>, Vec<Vec<u32>>, Vec<u32>, Option<u32>) {
        let product = &self.data.product;
        let dfa = product.dfa();
        let letters = (0..product.world().states() as u32)
            .map(|s| dfa.letter_index(product.letter(s)).expect("the DFA's alphabet holds every letter of the world"))
            .collect();
        let step =
            (0..dfa.states() as u32).map(|q| (0..dfa.letters().len()).map(|l| dfa.step(q, l)).collect()).collect();
        let accepting = (0..dfa.states() as u32).filter(|&q| dfa.is_accepting(q)).collect();
        (letters, step, accepting, dfa.rejecting_sink())
    }

    /// The exact optimum: (mean over the valid starts, [(row, column, probability)] for
    /// every candidate start).
    fn optimum(&self) -> (f64, Vec<(usize, usize, f64)>) {
        let world = self.data.product.world();
        let per_start =
            self.data.optimum.values.iter().map(|&(c, v)| (world.position(c).row, world.position(c).col, v)).collect();
        (self.data.optimum.mean_over_valid(), per_start)
    }

    /// The observation of product state `state` (its index) with `moves_left`:
    /// (grid bytes, row, column, automaton state, moves left, state).
    fn observation<'py>(
        &self,
        py: Python<'py>,
        state: usize,
        moves_left: usize,
    ) -> PyResult<(Bound<'py, PyBytes>, usize, usize, u32, usize, usize)> {
        let data = &self.data;
        if state >= data.product.states() || moves_left > data.moves() {
            return Err(error(format!(
                "state {state}, moves_left {moves_left}: this task has {} states and {} moves",
                data.product.states(),
                data.moves()
            )));
        }
        let s = data.product.state_at(state);
        let mut buffer = vec![0.0; data.encoder.shape().len()];
        let (row, col) = data.position(s);
        Ok((data.grid(py, s, moves_left, &mut buffer)?, row, col, s.dfa, moves_left, state))
    }

    /// Scores a policy: `ask(state, moves_left) -> action` is asked about every (state,
    /// moves left) the policy can reach from the valid starts. Returns (exact success, mean
    /// over the valid starts; sampled successes; sampled runs).
    #[pyo3(signature = (ask, sampled=1000, seed=0))]
    fn score(&self, ask: &Bound<'_, PyAny>, sampled: usize, seed: u64) -> PyResult<(f64, usize, usize)> {
        let data = &self.data;
        let mut policy = AskedPolicy { data, ask, error: None };
        let exact = judge(|| evaluate_exact(&mut policy, data.horizon, data.semantics, &data.valid))
            .map_err(error)?
            .mean_over(&data.valid);
        if let Some(e) = policy.error.take() {
            return Err(e);
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let fraction = evaluate_sampled(&mut policy, data.horizon, data.semantics, &data.valid, sampled, &mut rng)
            .map_err(error)?;
        if let Some(e) = policy.error.take() {
            return Err(e);
        }
        let successes = (fraction * sampled as f64).round() as usize;
        Ok((exact, successes, sampled))
    }
}

/// A Python policy, asked through `ask(state, moves_left)`. The library's scorers take a
/// policy that cannot fail with a Python error, so the first one is kept and every later
/// question answered with `Up` until the scorer returns and the error is raised.
struct AskedPolicy<'a, 'py> {
    data: &'a TaskData,
    ask: &'a Bound<'py, PyAny>,
    error: Option<PyErr>,
}

impl<'a> Policy<'a> for AskedPolicy<'a, '_> {
    fn product(&self) -> &'a Product {
        &self.data.product
    }

    fn action(&mut self, state: ProductState, remaining: usize) -> Result<Action, NetworkError> {
        if self.error.is_some() {
            return Ok(Action::Up);
        }
        let index = self.data.product.index(state);
        let answer = self.ask.call1((index, remaining)).and_then(|a| a.extract::<i64>());
        let action = match answer {
            Ok(a) => usize::try_from(a).ok().and_then(Action::from_index).ok_or_else(|| {
                let (row, col) = self.data.position(state);
                error(format!(
                    "the policy answered {a} at cell ({row}, {col}), automaton state {}, {remaining} moves left: \
                     actions are 0 (up), 1 (right), 2 (down), 3 (left)",
                    state.dfa
                ))
            }),
            Err(e) => Err(e),
        };
        Ok(action.unwrap_or_else(|e| {
            self.error = Some(e);
            Action::Up
        }))
    }
}

/// The Wilson score interval of `successes` in `runs` at confidence `z` standard
/// deviations (1.96: 95%), as (low, high).
#[pyfunction]
#[pyo3(signature = (successes, runs, z=1.96))]
pub fn wilson(successes: usize, runs: usize, z: f64) -> PyResult<(f64, f64)> {
    if successes > runs {
        return Err(error(format!("{successes} successes in {runs} runs")));
    }
    Ok(ltlzero::confidence::wilson(successes, runs, z))
}
