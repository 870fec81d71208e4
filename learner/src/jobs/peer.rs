//! Training a peer — CSRL, CRM, the model planner or DQN — on a case, evaluating it and saving
//! the run. `learner baseline` and the paper suite run it.

use super::cases::load_case;
use crate::cli::{BaselineArgs, MethodArg};
use crate::run_dir::{BaselineSummary, write_baseline_run};
use anyhow::ensure;
use indicatif::{ProgressBar, ProgressStyle};
use ltlzero::baseline::{BaselineConfig, Budget, Method, RunSettings};
use ltlzero::product::Product;
use ltlzero::world::Case;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};

/// Validated `baseline` flags.
pub struct BaselineRequest {
    pub case: Case,
    pub config: BaselineConfig,
    pub out: PathBuf,
    pub json: bool,
}

impl BaselineRequest {
    pub fn new(args: &BaselineArgs) -> anyhow::Result<BaselineRequest> {
        let BaselineArgs { method, task, seed, episodes, steps, seconds, target, whole_budget, out, settings, json } =
            args;
        task.check()?;
        ensure!(*target > 0.0 && *target <= 1.0, "--target {target}: a fraction of the optimum in (0, 1]");
        let method = match method {
            MethodArg::Csrl => Method::Csrl,
            MethodArg::Crm => Method::Crm,
            MethodArg::Model => Method::Model,
            MethodArg::Dqn => Method::Dqn,
        };
        ensure!(
            !(method == Method::Model && episodes.is_some()),
            "--episodes: the model planner plays no episodes; give it --samples (simulator calls) or --seconds"
        );
        let budget = match (episodes, steps, seconds) {
            (Some(k), _, _) => Budget::Episodes(*k),
            (_, Some(n), _) => Budget::Steps(*n),
            (_, _, Some(s)) => Budget::Seconds(*s),
            _ => method.published_budget(),
        };
        match budget {
            Budget::Episodes(0) | Budget::Steps(0) => anyhow::bail!("the budget must be at least 1"),
            Budget::Seconds(s) => ensure!(s.is_finite() && s > 0.0, "--seconds {s}: must be positive"),
            _ => {}
        }
        let case = load_case(&task.case)?;
        let slip = task.slip.unwrap_or(case.world.slip());
        let horizon = task.horizon.map_or(case.horizon, |t| t as usize);
        let run = RunSettings { stop_at_target: !whole_budget, ..RunSettings::new(*seed, budget, slip) };
        let mut config = BaselineConfig::new(&case, method, slip, horizon, run, *target);
        for (key, value) in settings {
            config = config.with(key, value).map_err(|e| anyhow::anyhow!("--set: {e}"))?;
        }
        config.validate().map_err(|e| anyhow::anyhow!("--set: {e}"))?;
        let out = out.clone().unwrap_or_else(|| {
            PathBuf::from("runs").join(format!("{}-{}-p{slip}-T{horizon}-s{seed}", case.name, method.name()))
        });
        Ok(BaselineRequest { case, config, out, json: *json })
    }
}

/// Refuses, by name, a product a peer cannot run on: past the layers the referee finds the
/// optimum with (the Q-learners' tables, 32 bytes a state, would not fit either), and for
/// the planner past the whole time-indexed table it plans over.
fn fits(case: &Case, config: &BaselineConfig, product: &Product) -> anyhow::Result<()> {
    ltlzero::solver::check_layers(product).map_err(|e| {
        anyhow::anyhow!(
            "{}: {e}; nor could a peer's table hold them (learner train runs there, scored by sampled runs)",
            case.name
        )
    })?;
    if config.method == Method::Model {
        ltlzero::solver::check_table(product, config.horizon).map_err(|e| {
            let note = if case.world.movers().is_empty() {
                ""
            } else {
                "; the planner plans on its estimate over the whole time-indexed table, which movers \
                 make too large here (CSRL, CRM and DQN run, scored by the referee's layers or sampled runs)"
            };
            anyhow::anyhow!("{}: {e}{note}", case.name)
        })?;
    }
    Ok(())
}

/// Trains the baseline and writes its run directory; with `show_progress`, a spinner with
/// the greedy policy's success on a terminal.
pub fn train(case: &Case, config: &BaselineConfig, out: &Path, show_progress: bool) -> anyhow::Result<BaselineSummary> {
    let product = Product::new(case.world.clone().with_slip(config.slip), &case.formula)?;
    fits(case, config, &product)?;
    let bar = if show_progress && std::io::stderr().is_terminal() {
        let bar = ProgressBar::new_spinner();
        bar.set_style(ProgressStyle::with_template("{spinner} {elapsed_precise} {msg}").expect("a valid template"));
        bar
    } else {
        ProgressBar::hidden()
    };
    let unit = if config.method == Method::Model { "rounds" } else { "episodes" };
    let outcome = config.run(&product, &mut |check| {
        bar.set_message(format!(
            "{} {unit}, {} simulator calls: policy {:.1}%",
            check.episodes,
            check.steps,
            100.0 * check.success_exact
        ));
        bar.tick();
    })?;
    bar.finish_and_clear();
    write_baseline_run(out, case, config, &product, &outcome)
}
