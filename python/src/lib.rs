//! `ltlzero._native`: the Rust half of the `ltlzero` Python package, thin over the
//! `ltlzero` library (nothing here is a second implementation of the domain).
//!
//! - [`case`]: case files — loaded, shipped (embedded at build time) or generated — and
//!   formulas' DFAs.
//! - [`task`]: a case made playable and scorable: its product MDP, the network's encoding,
//!   the valid starts, the exact optimum, and the exact and sampled score of a policy.
//! - [`env`]: one episode at a time, for `ltlzero.LtlzeroEnv` (a `gymnasium.Env`).
//! - [`vector`]: many episodes stepped in one call, for `ltlzero.LtlzeroVectorEnv`.
//! - [`run`]: a saved run directory (`learner train`, `learner baseline`) played and scored
//!   as `learner eval` does.
//! - [`client`]: the learner's gRPC control service (start, stop, status).
//!
//! Every error reaches Python as `ltlzero.LtlzeroError` (a `ValueError`) carrying the
//! library's located message; nothing here panics on input.

mod case;
mod client;
mod env;
mod render;
mod run;
mod task;
mod vector;

use pyo3::prelude::*;

pyo3::create_exception!(
    ltlzero,
    LtlzeroError,
    pyo3::exceptions::PyValueError,
    "Bad input to ltlzero: a case, formula, policy or argument it cannot accept. The message names the file, line and column, or the argument."
);

/// An `LtlzeroError` with `message`.
pub(crate) fn error(message: impl std::fmt::Display) -> PyErr {
    LtlzeroError::new_err(message.to_string())
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("LtlzeroError", m.py().get_type::<LtlzeroError>())?;
    m.add_function(wrap_pyfunction!(case::load_case, m)?)?;
    m.add_function(wrap_pyfunction!(case::shipped_cases, m)?)?;
    m.add_function(wrap_pyfunction!(case::generate, m)?)?;
    m.add_function(wrap_pyfunction!(case::dfa_json, m)?)?;
    m.add_function(wrap_pyfunction!(task::wilson, m)?)?;
    m.add_class::<case::Case>()?;
    m.add_class::<task::Task>()?;
    m.add_class::<env::Episode>()?;
    m.add_class::<vector::Episodes>()?;
    m.add_class::<run::Run>()?;
    m.add_class::<client::Client>()?;
    Ok(())
}
