//! `learner eval`: re-evaluate a saved run (ours or a baseline's) at other horizons.

use crate::run_dir::LoadedRun;
use std::path::Path;

pub fn run(dir: &Path, horizons: &[i64], runs: usize, json: bool, alone: bool) -> anyhow::Result<()> {
    let listed = horizons.iter().map(|&t| crate::cli::horizon_flag(t)).collect::<anyhow::Result<Vec<usize>>>()?;
    let run = LoadedRun::load(dir)?;
    let horizons = if listed.is_empty() { vec![run.horizon] } else { listed };
    let mut rng = run.evaluation_rng();
    let mut results = Vec::new();
    for horizon in horizons {
        results.push(run.evaluate_at(horizon, runs, &mut rng)?);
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
    if alone {
        match crate::jobs::evaluate::network_alone(&run)? {
            Some(success) => println!("the network alone at T = {}: {:.2}% (exact)", run.horizon, 100.0 * success),
            None => println!("the network alone: not scored (a peer's run, or too much work for the paper's network)"),
        }
    }
    Ok(())
}
