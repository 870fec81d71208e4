//! The messages between actors, learners and people, as the rest of the code sees them:
//! plain Rust types. [`super::wire`] maps them to and from the protobuf of
//! proto/ltlzero.proto; the two transports carry them.

use crate::method::config::RunConfig;
use crate::method::episode::{Episode, EpisodeStep};
use crate::method::search::{NodeDelta, Successor};
use crate::world::CellIndex;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// What an actor needs to play an experiment: the case file's text and the configuration.
#[derive(Clone, Debug, PartialEq)]
pub struct ExperimentSpec {
    pub experiment_id: String,
    pub case_toml: String,
    pub case_name: String,
    pub config: RunConfig,
}

/// Versioned network weights (safetensors bytes); the checksum is checked by the wire.
#[derive(Clone, PartialEq)]
pub struct WeightsUpdate {
    pub version: u64,
    pub safetensors: Arc<Vec<u8>>,
    /// The experiment has ended: these are its final weights, and actors play no more.
    /// The end travels with the weights broadcast, so that an actor hears it at once
    /// instead of with the acknowledgement of its next episode.
    pub last: bool,
}

impl std::fmt::Debug for WeightsUpdate {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let last = if self.last { ", the last" } else { "" };
        write!(f, "WeightsUpdate {{ version: {}, {} bytes{last} }}", self.version, self.safetensors.len())
    }
}

/// Who sent an episode, and with which weights.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct EpisodeOrigin {
    pub experiment_id: String,
    pub actor_run_id: String,
    pub sequence: u64,
    pub weights_version: u64,
}

/// An episode as an actor reports it: with the search statistics it gained.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeReport {
    pub origin: EpisodeOrigin,
    pub episode: Episode,
    pub statistics: Vec<NodeDelta>,
}

/// The longest actor run id a learner takes.
pub const MAX_RUN_ID_BYTES: usize = 64;

/// Whether `id` may name an actor run: 1 to [`MAX_RUN_ID_BYTES`] ASCII letters, digits, `-`
/// or `_`. It becomes part of a shared-memory channel's name, and appears in logs and status.
pub fn check_run_id(id: &str) -> Result<(), String> {
    let allowed = |c: char| c.is_ascii_alphanumeric() || c == '-' || c == '_';
    if id.is_empty() || id.len() > MAX_RUN_ID_BYTES || !id.chars().all(allowed) {
        return Err(format!(
            "an actor run id is 1 to {MAX_RUN_ID_BYTES} ASCII letters, digits, `-` or `_` (got {} bytes)",
            id.len()
        ));
    }
    Ok(())
}

#[derive(Clone, Debug, PartialEq, Eq)]
pub struct JoinRequest {
    /// `None`: any running experiment.
    pub experiment_id: Option<String>,
    pub actor_run_id: String,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Welcome {
    pub spec: ExperimentSpec,
    pub weights: WeightsUpdate,
    /// The starts of the first episodes: one credit each.
    pub starts: Vec<CellIndex>,
    /// The learner's merged search statistics at the join (`training.share_statistics`;
    /// bounded, the oldest nodes first), so that a late or restarted actor searches with
    /// what the others found, not from nothing. The acknowledgements then forward only
    /// what is merged after it.
    pub snapshot: Vec<NodeDelta>,
}

/// The learner has the episode durably.
#[derive(Clone, Debug, PartialEq)]
pub struct Ack {
    pub sequence: u64,
    /// One more episode's start (the credit back), `None` when the experiment is over.
    pub next_start: Option<CellIndex>,
    pub stop: bool,
    pub weights_version: u64,
    /// False when the episode's weights were too old to train on.
    pub accepted: bool,
    /// What other actors reported (`training.share_statistics`) and the transport has not
    /// yet delivered in a [`ToActor::Shared`]: merged into the actor's tree, so that every
    /// actor searches with what all of them found. Shared, not copied, between actors.
    pub shared: Vec<Arc<Vec<NodeDelta>>>,
}

/// Shared memory: what an actor publishes.
#[derive(Clone, Debug, PartialEq)]
pub enum ToLearner {
    Join(JoinRequest),
    Episode(Box<EpisodeReport>),
}

/// What a learner sends an actor.
#[derive(Clone, Debug, PartialEq)]
pub enum ToActor {
    Welcome(Box<Welcome>),
    Ack(Ack),
    Weights(WeightsUpdate),
    /// Other actors' statistics, delivered as soon as they are merged rather than with
    /// this actor's next acknowledgement: an actor absorbs them between two moves.
    Shared(Vec<Arc<Vec<NodeDelta>>>),
    /// The learner refused a request; the reason.
    Refused(String),
    /// The experiment had ended when the actor asked to join: nothing to play.
    Ended(String),
}

/// Why a learner did not let an actor join.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum JoinRefusal {
    /// The experiment has ended: not an error for an actor that was to stop with it.
    #[error("{0}")]
    Ended(String),
    /// Anything else (a malformed run id, as many actors as it takes, a failure).
    #[error("{0}")]
    Refused(String),
}

/// `learner ctl start`: a case file's text, a name, and `--set` overrides.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct StartRequest {
    pub case_toml: String,
    pub case_name: String,
    pub settings: Vec<(String, String)>,
}

/// An experiment's lifecycle.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ExperimentState {
    Running,
    /// The stopping rule's goal was met.
    Solved,
    /// Stopped by a person or a budget.
    Stopped,
    Failed,
}

impl ExperimentState {
    pub fn name(self) -> &'static str {
        match self {
            ExperimentState::Running => "running",
            ExperimentState::Solved => "solved",
            ExperimentState::Stopped => "stopped",
            ExperimentState::Failed => "failed",
        }
    }

    pub fn parse(name: &str) -> Option<ExperimentState> {
        [ExperimentState::Running, ExperimentState::Solved, ExperimentState::Stopped, ExperimentState::Failed]
            .into_iter()
            .find(|s| s.name() == name)
    }
}

/// One actor run as the learner sees it.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ActorStatus {
    pub actor_run_id: String,
    pub episodes: u64,
    /// Policy lag of its episodes, in weights versions.
    pub lag_min: u64,
    pub lag_avg: f64,
    pub lag_max: u64,
    pub idle_seconds: f64,
}

/// `learner ctl status`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExperimentStatus {
    pub experiment_id: String,
    pub case_name: String,
    pub state: ExperimentState,
    /// Why it ended (a stop reason, `stopped`, or the failure); empty while running.
    pub reason: String,
    pub episodes: u64,
    pub successful_episodes: u64,
    pub success_exact: f64,
    pub optimum: f64,
    pub weights_version: u64,
    /// Actors heard from in the last 10 s.
    pub actors: u32,
    pub episodes_per_second: f64,
    pub search_steps_per_second: f64,
    pub dropped_episodes: u64,
    pub buffer_fill: u64,
    pub buffer_capacity: u64,
    pub training_steps: u64,
    /// Training seconds so far; once ended, until the end (the time to solve).
    pub seconds: f64,
    pub actor_details: Vec<ActorStatus>,
}

/// What a transport hands an experiment's learner loop, with where to answer. Both
/// transports produce these; the loop takes them in batches (one durable write, then
/// the acknowledgements).
#[derive(Debug)]
pub enum Inbound {
    Join {
        request: JoinRequest,
        reply: tokio::sync::oneshot::Sender<Result<Welcome, JoinRefusal>>,
    },
    Episode {
        report: Box<EpisodeReport>,
        reply: tokio::sync::oneshot::Sender<Result<Ack, String>>,
        /// The report's share of the inbound budget, given back when the loop drops it.
        reserved: Reserved,
    },
    /// The actor's connection ended: its outstanding starts return to the pool.
    Left {
        actor_run_id: String,
    },
}

/// The bytes of decoded episode reports that may wait inside one experiment's learner,
/// between their transport and the end of the loop's work on them. The inbound channel's
/// bound counts messages, and one message may be as large as the transport allows: this
/// bounds the memory they hold.
#[derive(Clone, Debug)]
pub struct InboundBudget {
    bytes: Arc<tokio::sync::Semaphore>,
    capacity: u32,
}

/// What one report holds of an [`InboundBudget`]; given back when dropped.
#[derive(Debug)]
pub struct Reserved {
    _permit: tokio::sync::OwnedSemaphorePermit,
}

impl InboundBudget {
    /// The default: a few thousand of the largest reports our runs send (135 KB on the
    /// stochastic office world), and room for one message of the gRPC limit.
    pub const DEFAULT_BYTES: usize = 256 << 20;

    /// A budget of `bytes` (at most 4 GiB; at least one byte).
    pub fn new(bytes: usize) -> InboundBudget {
        let capacity = bytes.clamp(1, u32::MAX as usize) as u32;
        InboundBudget { bytes: Arc::new(tokio::sync::Semaphore::new(capacity as usize)), capacity }
    }

    /// Waits until `report` fits beside what the loop has not yet taken in. A report larger
    /// than the whole budget waits for all of it, so that it still passes, alone.
    pub async fn reserve(&self, report: &EpisodeReport) -> Reserved {
        let bytes = report.memory_bytes().min(self.capacity as usize) as u32;
        let permit = self.bytes.clone().acquire_many_owned(bytes).await;
        Reserved { _permit: permit.expect("an inbound budget is never closed") }
    }

    /// Bytes free now.
    pub fn available(&self) -> usize {
        self.bytes.available_permits()
    }

    /// Bytes held now by episodes the loop has not yet let go of.
    pub fn held(&self) -> usize {
        (self.capacity as usize).saturating_sub(self.available())
    }
}

impl EpisodeReport {
    /// About the bytes this report occupies in memory, decoded.
    pub fn memory_bytes(&self) -> usize {
        use std::mem::size_of;
        let successors: usize = self.statistics.iter().map(|d| d.successors.capacity()).sum();
        size_of::<EpisodeReport>()
            + self.origin.experiment_id.capacity()
            + self.origin.actor_run_id.capacity()
            + self.episode.steps.capacity() * size_of::<EpisodeStep>()
            + self.statistics.capacity() * size_of::<NodeDelta>()
            + successors * size_of::<(usize, Successor, u32)>()
    }
}

/// A running experiment's loop has ended: it takes no more messages.
#[derive(Debug, thiserror::Error)]
#[error("the experiment's loop has ended")]
pub struct LoopEnded;

/// A running experiment as a transport reaches it.
#[derive(Clone, Debug)]
pub struct ExperimentLink {
    pub experiment_id: String,
    /// Bounded: a busy learner slows its actors down.
    pub inbound: tokio::sync::mpsc::Sender<Inbound>,
    /// Bounds the bytes of the episodes in `inbound` (and in the loop's hands).
    pub budget: InboundBudget,
    /// The newest weights: every actor gets the newest version it has not seen (over
    /// shared memory once it has loaded the one sent before).
    pub weights: tokio::sync::watch::Receiver<WeightsUpdate>,
    /// Each joined actor's statistics from the others.
    pub mailboxes: super::mailbox::Mailboxes,
}

impl ExperimentLink {
    /// Hands `report` to the loop once the inbound budget has room for it; the answer
    /// comes on the returned receiver.
    pub async fn send_episode(
        &self,
        report: Box<EpisodeReport>,
    ) -> Result<tokio::sync::oneshot::Receiver<Result<Ack, String>>, LoopEnded> {
        let reserved = self.budget.reserve(&report).await;
        let (reply, answer) = tokio::sync::oneshot::channel();
        self.inbound.send(Inbound::Episode { report, reply, reserved }).await.map_err(|_| LoopEnded)?;
        Ok(answer)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    /// A run id names a shared-memory channel: what an actor makes passes, the rest is refused.
    #[test]
    fn run_ids_are_short_plain_names() {
        assert!(check_run_id("a0123456789abcdef").is_ok() && check_run_id("worker_7-b").is_ok());
        for bad in ["", "a/b", "a b", "é", &"x".repeat(65)] {
            assert!(check_run_id(bad).is_err(), "{bad:?}");
        }
    }

    fn report(nodes: usize) -> EpisodeReport {
        let delta = NodeDelta { key: 0, expansion: None, visits: [1; 4], value_sum: [0.5; 4], successors: Vec::new() };
        EpisodeReport {
            origin: EpisodeOrigin {
                experiment_id: "e".into(),
                actor_run_id: "a".into(),
                sequence: 0,
                weights_version: 0,
            },
            episode: Episode {
                start: 0,
                steps: Vec::new(),
                success: false,
                search_steps: 0,
                simulator_calls: 0,
                expansions: 0,
            },
            statistics: vec![delta; nodes],
        }
    }

    #[test]
    fn a_full_inbound_budget_holds_a_report_back_until_one_before_it_is_dropped() {
        let runtime = tokio::runtime::Builder::new_current_thread().enable_time().build().unwrap();
        let small = report(100);
        let budget = InboundBudget::new(small.memory_bytes() * 3 / 2);
        runtime.block_on(async {
            let first = budget.reserve(&small).await;
            let waiting = tokio::time::timeout(Duration::from_millis(50), budget.reserve(&small)).await;
            assert!(waiting.is_err(), "no room for a second report");
            drop(first);
            let second = tokio::time::timeout(Duration::from_secs(1), budget.reserve(&small)).await;
            drop(second.expect("room once the first is dropped"));
            // One larger than the whole budget still passes, alone.
            let large = report(1000);
            assert!(large.memory_bytes() > small.memory_bytes() * 3 / 2);
            let alone = tokio::time::timeout(Duration::from_secs(1), budget.reserve(&large)).await;
            let alone = alone.expect("a report above the budget passes when nothing else waits");
            assert_eq!(budget.available(), 0);
            drop(alone);
            assert_eq!(budget.available(), small.memory_bytes() * 3 / 2);
        });
    }
}
