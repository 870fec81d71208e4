//! `learner bench dqn`: the speed of the deep Q-learning peer's training loop — simulator
//! steps and Adam steps per second of learning — as medians over seeds.

use crate::jobs::cases::load_case;
use crate::stats::median;
use ltlzero::baseline::{BaselineConfig, Budget, Method, RunSettings};
use ltlzero::product::Product;
use std::path::Path;

/// Runs DQN for `steps` simulator steps with each of `seeds` seeds on `case` at its slip
/// and horizon, the whole budget (no stop at the target), and prints the medians.
pub fn run(case: &Path, steps: u64, seeds: u64) -> anyhow::Result<()> {
    anyhow::ensure!(steps > 0 && seeds > 0, "--steps and --seeds must be at least 1");
    let case = load_case(case)?;
    let product = Product::of_case(&case)?;
    let slip = case.world.slip();
    let (mut rates, mut training_rates) = (Vec::new(), Vec::new());
    println!(
        "dqn on {} (p = {slip}, T = {}), {steps} steps a run, {} threads",
        case.name,
        case.horizon,
        std::env::var("RAYON_NUM_THREADS").unwrap_or_else(|_| "default".into())
    );
    for seed in 0..seeds {
        let settings = RunSettings { stop_at_target: false, ..RunSettings::new(seed, Budget::Steps(steps), slip) };
        let config = BaselineConfig::new(&case, Method::Dqn, slip, case.horizon, settings, 0.98);
        let outcome = config.run(&product, &mut |_| {})?;
        let training_steps = outcome.network.as_ref().map_or(0, |n| n.training_steps);
        let (rate, training_rate) = (outcome.steps as f64 / outcome.seconds, training_steps as f64 / outcome.seconds);
        println!(
            "  seed {seed}: {} steps and {training_steps} training steps in {:.2} s: {rate:.0} steps/s, \
             {training_rate:.1} training steps/s; greedy policy {:.1}% (optimum {:.1}%)",
            outcome.steps,
            outcome.seconds,
            100.0 * outcome.success_exact,
            100.0 * outcome.optimum
        );
        rates.push(rate);
        training_rates.push(training_rate);
    }
    println!(
        "median: {:.0} steps/s, {:.1} training steps/s (batch {}, one every {} steps)",
        median(&rates),
        median(&training_rates),
        ltlzero::baseline::dqn::DqnConfig::default().batch,
        ltlzero::baseline::dqn::DqnConfig::default().train_every
    );
    Ok(())
}
