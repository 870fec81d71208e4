//! Scoring a saved run as the referee does. At a horizon, exactly and by sampled runs
//! beside the optimum, it is [`LoadedRun::evaluate_at`] (shared with the Python package);
//! here is what only the learner's reports need: the network alone.

use crate::run_dir::{LoadedRun, SavedMethod};
use ltlzero::method::training::Scoring;
use ltlzero::referee::judge;
pub use ltlzero::saved_run::HorizonEvaluation;
use ltlzero::solver;
use ltlzero::transfer::{greedy_sampled, greedy_success};

/// Exact success of the network of a run of ours alone (its greedy move with the time left,
/// no search, no table) at the run's horizon, mean over the valid starts: what the network
/// learned on its own. `None` for a peer's run, or where scoring it would take too long
/// (`NETWORK_GREEDY_MAX_WORK`).
pub fn network_alone(run: &LoadedRun) -> anyhow::Result<Option<f64>> {
    let SavedMethod::Ours { net, encoder, train_horizon, .. } = &run.method else { return Ok(None) };
    if solver::check_table(&run.product, run.horizon).is_err() {
        return Ok(None);
    }
    let optimum = judge(|| solver::solve(&run.product, run.horizon, run.semantics).start_values(&run.product));
    Ok(greedy_success(&run.product, (net, encoder, *train_horizon), run.horizon, run.semantics, &optimum)?)
}

/// The network alone, exactly where the evaluation fits ([`network_alone`]), else by the
/// referee's sampled runs ([`network_alone_sampled`]), with how it was found.
pub fn network_alone_scored(run: &LoadedRun) -> anyhow::Result<Option<(f64, Scoring)>> {
    match network_alone(run)? {
        Some(success) => Ok(Some((success, Scoring::Exact))),
        None => network_alone_sampled(run),
    }
}

/// Where the exact evaluation does not fit (worlds with movers): the network alone (an
/// empty table, so every move is the network's) over the referee's sampled runs from the
/// valid starts, with its 95% interval. `None` for a peer's run or a world that fits, which
/// [`network_alone`] scores exactly.
pub fn network_alone_sampled(run: &LoadedRun) -> anyhow::Result<Option<(f64, Scoring)>> {
    let SavedMethod::Ours { net, encoder, train_horizon, .. } = &run.method else { return Ok(None) };
    if solver::check_table(&run.product, run.horizon).is_ok() {
        return Ok(None);
    }
    let optimum = judge(|| solver::optimum(&run.product, run.horizon, run.semantics, &mut |_| {}))?;
    let network = (net, encoder, *train_horizon);
    let valid = optimum.valid();
    Ok(Some(greedy_sampled(&run.product, network, run.horizon, run.semantics, &valid, &mut run.evaluation_rng())?))
}
