//! The evaluation beside the loop: a snapshot of the policy judged on a thread of its
//! own, so that the loop goes on taking episodes and acknowledging its actors meanwhile.
//! On a 100×100 map one exact evaluation takes about 80 s; in the loop it held every
//! acknowledgement that long and the actors gave up on the learner.
//!
//! Its seconds run alongside the learner's and are counted as the learner's (the actors
//! play on meanwhile). The loop starts one at a time and paces them
//! (`super::DUE_EVALUATION_PACE`), so the referee takes a bounded share of the machine.

use anyhow::Context;
use ltlzero::method::judging::{Judged, PolicySnapshot};
use ltlzero::network::NetworkError;
use std::sync::Arc;
use std::thread::JoinHandle;
use tokio::sync::Notify;

/// A snapshot under judgement.
pub(super) struct JudgingBeside {
    /// The learner's seconds when the snapshot was taken: the time to the target if its
    /// verdict meets it.
    pub seconds_at: f64,
    handle: JoinHandle<(PolicySnapshot, Result<Judged, NetworkError>)>,
}

impl JudgingBeside {
    /// Starts judging `snapshot`; `ready` is told when the verdict is in.
    pub fn start(snapshot: PolicySnapshot, seconds_at: f64, ready: Arc<Notify>) -> anyhow::Result<JudgingBeside> {
        let handle = std::thread::Builder::new()
            .name("referee".into())
            .spawn(move || {
                let mut snapshot = snapshot;
                let judged = snapshot.judge();
                ready.notify_one();
                (snapshot, judged)
            })
            .context("cannot start the referee's thread")?;
        Ok(JudgingBeside { seconds_at, handle })
    }

    pub fn is_finished(&self) -> bool {
        self.handle.is_finished()
    }

    /// Waits for the verdict.
    pub fn wait(self) -> anyhow::Result<(PolicySnapshot, Judged)> {
        let (snapshot, judged) = self.handle.join().map_err(|_| anyhow::anyhow!("the referee's thread panicked"))?;
        Ok((snapshot, judged.context("the referee's evaluation")?))
    }
}
