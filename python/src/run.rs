//! A saved run directory (`learner train`, `learner baseline`) for Python: its policy played
//! in an environment, and scored exactly as `learner eval` scores it.

use crate::case::Case;
use crate::error;
use ltlzero::saved_run::LoadedRun;
use pyo3::prelude::*;
use rand::SeedableRng;

/// A run directory read back.
#[pyclass(module = "ltlzero._native", frozen)]
pub struct Run {
    run: LoadedRun,
}

#[pymethods]
impl Run {
    #[new]
    fn new(dir: &str) -> PyResult<Run> {
        Ok(Run { run: LoadedRun::load(std::path::Path::new(dir)).map_err(error)? })
    }

    /// The run's case, as its directory holds it.
    #[getter]
    fn case(&self) -> Case {
        Case { case: self.run.case.clone() }
    }
    #[getter]
    fn slip(&self) -> f64 {
        self.run.slip
    }
    /// The horizon it was trained for.
    #[getter]
    fn horizon(&self) -> usize {
        self.run.horizon
    }
    #[getter]
    fn semantics(&self) -> &'static str {
        self.run.semantics.name()
    }
    /// `ours`, `csrl`, `crm`, `model` or `dqn`.
    #[getter]
    fn method(&self) -> String {
        self.run.method_name()
    }

    /// The saved policy's move in product state `state` (an observation's `state`) with
    /// `moves_left`, on the run's own product (its case at its slip).
    fn act(&self, state: usize, moves_left: usize) -> PyResult<i64> {
        let product = &self.run.product;
        if state >= product.states() {
            return Err(error(format!("state {state}: this run's product has {} states", product.states())));
        }
        let action = self.run.policy().action(product.state_at(state), moves_left).map_err(error)?;
        Ok(action as i64)
    }

    /// `learner eval`'s figures at `horizon` (default: the run's): (exact success, sampled
    /// success over `sampled` runs, optimum, valid starts), each a mean over the starts
    /// valid at that horizon.
    #[pyo3(signature = (horizon=None, sampled=1000, seed=None))]
    fn evaluate(&self, horizon: Option<i64>, sampled: usize, seed: Option<u64>) -> PyResult<(f64, f64, f64, usize)> {
        let run = &self.run;
        let horizon = match horizon {
            Some(t) => ltlzero::world::horizon_in_range(t).map_err(|e| error(format!("horizon {e}")))?,
            None => run.horizon,
        };
        // `learner eval`'s generator, unless told otherwise.
        let mut rng = seed.map_or_else(|| run.evaluation_rng(), rand_chacha::ChaCha8Rng::seed_from_u64);
        let e = run.evaluate_at(horizon, sampled, &mut rng).map_err(error)?;
        Ok((e.success_exact, e.success_sampled, e.optimum, e.valid_starts))
    }
}
