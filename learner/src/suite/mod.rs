//! The suites: many learners on many worlds, each scored exactly by the referee.
//!
//! - [`paper`]: `learner experiment paper`, the paper's case studies.
//! - [`scale`]: `learner experiment scale`, generated worlds of growing size.
//! - [`generalize`]: `learner experiment generalize`, networks on worlds and tasks they
//!   never saw (its own pieces: pretrained networks, zero-shot scores, fine-tunings).
//!
//! The first two are made of *cells*: one world and task at one p, trained at one horizon by one
//! [`Contender`] and evaluated at the horizons the suite reports. Each finished cell is a
//! JSON file ([`CellResult`]) under OUT/cells, written atomically, so that a rerun skips it;
//! OUT/runs holds the run directories (for `learner eval` and `learner playback`). This
//! module plays a cell ([`play`]) and runs a list of them ([`run_cells`]); each suite says
//! which cells there are, what budget each contender gets, and how its report reads.

mod format;
pub mod generalize;
pub mod paper;
pub mod scale;

use crate::cli::{PresetArg, TaskArgs, TrainArgs};
use crate::jobs::evaluate::{HorizonEvaluation, network_alone_scored};
use crate::jobs::peer as baseline;
use crate::jobs::train::{TrainRequest, train_and_save};
use crate::memory::PeakWatch;
use crate::run_dir::{LoadedRun, SAMPLED_RUNS, write_json};
use anyhow::Context;
use indicatif::ProgressBar;
use ltlzero::baseline::{BaselineConfig, Budget, Method, RunSettings};
use ltlzero::method::training::Scoring;
use ltlzero::world::Case;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Who plays a cell.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Contender {
    /// Ours, best preset, with local actors.
    OursBest,
    /// Ours, the paper's preset (the published method), in one process.
    OursPaper,
    /// CSRL under a wall-clock budget equal to ours (best preset, same cell).
    Csrl,
    /// CRM under a wall-clock budget equal to ours.
    Crm,
    /// CSRL under its published budget, 3 million episodes.
    CsrlPublished,
    /// CRM under its published budget, 100,000 steps.
    CrmPublished,
    /// Certainty-equivalence planning on a sampled model, until its own rule stops it.
    Model,
    /// Deep Q-learning, until the target or its budget.
    Dqn,
}

impl Contender {
    pub const ALL: [Contender; 8] = [
        Contender::OursBest,
        Contender::OursPaper,
        Contender::Csrl,
        Contender::Crm,
        Contender::CsrlPublished,
        Contender::CrmPublished,
        Contender::Model,
        Contender::Dqn,
    ];

    /// The name in file names and the CSV.
    pub fn name(self) -> &'static str {
        match self {
            Contender::OursBest => "ours-best",
            Contender::OursPaper => "ours-paper",
            Contender::Csrl => "csrl",
            Contender::Crm => "crm",
            Contender::CsrlPublished => "csrl-published",
            Contender::CrmPublished => "crm-published",
            Contender::Model => "model",
            Contender::Dqn => "dqn",
        }
    }

    /// The name in tables and legends.
    pub fn label(self) -> &'static str {
        match self {
            Contender::OursBest => "Ours (best preset)",
            Contender::OursPaper => "Ours (paper preset)",
            Contender::Csrl => "CSRL (our time)",
            Contender::Crm => "CRM (our time)",
            Contender::CsrlPublished => "CSRL (3M episodes)",
            Contender::CrmPublished => "CRM (1e5 steps)",
            Contender::Model => "Model-based (CE)",
            Contender::Dqn => "DQN",
        }
    }

    fn baseline(self) -> Option<Method> {
        match self {
            Contender::Csrl | Contender::CsrlPublished => Some(Method::Csrl),
            Contender::Crm | Contender::CrmPublished => Some(Method::Crm),
            Contender::Model => Some(Method::Model),
            Contender::Dqn => Some(Method::Dqn),
            Contender::OursBest | Contender::OursPaper => None,
        }
    }
}

/// What one contender achieved on one cell: a file under OUT/cells.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct CellResult {
    pub case: String,
    pub slip: f64,
    pub contender: Contender,
    pub train_horizon: usize,
    /// Ours (best) retrained at another T of a published sweep.
    #[serde(default)]
    pub sweep: bool,
    pub seed: u64,
    /// Seconds of training (for a baseline: of learning, its checks excluded).
    pub train_seconds: f64,
    /// Seconds until the target was first met (every valid start solved; in stochastic
    /// worlds 98% of the optimum), or none.
    pub seconds_to_target: Option<f64>,
    pub episodes: u64,
    /// A baseline's simulated steps per second of learning.
    #[serde(default)]
    pub steps_per_second: Option<f64>,
    /// Simulator calls while learning (our search steps, a peer's steps or samples).
    #[serde(default)]
    pub simulator_calls: Option<u64>,
    /// Simulator calls until the target was first met, or none.
    #[serde(default)]
    pub calls_to_target: Option<u64>,
    /// The budget, in words.
    pub budget: String,
    /// Ours: exact success of the network's own greedy policy (no search, no table) at the
    /// training horizon, mean over the valid starts.
    #[serde(default)]
    pub network_alone: Option<f64>,
    /// How `network_alone` was found: exactly, or by sampled runs past the whole table.
    #[serde(default)]
    pub network_alone_scoring: Scoring,
    /// States of the product (world × automaton) the contender learned on.
    #[serde(default)]
    pub product_states: Option<usize>,
    /// Peak resident memory while learning, of this process and its actor processes.
    #[serde(default)]
    pub peak_memory_bytes: Option<u64>,
    /// Bytes the run directory holds once saved.
    #[serde(default)]
    pub disk_bytes: Option<u64>,
    /// The policy at every evaluated horizon, exactly and by sampled runs.
    pub evaluations: Vec<HorizonEvaluation>,
    /// The run directory, relative to OUT.
    pub run: String,
}

impl CellResult {
    /// The evaluation at `horizon`, if it was evaluated there.
    pub fn at(&self, horizon: usize) -> Option<&HorizonEvaluation> {
        self.evaluations.iter().find(|e| e.horizon == horizon)
    }
}

/// Slack of the exact comparisons (the evaluator sums floating-point probabilities).
const EPS: f64 = 1e-9;

/// What no suite may show, whoever plays: a policy whose exact success is above the optimum
/// (the referee's ceiling), one line per such evaluation.
fn above_optimum(results: &[CellResult]) -> Vec<String> {
    let mut broken = Vec::new();
    for r in results {
        for e in r.evaluations.iter().filter(|e| e.success_exact > e.optimum + EPS) {
            broken.push(format!(
                "{} p = {} T = {}: {} has {} > the optimum {}",
                r.case,
                r.slip,
                e.horizon,
                r.contender.label(),
                e.success_exact,
                e.optimum
            ));
        }
    }
    broken
}

/// A world and task at one p and training horizon: what a contender plays.
#[derive(Clone, Debug)]
pub struct Task {
    pub path: PathBuf,
    pub case: Case,
    pub slip: f64,
    pub train_horizon: usize,
    pub eval_horizons: Vec<usize>,
    /// A sweep cell of the paper suite: ours (best) retrained at another T.
    pub sweep: bool,
    /// Names the cell's files: `case-p0.8` (or `case-p0.8-T60` for a sweep cell).
    pub id: String,
}

/// How a contender learns on a cell, and when it stops.
#[derive(Clone, Debug)]
pub enum Plan {
    /// Ours: `preset`, for `max_seconds` (and, if set, `max_episodes`), with `actors` local
    /// actor processes (0: the single-process trainer), until the target.
    Ours { preset: PresetArg, max_seconds: f64, max_episodes: Option<usize>, actors: usize },
    /// A peer, for `budget`; with `stop_at_target`, it stops when its policy first meets the
    /// target (else it spends its whole budget and the first time is recorded).
    Peer { method: Method, budget: Budget, stop_at_target: bool },
}

/// Trains `contender` on `task` as `plan` says and evaluates its policy at the task's
/// horizons, with the run directory under `out`.
fn play(out: &Path, seed: u64, task: &Task, contender: Contender, plan: &Plan) -> anyhow::Result<CellResult> {
    let run_rel = format!("runs/{}-{}", task.id, contender.name());
    let run_dir = out.join(&run_rel);
    let watch = PeakWatch::start();
    let trained = match *plan {
        Plan::Ours { preset, max_seconds, max_episodes, actors } => {
            let request = TrainRequest::new(&TrainArgs {
                task: TaskArgs {
                    case: task.path.clone(),
                    slip: Some(task.slip),
                    horizon: Some(task.train_horizon as i64),
                },
                seed,
                preset,
                max_episodes,
                max_seconds: Some(max_seconds),
                target: None,
                out: Some(run_dir.clone()),
                online_runs: 0,
                settings: Vec::new(),
                json: false,
                actors: Some(actors),
                init: None,
            })?
            .quiet();
            let summary = train_and_save(&request)?;
            let reached = summary.stop_reason.met().then_some(summary.train_seconds);
            Trained {
                train_seconds: summary.train_seconds,
                seconds_to_target: reached,
                episodes: summary.episodes as u64,
                steps_per_second: None,
                budget: match max_episodes {
                    Some(k) => format!("{k} episodes or {max_seconds} s"),
                    None => format!("{max_seconds} s"),
                },
                simulator_calls: summary.simulator_calls,
                // Ours stops at the target, so every call it made was spent reaching it.
                calls_to_target: reached.map(|_| summary.simulator_calls),
            }
        }
        Plan::Peer { method, budget, stop_at_target } => {
            let settings = RunSettings { stop_at_target, ..RunSettings::new(seed, budget, task.slip) };
            let config = BaselineConfig::new(&task.case, method, task.slip, task.train_horizon, settings, 0.98);
            let summary = baseline::train(&task.case, &config, &run_dir, false)?;
            Trained {
                train_seconds: summary.train_seconds,
                seconds_to_target: summary.seconds_to_target,
                episodes: summary.episodes,
                steps_per_second: Some(summary.steps_per_second),
                budget: budget.to_string(),
                simulator_calls: summary.simulator_calls,
                calls_to_target: summary.calls_to_target,
            }
        }
    };
    let peak_memory_bytes = watch.finish();
    let run = LoadedRun::load(&run_dir)?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0xe7a1);
    let evaluations = task
        .eval_horizons
        .iter()
        .map(|&horizon| run.evaluate_at(horizon, SAMPLED_RUNS, &mut rng))
        .collect::<Result<Vec<_>, _>>()?;
    let alone = if task.sweep { None } else { network_alone_scored(&run)? };
    Ok(CellResult {
        case: task.case.name.clone(),
        slip: task.slip,
        contender,
        train_horizon: task.train_horizon,
        sweep: task.sweep,
        seed,
        train_seconds: trained.train_seconds,
        seconds_to_target: trained.seconds_to_target,
        episodes: trained.episodes,
        steps_per_second: trained.steps_per_second,
        simulator_calls: Some(trained.simulator_calls),
        calls_to_target: trained.calls_to_target,
        budget: trained.budget,
        // At the training horizon only: scoring it is a network query per state and time.
        network_alone: alone.map(|(success, _)| success),
        network_alone_scoring: alone.map_or(Scoring::Exact, |(_, scoring)| scoring),
        product_states: Some(run.product.states()),
        peak_memory_bytes: Some(peak_memory_bytes),
        disk_bytes: Some(bytes_under(&run_dir)),
        evaluations,
        run: run_rel,
    })
}

/// What training a contender on a cell gave, before its policy is evaluated.
struct Trained {
    train_seconds: f64,
    seconds_to_target: Option<f64>,
    episodes: u64,
    steps_per_second: Option<f64>,
    budget: String,
    simulator_calls: u64,
    calls_to_target: Option<u64>,
}

/// The bytes of the files under `dir`, recursively (what a run leaves on disk).
fn bytes_under(dir: &Path) -> u64 {
    let Ok(entries) = std::fs::read_dir(dir) else { return 0 };
    entries
        .filter_map(Result::ok)
        .map(|e| match e.file_type() {
            Ok(t) if t.is_dir() => bytes_under(&e.path()),
            _ => e.metadata().map_or(0, |m| m.len()),
        })
        .sum()
}

/// Plays every `(task, contender)` in order under `out`, skipping the cells already done
/// (unless `fresh`); `plan` gives each its budget, knowing the cells finished before it, and
/// `label` names contenders in the progress. Returns every cell's result and how many were
/// skipped.
fn run_cells(
    out: &Path,
    seed: u64,
    fresh: bool,
    tasks: &[(&Task, Contender)],
    label: fn(Contender) -> &'static str,
    plan: impl Fn(&Task, Contender, &[CellResult]) -> anyhow::Result<Plan>,
) -> anyhow::Result<(Vec<CellResult>, usize)> {
    std::fs::create_dir_all(out.join("cells"))
        .with_context(|| format!("{}: cannot create the results directory", out.display()))?;
    let bar = suite_bar(tasks.len());
    let (mut results, mut skipped) = (Vec::new(), 0);
    for &(task, contender) in tasks {
        bar.set_message(format!(
            "{} p = {} T = {}: {}",
            task.case.name,
            task.slip,
            task.train_horizon,
            label(contender)
        ));
        let file = out.join("cells").join(format!("{}-{}.json", task.id, contender.name()));
        let result = match (fresh, read_cell(&file)) {
            (false, Some(done)) => {
                skipped += 1;
                done
            }
            _ => {
                let played = plan(task, contender, &results).and_then(|p| play(out, seed, task, contender, &p));
                let result = played.with_context(|| format!("{}: {}", task.id, label(contender)))?;
                write_atomically(&file, &result)?;
                if bar.is_hidden() {
                    eprintln!("[{}/{}] {}", results.len() + 1, tasks.len(), bar.message());
                }
                result
            }
        };
        results.push(result);
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok((results, skipped))
}

/// Says what a suite did, and fails if its results break what must hold.
fn finish(
    out: &Path,
    cells: usize,
    skipped: usize,
    started: std::time::Instant,
    violations: &[String],
) -> anyhow::Result<()> {
    println!(
        "{cells} cells ({skipped} already done) in {:.0} s; report in {}",
        started.elapsed().as_secs_f64(),
        out.join("REPORT.md").display()
    );
    anyhow::ensure!(violations.is_empty(), "the results break what must hold:\n  {}", violations.join("\n  "));
    Ok(())
}

/// A bar over the whole suite; hidden (and replaced by a line per cell played) without a
/// terminal.
fn suite_bar(tasks: usize) -> ProgressBar {
    crate::jobs::progress::bar(tasks as u64, "{bar:30} {pos}/{len} cells {elapsed_precise} (eta {eta}) {msg}")
}

/// A finished cell (or another suite's finished piece), if its file is there and readable
/// (a damaged one is run again).
fn read_cell<T: serde::de::DeserializeOwned>(path: &Path) -> Option<T> {
    let text = std::fs::read_to_string(path).ok()?;
    match serde_json::from_str(&text) {
        Ok(result) => Some(result),
        Err(e) => {
            tracing::warn!(file = %path.display(), error = %e, "unreadable cell: running it again");
            None
        }
    }
}

/// Writes a cell's file whole or not at all (a write cut short leaves only a temporary).
fn write_atomically(path: &Path, result: &impl Serialize) -> anyhow::Result<()> {
    let dir = path.parent().expect("cells have a directory");
    let name = path.file_name().expect("cells have a name").to_string_lossy();
    let tmp = format!(".{name}.tmp");
    write_json(dir, &tmp, result)?;
    std::fs::rename(dir.join(&tmp), path).with_context(|| format!("{}: cannot write", path.display()))
}
