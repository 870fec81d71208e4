//! The referee: the only code that may read the world's true model.
//!
//! [`World::transition`](crate::world::World::transition) is the ground truth. The exact
//! solver reads it to find the optimum, the valid starts and the exact value of a policy:
//! what a benchmark reports. A learner — ours or a peer — that read it would be planning
//! with knowledge no user of an unknown world has. So every reading of the true model is
//! counted, per thread, unless it happens inside [`judge`], and a test asserts that a
//! learner's run counts none.
//!
//! The count is per thread because learners run on their own threads and tests in
//! parallel; a learner that spawns threads must keep them clean the same way.

use std::cell::Cell;

thread_local! {
    /// How many [`judge`] calls this thread is inside.
    static JUDGING: Cell<u32> = const { Cell::new(0) };
    /// Readings of the true model on this thread outside [`judge`].
    static UNJUDGED_READS: Cell<u64> = const { Cell::new(0) };
}

/// Runs `score` as the referee: what it reads of the true model is not a learner's.
pub fn judge<T>(score: impl FnOnce() -> T) -> T {
    struct Leave;
    impl Drop for Leave {
        fn drop(&mut self) {
            JUDGING.with(|j| j.set(j.get() - 1));
        }
    }
    JUDGING.with(|j| j.set(j.get() + 1));
    let _leave = Leave;
    score()
}

/// Counts one reading of the true model (by [`World::transition`](crate::world::World::transition)).
#[inline]
pub(crate) fn note_true_model_read() {
    if JUDGING.with(Cell::get) == 0 {
        UNJUDGED_READS.with(|r| r.set(r.get() + 1));
    }
}

/// Readings of the true model on this thread so far outside [`judge`].
pub fn unjudged_reads() -> u64 {
    UNJUDGED_READS.with(Cell::get)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::baseline::{BaselineConfig, Budget, Method, RunSettings};
    use crate::ltlf::parse;
    use crate::method::config::Preset;
    use crate::method::training::train;
    use crate::product::{Product, Semantics};
    use crate::world::{CellSpec, World};

    /// A 3×4 slippery room with `g` in a corner, starts everywhere else.
    fn room() -> Product {
        let mut cells = vec![CellSpec::default(); 12];
        cells[11].labels = vec![0];
        let world = World::new(3, 4, cells, vec!["g".into()], vec![], 0.8, (0..11).collect());
        Product::new(world, &parse("F g").unwrap()).unwrap()
    }

    /// Ours and every peer learn only through the simulator: each run reads the true model
    /// as often as its referee's scoring does, and never outside [`judge`]. (Before the
    /// referee was kept apart, ours and the Q-learners asked the solver for their starts.)
    #[test]
    fn no_learner_reads_the_true_model_while_it_learns() {
        let product = room();
        let before = unjudged_reads();
        for method in [Method::Csrl, Method::Crm, Method::Model, Method::Dqn] {
            let calls = if method == Method::Dqn { 3_000 } else { 20_000 };
            let settings = RunSettings::new(1, Budget::Steps(calls), 0.8);
            let config = BaselineConfig {
                case: "room".into(),
                method,
                slip: 0.8,
                horizon: 12,
                semantics: Semantics::FirstAcceptance,
                settings,
                csrl: Default::default(),
                crm: Default::default(),
                model: Default::default(),
                dqn: Default::default(),
            };
            let outcome = config.run(&product, &mut |_| {}).unwrap();
            assert!(outcome.steps > 0, "{method:?} learned");
            assert_eq!(unjudged_reads(), before, "{method:?} read the true model");
        }
        let mut training = Preset::Best.config(0.8);
        training.max_episodes = 40;
        let (_, outcome) = train(&product, 12, Semantics::FirstAcceptance, &training, &mut |_| {}).unwrap();
        assert!(outcome.episodes > 0 && outcome.search_steps > 0, "ours learned");
        assert_eq!(unjudged_reads(), before, "ours read the true model");
        // The count works: the world's model, read outside a judge, is counted.
        product.world().transition(0, crate::world::Action::Up);
        assert_eq!(unjudged_reads(), before + 1);
    }

    #[test]
    fn reads_count_only_outside_judging() {
        let before = unjudged_reads();
        note_true_model_read();
        judge(|| judge(note_true_model_read));
        note_true_model_read();
        assert_eq!(unjudged_reads() - before, 2);
    }
}
