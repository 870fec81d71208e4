//! `learner eval`: re-evaluate a saved run at other horizons.

use crate::run_dir::{RunConfig, SavedPolicy, read_json};
use anyhow::{Context, ensure};
use ltlzero::encoding::Encoder;
use ltlzero::method::policy::{ExtractedPolicy, PolicyTable, evaluate_exact, evaluate_sampled};
use ltlzero::network::PolicyValueNet;
use ltlzero::product::Product;
use ltlzero::solver;
use ltlzero::world::Case;
use rand::SeedableRng;
use serde::Serialize;
use std::path::Path;

#[derive(Serialize)]
struct HorizonEvaluation {
    horizon: usize,
    success_exact: f64,
    success_sampled: f64,
    optimum: f64,
    ratio: f64,
    valid_starts: usize,
}

pub fn run(dir: &Path, horizons: &[i64], runs: usize, json: bool) -> anyhow::Result<()> {
    if let Some(bad) = horizons.iter().find(|&&t| t < 1) {
        anyhow::bail!("--horizon {bad}: a horizon counts the states of a trajectory and is at least 1");
    }
    let config: RunConfig = read_json(dir, "config.json")?;
    let saved: SavedPolicy = read_json(dir, "policy.json")?;
    ensure!(config.horizon >= 1, "{}: config.json: horizon must be at least 1", dir.display());
    ensure!(
        saved.train_horizon >= 1 && (saved.time_slots == 1 || saved.time_slots == saved.train_horizon),
        "{}: policy.json: time_slots must be 1 or train_horizon (≥ 1)",
        dir.display()
    );
    let case_path = dir.join("case.toml");
    let text = std::fs::read_to_string(&case_path).with_context(|| format!("{}: cannot read", case_path.display()))?;
    let case = Case::parse(&text, &case_path.display().to_string(), &config.case)?;
    let product = Product::new(case.world.clone().with_slip(config.slip), &case.formula)?;
    let encoder = Encoder::new(&product, config.training.search.time_aware);
    let mut net = PolicyValueNet::new(encoder.shape(), &config.training.network, 0)?;
    net.load(&dir.join("network.safetensors")).with_context(|| format!("{}: network.safetensors", dir.display()))?;
    let table = PolicyTable::from_entries(&product, saved.time_slots, &saved.entries)
        .with_context(|| format!("{}: policy.json names states this case does not have", dir.display()))?;
    ensure!(
        table.time_slots() == 1 || table.time_slots() == saved.train_horizon,
        "policy.json: inconsistent time slots"
    );

    let horizons: Vec<usize> =
        if horizons.is_empty() { vec![config.horizon] } else { horizons.iter().map(|&t| t as usize).collect() };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(config.training.seed ^ 0xe7a1);
    let mut results = Vec::new();
    for horizon in horizons {
        let optimum = solver::solve(&product, horizon, config.semantics).start_values(&product);
        let valid = optimum.valid();
        let mut policy = ExtractedPolicy::new(&table, &net, &encoder, &product, saved.train_horizon);
        let exact = evaluate_exact(&mut policy, horizon, config.semantics, &valid)?.mean_over(&valid);
        let sampled = evaluate_sampled(&mut policy, horizon, config.semantics, &valid, runs, &mut rng)?;
        let best = optimum.mean_over_valid();
        results.push(HorizonEvaluation {
            horizon,
            success_exact: exact,
            success_sampled: sampled,
            optimum: best,
            ratio: if best > 0.0 { exact / best } else { 0.0 },
            valid_starts: valid.len(),
        });
    }
    if json {
        println!("{}", serde_json::to_string_pretty(&results)?);
        return Ok(());
    }
    println!("{} (p = {}, trained at T = {})", config.case, config.slip, config.horizon);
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
