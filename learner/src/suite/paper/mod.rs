//! `learner experiment paper`: the paper's case studies, ours against the baselines.
//!
//! A cell is one case at one p (1 or 0.8), trained at the paper's horizon by one contender
//! and evaluated at the horizons its figures sweep. CSRL and CRM get our best preset's time
//! on the same cell, so ours plays first; [`report`] turns the cells into REPORT.md,
//! results.csv and the charts in the manner of the paper's Fig. 5.

pub mod published;
mod report;

use super::{CellResult, Contender, Plan, Task, finish, run_cells};
use crate::cli::{PaperArgs, PresetArg};
use anyhow::Context;
use ltlzero::baseline::Budget;
use ltlzero::world::Case;
use std::path::Path;

/// The stochastic p of the paper's figures.
pub const STOCHASTIC_SLIP: f64 = 0.8;

/// The paper's code trains 50 episodes in stochastic worlds; so does our paper preset here
/// (its c, growing 2% per episode, swamps the search over longer runs).
pub const PAPER_STOCHASTIC_EPISODES: usize = 50;

/// The paper's cells of a case: p = 1 at its deterministic claim's horizon, and p = 0.8 at
/// its training horizon, evaluated at the horizons its figures sweep; with `sweeps`, also
/// one cell per other T of a published table, where our time-aware policy is trained again
/// (the stationary contenders are re-evaluated from the main cell).
fn cells_of_case(path: &Path, case: &Case, sweeps: bool) -> Vec<Task> {
    let deterministic = case.paper.deterministic_horizon.unwrap_or(case.horizon);
    let eval = if case.paper.horizons.is_empty() { vec![case.horizon] } else { case.paper.horizons.clone() };
    let cell = |slip, train_horizon, eval_horizons, sweep: bool| {
        let t = if sweep { format!("-T{train_horizon}") } else { String::new() };
        Task {
            path: path.to_path_buf(),
            case: case.clone(),
            slip,
            train_horizon,
            eval_horizons,
            sweep,
            id: format!("{}-p{slip}{t}", case.name),
        }
    };
    let mut cells =
        vec![cell(1.0, deterministic, vec![deterministic], false), cell(STOCHASTIC_SLIP, case.horizon, eval, false)];
    if sweeps {
        let published = case.paper.horizons.iter().filter(|&&t| published::ours(&case.name, t).is_some());
        cells.extend(published.filter(|&&t| t != case.horizon).map(|&t| cell(STOCHASTIC_SLIP, t, vec![t], true)));
    }
    cells
}

/// Who plays a cell: everyone on a main cell, ours (best) alone on a sweep cell.
fn contenders_of(cell: &Task, all: &[Contender]) -> Vec<Contender> {
    all.iter().copied().filter(|&c| !cell.sweep || c == Contender::OursBest).collect()
}

/// The budget of `contender` on `cell`: ours for `--max-seconds` (the paper preset at
/// p = 0.8 also for the paper's 50 episodes); CSRL and CRM for our best preset's time on the
/// cell, or their published budgets; the planner until its own rule stops it; DQN for
/// `--dqn-seconds`.
fn plan(
    args: &PaperArgs,
    actors: usize,
    cell: &Task,
    contender: Contender,
    done: &[CellResult],
) -> anyhow::Result<Plan> {
    let Some(method) = contender.baseline() else {
        let preset = if contender == Contender::OursBest { PresetArg::Best } else { PresetArg::Paper };
        let paper_budget = preset == PresetArg::Paper && cell.slip < 1.0;
        return Ok(Plan::Ours {
            preset,
            max_seconds: args.max_seconds,
            max_episodes: paper_budget.then_some(PAPER_STOCHASTIC_EPISODES),
            // The published method runs in one process, as the paper's code does, and so
            // repeats from its seed.
            actors: if preset == PresetArg::Paper { 0 } else { actors },
        });
    };
    let budget = if published(contender) || contender == Contender::Model {
        // The planner's own rule stops it long before its budget of calls.
        method.published_budget()
    } else if contender == Contender::Dqn {
        // Its network trains at a few hundred steps a second: our time would be a few
        // thousand steps, too few to judge it by.
        Budget::Seconds(args.dqn_seconds)
    } else {
        let ours = done
            .iter()
            .find(|r| r.contender == Contender::OursBest && !r.sweep && r.case == cell.case.name && r.slip == cell.slip)
            .context("the wall-clock budget is ours: our best preset runs first")?;
        Budget::Seconds(ours.train_seconds)
    };
    // Like the published baselines, spend the whole budget; the first time the target was
    // met is recorded. DQN, without a published budget, stops there, as ours does.
    Ok(Plan::Peer { method, budget, stop_at_target: contender == Contender::Dqn })
}

/// The quick suite's cases.
const QUICK_CASES: [&str; 3] = ["sequential_delivery_0", "sequential_delivery_4", "craft_world_3"];

pub fn run(args: &PaperArgs) -> anyhow::Result<()> {
    let actors = crate::cli::local_actors_flag(args.actors)?;
    anyhow::ensure!(args.max_seconds > 0.0, "--max-seconds {}: must be positive", args.max_seconds);
    anyhow::ensure!(
        args.dqn_seconds > 0.0 && args.dqn_seconds.is_finite(),
        "--dqn-seconds {}: must be positive",
        args.dqn_seconds
    );
    let mut cells = Vec::new();
    for (path, case) in crate::jobs::cases::paper_cases(&args.cases)? {
        if args.quick && !QUICK_CASES.contains(&case.name.as_str()) {
            continue;
        }
        cells.extend(cells_of_case(&path, &case, !args.quick));
    }
    anyhow::ensure!(!cells.is_empty(), "{}: none of the paper's cases is there", args.cases.display());
    let contenders: Vec<Contender> =
        Contender::ALL.into_iter().filter(|c| !args.quick || c.baseline().is_none() || !published(*c)).collect();
    let tasks: Vec<(&Task, Contender)> =
        cells.iter().flat_map(|c| contenders_of(c, &contenders).into_iter().map(move |k| (c, k))).collect();
    let started = std::time::Instant::now();
    let (results, skipped) =
        run_cells(&args.out, args.seed, args.fresh, &tasks, Contender::label, |cell, contender, done| {
            plan(args, actors, cell, contender, done)
        })?;
    let violations = report::write(&args.out, &results, args.quick)?;
    finish(&args.out, results.len(), skipped, started, &violations)
}

fn published(contender: Contender) -> bool {
    matches!(contender, Contender::CsrlPublished | Contender::CrmPublished)
}
