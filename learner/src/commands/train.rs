//! `learner train`: train, evaluate and save a run.

use super::load_case;
use crate::cli::TrainArgs;
use crate::run_dir::{RunConfig, SavedPolicy, Summary, write_json};
use anyhow::{Context, ensure};
use indicatif::{ProgressBar, ProgressStyle};
use ltlzero::method::config::{Preset, TrainingConfig};
use ltlzero::method::policy::{evaluate_online, evaluate_sampled};
use ltlzero::method::training::{EpisodeRecord, train};
use ltlzero::product::Product;
use ltlzero::world::Case;
use rand::SeedableRng;
use std::io::{IsTerminal, Write};
use std::path::PathBuf;

/// Validated `train` flags.
pub struct TrainRequest {
    case: Case,
    slip: f64,
    horizon: usize,
    preset: Preset,
    config: TrainingConfig,
    out: PathBuf,
    json: bool,
    online_runs: usize,
}

/// Sampled runs for the paper's protocol.
const SAMPLED_RUNS: usize = 1000;

impl TrainRequest {
    pub fn new(args: &TrainArgs) -> anyhow::Result<TrainRequest> {
        let TrainArgs {
            case,
            slip,
            horizon,
            seed,
            preset,
            max_episodes,
            max_seconds,
            target,
            out,
            settings,
            json,
            online_runs,
        } = args;
        let (slip, horizon, seed, max_episodes, max_seconds, target) =
            (*slip, *horizon, *seed, *max_episodes, *max_seconds, *target);
        if let Some(p) = slip {
            ensure!((0.0..=1.0).contains(&p), "--slip {p}: not a probability in [0, 1]");
        }
        if let Some(t) = horizon {
            ensure!(t >= 1, "--horizon {t}: a horizon counts the states of a trajectory and is at least 1");
        }
        if let Some(s) = max_seconds {
            ensure!(s > 0.0, "--max-seconds {s}: must be positive");
        }
        if let Some(f) = target {
            ensure!(f > 0.0 && f <= 1.0, "--target {f}: a fraction of the optimum in (0, 1]");
        }
        let case = load_case(case)?;
        let slip = slip.unwrap_or(case.world.slip());
        let horizon = horizon.map_or(case.horizon, |t| t as usize);
        let preset = Preset::from(*preset);
        let mut config = preset.config(slip);
        config.seed = seed;
        if let Some(n) = max_episodes {
            config.max_episodes = n;
        }
        if let Some(s) = max_seconds {
            config.max_seconds = s;
        }
        if let Some(f) = target {
            config.target_fraction = f;
        }
        for setting in settings {
            let (key, value) = setting
                .split_once('=')
                .with_context(|| format!("--set {setting}: expected KEY=VALUE, e.g. search.simulations=400"))?;
            config = config.with(key.trim(), value.trim()).map_err(|e| anyhow::anyhow!("--set {e}"))?;
        }
        config.validate().map_err(|e| anyhow::anyhow!("invalid settings: {e}"))?;
        let out = out.clone().unwrap_or_else(|| {
            PathBuf::from("runs").join(format!("{}-{}-p{slip}-T{horizon}-s{}", case.name, preset.name(), config.seed))
        });
        Ok(TrainRequest { case, slip, horizon, preset, config, out, json: *json, online_runs: *online_runs })
    }
}

fn progress_bar(max_episodes: usize) -> ProgressBar {
    if !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(max_episodes as u64);
    bar.set_style(
        ProgressStyle::with_template("{spinner} episode {pos}/{len} {elapsed_precise} {msg}")
            .expect("a valid template"),
    );
    bar
}

pub fn run(request: &TrainRequest) -> anyhow::Result<()> {
    let TrainRequest { case, slip, horizon, preset, config, out, json, online_runs } = request;
    let product = Product::new(case.world.clone().with_slip(*slip), &case.formula)?;
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create the run directory", out.display()))?;
    let mut metrics = std::io::BufWriter::new(
        std::fs::File::create(out.join("metrics.jsonl")).with_context(|| format!("{}: cannot write", out.display()))?,
    );
    let bar = progress_bar(config.max_episodes);
    let mut successes = 0;
    let mut write_error = None;
    // Without a terminal the bar is hidden: report progress as log lines, every few seconds.
    let mut last_log = 0.0;
    let (model, outcome) = train(&product, *horizon, case.semantics, config, &mut |record: &EpisodeRecord| {
        successes += usize::from(record.success);
        bar.inc(1);
        let exact = record.success_exact.map_or(String::new(), |e| format!(", policy {:.1}%", 100.0 * e));
        bar.set_message(format!("{successes} successful episodes{exact}"));
        if bar.is_hidden() && record.seconds - last_log >= 5.0 {
            last_log = record.seconds;
            tracing::info!(
                episode = record.episode,
                successful = successes,
                seconds = format!("{:.1}", record.seconds),
                "training{exact}"
            );
        }
        if let Err(e) = serde_json::to_writer(&mut metrics, record)
            .map_err(anyhow::Error::from)
            .and_then(|()| Ok(writeln!(metrics)?))
        {
            write_error.get_or_insert(e);
        }
    })?;
    bar.finish_and_clear();
    if let Some(e) = write_error {
        return Err(e.context(format!("{}: cannot write metrics.jsonl", out.display())));
    }
    metrics.flush()?;

    let mut policy = model.policy(&product);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(config.seed ^ 0x5eed);
    let success_sampled =
        evaluate_sampled(&mut policy, *horizon, case.semantics, &outcome.valid_starts, SAMPLED_RUNS, &mut rng)?;

    let success_online = if *online_runs > 0 {
        Some(evaluate_online(
            &product,
            *horizon,
            case.semantics,
            &config.search,
            &model.tree,
            &model.net,
            &outcome.valid_starts,
            *online_runs,
            config.seed ^ 0x0411,
        )?)
    } else {
        None
    };
    std::fs::write(out.join("case.toml"), &case.source)?;
    write_json(
        out,
        "config.json",
        &RunConfig {
            case: case.name.clone(),
            slip: *slip,
            horizon: *horizon,
            semantics: case.semantics,
            preset: *preset,
            training: config.clone(),
        },
    )?;
    model.net.save(&out.join("network.safetensors"))?;
    write_json(
        out,
        "policy.json",
        &SavedPolicy {
            train_horizon: *horizon,
            time_slots: model.table.time_slots(),
            entries: model.table.entries(&product),
        },
    )?;
    let summary = Summary {
        case: case.name.clone(),
        preset: *preset,
        slip: *slip,
        horizon: *horizon,
        semantics: case.semantics,
        seed: config.seed,
        success_exact: outcome.success_exact,
        success_sampled,
        success_online,
        optimum: outcome.optimum,
        ratio: if outcome.optimum > 0.0 { outcome.success_exact / outcome.optimum } else { 0.0 },
        episodes: outcome.episodes,
        successful_episodes: outcome.successful_episodes,
        train_seconds: outcome.train_seconds,
        search_steps: outcome.search_steps,
        search_steps_per_second: outcome.search_steps as f64 / outcome.seconds_episodes.max(1e-9),
        seconds_episodes: outcome.seconds_episodes,
        seconds_training: outcome.seconds_training,
        seconds_evaluation: outcome.seconds_evaluation,
        stop_reason: outcome.stop_reason,
        valid_starts: outcome.valid_starts.len(),
        policy_entries: model.table.len(),
    };
    write_json(out, "summary.json", &summary)?;
    if *json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        println!("{} ({} preset, p = {slip}, T = {horizon}, seed {})", case.name, preset.name(), config.seed);
        println!(
            "  trained {} episodes ({} successful) in {:.2} s, stopped: {:?}",
            summary.episodes, summary.successful_episodes, summary.train_seconds, summary.stop_reason
        );
        println!(
            "  success: {:.2}% exact, {:.1}% over {SAMPLED_RUNS} sampled runs; optimum {:.2}%; ratio {:.3}",
            100.0 * summary.success_exact,
            100.0 * summary.success_sampled,
            100.0 * summary.optimum,
            summary.ratio
        );
        if let Some(online) = success_online {
            println!("  online mode (search at every step): {:.1}% over {online_runs} sampled runs", 100.0 * online);
        }
        println!("  run saved in {}", out.display());
    }
    Ok(())
}
