//! Scoring a saved run at a horizon, as the referee does: exactly and by sampled runs,
//! beside the optimum. `learner eval` and the paper suite run it.

use crate::run_dir::LoadedRun;
use ltlzero::method::policy::{evaluate_exact, evaluate_sampled};
use ltlzero::referee::judge;
use ltlzero::solver;
use serde::Serialize;

/// A saved policy's success at one horizon, exact and sampled, beside the optimum.
#[derive(Clone, Debug, Serialize, serde::Deserialize)]
pub struct HorizonEvaluation {
    pub horizon: usize,
    pub success_exact: f64,
    pub success_sampled: f64,
    pub optimum: f64,
    pub ratio: f64,
    pub valid_starts: usize,
}

/// Scores `run`'s policy at `horizon` from the starts valid there: exactly, and over `runs`
/// sampled runs.
pub fn evaluate_at(
    run: &LoadedRun,
    horizon: usize,
    runs: usize,
    rng: &mut rand_chacha::ChaCha8Rng,
) -> anyhow::Result<HorizonEvaluation> {
    solver::check_table(&run.product, horizon).map_err(|e| anyhow::anyhow!("--horizon {horizon}: {e}"))?;
    let optimum = judge(|| solver::solve(&run.product, horizon, run.semantics).start_values(&run.product));
    let valid = optimum.valid();
    let mut policy = run.policy();
    let exact = judge(|| evaluate_exact(&mut *policy, horizon, run.semantics, &valid))?.mean_over(&valid);
    let sampled = evaluate_sampled(&mut *policy, horizon, run.semantics, &valid, runs, rng)?;
    let best = optimum.mean_over_valid();
    Ok(HorizonEvaluation {
        horizon,
        success_exact: exact,
        success_sampled: sampled,
        optimum: best,
        ratio: if best > 0.0 { exact / best } else { 0.0 },
        valid_starts: valid.len(),
    })
}
