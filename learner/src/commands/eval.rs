//! `learner eval`: re-evaluate a saved run (ours or a baseline's) at other horizons, or
//! score its network on a case it never saw (zero-shot).

use crate::run_dir::LoadedRun;
use ltlzero::method::training::Scoring;
use ltlzero::transfer::TransferredNetwork;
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
        if r.scoring != Scoring::Exact {
            println!(
                "       the exact evaluation does not fit at T = {}: `exact` is {}",
                r.horizon,
                r.scoring.describe()
            );
        }
    }
    if alone {
        match crate::jobs::evaluate::network_alone_scored(&run)? {
            Some((success, Scoring::Exact)) => {
                println!("the network alone at T = {}: {:.2}% (exact)", run.horizon, 100.0 * success)
            }
            Some((success, scoring)) => {
                println!("the network alone at T = {}: {:.1}% {}", run.horizon, 100.0 * success, scoring.describe())
            }
            None => println!(
                "the network alone: not scored (a peer's run, too much work for the paper's network, or a world past the exact evaluation)"
            ),
        }
    }
    Ok(())
}

/// `learner eval RUN --case CASE`'s other flags.
pub struct ZeroShotFlags<'a> {
    pub slip: Option<f64>,
    pub horizon: &'a [i64],
    pub online_runs: usize,
    pub online_simulations: Option<usize>,
    pub json: bool,
}

/// Scores the run's network on a case it was not trained on: greedy exactly, online sampled.
pub fn zero_shot(dir: &Path, case_path: &Path, flags: ZeroShotFlags) -> anyhow::Result<()> {
    let ZeroShotFlags { slip, horizon, online_runs, online_simulations, json } = flags;
    let online_simulations = online_simulations.map(crate::cli::online_simulations_flag).transpose()?;
    if let Some(p) = slip {
        anyhow::ensure!((0.0..=1.0).contains(&p), "--slip {p}: not a probability in [0, 1]");
    }
    let horizon = match horizon {
        [] => None,
        [t] => Some(crate::cli::horizon_flag(*t)?),
        _ => anyhow::bail!("--horizon: one horizon with --case"),
    };
    let case = crate::jobs::cases::load_case(case_path)?;
    let mut network = TransferredNetwork::load(dir, &case, slip, horizon)?;
    if let Some(n) = online_simulations {
        network.training.search.simulations = n;
    }
    let score = network.score(&case.name, online_runs, network.training.seed ^ 0x5e70)?;
    if json {
        println!("{}", serde_json::to_string_pretty(&score)?);
        return Ok(());
    }
    println!(
        "the network of {} on {} (p = {}, T = {}), never trained there:",
        dir.display(),
        case.name,
        score.slip,
        score.horizon
    );
    match (score.greedy_exact, score.greedy_sampled, score.greedy_ratio) {
        (Some(g), _, Some(r)) => println!(
            "  greedy (no search): {:.2}% exact; optimum {:.2}%; ratio {r:.3}",
            100.0 * g,
            100.0 * score.optimum
        ),
        (None, Some((g, (low, high))), Some(r)) => println!(
            "  greedy (no search): {:.1}% over {} sampled runs (95%: {:.1}–{:.1}%; the exact evaluation does not \
             fit); optimum {:.2}% (exact); ratio {r:.3}",
            100.0 * g,
            ltlzero::method::training::REFEREE_SAMPLED_RUNS,
            100.0 * low,
            100.0 * high,
            100.0 * score.optimum
        ),
        _ => println!("  greedy: not scored (the paper's network on a map this big would take too long)"),
    }
    if let (Some(s), Some(r)) = (score.saved_policy_exact, score.saved_policy_ratio) {
        println!("  the run's saved policy (its table, else the network): {:.2}% exact; ratio {r:.3}", 100.0 * s);
    }
    if let (Some(rate), Some((low, high))) = (score.online, score.online_interval) {
        println!(
            "  online (search at every step): {:.1}% over {} sampled runs (95%: {:.1}–{:.1}%)",
            100.0 * rate,
            score.online_runs,
            100.0 * low,
            100.0 * high
        );
    }
    Ok(())
}
