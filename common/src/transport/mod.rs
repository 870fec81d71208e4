//! Transports between actors and learners, and to the people and scrapers that watch them.
//! Only this module knows about the wire format (prost types), tonic, iceoryx2 and axum.
//!
//! - [`protocol`]: the messages, as plain Rust types.
//! - [`wire`]: the messages to and from protobuf, with every check a receiver must make.
//! - [`mailbox`]: other actors' statistics waiting for one actor, which its transport
//!   delivers mid-episode.
//! - [`grpc`]: the `Learner` gRPC service (data and control plane) across machines: a
//!   server over any [`grpc::Hub`], and clients for actors and `learner ctl`.
//! - [`shm`]: the same data plane over iceoryx2 shared memory on one machine.
//! - [`http`]: the HTTP listener of a learner or an actor: Prometheus metrics, health, and
//!   the routes a process adds (the learner's dashboard).
//! - [`bench`]: throughput and latency of both, for `learner bench transport`.

pub mod bench;
pub mod grpc;
pub mod http;
pub mod mailbox;
pub mod protocol;
pub mod shm;
pub mod wire;

use protocol::{EpisodeReport, JoinRequest, ToActor, Welcome};
use std::time::Duration;

/// Why an actor's link failed.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// Worth retrying after a pause (the learner is down or restarting).
    #[error("{0}")]
    Transient(String),
    /// No such experiment, or none running: worth waiting for one.
    #[error("{0}")]
    NoExperiment(String),
    /// The learner said no (bad token, malformed episode): retrying will not help.
    #[error("the learner refused: {0}")]
    Refused(String),
    /// The experiment ended before this actor joined it: nothing to play.
    #[error("{0}")]
    Ended(String),
}

/// An actor's end of either transport, as its (synchronous) episode loop uses it.
pub trait ActorLink {
    fn join(&mut self, request: &JoinRequest) -> Result<Welcome, LinkError>;
    fn send(&mut self, report: EpisodeReport) -> Result<(), LinkError>;
    /// The next message from the learner, waiting up to `timeout`.
    fn recv(&mut self, timeout: Duration) -> Result<Option<ToActor>, LinkError>;
}
