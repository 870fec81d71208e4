//! `learner experiment scale`: generated worlds of growing size, every learner under the
//! same wall-clock budget.
//!
//! A cell is one generated world (`learner generate FAMILY --size N --seed S [--movers M]`,
//! p = 0.8, its own horizon) played by one contender: ours (best preset), CSRL, CRM, the
//! model-based planner and DQN. Every contender gets the same budget for the world's size and
//! stops at the target (98% of the optimum), so the time and simulator calls to the target
//! compare directly; the referee scores each policy exactly, or — a network's policy on a
//! world with people past the whole table — by 2000 sampled runs with their interval. The
//! planner plays only where its time-indexed table fits. The generated case files are
//! written to OUT/cases, so that `learner eval`, `learner playback` and a rerun read the
//! same worlds. [`report`] writes REPORT.md, results.csv and the plots.

mod report;

use super::{Contender, Plan, Task, finish, run_cells};
use crate::cli::{FamilyArg, PresetArg, ScaleArgs};
use anyhow::Context;
use ltlzero::baseline::Budget;
use ltlzero::generate::{GenerateError, GenerateSpec, generate};
use ltlzero::product::Product;

/// Who plays every world.
const CONTENDERS: [Contender; 5] =
    [Contender::OursBest, Contender::Csrl, Contender::Crm, Contender::Model, Contender::Dqn];

/// DQN plays a world only if scoring its greedy policy exactly — one network query per
/// product state (and per moves left, if its input holds the time), at every one of its
/// checks — stays within this many queries a check (a time-aware network's checks fit
/// 10×10 worlds; at 25×25 one takes minutes on two cores).
pub const DQN_MAX_QUERIES: usize = 1 << 17;

/// The sides of the full suite and of `--quick`.
const SIZES: [usize; 4] = [10, 25, 50, 100];
const QUICK_SIZES: [usize; 2] = [10, 25];

/// Every contender's budget on a world of `size` cells a side, in seconds: the goals' 120 s
/// at 50 and 15 minutes at 100, and room in proportion below.
pub fn budget_seconds(size: usize) -> f64 {
    match size {
        0..=10 => 10.0,
        11..=25 => 40.0,
        26..=50 => 120.0,
        _ => 900.0,
    }
}

/// A generated world of the suite.
#[derive(Clone, Debug)]
pub struct World {
    pub family: &'static str,
    pub size: usize,
    /// People walking at random.
    pub movers: usize,
    pub budget_seconds: f64,
    pub task: Task,
}

pub fn run(args: &ScaleArgs) -> anyhow::Result<()> {
    let sizes = match (args.sizes.is_empty(), args.quick) {
        (false, _) => args.sizes.clone(),
        (true, true) => QUICK_SIZES.to_vec(),
        (true, false) => SIZES.to_vec(),
    };
    let families = match args.families.is_empty() {
        true => vec![FamilyArg::Warehouse, FamilyArg::Rooms, FamilyArg::Maze],
        false => args.families.clone(),
    };
    if let Some(s) = args.seconds {
        anyhow::ensure!(s > 0.0 && s.is_finite(), "--seconds {s}: must be positive");
    }
    let actors = crate::cli::local_actors_flag(args.actors)?;
    let cases_dir = args.out.join("cases");
    std::fs::create_dir_all(&cases_dir).with_context(|| format!("{}: cannot create", cases_dir.display()))?;
    let mut worlds = Vec::new();
    // Maps the generator refuses with so many people (their world states past the limit).
    let mut not_generated = Vec::new();
    let combinations =
        families.iter().flat_map(|f| sizes.iter().flat_map(move |s| args.movers.iter().map(move |m| (f, s, m))));
    for (&family, &size, &movers) in combinations {
        let spec = GenerateSpec { movers, ..GenerateSpec::new(family.family(), size, args.seed) };
        let generated = match generate(&spec) {
            Ok(generated) => generated,
            Err(e @ GenerateError::Movers { .. }) if movers > 0 => {
                not_generated.push(format!("{} {size}×{size}, {e}", spec.family.name()));
                continue;
            }
            Err(e) => anyhow::bail!("--{e}"),
        };
        let path = cases_dir.join(format!("{}.toml", generated.name));
        std::fs::write(&path, &generated.text).with_context(|| format!("{}: cannot write", path.display()))?;
        let case = generated.case;
        let slip = case.world.slip();
        worlds.push(World {
            family: spec.family.name(),
            size,
            movers,
            budget_seconds: args.seconds.unwrap_or_else(|| budget_seconds(size)),
            task: Task {
                id: format!("{}-p{slip}", case.name),
                path,
                slip,
                train_horizon: case.horizon,
                eval_horizons: vec![case.horizon],
                sweep: false,
                case,
            },
        });
    }
    let mut tasks: Vec<(&Task, Contender)> = Vec::new();
    for world in &worlds {
        let product = Product::of_case(&world.task.case)
            .with_context(|| format!("{}: cannot build its product", world.task.case.name))?;
        let times = if ltlzero::baseline::dqn::DqnConfig::default().time_aware { world.task.train_horizon } else { 1 };
        let dqn_fits = product.states().saturating_mul(times) <= DQN_MAX_QUERIES;
        let planner_fits = ltlzero::solver::check_table(&product, world.task.train_horizon).is_ok();
        let plays = |c: Contender| match c {
            Contender::Dqn => dqn_fits,
            Contender::Model => planner_fits,
            _ => true,
        };
        tasks.extend(CONTENDERS.iter().filter(|&&c| plays(c)).map(|&c| (&world.task, c)));
    }
    let budget_of = |task: &Task| {
        worlds.iter().find(|w| w.task.id == task.id).map_or(args.seconds.unwrap_or(0.0), |w| w.budget_seconds)
    };
    let started = std::time::Instant::now();
    let (results, skipped) =
        run_cells(&args.out, args.seed, args.fresh, &tasks, report::label, |task, contender, _| {
            let seconds = budget_of(task);
            Ok(match contender.baseline() {
                None => Plan::Ours { preset: PresetArg::Best, max_seconds: seconds, max_episodes: None, actors },
                Some(method) => Plan::Peer { method, budget: Budget::Seconds(seconds), stop_at_target: true },
            })
        })?;
    let command = command_line(args);
    let violations = report::write(&args.out, &worlds, &not_generated, &results, &command)?;
    finish(&args.out, results.len(), skipped, started, &violations)
}

/// The command that reproduces this suite's worlds and budgets, for the report.
fn command_line(args: &ScaleArgs) -> String {
    let mut command = "learner experiment scale".to_string();
    if args.quick {
        command.push_str(" --quick");
    }
    if !args.sizes.is_empty() {
        let sizes: Vec<String> = args.sizes.iter().map(|s| s.to_string()).collect();
        command.push_str(&format!(" --sizes {}", sizes.join(",")));
    }
    if !args.families.is_empty() {
        let names: Vec<&str> = args.families.iter().map(|f| f.family().name()).collect();
        command.push_str(&format!(" --families {}", names.join(",")));
    }
    if args.movers != [0] {
        let movers: Vec<String> = args.movers.iter().map(|m| m.to_string()).collect();
        command.push_str(&format!(" --movers {}", movers.join(",")));
    }
    if args.seed != 0 {
        command.push_str(&format!(" --seed {}", args.seed));
    }
    if let Some(s) = args.seconds {
        command.push_str(&format!(" --seconds {s}"));
    }
    if args.out != std::path::Path::new("results/scale") {
        command.push_str(&format!(" --out {}", args.out.display()));
    }
    command
}
