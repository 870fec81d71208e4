//! The evaluation beside the loop: a snapshot of the policy judged on a thread of its
//! own, so that the loop goes on taking episodes and acknowledging its actors meanwhile.
//! On a 100×100 map one exact evaluation took about 80 s; in the loop it held every
//! acknowledgement that long and the actors gave up on the learner.
//!
//! Its seconds run alongside the learner's and are counted as the learner's (the actors
//! play on meanwhile). The loop starts one at a time and paces them
//! (`super::DUE_EVALUATION_PACE`), so the referee takes a bounded share of the machine.

use anyhow::Context;
use ltlzero::method::judging::{Judged, PolicySnapshot};
use ltlzero::network::NetworkError;
use std::sync::Arc;
use std::sync::mpsc::{Receiver, TryRecvError};
use tokio::sync::Notify;

type Verdict = (PolicySnapshot, Result<Judged, NetworkError>);

/// A verdict taken in, with the snapshot it judged and when that was taken.
pub(super) struct Taken {
    pub seconds_at: f64,
    pub snapshot: PolicySnapshot,
    pub judged: Judged,
}

/// A snapshot under judgement.
pub(super) struct JudgingBeside {
    /// The learner's seconds when the snapshot was taken: the time to the target if its
    /// verdict meets it.
    seconds_at: f64,
    verdict: Receiver<Verdict>,
}

impl JudgingBeside {
    /// Starts judging `snapshot`; `ready` is told once the verdict can be taken.
    pub fn start(snapshot: PolicySnapshot, seconds_at: f64, ready: Arc<Notify>) -> anyhow::Result<JudgingBeside> {
        let (sender, verdict) = std::sync::mpsc::sync_channel(1);
        std::thread::Builder::new()
            .name("referee".into())
            .spawn(move || {
                let mut snapshot = snapshot;
                let judged = snapshot.judge();
                // The loop may have stopped waiting (it shut down): then nobody needs it.
                let _ = sender.send((snapshot, judged));
                ready.notify_one();
            })
            .context("cannot start the referee's thread")?;
        Ok(JudgingBeside { seconds_at, verdict })
    }

    /// The verdict, if it is in.
    pub fn try_take(&self) -> Option<anyhow::Result<Taken>> {
        match self.verdict.try_recv() {
            Ok(verdict) => Some(self.checked(verdict)),
            Err(TryRecvError::Empty) => None,
            Err(TryRecvError::Disconnected) => Some(Err(anyhow::anyhow!("the referee's thread panicked"))),
        }
    }

    /// Waits for the verdict.
    pub fn wait(self) -> anyhow::Result<Taken> {
        self.checked(self.verdict.recv().map_err(|_| anyhow::anyhow!("the referee's thread panicked"))?)
    }

    fn checked(&self, (snapshot, judged): Verdict) -> anyhow::Result<Taken> {
        Ok(Taken { seconds_at: self.seconds_at, snapshot, judged: judged.context("the referee's evaluation")? })
    }
}
