//! Other actors' search statistics on their way to one actor.
//!
//! The learner loop posts every report it merges into the mailbox of each other actor;
//! the actor's transport delivers it as soon as it can (a [`ToActor::Shared`] message,
//! mid-episode), and the actor's next acknowledgement takes whatever is left. Each report
//! leaves a mailbox once, by whichever path takes it first.
//!
//! [`ToActor::Shared`]: super::protocol::ToActor::Shared

use crate::method::search::NodeDelta;
use std::collections::{HashMap, VecDeque};
use std::sync::{Arc, Mutex};

/// Most node deltas waiting in one mailbox, or in a welcome's snapshot (about 16 MB on
/// the wire). Beyond it the oldest reports are dropped: they only speed that actor's
/// search up, and the learner's merged tree has them.
pub const SHARED_NODES: usize = 1 << 18;

/// One actor's statistics from the others, bounded by [`SHARED_NODES`].
#[derive(Debug, Default)]
pub struct Mailbox {
    waiting: Mutex<Waiting>,
    /// Wakes an async transport when a report is posted.
    posted: tokio::sync::Notify,
}

#[derive(Debug, Default)]
struct Waiting {
    reports: VecDeque<Arc<Vec<NodeDelta>>>,
    nodes: usize,
}

impl Mailbox {
    /// Posts a report; how many old ones were dropped to make room.
    pub fn post(&self, report: Arc<Vec<NodeDelta>>) -> usize {
        let mut dropped = 0;
        {
            let mut waiting = self.waiting.lock().expect("mailbox lock");
            waiting.nodes += report.len();
            waiting.reports.push_back(report);
            while waiting.nodes > SHARED_NODES && waiting.reports.len() > 1 {
                let oldest = waiting.reports.pop_front().expect("more than one");
                waiting.nodes -= oldest.len();
                dropped += 1;
            }
        }
        self.posted.notify_one();
        dropped
    }

    /// Everything waiting, oldest first; the mailbox is empty after.
    pub fn take(&self) -> Vec<Arc<Vec<NodeDelta>>> {
        let mut waiting = self.waiting.lock().expect("mailbox lock");
        waiting.nodes = 0;
        waiting.reports.drain(..).collect()
    }

    /// Whether anything waits.
    pub fn is_empty(&self) -> bool {
        self.waiting.lock().expect("mailbox lock").reports.is_empty()
    }

    /// Resolves once a report has been posted since the previous call returned (or at
    /// once, if one was posted while nobody waited).
    pub async fn posted(&self) {
        self.posted.notified().await
    }
}

/// Every actor's mailbox in one experiment, by actor run id: the loop opens and fills
/// them, the transports look up the ones of the actors they carry.
#[derive(Clone, Debug, Default)]
pub struct Mailboxes(Arc<Mutex<HashMap<String, Arc<Mailbox>>>>);

impl Mailboxes {
    /// The actor's mailbox, emptied (a joining actor starts from a fresh snapshot).
    pub fn open(&self, actor_run_id: &str) -> Arc<Mailbox> {
        let mailbox = self.0.lock().expect("mailboxes lock").entry(actor_run_id.to_string()).or_default().clone();
        mailbox.take();
        mailbox
    }

    pub fn get(&self, actor_run_id: &str) -> Option<Arc<Mailbox>> {
        self.0.lock().expect("mailboxes lock").get(actor_run_id).cloned()
    }

    /// The actor has left: its mailbox is emptied and forgotten.
    pub fn close(&self, actor_run_id: &str) {
        if let Some(mailbox) = self.0.lock().expect("mailboxes lock").remove(actor_run_id) {
            mailbox.take();
        }
    }
}

/// A report of one visited node per key, for tests.
#[cfg(test)]
pub(crate) fn report_of(keys: impl IntoIterator<Item = u64>) -> Arc<Vec<NodeDelta>> {
    use crate::network::ACTIONS;
    let delta = |key| NodeDelta {
        key,
        expansion: None,
        visits: [1; ACTIONS],
        value_sum: [0.0; ACTIONS],
        successors: Vec::new(),
    };
    Arc::new(keys.into_iter().map(delta).collect())
}

/// The node keys of `reports`, in order, for tests.
#[cfg(test)]
pub(crate) fn keys_of(reports: &[Arc<Vec<NodeDelta>>]) -> Vec<u64> {
    reports.iter().flat_map(|report| report.iter()).map(|d| d.key).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(nodes: usize) -> Arc<Vec<NodeDelta>> {
        report_of(std::iter::repeat_n(0, nodes))
    }

    /// A mailbox holds at most [`SHARED_NODES`] deltas, dropping the oldest reports (never
    /// the newest, however large); taking empties it; reopening empties it too.
    #[test]
    fn a_mailbox_stays_bounded_and_hands_each_report_out_once() {
        let boxes = Mailboxes::default();
        let mailbox = boxes.open("a");
        assert_eq!(mailbox.post(report(SHARED_NODES / 2)), 0);
        assert_eq!(mailbox.post(report(SHARED_NODES / 2)), 0);
        assert_eq!(mailbox.post(report(1)), 1, "the oldest makes room");
        assert_eq!(mailbox.take().iter().map(|r| r.len()).collect::<Vec<_>>(), vec![SHARED_NODES / 2, 1]);
        assert!(mailbox.take().is_empty() && mailbox.is_empty(), "each report once");
        assert_eq!(mailbox.post(report(2 * SHARED_NODES)), 0, "a lone large report stays");
        assert!(Arc::ptr_eq(&boxes.get("a").unwrap(), &mailbox));
        assert!(boxes.open("a").is_empty(), "a repeated join starts over");
        mailbox.post(report(1));
        boxes.close("a");
        assert!(mailbox.is_empty() && boxes.get("a").is_none(), "a departed actor's mailbox is gone");
    }

    /// A post wakes a transport waiting for one, also when it came before the wait.
    #[test]
    fn a_post_wakes_the_waiting_transport() {
        let runtime = tokio::runtime::Builder::new_current_thread().enable_time().build().unwrap();
        let mailbox = Arc::new(Mailbox::default());
        mailbox.post(report(1));
        runtime.block_on(async {
            tokio::time::timeout(std::time::Duration::from_secs(5), mailbox.posted()).await.expect("posted before");
            let waiter = tokio::spawn({
                let mailbox = mailbox.clone();
                async move { mailbox.posted().await }
            });
            tokio::task::yield_now().await;
            mailbox.post(report(1));
            tokio::time::timeout(std::time::Duration::from_secs(5), waiter).await.expect("woken").unwrap();
        });
        assert_eq!(mailbox.take().len(), 2);
    }
}
