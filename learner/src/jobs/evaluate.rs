//! Scoring a saved run at a horizon, as the referee does: exactly and by sampled runs,
//! beside the optimum. `learner eval` and the paper suite run it.

use crate::run_dir::{LoadedRun, SavedMethod};
use ltlzero::method::policy::{TablePolicy, evaluate_exact, evaluate_sampled, network_greedy};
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

/// Exact success of the network of a run of ours alone (its greedy move with the time left,
/// no search, no table) at the run's horizon, mean over the valid starts: what the network
/// learned on its own. `None` for a peer's run, or where scoring it would take too long
/// (`NETWORK_GREEDY_MAX_WORK`).
pub fn network_alone(run: &LoadedRun) -> anyhow::Result<Option<f64>> {
    let SavedMethod::Ours { net, encoder, train_horizon, .. } = &run.method else { return Ok(None) };
    let Some(table) = network_greedy(&run.product, net, encoder, run.horizon, *train_horizon)? else { return Ok(None) };
    let optimum = judge(|| solver::solve(&run.product, run.horizon, run.semantics).start_values(&run.product));
    let valid = optimum.valid();
    let mut policy = TablePolicy::new(&run.product, &table);
    Ok(Some(judge(|| evaluate_exact(&mut policy, run.horizon, run.semantics, &valid))?.mean_over(&valid)))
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
