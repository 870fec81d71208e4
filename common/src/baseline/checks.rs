//! The referee's checks of a learning peer's greedy policy, kept apart from the learner:
//! the optimum and the valid starts are found once, before learning, and every check is
//! timed outside the learning time.
//!
//! Where the whole time-indexed table fits, a check is the solver's exact policy
//! evaluation. Past it (worlds with movers) the optimum is still exact, by two time layers,
//! and so is a tabular learner's final policy ([`solver::evaluate_by_layers`]); its checks
//! along the way, and every check of a network's policy (which would be asked once per
//! product state), are [`REFEREE_SAMPLED_RUNS`](crate::method::training::REFEREE_SAMPLED_RUNS)
//! sampled runs with their 95% interval, as ours are. A sweep over every layer takes seconds
//! to a minute there, and a run checks dozens of times.

use super::{BaselineOutcome, BaselineStop, Check, TrainedNetwork};
use crate::method::policy::{Policy, PolicyTable, StationaryPolicy, evaluate_exact};
use crate::method::training::{Scoring, referee_sampled};
use crate::network::NetworkError;
use crate::product::{Product, Semantics};
use crate::referee::judge;
use crate::solver::{self, LayersTooLarge};
use crate::world::{Action, CellIndex};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::time::{Duration, Instant};

/// The referee of one peer's run.
pub(crate) struct Referee<'a> {
    product: &'a Product,
    horizon: usize,
    semantics: Semantics,
    /// Whether the whole time-indexed table fits (else layers, or sampled runs).
    whole_table: bool,
    /// The starts from which success is possible, and the optimum's mean over them.
    pub(crate) valid: Vec<CellIndex>,
    pub(crate) optimum: f64,
    pub(crate) checks: Vec<Check>,
    /// Seconds spent checking.
    seconds: f64,
    /// Draws the sampled runs of a network's checks past the table.
    rng: ChaCha8Rng,
}

impl<'a> Referee<'a> {
    /// Finds the optimum and the valid starts; refuses a product too large even for layers.
    pub(crate) fn new(
        product: &'a Product,
        horizon: usize,
        semantics: Semantics,
        seed: u64,
    ) -> Result<Referee<'a>, LayersTooLarge> {
        let optimum = judge(|| solver::optimum(product, horizon, semantics, &mut |_| {}))?;
        Ok(Referee {
            product,
            horizon,
            semantics,
            whole_table: solver::check_table(product, horizon).is_ok(),
            valid: optimum.valid(),
            optimum: optimum.mean_over_valid(),
            checks: Vec::new(),
            seconds: 0.0,
            rng: ChaCha8Rng::seed_from_u64(seed ^ 0x00c0_ffee),
        })
    }

    /// Scores `policy` into `check` and records it: exactly where the table fits, else by
    /// sampled runs.
    pub(crate) fn check<'p>(&mut self, policy: &mut dyn Policy<'p>, mut check: Check) -> Result<Check, NetworkError> {
        let started = Instant::now();
        let (horizon, semantics) = (self.horizon, self.semantics);
        let scored = judge(|| {
            if self.whole_table {
                let values = evaluate_exact(policy, horizon, semantics, &self.valid)?;
                Ok((values.mean_over(&self.valid), Scoring::Exact))
            } else {
                referee_sampled(policy, horizon, semantics, &self.valid, &mut self.rng)
            }
        });
        self.seconds += started.elapsed().as_secs_f64();
        (check.success_exact, check.scoring) = scored?;
        self.checks.push(check);
        Ok(check)
    }

    /// Scores the stationary greedy `actions` of a tabular learner (by product-state index)
    /// during its run: exactly where the whole table fits, else by sampled runs.
    pub(crate) fn check_table(&mut self, actions: &[Action], check: Check) -> Check {
        let mut policy = StationaryPolicy::new(self.product, actions.to_vec());
        self.check(&mut policy, check).expect("a table policy cannot fail")
    }

    /// The last check of a tabular learner, at `check`: exact, by layers past the whole
    /// table, in place of a sampled check made at the same point; `None` when the last
    /// check made was already this one, exact (so that nobody hears of it twice).
    pub(crate) fn final_table_check(&mut self, actions: &[Action], check: Check) -> Option<Check> {
        match self.checks.last() {
            Some(last) if last.episodes == check.episodes && last.scoring == Scoring::Exact => return None,
            Some(last) if last.episodes == check.episodes => {
                self.checks.pop();
            }
            _ => {}
        }
        Some(self.exact_table(actions, check))
    }

    /// The exact score of `actions`: over the whole table where it fits (as every check
    /// there), else by layers.
    fn exact_table(&mut self, actions: &[Action], mut check: Check) -> Check {
        if self.whole_table {
            return self.check_table(actions, check);
        }
        let started = Instant::now();
        let (product, horizon, semantics) = (self.product, self.horizon, self.semantics);
        let values = judge(|| solver::evaluate_by_layers(product, horizon, semantics, actions))
            .expect("the referee found the optimum by layers, so its layers fit");
        self.seconds += started.elapsed().as_secs_f64();
        check.success_exact = values.mean_over(&self.valid);
        check.scoring = Scoring::Exact;
        self.checks.push(check);
        check
    }

    /// The outcome of a learner's run after its last check: `counts` are its episodes, steps
    /// and learning time, `met` the target test against the optimum.
    pub(crate) fn outcome(
        self,
        table: PolicyTable,
        counts: (u64, u64, Duration),
        stop: BaselineStop,
        met: &dyn Fn(f64) -> bool,
        network: Option<TrainedNetwork>,
    ) -> BaselineOutcome {
        let (episodes, steps, learning) = counts;
        let checks = self.checks;
        let last = *checks.last().expect("checked at least once");
        BaselineOutcome {
            table,
            episodes,
            steps,
            seconds: learning.as_secs_f64(),
            seconds_checking: self.seconds,
            success_exact: last.success_exact,
            scoring: last.scoring,
            optimum: self.optimum,
            valid_starts: self.valid,
            stop,
            solved_at: checks.iter().find(|c| met(c.success_exact)).copied(),
            checks,
            estimated_value: None,
            network,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::baseline::{BaselineConfig, Budget, Method, RunSettings};
    use crate::method::policy::StationaryPolicy;
    use crate::world::Case;

    /// A 5×6 room with two people walking at random: 70 thousand product states, so at
    /// T = 1000 the whole time-indexed table (a value per state and time) does not fit.
    const CROWD: &str = r#"formula = "F a & G !person"
horizon = 1000
slip = 0.8
map = """
. . . . . a
. # . . . .
P . . . . .
. . . . # P
. . . . . .
"""
[legend]
a = "a"
P = []

[[mover]]
label = "person"
start = "P"

[[mover]]
label = "person"
start = "P"
"#;

    /// Whether a sampled check agrees with an exact value within four standard errors (a
    /// 95% interval misses one time in twenty, and the seeds are fixed).
    fn agrees(sampled: Check, exact: f64) -> bool {
        let Scoring::Sampled { runs, .. } = sampled.scoring else { return false };
        (sampled.success_exact - exact).abs() <= 4.0 * (exact * (1.0 - exact) / runs as f64).sqrt()
    }

    fn crowd() -> (Product, usize) {
        let case = Case::parse(CROWD, "crowd.toml", "crowd").unwrap();
        let product = Product::of_case(&case).unwrap();
        assert!(solver::check_table(&product, case.horizon).is_err(), "the whole table must not fit");
        (product, case.horizon)
    }

    /// Past the table the referee scores a table's last check exactly (by layers), and its
    /// checks along the way, as a network's policy, by sampled runs that agree with it.
    #[test]
    fn past_the_table_tables_are_scored_by_layers_and_networks_by_sampled_runs() {
        let (product, horizon) = crowd();
        let semantics = Semantics::FirstAcceptance;
        let mut referee = Referee::new(&product, horizon, semantics, 0).unwrap();
        let best = solver::optimum_by_layers(&product, horizon, semantics, &mut |_| {}).unwrap();
        assert_eq!(referee.valid, best.valid());
        assert!((referee.optimum - best.mean_over_valid()).abs() < 1e-12);
        // A fixed policy: right, else down on the rightmost column (towards `a`).
        let actions: Vec<Action> = (0..product.states())
            .map(|i| {
                let cell = product.world().cell_of(product.state_at(i).world);
                if cell % 6 == 5 { Action::Up } else { Action::Right }
            })
            .collect();
        let along = referee.check_table(&actions, Check::default());
        assert!(along.scoring.interval().is_some(), "sampled past the table");
        let exact = referee.final_table_check(&actions, Check::default()).expect("the sampled check is replaced");
        assert_eq!(exact.scoring, Scoring::Exact);
        assert_eq!(referee.final_table_check(&actions, Check::default()), None, "an exact last check is not repeated");
        assert!(exact.success_exact > 0.05 && exact.success_exact < referee.optimum, "{exact:?}");
        assert_eq!(referee.checks, vec![exact], "the exact last check replaces the sampled one at the same point");
        assert!(agrees(along, exact.success_exact), "{along:?} vs {exact:?}");
        let mut policy = StationaryPolicy::new(&product, actions);
        let sampled = referee.check(&mut policy, Check { episodes: 1, ..Check::default() }).unwrap();
        assert!(agrees(sampled, exact.success_exact), "{sampled:?} vs {exact:?}");
        assert_eq!(referee.checks.len(), 2);
    }

    /// The Q-learners run on worlds whose table does not fit (they were refused before), are
    /// scored exactly, and save rows only where they learned something.
    #[test]
    fn crm_learns_among_people_past_the_table_and_saves_what_it_learned() {
        let (product, horizon) = crowd();
        let case = Case::parse(CROWD, "crowd.toml", "crowd").unwrap();
        // Two checks: after the first episode and at the end (each sweeps every layer).
        let settings = RunSettings {
            stop_at_target: false,
            check_growth: 1e6,
            ..RunSettings::new(1, Budget::Steps(3_000_000), 0.8)
        };
        let config = BaselineConfig::new(&case, Method::Crm, 0.8, horizon, settings, 0.98);
        let outcome = config.run(&product, &mut |_| {}).unwrap();
        assert_eq!(outcome.scoring, Scoring::Exact, "the final policy is scored exactly");
        assert_eq!(outcome.checks.len(), 2);
        assert!(outcome.checks[0].scoring.interval().is_some(), "checks along the way are sampled");
        let untrained = outcome.checks[0].success_exact;
        assert!(
            outcome.success_exact > untrained + 0.1,
            "{} after learning, {untrained} before",
            outcome.success_exact
        );
        let running = (0..product.states())
            .filter(|&i| {
                product.status(product.state_at(i), Semantics::FirstAcceptance) == crate::product::Status::Running
            })
            .count();
        assert!(outcome.table.len() < running, "{} rows of {running} running states", outcome.table.len());
        // policy.json holds a table this full as letters (a row each would take 100 bytes).
        let saved = crate::saved_run::SavedPolicy::new(&product, horizon, &outcome.table);
        assert!(saved.letters.is_some() && saved.rows.is_empty());
        assert_eq!(saved.table(&product), Ok(outcome.table.clone()));
        // The saved table plays as the learner's greedy policy did.
        let mut saved = crate::method::policy::TablePolicy::new(&product, &outcome.table);
        let mut referee = Referee::new(&product, horizon, Semantics::FirstAcceptance, 0).unwrap();
        let replayed = referee.check(&mut saved, Check::default()).unwrap();
        assert!(agrees(replayed, outcome.success_exact), "{replayed:?} vs {}", outcome.success_exact);
    }
}
