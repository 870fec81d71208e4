//! One episode of a task at a time, for `ltlzero.LtlzeroEnv`: reset to a start, step with
//! a move, observe. [`Play`] is the episode's state, shared with the vectorised form.

use crate::error;
use crate::task::{Task, TaskData};
use ltlzero::product::ProductState;
use ltlzero::world::{Action, Position};
use pyo3::prelude::*;
use pyo3::types::PyBytes;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::sync::Arc;

/// Where one episode stands.
pub(crate) struct Play {
    pub state: ProductState,
    /// Moves made since the start.
    pub moves: usize,
    pub rng: ChaCha8Rng,
    /// The episode has ended (terminated or truncated); the next step starts another.
    pub over: bool,
}

/// What one step gave: the reward (1 on success), terminated (the task's verdict),
/// truncated (the horizon).
pub(crate) type StepResult = (f64, bool, bool);

impl Play {
    /// An episode from `start`, or from a valid start drawn uniformly.
    pub fn start(task: &TaskData, mut rng: ChaCha8Rng, start: Option<(usize, usize)>) -> PyResult<Play> {
        let world = task.product.world();
        let cell = match start {
            Some((row, col)) => {
                world.cell_at(Position { row, col }).filter(|&c| !world.is_wall(c)).ok_or_else(|| {
                    error(format!(
                        "start ({row}, {col}): not a free cell of this {}×{} map",
                        world.rows(),
                        world.cols()
                    ))
                })?
            }
            None if task.valid.is_empty() => {
                return Err(error(format!(
                    "no start from which success is possible within T = {} (give one: options={{\"start\": (row, col)}})",
                    task.horizon
                )));
            }
            None => task.valid[rng.random_range(0..task.valid.len())],
        };
        Ok(Play { state: task.product.sample_start(cell, &mut rng), moves: 0, rng, over: false })
    }

    pub fn remaining(&self, task: &TaskData) -> usize {
        task.moves() - self.moves
    }

    /// Plays `action`; a run that was already decided where it started (an accepting
    /// start, or no moves at all) reports its verdict without moving.
    pub fn step(&mut self, task: &TaskData, action: Action) -> StepResult {
        if task.outcome(self.state, self.remaining(task)).is_none() {
            let next = task.product.world().sample(self.state.world, action, &mut self.rng);
            self.state = task.product.advance(self.state, next);
            self.moves += 1;
        }
        match task.outcome(self.state, self.remaining(task)) {
            Some(reward) => {
                self.over = true;
                let decided = task.decided(self.state);
                (reward, decided, !decided)
            }
            None => (0.0, false, false),
        }
    }
}

/// A move's index (0 up, 1 right, 2 down, 3 left), checked.
pub(crate) fn action(index: i64) -> PyResult<Action> {
    usize::try_from(index)
        .ok()
        .and_then(Action::from_index)
        .ok_or_else(|| error(format!("action {index}: actions are 0 (up), 1 (right), 2 (down), 3 (left)")))
}

/// One episode at a time of a task.
#[pyclass(module = "ltlzero._native")]
pub struct Episode {
    task: Arc<TaskData>,
    play: Option<Play>,
    closed: bool,
    buffer: Vec<f32>,
}

impl Episode {
    fn play(&self) -> PyResult<&Play> {
        if self.closed {
            return Err(error("the environment is closed"));
        }
        self.play.as_ref().ok_or_else(|| error("call reset() before step()"))
    }
}

#[pymethods]
impl Episode {
    #[new]
    fn new(task: &Task) -> Episode {
        let buffer = vec![0.0; task.data.encoder.shape().len()];
        Episode { task: task.data.clone(), play: None, closed: false, buffer }
    }

    /// Starts an episode at `start` (row, column), or at a valid start drawn with `seed`.
    #[pyo3(signature = (seed, start=None))]
    fn reset(&mut self, seed: u64, start: Option<(usize, usize)>) -> PyResult<()> {
        if self.closed {
            return Err(error("the environment is closed"));
        }
        self.play = Some(Play::start(&self.task, ChaCha8Rng::seed_from_u64(seed), start)?);
        Ok(())
    }

    /// Plays `action`: (reward, terminated, truncated).
    fn step(&mut self, action: i64) -> PyResult<(f64, bool, bool)> {
        let action = self::action(action)?;
        if self.play()?.over {
            return Err(error("the episode is over: call reset()"));
        }
        let task = self.task.clone();
        Ok(self.play.as_mut().expect("checked above").step(&task, action))
    }

    /// (grid bytes, row, column, automaton state, moves left, state index).
    fn observation<'py>(
        &mut self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyBytes>, usize, usize, u32, usize, usize)> {
        let play = self.play()?;
        let (state, remaining) = (play.state, play.remaining(&self.task));
        let grid = self.task.grid(py, state, remaining, &mut self.buffer)?;
        let (row, col) = self.task.position(state);
        Ok((grid, row, col, state.dfa, remaining, self.task.product.index(state)))
    }

    /// The atoms that hold where the robot is, and the run's status.
    fn letter(&self) -> PyResult<(Vec<String>, &'static str)> {
        let play = self.play()?;
        let status = match self.task.outcome(play.state, play.remaining(&self.task)) {
            None => "running",
            Some(r) if r > 0.0 => "succeeded",
            Some(_) => "failed",
        };
        Ok((self.task.letter(play.state), status))
    }

    /// The map and the robot as RGB bytes: (bytes, height, width), `scale` pixels a cell.
    #[pyo3(signature = (scale=16))]
    fn render<'py>(&self, py: Python<'py>, scale: usize) -> PyResult<(Bound<'py, PyBytes>, usize, usize)> {
        if !(1..=64).contains(&scale) {
            return Err(error(format!("scale {scale}: from 1 to 64 pixels a cell")));
        }
        let play = self.play()?;
        let (bytes, height, width) = crate::render::rgb(&self.task, play.state, scale);
        Ok((PyBytes::new(py, &bytes), height, width))
    }

    fn close(&mut self) {
        self.closed = true;
        self.play = None;
    }
}
