//! `learner experiment paper`: the paper's case studies, ours against the baselines.
//!
//! A *cell* is one case at one p (1 or 0.8), trained at the paper's horizon by one
//! *contender* and evaluated at the horizons its figures sweep. Each finished cell is a JSON
//! file under OUT/cells, written atomically, so a rerun skips it; OUT/runs holds the run
//! directories (for `learner eval` and `learner playback`). [`report`] turns the cells into
//! REPORT.md, results.csv and the charts.

pub mod published;
mod report;

use crate::cli::{PaperArgs, PresetArg, TaskArgs, TrainArgs};
use crate::jobs::evaluate::{HorizonEvaluation, evaluate_at, network_alone};
use crate::jobs::peer as baseline;
use crate::jobs::train::{TrainRequest, train_and_save};
use crate::run_dir::{LoadedRun, SAMPLED_RUNS, write_json};
use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use ltlzero::baseline::{BaselineConfig, Budget, Method, RunSettings};
use ltlzero::world::Case;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The stochastic p of the paper's figures.
pub const STOCHASTIC_SLIP: f64 = 0.8;

/// The paper's code trains 50 episodes in stochastic worlds; so does our paper preset here
/// (its c, growing 2% per episode, swamps the search over longer runs).
pub const PAPER_STOCHASTIC_EPISODES: usize = 50;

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
    /// Deep Q-learning, until the target or `--dqn-seconds`.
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

/// One case at one p: where it is trained and evaluated.
#[derive(Clone, Debug)]
pub struct Cell {
    pub path: PathBuf,
    pub case: Case,
    pub slip: f64,
    pub train_horizon: usize,
    pub eval_horizons: Vec<usize>,
    /// A sweep cell: ours (best) retrained at another T of a published sweep.
    pub sweep: bool,
}

impl Cell {
    /// The paper's cells of a case: p = 1 at its deterministic claim's horizon, and p = 0.8
    /// at its training horizon, evaluated at the horizons its figures sweep; with `sweeps`,
    /// also one cell per other T of a published table, where our time-aware policy is
    /// trained again (the stationary contenders are re-evaluated from the main cell).
    fn of_case(path: &Path, case: &Case, sweeps: bool) -> Vec<Cell> {
        let deterministic = case.paper.deterministic_horizon.unwrap_or(case.horizon);
        let eval = if case.paper.horizons.is_empty() { vec![case.horizon] } else { case.paper.horizons.clone() };
        let cell = |slip, train_horizon, eval_horizons, sweep| Cell {
            path: path.to_path_buf(),
            case: case.clone(),
            slip,
            train_horizon,
            eval_horizons,
            sweep,
        };
        let mut cells = vec![
            cell(1.0, deterministic, vec![deterministic], false),
            cell(STOCHASTIC_SLIP, case.horizon, eval, false),
        ];
        if sweeps {
            let published = case.paper.horizons.iter().filter(|&&t| published::ours(&case.name, t).is_some());
            cells.extend(published.filter(|&&t| t != case.horizon).map(|&t| cell(STOCHASTIC_SLIP, t, vec![t], true)));
        }
        cells
    }

    /// `case-p0.8` (or `case-p0.8-T60` for a sweep cell): names the cell's files.
    fn id(&self) -> String {
        let t = if self.sweep { format!("-T{}", self.train_horizon) } else { String::new() };
        format!("{}-p{}{t}", self.case.name, self.slip)
    }

    /// Who plays this cell.
    fn contenders(&self, all: &[Contender]) -> Vec<Contender> {
        all.iter().copied().filter(|&c| !self.sweep || c == Contender::OursBest).collect()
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

/// The quick suite's cases.
const QUICK_CASES: [&str; 3] = ["sequential_delivery_0", "sequential_delivery_4", "craft_world_3"];

pub fn run(args: &PaperArgs) -> anyhow::Result<()> {
    let actors = args.actors.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    anyhow::ensure!(args.max_seconds > 0.0, "--max-seconds {}: must be positive", args.max_seconds);
    anyhow::ensure!(
        args.dqn_seconds > 0.0 && args.dqn_seconds.is_finite(),
        "--dqn-seconds {}: must be positive",
        args.dqn_seconds
    );
    let mut cells = Vec::new();
    for path in crate::jobs::cases::case_paths(&args.cases)? {
        let case = crate::jobs::cases::load_case(&path)?;
        if args.quick && !QUICK_CASES.contains(&case.name.as_str()) {
            continue;
        }
        cells.extend(Cell::of_case(&path, &case, !args.quick));
    }
    anyhow::ensure!(!cells.is_empty(), "{}: none of the paper's cases is there", args.cases.display());
    let contenders: Vec<Contender> =
        Contender::ALL.into_iter().filter(|c| !args.quick || c.baseline().is_none() || !published(*c)).collect();
    std::fs::create_dir_all(args.out.join("cells"))
        .with_context(|| format!("{}: cannot create the results directory", args.out.display()))?;
    let tasks: Vec<(&Cell, Contender)> =
        cells.iter().flat_map(|c| c.contenders(&contenders).into_iter().map(move |k| (c, k))).collect();
    let bar = suite_bar(tasks.len());
    let started = std::time::Instant::now();
    let (mut results, mut skipped) = (Vec::new(), 0);
    for (cell, contender) in tasks {
        bar.set_message(format!(
            "{} p = {} T = {}: {}",
            cell.case.name,
            cell.slip,
            cell.train_horizon,
            contender.label()
        ));
        let file = args.out.join("cells").join(format!("{}-{}.json", cell.id(), contender.name()));
        let result = match (args.fresh, read_cell(&file)) {
            (false, Some(done)) => {
                skipped += 1;
                done
            }
            _ => {
                let result = play_cell(args, actors, cell, contender, &results)
                    .with_context(|| format!("{}: {}", cell.id(), contender.label()))?;
                write_atomically(&file, &result)?;
                result
            }
        };
        if bar.is_hidden() {
            eprintln!("[{}/{}] {}", results.len() + 1, bar.length().unwrap_or(0), bar.message());
        }
        results.push(result);
        bar.inc(1);
    }
    bar.finish_and_clear();
    let violations = report::write(&args.out, &results, args.quick)?;
    println!(
        "{} cells ({} already done) in {:.0} s; report in {}",
        results.len(),
        skipped,
        started.elapsed().as_secs_f64(),
        args.out.join("REPORT.md").display()
    );
    anyhow::ensure!(violations.is_empty(), "the results break what must hold:\n  {}", violations.join("\n  "));
    Ok(())
}

fn published(contender: Contender) -> bool {
    matches!(contender, Contender::CsrlPublished | Contender::CrmPublished)
}

/// A bar over the whole suite; hidden (and replaced by a line per cell) without a terminal.
fn suite_bar(tasks: usize) -> ProgressBar {
    use std::io::IsTerminal;
    let bar = ProgressBar::new(tasks as u64);
    if !std::io::stderr().is_terminal() {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} cells {elapsed_precise} (eta {eta}) {msg}")
            .expect("a valid template"),
    );
    bar
}

/// A finished cell, if its file is there and readable (a damaged one is run again).
fn read_cell(path: &Path) -> Option<CellResult> {
    let text = std::fs::read_to_string(path).ok()?;
    match serde_json::from_str(&text) {
        Ok(result) => Some(result),
        Err(e) => {
            tracing::warn!(file = %path.display(), error = %e, "unreadable cell: running it again");
            None
        }
    }
}

fn write_atomically(path: &Path, result: &CellResult) -> anyhow::Result<()> {
    let dir = path.parent().expect("cells have a directory");
    let name = path.file_name().expect("cells have a name").to_string_lossy();
    let tmp = format!(".{name}.tmp");
    write_json(dir, &tmp, result)?;
    std::fs::rename(dir.join(&tmp), path).with_context(|| format!("{}: cannot write", path.display()))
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

/// Trains `contender` on `cell` and evaluates its policy at the cell's horizons.
fn play_cell(
    args: &PaperArgs,
    actors: usize,
    cell: &Cell,
    contender: Contender,
    done: &[CellResult],
) -> anyhow::Result<CellResult> {
    let run_rel = format!("runs/{}-{}", cell.id(), contender.name());
    let run_dir = args.out.join(&run_rel);
    let trained = match contender.baseline() {
        None => {
            let preset = if contender == Contender::OursBest { PresetArg::Best } else { PresetArg::Paper };
            let paper_budget = preset == PresetArg::Paper && cell.slip < 1.0;
            let request = TrainRequest::new(&TrainArgs {
                task: TaskArgs {
                    case: cell.path.clone(),
                    slip: Some(cell.slip),
                    horizon: Some(cell.train_horizon as i64),
                },
                seed: args.seed,
                preset,
                max_episodes: paper_budget.then_some(PAPER_STOCHASTIC_EPISODES),
                max_seconds: Some(args.max_seconds),
                target: None,
                out: Some(run_dir.clone()),
                online_runs: 0,
                settings: Vec::new(),
                json: false,
                // The published method runs in one process, as the paper's code does, and so
                // repeats from its seed.
                actors: Some(if preset == PresetArg::Paper { 0 } else { actors }),
            })?
            .quiet();
            let summary = train_and_save(&request)?;
            let reached = summary.stop_reason.met().then_some(summary.train_seconds);
            let budget = match paper_budget {
                true => format!("{PAPER_STOCHASTIC_EPISODES} episodes or {} s", args.max_seconds),
                false => format!("{} s", args.max_seconds),
            };
            Trained {
                train_seconds: summary.train_seconds,
                seconds_to_target: reached,
                episodes: summary.episodes as u64,
                steps_per_second: None,
                budget,
                simulator_calls: summary.simulator_calls,
                // Ours stops at the target, so every call it made was spent reaching it.
                calls_to_target: reached.map(|_| summary.simulator_calls),
            }
        }
        Some(method) => {
            let budget = if published(contender) || contender == Contender::Model {
                // The planner's own rule stops it long before its budget of calls.
                method.published_budget()
            } else if contender == Contender::Dqn {
                // Its network trains at a few hundred steps a second: our time would be
                // a few thousand steps, too few to judge it by.
                Budget::Seconds(args.dqn_seconds)
            } else {
                let ours = done
                    .iter()
                    .find(|r| {
                        r.contender == Contender::OursBest
                            && !r.sweep
                            && r.case == cell.case.name
                            && r.slip == cell.slip
                    })
                    .context("the wall-clock budget is ours: our best preset runs first")?;
                Budget::Seconds(ours.train_seconds)
            };
            // Like the published baselines, spend the whole budget; the first time the target
            // was met is recorded. DQN, without a published budget, stops there, as ours does.
            let stop_at_target = contender == Contender::Dqn;
            let settings = RunSettings { stop_at_target, ..RunSettings::new(args.seed, budget, cell.slip) };
            let config = BaselineConfig::new(&cell.case, method, cell.slip, cell.train_horizon, settings, 0.98);
            let summary = baseline::train(&cell.case, &config, &run_dir, false)?;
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
    let run = LoadedRun::load(&run_dir)?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(args.seed ^ 0xe7a1);
    let evaluations = cell
        .eval_horizons
        .iter()
        .map(|&horizon| evaluate_at(&run, horizon, SAMPLED_RUNS, &mut rng))
        .collect::<anyhow::Result<Vec<_>>>()?;
    Ok(CellResult {
        case: cell.case.name.clone(),
        slip: cell.slip,
        contender,
        train_horizon: cell.train_horizon,
        sweep: cell.sweep,
        seed: args.seed,
        train_seconds: trained.train_seconds,
        seconds_to_target: trained.seconds_to_target,
        episodes: trained.episodes,
        steps_per_second: trained.steps_per_second,
        simulator_calls: Some(trained.simulator_calls),
        calls_to_target: trained.calls_to_target,
        budget: trained.budget,
        // At the training horizon only: scoring it is a network query per state and time.
        network_alone: if cell.sweep { None } else { network_alone(&run)? },
        evaluations,
        run: run_rel,
    })
}
