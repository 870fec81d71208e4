//! `learner baseline`: train a peer on a case (see [`crate::jobs::peer`]) and print what it
//! achieved.

use crate::jobs::peer::{BaselineRequest, train};
use crate::run_dir::success_line_scored;
use ltlzero::baseline::Method;

pub fn run(request: &BaselineRequest) -> anyhow::Result<()> {
    let BaselineRequest { case, config, out, json } = request;
    let summary = train(case, config, out, true)?;
    if *json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
        return Ok(());
    }
    println!(
        "{} by {} (p = {}, T = {}, seed {}, budget {})",
        summary.case,
        summary.method.name(),
        summary.slip,
        summary.horizon,
        summary.seed,
        summary.budget
    );
    let reached = summary.seconds_to_target.map_or("never".to_string(), |s| format!("after {s:.2} s"));
    let unit = if summary.method == Method::Model { "rounds of planning" } else { "episodes" };
    println!(
        "  learned {} {unit} ({} simulator calls, {:.1} M/s) in {:.2} s; target reached {reached}; stopped: {}",
        summary.episodes,
        summary.simulator_calls,
        summary.steps_per_second / 1e6,
        summary.train_seconds,
        summary.stop.describe()
    );
    println!(
        "  {}",
        success_line_scored(
            summary.success_exact,
            summary.scoring,
            summary.success_sampled,
            summary.optimum,
            summary.ratio
        )
    );
    if let Some(estimated) = summary.estimated_value {
        println!(
            "  its own estimate of its success: {:.2}% (exact {:.2}%)",
            100.0 * estimated,
            100.0 * summary.success_exact
        );
    }
    println!("  peak memory {:.0} MiB", summary.peak_memory_bytes as f64 / (1 << 20) as f64);
    println!("  run saved in {}", out.display());
    Ok(())
}
