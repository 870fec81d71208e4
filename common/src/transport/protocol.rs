//! The messages between actors, learners and people, as the rest of the code sees them:
//! plain Rust types. [`super::wire`] maps them to and from the protobuf of
//! proto/ltlzero.proto; the two transports carry them.

use crate::method::config::RunConfig;
use crate::method::episode::Episode;
use crate::method::search::NodeDelta;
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
        reply: tokio::sync::oneshot::Sender<Result<Welcome, String>>,
    },
    Episode {
        report: Box<EpisodeReport>,
        reply: tokio::sync::oneshot::Sender<Result<Ack, String>>,
    },
    /// The actor's connection ended: its outstanding starts return to the pool.
    Left {
        actor_run_id: String,
    },
}

/// A running experiment as a transport reaches it.
#[derive(Clone, Debug)]
pub struct ExperimentLink {
    pub experiment_id: String,
    /// Bounded: a busy learner slows its actors down.
    pub inbound: tokio::sync::mpsc::Sender<Inbound>,
    /// The newest weights: every actor gets the newest version it has not seen (over
    /// shared memory once it has loaded the one sent before).
    pub weights: tokio::sync::watch::Receiver<WeightsUpdate>,
    /// Each joined actor's statistics from the others.
    pub mailboxes: super::mailbox::Mailboxes,
}
