//! `learner train`: train, evaluate and save a run (see [`crate::jobs::train`]), and print
//! what it achieved.

use crate::jobs::train::{TrainRequest, train_and_save};
use crate::run_dir::{Summary, success_line_scored};

pub fn run(request: &TrainRequest) -> anyhow::Result<()> {
    report(request, &train_and_save(request)?)
}

fn report(request: &TrainRequest, summary: &Summary) -> anyhow::Result<()> {
    let TrainRequest { config, out, json, online_runs, .. } = request;
    if *json {
        println!("{}", serde_json::to_string_pretty(summary)?);
        return Ok(());
    }
    let actors = if summary.actors > 0 { format!(", {} actors", summary.actors) } else { String::new() };
    println!(
        "{} ({} preset, p = {}, T = {}, seed {}{actors})",
        summary.case,
        config.preset.name(),
        config.slip,
        config.horizon,
        config.training.seed
    );
    println!(
        "  trained {} episodes ({} successful) in {:.2} s; stopped: {}",
        summary.episodes,
        summary.successful_episodes,
        summary.train_seconds,
        summary.stop_reason.describe()
    );
    if let Some(from) = &summary.started_from {
        println!("  the network started from that of {from}");
    }
    let (success, scoring) = (summary.success_exact, summary.scoring);
    println!("  {}", success_line_scored(success, scoring, summary.success_sampled, summary.optimum, summary.ratio));
    if let Some(online) = summary.success_online {
        println!("  online mode (search at every step): {:.1}% over {online_runs} sampled runs", 100.0 * online);
    }
    println!("  run saved in {}", out.display());
    Ok(())
}
