//! `learner eval`: re-evaluate a saved run (ours or a baseline's) at other horizons.

use crate::run_dir::LoadedRun;
use ltlzero::method::policy::{evaluate_exact, evaluate_sampled};
use ltlzero::solver;
use rand::SeedableRng;
use serde::Serialize;
use std::path::Path;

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
    let optimum = solver::solve(&run.product, horizon, run.semantics).start_values(&run.product);
    let valid = optimum.valid();
    let mut policy = run.policy();
    let exact = evaluate_exact(&mut *policy, horizon, run.semantics, &valid)?.mean_over(&valid);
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

pub fn run(dir: &Path, horizons: &[i64], runs: usize, json: bool) -> anyhow::Result<()> {
    let listed = horizons.iter().map(|&t| super::horizon_flag(t)).collect::<anyhow::Result<Vec<usize>>>()?;
    let run = LoadedRun::load(dir)?;
    let horizons = if listed.is_empty() { vec![run.horizon] } else { listed };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(run.seed ^ 0xe7a1);
    let mut results = Vec::new();
    for horizon in horizons {
        results.push(evaluate_at(&run, horizon, runs, &mut rng)?);
    }
    if json {
        println!("{}", serde_json::to_string_pretty(&results)?);
        return Ok(());
    }
    println!("{} by {} (p = {}, trained at T = {})", run.case.name, run.method_name(), run.slip, run.horizon);
    println!("{:>5}  {:>9}  {:>9}  {:>9}  {:>6}  {:>6}", "T", "exact", "sampled", "optimum", "ratio", "starts");
    for r in &results {
        println!(
            "{:>5}  {:>8.2}%  {:>8.1}%  {:>8.2}%  {:>6.3}  {:>6}",
            r.horizon,
            100.0 * r.success_exact,
            100.0 * r.success_sampled,
            100.0 * r.optimum,
            r.ratio,
            r.valid_starts
        );
    }
    Ok(())
}
