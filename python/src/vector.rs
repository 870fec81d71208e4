//! Many episodes of one task stepped in one call, for `ltlzero.LtlzeroVectorEnv`: the
//! Python side pays one call per batch, not one per move. An episode that ended is
//! started again at the next step, whose move it ignores (Gymnasium's next-step autoreset).

use crate::env::{Play, action};
use crate::error;
use crate::task::{Task, TaskData};
use pyo3::prelude::*;
use pyo3::types::PyBytes;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::sync::Arc;

/// The batch's observations as native-endian bytes: cells (n × 2 i64), automaton states,
/// moves left and state indices (n i64 each), and the grids (n × C × H × W f32) when asked.
type Observations<'py> =
    (Bound<'py, PyBytes>, Bound<'py, PyBytes>, Bound<'py, PyBytes>, Bound<'py, PyBytes>, Option<Bound<'py, PyBytes>>);

/// `count` episodes of one task.
#[pyclass(module = "ltlzero._native")]
pub struct Episodes {
    task: Arc<TaskData>,
    count: usize,
    grids: bool,
    plays: Vec<Play>,
    buffer: Vec<f32>,
}

impl Episodes {
    fn observations<'py>(&mut self, py: Python<'py>) -> PyResult<Observations<'py>> {
        let n = self.plays.len();
        let (mut cells, mut automata, mut left, mut states) = (
            Vec::with_capacity(16 * n),
            Vec::with_capacity(8 * n),
            Vec::with_capacity(8 * n),
            Vec::with_capacity(8 * n),
        );
        for play in &self.plays {
            let (row, col) = self.task.position(play.state);
            cells.extend((row as i64).to_ne_bytes());
            cells.extend((col as i64).to_ne_bytes());
            automata.extend(i64::from(play.state.dfa).to_ne_bytes());
            left.extend((play.remaining(&self.task) as i64).to_ne_bytes());
            states.extend((self.task.product.index(play.state) as i64).to_ne_bytes());
        }
        let grids = if self.grids {
            // Written in place: at thousands of copies the grids are megabytes a step.
            let (task, plays, buffer) = (&self.task, &self.plays, &mut self.buffer);
            let size = 4 * buffer.len();
            Some(PyBytes::new_with(py, n * size, |out| {
                for (chunk, play) in out.chunks_exact_mut(size).zip(plays) {
                    task.encode_into(play.state, play.remaining(task), buffer, chunk);
                }
                Ok(())
            })?)
        } else {
            None
        };
        Ok((
            PyBytes::new(py, &cells),
            PyBytes::new(py, &automata),
            PyBytes::new(py, &left),
            PyBytes::new(py, &states),
            grids,
        ))
    }
}

#[pymethods]
impl Episodes {
    /// `count` episodes; `grids`: whether observations carry the network's encoding (the
    /// costliest part of a step by far).
    #[new]
    #[pyo3(signature = (task, count, grids=true))]
    fn new(task: &Task, count: usize, grids: bool) -> PyResult<Episodes> {
        if !(1..=1 << 20).contains(&count) {
            return Err(error(format!("num_envs {count}: from 1 to {}", 1 << 20)));
        }
        let buffer = vec![0.0; task.data.encoder.shape().len()];
        Ok(Episodes { task: task.data.clone(), count, grids, plays: Vec::new(), buffer })
    }

    /// Starts every episode at a valid start; episode i draws from stream i of `seed`.
    fn reset<'py>(&mut self, py: Python<'py>, seed: u64) -> PyResult<Observations<'py>> {
        self.plays = (0..self.count)
            .map(|i| {
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                rng.set_stream(i as u64);
                Play::start(&self.task, rng, None)
            })
            .collect::<PyResult<_>>()?;
        self.observations(py)
    }

    /// Plays one move in every episode (`actions`: n native-endian i64): the observations,
    /// then rewards (n f64), terminated and truncated (n bytes, 0 or 1).
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: &[u8],
    ) -> PyResult<(Observations<'py>, Bound<'py, PyBytes>, Bound<'py, PyBytes>, Bound<'py, PyBytes>)> {
        if self.plays.is_empty() {
            return Err(error("call reset() before step()"));
        }
        if actions.len() != 8 * self.count {
            return Err(error(format!("{} bytes of actions: expected {} int64", actions.len(), self.count)));
        }
        let n = self.count;
        let (mut rewards, mut terminated, mut truncated) = (Vec::with_capacity(8 * n), vec![0u8; n], vec![0u8; n]);
        // Every action is checked before any episode moves: a bad one changes nothing.
        let moves = actions
            .chunks_exact(8)
            .enumerate()
            .map(|(i, chunk)| {
                action(i64::from_ne_bytes(chunk.try_into().expect("8 bytes")))
                    .map_err(|e| error(format!("actions[{i}]: {}", e.value(py))))
            })
            .collect::<PyResult<Vec<_>>>()?;
        let task = self.task.clone();
        for (i, (play, &move_)) in self.plays.iter_mut().zip(&moves).enumerate() {
            let (reward, term, trunc) = if play.over {
                let rng = play.rng.clone();
                *play = Play::start(&task, rng, None)?;
                (0.0, false, false)
            } else {
                play.step(&task, move_)
            };
            rewards.extend(reward.to_ne_bytes());
            terminated[i] = u8::from(term);
            truncated[i] = u8::from(trunc);
        }
        let observations = self.observations(py)?;
        Ok((observations, PyBytes::new(py, &rewards), PyBytes::new(py, &terminated), PyBytes::new(py, &truncated)))
    }
}
