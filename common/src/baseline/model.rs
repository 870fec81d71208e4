//! Certainty-equivalence planning with a generative model: the strongest peer on worlds
//! small enough to enumerate.
//!
//! Our setting gives every learner a simulator that can be asked what happens when action
//! `a` is taken in world state `w`, from any state (the search relies on it). With it, the
//! textbook answer is to sample each pair, estimate its outcome distribution, and plan
//! exactly on the estimate (Azar, Munos & Kappen 2013; Agarwal, Kakade & Yang 2020). This
//! planner learns only through [`World::sample`](crate::world::World::sample), counting
//! every call, and plans with the exact solver on its estimate ([`solver::solve_on`]):
//! time-indexed, under either semantics.
//!
//! - **Discovery.** From the candidate starts it walks the product over what it has
//!   sampled; every world state a running product state reaches is sampled
//!   `initial_samples` times per action when it is first met.
//! - **Rounds.** It plans, then follows its plan forward over the estimate and doubles the
//!   samples of every pair that can change the plan: the chosen action of each state the
//!   plan reaches, and every other action whose Hoeffding interval overlaps the chosen
//!   one's. A fixed number of samples is not enough everywhere: the plan favours moves
//!   whose risk the sample underestimates (the optimizer's curse), which is what the
//!   refinement of the chosen moves corrects.
//! - **Stopping.** The new samples of a round are fresh, so the plan is first scored on
//!   them alone (held out from the estimate that chose it), then they join the estimate.
//!   Its own rule stops once the value the plan was chosen for and its held-out value
//!   differ by at most `tolerance`: the optimizer's curse is then spent. It reports the
//!   held-out value as its estimate; the budget (simulator calls or seconds) may stop it
//!   first.
//!
//! The referee ([`crate::referee::judge`]) scores each round's plan exactly, outside the
//! learning time, and may end a benchmark run at its target; nothing it computes reaches
//! the planner.

use super::{BaselineOutcome, BaselineStop, Budget, Check, RunSettings};
use crate::method::policy::{PolicyTable, TablePolicy, evaluate_exact};
use crate::method::training::Scoring;
use crate::product::{Product, ProductState, Semantics, Status};
use crate::referee::judge;
use crate::solver::{self, Dynamics, Solution};
use crate::world::{Action, SampledModel, WorldState};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::time::{Duration, Instant};

/// The most samples per (world state, action) a planner may start with: the first round's
/// calls are this times the pairs it meets.
pub const MAX_INITIAL_SAMPLES: u32 = 1 << 16;

/// The planner's constants.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ModelConfig {
    /// Samples of every action of a world state when the state is first met.
    pub initial_samples: u32,
    /// Stop once the plan's value on the estimate that chose it and on fresh samples
    /// (means over the starts it believes can succeed) differ by at most this much.
    pub tolerance: f64,
    /// Confidence of the Hoeffding intervals that decide which pairs to refine.
    pub confidence: f64,
}

impl Default for ModelConfig {
    fn default() -> Self {
        ModelConfig { initial_samples: 16, tolerance: 0.01, confidence: 0.95 }
    }
}

/// Fresh samples where they were taken, the estimate elsewhere: what a plan is scored on
/// held out (the pairs left out weigh less than a tenth of the tolerance).
struct HeldOut<'a> {
    fresh: &'a SampledModel,
    estimate: &'a SampledModel,
}

impl Dynamics for HeldOut<'_> {
    fn outcomes(&self, state: WorldState, action: Action) -> Vec<(WorldState, f64)> {
        let model = if self.fresh.samples(state, action) > 0 { self.fresh } else { self.estimate };
        model.outcomes(state, action)
    }
}

impl Dynamics for SampledModel {
    fn outcomes(&self, state: WorldState, action: Action) -> Vec<(WorldState, f64)> {
        let Some(&row) = self.slot.get(&state) else { return Vec::new() };
        let (seen, taken) = &self.outcomes[row][action as usize];
        seen.iter().map(|&(next, count)| (next, f64::from(count) / f64::from(*taken))).collect()
    }
}

/// The planner of one product at one horizon.
struct Planner<'a> {
    product: &'a Product,
    horizon: usize,
    semantics: Semantics,
    config: &'a ModelConfig,
    model: SampledModel,
    rng: ChaCha8Rng,
    /// The most simulator calls the budget allows.
    call_limit: u64,
}

/// Why sampling stopped short.
struct OutOfCalls;

impl Planner<'_> {
    /// Walks the product from the candidate starts over the estimate, meeting every world
    /// state a running product state reaches. Returns how many states it met.
    fn discover(&mut self) -> Result<usize, OutOfCalls> {
        let product = self.product;
        let world = product.world();
        let mut seen = vec![false; product.states()];
        let mut queue: Vec<ProductState> =
            world.starts().iter().flat_map(|&c| product.starts_from(c)).map(|(s, _)| s).collect();
        let before = self.model.states();
        while let Some(state) = queue.pop() {
            let index = product.index(state);
            if std::mem::replace(&mut seen[index], true) || product.status(state, self.semantics) != Status::Running {
                continue;
            }
            if !self.model.slot.contains_key(&state.world) {
                if self.model.calls + 4 * u64::from(self.config.initial_samples) > self.call_limit {
                    return Err(OutOfCalls);
                }
                for action in Action::ALL {
                    self.model.draw(world, state.world, action, self.config.initial_samples, &mut self.rng);
                }
            }
            for action in Action::ALL {
                for (next, _) in self.model.outcomes(state.world, action) {
                    let next = product.advance(state, next);
                    if !seen[product.index(next)] {
                        queue.push(next);
                    }
                }
            }
        }
        Ok(self.model.states() - before)
    }

    fn plan(&self) -> Solution {
        solver::solve_on(self.product, &self.model, self.horizon, self.semantics)
    }

    /// The pairs (world state, action) whose samples can change `plan` or its value by a
    /// share of the tolerance. The plan is followed forward over the estimate from
    /// uniformly drawn `starts`, which gives each (time, state) its probability μ of being
    /// reached. A chosen pair counts Σ μ · w(n) (w the Hoeffding width after its n
    /// samples: how far its error can move the value); another action Σ μ · (Q̂ + w − Q̂*)
    /// where its interval reaches above the chosen one's estimate (what picking it could
    /// gain). Pairs past a tenth of the tolerance are refined, the weightiest first.
    fn pairs_to_refine(&self, plan: &Solution, starts: &[ProductState]) -> Vec<(WorldState, Action)> {
        let (product, horizon) = (self.product, self.horizon);
        // Hoeffding: |estimated - true| of a mean of values in [0, 1] after n samples.
        let spread = (2.0 / (1.0 - self.config.confidence)).ln() / 2.0;
        let width = |n: u32| (spread / f64::from(n.max(1))).sqrt();
        let mut weight = vec![[0.0f64; 4]; self.model.states()];
        let start_mass = 1.0 / starts.len().max(1) as f64;
        let mut layer: Vec<(ProductState, f64)> = Vec::new();
        let mut slot_of = vec![usize::MAX; product.states()];
        let add = |layer: &mut Vec<(ProductState, f64)>, slot_of: &mut [usize], state: ProductState, mass: f64| {
            let i = product.index(state);
            match layer.get_mut(slot_of[i]).filter(|(s, _)| *s == state) {
                Some((_, m)) => *m += mass,
                None => {
                    slot_of[i] = layer.len();
                    layer.push((state, mass));
                }
            }
        };
        for &start in starts {
            add(&mut layer, &mut slot_of, start, start_mass);
        }
        for t in 0..horizon.saturating_sub(1) {
            let mut next_layer = Vec::new();
            for &(state, mass) in &layer {
                let Some(chosen) = plan.action(product, t, state) else { continue };
                let Some(&row) = self.model.slot.get(&state.world) else { continue };
                let worth = |a: Action| -> f64 {
                    let outcomes = self.model.outcomes(state.world, a);
                    outcomes.iter().map(|&(w, p)| p * plan.value(product, t + 1, product.advance(state, w))).sum()
                };
                let best = worth(chosen);
                for a in Action::ALL {
                    let w = width(self.model.samples(state.world, a));
                    let stake = if a == chosen { w } else { (worth(a) + w - best).max(0.0) };
                    weight[row][a as usize] += mass * stake;
                }
                for (w, p) in self.model.outcomes(state.world, chosen) {
                    add(&mut next_layer, &mut slot_of, product.advance(state, w), mass * p);
                }
            }
            layer = next_layer;
        }
        let threshold = self.config.tolerance / 10.0;
        let mut pairs: Vec<(f64, WorldState, Action)> = (self.model.slot.iter())
            .flat_map(|(&state, &row)| Action::ALL.into_iter().map(move |a| (row, state, a)))
            .map(|(row, state, a)| (weight[row][a as usize], state, a))
            .filter(|&(stake, _, _)| stake >= threshold)
            .collect();
        pairs.sort_by(|x, y| y.0.total_cmp(&x.0).then((x.1, x.2).cmp(&(y.1, y.2))));
        pairs.into_iter().map(|(_, state, a)| (state, a)).collect()
    }

    /// As many fresh samples of each of `pairs` as the estimate holds (doubling them once
    /// they join it), kept apart; `None` if the budget does not allow them all.
    fn fresh_samples(&mut self, pairs: &[(WorldState, Action)]) -> Option<SampledModel> {
        // A pair's count doubles each round; past 2^30 samples it stays (its counts are u32).
        let pairs: Vec<(WorldState, Action)> =
            pairs.iter().copied().filter(|&(w, a)| self.model.samples(w, a) < 1 << 30).collect();
        let pairs = &pairs[..];
        let wanted: u64 = pairs.iter().map(|&(w, a)| u64::from(self.model.samples(w, a))).sum();
        if self.model.calls + wanted > self.call_limit {
            return None;
        }
        let mut fresh = SampledModel::default();
        for &(state, action) in pairs {
            fresh.draw(self.product.world(), state, action, self.model.samples(state, action), &mut self.rng);
        }
        Some(fresh)
    }

    /// The plan's value, mean over `starts`, on `dynamics`.
    fn value_on(&self, dynamics: &dyn Dynamics, plan: &Solution, starts: &[usize]) -> f64 {
        let (product, horizon) = (self.product, self.horizon);
        solver::evaluate_on(product, dynamics, horizon, self.semantics, starts, &mut |t, state| {
            plan.action(product, t, state).unwrap_or(Action::Up)
        })
        .mean_over(starts)
    }
}

/// The plan as a time-indexed table, over the world states the planner met.
fn table_of(product: &Product, plan: &Solution, model: &SampledModel) -> PolicyTable {
    let horizon = plan.horizon();
    let entries = (0..product.states()).map(|i| product.state_at(i)).filter(|s| model.slot.contains_key(&s.world));
    let entries = entries.flat_map(|state| {
        (0..horizon).filter_map(move |t| Some((state, horizon - 1 - t, plan.action(product, t, state)?)))
    });
    PolicyTable::from_actions(product, horizon, entries)
}

/// Samples and plans on `product` until its estimate settles, the budget runs out, or
/// (with `settings.stop_at_target`) the referee finds the target met; calls `on_check`
/// after every round's check.
pub fn plan(
    product: &Product,
    horizon: usize,
    semantics: Semantics,
    settings: &RunSettings,
    config: &ModelConfig,
    on_check: &mut dyn FnMut(&Check),
) -> BaselineOutcome {
    assert!(horizon >= 1, "a trajectory has at least one state");
    let (optimum, valid) = judge(|| {
        let optimum = solver::solve(product, horizon, semantics).start_values(product);
        (optimum.mean_over_valid(), optimum.valid())
    });
    let met = |success: f64| settings.target_met(success, optimum);
    if valid.is_empty() {
        // Nothing can succeed: the referee ends the benchmark run before it starts.
        let table = PolicyTable::from_actions(product, horizon, std::iter::empty());
        let check = Check::default();
        on_check(&check);
        return BaselineOutcome {
            table,
            episodes: 0,
            steps: 0,
            seconds: 0.0,
            seconds_checking: 0.0,
            success_exact: 0.0,
            scoring: Scoring::Exact,
            optimum,
            valid_starts: valid,
            stop: BaselineStop::NoValidStart,
            solved_at: None,
            checks: vec![check],
            estimated_value: None,
            network: None,
        };
    }
    let call_limit = match settings.budget {
        Budget::Steps(n) => n,
        _ => u64::MAX,
    };
    let mut planner = Planner {
        product,
        horizon,
        semantics,
        config,
        model: SampledModel::default(),
        rng: ChaCha8Rng::seed_from_u64(settings.seed),
        call_limit,
    };
    let mut learning = Duration::ZERO;
    let (mut checks, mut seconds_checking) = (Vec::<Check>::new(), 0.0);
    let mut round = 0u64;
    let mut previous: Option<f64> = None;
    let (stop, plan, estimated) = loop {
        let started = Instant::now();
        let discovered = planner.discover();
        let plan = planner.plan();
        let values = plan.start_values(product);
        let believed = values.valid();
        let chosen_for = values.mean_over(&believed);
        let starts: Vec<ProductState> = believed.iter().flat_map(|&c| product.starts_from(c)).map(|(s, _)| s).collect();
        let pairs = planner.pairs_to_refine(&plan, &starts);
        let fresh = discovered.ok().and_then(|_| planner.fresh_samples(&pairs));
        let held_out =
            fresh.as_ref().map(|f| planner.value_on(&HeldOut { fresh: f, estimate: &planner.model }, &plan, &believed));
        if let Some(fresh) = fresh {
            planner.model.absorb(fresh);
        }
        learning += started.elapsed();
        round += 1;
        let clock = Instant::now();
        let table = table_of(product, &plan, &planner.model);
        let success_exact = exact(product, &table, horizon, semantics, &valid);
        let check = Check {
            episodes: round,
            steps: planner.model.calls(),
            seconds: learning.as_secs_f64(),
            success_exact,
            ..Check::default()
        };
        seconds_checking += clock.elapsed().as_secs_f64();
        checks.push(check);
        on_check(&check);
        let estimated = held_out.unwrap_or(chosen_for);
        if settings.stop_at_target && met(success_exact) {
            break (BaselineStop::Target, table, estimated);
        }
        match held_out {
            None => break (BaselineStop::Budget, table, estimated),
            // Within half the tolerance each: on every case measured, the held-out value it
            // reports was then within the tolerance of the truth (a bound it does not prove:
            // pairs weighing less than a tenth of the tolerance are not refined, and are
            // scored on the estimate).
            Some(h)
                if (h - chosen_for).abs() <= config.tolerance / 2.0
                    && previous.is_some_and(|p| (p - chosen_for).abs() <= config.tolerance / 2.0) =>
            {
                break (BaselineStop::Converged, table, estimated);
            }
            Some(_)
                if matches!(settings.budget, Budget::Seconds(s) if learning.as_secs_f64() >= s)
                    || matches!(settings.budget, Budget::Episodes(k) if round >= k) =>
            {
                break (BaselineStop::Budget, table, estimated);
            }
            Some(_) => previous = Some(chosen_for),
        }
    };
    let last = *checks.last().expect("checked every round");
    BaselineOutcome {
        table: plan,
        episodes: round,
        steps: planner.model.calls(),
        seconds: learning.as_secs_f64(),
        seconds_checking,
        success_exact: last.success_exact,
        scoring: Scoring::Exact,
        optimum,
        valid_starts: valid,
        stop,
        solved_at: checks.iter().find(|c| met(c.success_exact)).copied(),
        checks,
        estimated_value: Some(estimated),
        network: None,
    }
}

/// The referee's exact score of `table`, mean over the valid starts.
fn exact(product: &Product, table: &PolicyTable, horizon: usize, semantics: Semantics, valid: &[usize]) -> f64 {
    judge(|| {
        let mut policy = TablePolicy::new(product, table);
        evaluate_exact(&mut policy, horizon, semantics, valid).expect("a table policy cannot fail").mean_over(valid)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::baseline::tests::corridor;

    fn settings(budget: Budget, slip: f64) -> RunSettings {
        RunSettings { stop_at_target: false, ..RunSettings::new(7, budget, slip) }
    }

    #[test]
    fn the_estimate_is_exact_where_the_world_is_deterministic() {
        let product = corridor(6, 1.0);
        let outcome = plan(
            &product,
            8,
            Semantics::FirstAcceptance,
            &settings(Budget::Steps(1_000_000), 1.0),
            &ModelConfig::default(),
            &mut |_| {},
        );
        assert_eq!(outcome.success_exact, 1.0);
        assert_eq!(outcome.estimated_value, Some(1.0));
        assert_eq!(outcome.stop, BaselineStop::Converged);
        // Five cells to meet, four actions each, 16 samples at first (320 calls); each round
        // doubles at most every pair, and the second round finds nothing moved.
        assert_eq!(outcome.episodes, 2, "rounds");
        assert!(outcome.steps > 320 && outcome.steps <= 320 * 4, "{}", outcome.steps);
    }

    #[test]
    fn a_slippery_world_is_learnt_near_the_optimum_and_the_estimate_agrees() {
        let product = corridor(8, 0.8);
        let outcome = plan(
            &product,
            12,
            Semantics::FirstAcceptance,
            &settings(Budget::Steps(1_000_000), 0.8),
            &ModelConfig::default(),
            &mut |_| {},
        );
        assert!(outcome.success_exact >= 0.98 * outcome.optimum, "{} of {}", outcome.success_exact, outcome.optimum);
        let estimated = outcome.estimated_value.unwrap();
        assert!(
            (estimated - outcome.success_exact).abs() < 0.05,
            "estimated {estimated}, exact {}",
            outcome.success_exact
        );
        assert!(outcome.checks.windows(2).all(|w| w[0].steps < w[1].steps), "every round samples more");
    }

    /// With no start that can succeed there is no target: the run ends by name, and never
    /// reports the target met (it used to, as 0 ≥ 98% of an optimum of 0).
    #[test]
    fn a_task_no_start_can_succeed_at_ends_without_a_target() {
        let product = corridor(4, 0.8);
        let mut settings = settings(Budget::Steps(10_000), 0.8);
        settings.stop_at_target = true;
        let outcome = plan(&product, 1, Semantics::FirstAcceptance, &settings, &ModelConfig::default(), &mut |_| {});
        assert_eq!((outcome.stop, outcome.solved_at, outcome.steps), (BaselineStop::NoValidStart, None, 0));
        let mut csrl = crate::baseline::csrl::Csrl::new(&product, Semantics::FirstAcceptance, Default::default());
        let outcome =
            crate::baseline::learn(&product, 1, Semantics::FirstAcceptance, &settings, &mut csrl, &mut |_| {}).unwrap();
        assert_eq!((outcome.stop, outcome.solved_at), (BaselineStop::NoValidStart, None));
    }

    #[test]
    fn the_budget_of_calls_is_never_exceeded() {
        let product = corridor(8, 0.8);
        for budget in [10, 100, 700, 3000] {
            let outcome = plan(
                &product,
                12,
                Semantics::FirstAcceptance,
                &settings(Budget::Steps(budget), 0.8),
                &ModelConfig::default(),
                &mut |_| {},
            );
            assert!(outcome.steps <= budget, "{} calls for a budget of {budget}", outcome.steps);
        }
    }
}
