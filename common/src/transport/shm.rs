//! The data plane over iceoryx2 shared memory, for actors on the learner's machine.
//!
//! Services, all named under `ltlzero/<experiment>/` (so experiments never mix):
//! - `to-learner`: every actor publishes [`ToLearner`] envelopes; the learner subscribes.
//! - `to-learner/event`: actors notify after publishing; the learner's thread sleeps on it
//!   (and a [`ServeStop`] wakes it).
//! - `actor/<run id>` and `actor/<run id>/event`: the learner publishes one actor's
//!   welcome, acknowledgements, weights and the other actors' statistics, and wakes it.
//!
//! iceoryx2 drops samples silently until a subscriber has attached to a new publisher;
//! the join is a handshake (the actor repeats it until it is welcomed), and after it the
//! credit scheme keeps every buffer below its size, so nothing is lost. Waiting is on
//! events (a socket), never spinning. Ports are not `Send`: each side keeps them on one
//! thread. Nodes are created with signal handling off, so Ctrl-C stays the process's.

use super::mailbox::Mailbox;
use super::protocol::*;
use super::wire;
use super::{ActorLink, LinkError};
use iceoryx2::identifiers::UniqueNodeId;
use iceoryx2::node::NodeView;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use std::collections::HashMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use tokio::sync::oneshot;

type S = ipc::Service;
type BytesPublisher = iceoryx2::port::publisher::Publisher<S, [u8], ()>;
type BytesSubscriber = iceoryx2::port::subscriber::Subscriber<S, [u8], ()>;
type Notifier = iceoryx2::port::notifier::Notifier<S>;
type Listener = iceoryx2::port::listener::Listener<S>;

/// Most actors of one experiment on one machine.
pub const MAX_LOCAL_ACTORS: usize = 64;
const INITIAL_SLICE: usize = 64 * 1024;

// Buffers. A subscriber keeps one queue per publisher, and iceoryx2 gives every publisher
// a segment of (subscribers × (buffer + borrowed) + loaned) samples of its largest
// message so far, rounded up to a power of two. A buffer of 1024 made a 134 MB segment
// per actor at 64 KiB and 4.3 GB (sparse) once weights of over 1 MiB went through it, and
// creating the publisher that answers a join took 3–8 ms. So each channel's buffer is
// the most messages one publisher can have waiting, with room to spare.

/// How long a local actor repeats its join, and how often: after [`FIRST_JOIN_REPEAT`],
/// then twice as long each time up to [`JOIN_REPEAT`]. A join sent before the learner's
/// server has subscribed is lost, and an actor started with the learner can be that quick.
const JOIN_PATIENCE: Duration = Duration::from_secs(10);
const FIRST_JOIN_REPEAT: Duration = Duration::from_millis(5);
const JOIN_REPEAT: Duration = Duration::from_millis(100);
/// The most joins one actor session sends.
const MOST_JOINS: u128 = {
    let (mut joins, mut wait) =
        (1 + JOIN_PATIENCE.as_millis() / JOIN_REPEAT.as_millis(), FIRST_JOIN_REPEAT.as_millis());
    while wait < JOIN_REPEAT.as_millis() {
        joins += 1;
        wait *= 2;
    }
    joins
};
/// An actor's queue at the learner: its repeated joins and its episodes in flight (at
/// most its credits, which are below [`TO_ACTOR_BUFFER`]).
const TO_LEARNER_BUFFER: usize = 128;
const _: () = assert!(MOST_JOINS + TO_ACTOR_BUFFER as u128 <= TO_LEARNER_BUFFER as u128);
/// An actor's queue from the learner: its welcome (one per batch of joins), an
/// acknowledgement per episode in flight, one weights update (the next is sent once the
/// actor's episodes show it has loaded the last), the experiment's last weights, and
/// other actors' statistics: [`SHARED_PER_EPISODE`] messages between two of its episodes,
/// so at most twice that unread (it reads its queue before every move and every
/// episode). The learner's credits per actor must leave room for the rest.
pub const TO_ACTOR_BUFFER: usize = 16;
/// Messages of other actors' statistics sent to an actor between two of its episodes;
/// what is posted beyond them waits for its next acknowledgement or episode.
pub const SHARED_PER_EPISODE: usize = 2;
/// What an actor's queue holds besides its acknowledgements.
pub const TO_ACTOR_BESIDES_ACKS: usize = 3 + 2 * SHARED_PER_EPISODE;

/// Why shared memory failed.
#[derive(Debug, thiserror::Error)]
#[error("shared memory ({what}): {reason}")]
pub struct ShmError {
    what: String,
    reason: String,
}

fn fail<E: std::fmt::Debug>(what: impl Into<String>) -> impl FnOnce(E) -> ShmError {
    let what = what.into();
    move |e| ShmError { what, reason: format!("{e:?}") }
}

fn service_name(experiment_id: &str, tail: &str) -> Result<ServiceName, ShmError> {
    let name = format!("ltlzero/{experiment_id}/{tail}");
    ServiceName::new(&name).map_err(fail(name))
}

/// Where iceoryx2 keeps its node and service files when /dev/shm exists. Its default,
/// /tmp/iceoryx2, may be on disk, where it syncs every file it writes: creating a node
/// and its services then waits on the disk (here, 7 ms of a local actor's ~20 ms from
/// spawn to join).
const TMPFS_ROOT: &str = "/dev/shm/ltlzero-iceoryx2/";

/// iceoryx2's global configuration, with its root in [`TMPFS_ROOT`] where /dev/shm
/// exists. Every node of the learner and its actors must agree on it.
///
/// iceoryx2 by default scans and parses every node's files whenever a node is created or
/// dropped or a service opened, to clean up after dead ones: a learner hosting hundreds of
/// experiments (a node each) then took minutes to start and to stop, and each local actor
/// paid the same scan to join. Here that cleanup is off, and done where it is needed:
/// [`clean_up_dead_nodes`] when a learner opens and ends, and each server's liveness check
/// removes the dead actors it finds.
fn config() -> &'static iceoryx2::config::Config {
    static CONFIG: std::sync::OnceLock<iceoryx2::config::Config> = std::sync::OnceLock::new();
    CONFIG.get_or_init(|| {
        // iceoryx2 logs to stdout by itself (e.g. that no config file exists): errors only.
        set_log_level_from_env_or(LogLevel::Error);
        let mut config = iceoryx2::config::Config::global_config().clone();
        config.global.node.cleanup_dead_nodes_on_creation = false;
        config.global.node.cleanup_dead_nodes_on_destruction = false;
        config.global.service.cleanup_dead_nodes_on_open = false;
        if std::path::Path::new("/dev/shm").is_dir() {
            if let Ok(root) = Path::new(TMPFS_ROOT.as_bytes()) {
                config.global.set_root_path(&root);
            }
        }
        config
    })
}

/// The directory that holds every node's and service's files (for audits of what is left).
pub fn root() -> std::path::PathBuf {
    std::path::PathBuf::from(String::from_utf8_lossy(config().global.root_path().as_bytes()).into_owned())
}

fn node(name: &str) -> Result<Node<S>, ShmError> {
    let name = NodeName::new(name).map_err(fail(format!("node name {name}")))?;
    NodeBuilder::new()
        .name(&name)
        .config(config())
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<S>()
        .map_err(fail("creating a node (is /dev/shm writable?)"))
}

/// The two services of a byte channel: its data and its wake-up events.
type ChannelServices = (
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<S, [u8], ()>,
    iceoryx2::service::port_factory::event::PortFactory<S>,
);

/// A byte channel: publisher and notifier, or subscriber and listener.
fn channel_service(node: &Node<S>, experiment_id: &str, ends: Ends) -> Result<ChannelServices, ShmError> {
    let Ends { tail, publishers, buffer } = ends;
    let data = node
        .service_builder(&service_name(experiment_id, tail)?)
        .publish_subscribe::<[u8]>()
        .max_publishers(publishers)
        .max_subscribers(2)
        .subscriber_max_buffer_size(buffer)
        .enable_safe_overflow(false)
        .max_nodes(publishers + 2)
        .open_or_create()
        .map_err(fail(format!("service {tail}")))?;
    Ok((data, event_service(node, experiment_id, ends)?))
}

/// A channel's wake-up events. Beside its publishers' notifiers there is room for one more
/// (and its node): a [`ServeStop`]'s.
fn event_service(
    node: &Node<S>,
    experiment_id: &str,
    ends: Ends,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<S>, ShmError> {
    let Ends { tail, publishers, .. } = ends;
    node.service_builder(&service_name(experiment_id, &format!("{tail}/event"))?)
        .event()
        .max_notifiers(publishers + 1)
        .max_listeners(2)
        .max_nodes(publishers + 2)
        .open_or_create()
        .map_err(fail(format!("event {tail}")))
}

/// A channel's name under the experiment, its most publishers and its buffer.
#[derive(Clone, Copy)]
struct Ends<'a> {
    tail: &'a str,
    publishers: usize,
    buffer: usize,
}

/// Every actor publishes to the learner.
const TO_LEARNER: Ends<'static> = Ends { tail: "to-learner", publishers: MAX_LOCAL_ACTORS, buffer: TO_LEARNER_BUFFER };

/// The learner publishes to one actor: `tail` is [`actor_channel`]'s name for it.
fn to_actor(tail: &str) -> Ends<'_> {
    Ends { tail, publishers: 1, buffer: TO_ACTOR_BUFFER }
}

/// The name of the channel to one actor run.
fn actor_channel(actor_run_id: &str) -> String {
    format!("actor/{actor_run_id}")
}

struct Sender {
    publisher: BytesPublisher,
    notifier: Notifier,
}

impl Sender {
    fn new(node: &Node<S>, experiment_id: &str, ends: Ends) -> Result<Sender, ShmError> {
        let tail = ends.tail;
        let (data, event) = channel_service(node, experiment_id, ends)?;
        let publisher = data
            .publisher_builder()
            .initial_max_slice_len(INITIAL_SLICE)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
            .create()
            .map_err(fail(format!("publisher {tail}")))?;
        let notifier = event.notifier_builder().create().map_err(fail(format!("notifier {tail}")))?;
        Ok(Sender { publisher, notifier })
    }

    fn send(&self, bytes: &[u8]) -> Result<(), ShmError> {
        let sample = self.publisher.loan_slice_uninit(bytes.len()).map_err(fail("loan"))?;
        sample.write_from_slice(bytes).send().map_err(fail("send"))?;
        self.notifier.notify().map_err(fail("notify"))?;
        Ok(())
    }
}

struct Receiver {
    subscriber: BytesSubscriber,
    listener: Listener,
}

impl Receiver {
    fn new(node: &Node<S>, experiment_id: &str, ends: Ends) -> Result<Receiver, ShmError> {
        let tail = ends.tail;
        let (data, event) = channel_service(node, experiment_id, ends)?;
        let subscriber = data.subscriber_builder().create().map_err(fail(format!("subscriber {tail}")))?;
        let listener = event.listener_builder().create().map_err(fail(format!("listener {tail}")))?;
        Ok(Receiver { subscriber, listener })
    }

    /// The next message's bytes, waiting on the event up to `timeout`.
    fn receive(&self, timeout: Duration) -> Result<Option<Vec<u8>>, ShmError> {
        self.receive_with(timeout, <[u8]>::to_vec)
    }

    /// The next message, read by `read` straight from shared memory (reports run to
    /// hundreds of KB: decoding them in place saves the server a copy of each).
    fn receive_with<T>(&self, timeout: Duration, read: impl FnOnce(&[u8]) -> T) -> Result<Option<T>, ShmError> {
        if let Some(sample) = self.subscriber.receive().map_err(fail("receive"))? {
            return Ok(Some(read(sample.payload())));
        }
        // A zero timeout must not reach timed_wait: a socket timeout of 0 blocks forever.
        if !timeout.is_zero() {
            self.listener.timed_wait(|_| {}, timeout).map_err(fail("wait"))?;
        }
        let _ = self.listener.try_wait(|_| {});
        Ok(self.subscriber.receive().map_err(fail("receive"))?.map(|s| read(s.payload())))
    }
}

/// What the server knows of one local actor.
struct LocalActor {
    sender: Sender,
    /// The newest weights version sent to it (with its welcome or an update).
    sent: u64,
    /// The newest version its episodes were played with: it has loaded every update up
    /// to that one.
    loaded: u64,
    /// Other actors' statistics for it (once welcomed).
    mailbox: Option<Arc<Mailbox>>,
    /// [`ToActor::Shared`] messages sent since its last episode arrived.
    shared_sent: usize,
}

/// Ends a [`serve`] loop: sets its flag and wakes it, so that it ends at once rather than
/// at its next timed wake-up (up to [`IDLE_WAKE`] later).
#[derive(Clone)]
pub struct ServeStop {
    flag: Arc<AtomicBool>,
    experiment_id: String,
}

/// How long the server waits for an actor's message before it looks at its weights and flag.
const IDLE_WAKE: Duration = Duration::from_millis(50);
/// The same with no actor: nothing to forward, and a message or a stop request wakes it, so
/// hundreds of idle experiments' servers cost next to no CPU.
const IDLE_WAKE_WITHOUT_ACTORS: Duration = Duration::from_secs(1);

impl ServeStop {
    pub fn new(experiment_id: &str) -> ServeStop {
        ServeStop { flag: Arc::new(AtomicBool::new(false)), experiment_id: experiment_id.to_string() }
    }

    pub fn request(&self) {
        self.flag.store(true, Ordering::SeqCst);
        // Ports stay on the thread that made them: a node and a notifier of its own.
        let wake = || -> Result<(), ShmError> {
            let node = node(&format!("ltlzero-stop-{}", self.experiment_id))?;
            let event = event_service(&node, &self.experiment_id, TO_LEARNER)?;
            event.notifier_builder().create().map_err(fail("stop notifier"))?.notify().map_err(fail("notify"))?;
            Ok(())
        };
        if let Err(e) = wake() {
            tracing::debug!(error = %e, "the shared-memory server ends at its next wake-up instead");
        }
    }

    fn requested(&self) -> bool {
        self.flag.load(Ordering::SeqCst)
    }
}

/// Serves one experiment's local actors until `stop` is requested: forwards their joins and
/// episodes to the learner loop behind `link` and publishes its answers and weights.
/// An actor gets one welcome per batch of its repeated joins, and a weights update only
/// once it has loaded the last one sent: the newest version then, so that its queue stays
/// within [`TO_ACTOR_BUFFER`] however long its episodes, and it never loads stale weights.
/// The experiment's last weights go to every actor at once: they end its session. What
/// waits in an actor's mailbox goes to it after every round of answers, up to
/// [`SHARED_PER_EPISODE`] messages between two of its episodes: other actors' statistics
/// are posted while the loop handles the episode that brought them, so they leave with
/// its acknowledgement's round, mid-way through the receiver's episode.
///
/// It subscribes first and then waits for the loop's link (none: it ends), so that actors
/// started while the loop opens are heard: their joins wait in its inbox, not lost.
pub fn serve(
    experiment_id: &str,
    link: std::sync::mpsc::Receiver<ExperimentLink>,
    stop: ServeStop,
) -> Result<(), ShmError> {
    let id = experiment_id.to_string();
    let node = node(&format!("{LEARNER_NODE}{id}"))?;
    let inbox = Receiver::new(&node, &id, TO_LEARNER)?;
    let Ok(link) = link.recv() else { return Ok(()) };
    // Waits for room in the loop's inbound budget (an async semaphore) on this thread.
    let waiter = tokio::runtime::Builder::new_current_thread().build().map_err(fail("a runtime to wait on"))?;
    let mut actors: HashMap<String, LocalActor> = HashMap::new();
    let mut weights = link.weights.clone();
    // The newest weights (version, whether the last), encoded once for every actor.
    let mut newest: Option<(u64, bool, Vec<u8>)> = None;
    let mut last_liveness = Instant::now();
    let mut malformed = 0u64;
    let mut broken: Vec<(String, ShmError)> = Vec::new();
    while !stop.requested() {
        let mut answers: Vec<(String, oneshot::Receiver<Result<Ack, String>>)> = Vec::new();
        let mut welcomed = std::collections::HashSet::new();
        let mut timeout = if actors.is_empty() { IDLE_WAKE_WITHOUT_ACTORS } else { IDLE_WAKE };
        while let Some(message) = inbox.receive_with(timeout, wire::decode_to_learner)? {
            timeout = Duration::ZERO;
            match message {
                Ok(ToLearner::Join(request)) => {
                    let run = request.actor_run_id.clone();
                    // No channel can be named after it, so it cannot even be told why.
                    if let Err(reason) = check_run_id(&run) {
                        malformed += 1;
                        tracing::warn!(%reason, malformed, "ignored a local join");
                        continue;
                    }
                    if !welcomed.insert(run.clone()) {
                        continue;
                    }
                    if !actors.contains_key(&run) && actors.len() >= MAX_LOCAL_ACTORS {
                        tracing::warn!(actor = %run, "refused: {MAX_LOCAL_ACTORS} local actors already");
                        continue;
                    }
                    let (reply, answer) = oneshot::channel();
                    if link.inbound.blocking_send(Inbound::Join { request, reply }).is_err() {
                        return Ok(());
                    }
                    // The actor's channel opens while the loop prepares the welcome.
                    if !actors.contains_key(&run) {
                        let sender = match Sender::new(&node, &id, to_actor(&actor_channel(&run))) {
                            Ok(sender) => sender,
                            Err(e) => {
                                tracing::warn!(actor = %run, error = %e, "cannot open a channel to a local actor");
                                let _ = answer.blocking_recv();
                                let _ = link.inbound.blocking_send(Inbound::Left { actor_run_id: run });
                                continue;
                            }
                        };
                        actors.insert(
                            run.clone(),
                            LocalActor { sender, sent: 0, loaded: 0, mailbox: None, shared_sent: 0 },
                        );
                    }
                    let message = match answer.blocking_recv() {
                        Ok(Ok(welcome)) => {
                            let actor = actors.get_mut(&run).expect("inserted");
                            (actor.sent, actor.loaded) = (welcome.weights.version, welcome.weights.version);
                            actor.mailbox = link.mailboxes.get(&run);
                            ToActor::Welcome(Box::new(welcome))
                        }
                        Ok(Err(JoinRefusal::Ended(reason))) => ToActor::Ended(reason),
                        Ok(Err(JoinRefusal::Refused(reason))) => ToActor::Refused(reason),
                        Err(_) => return Ok(()),
                    };
                    if let Err(e) = actors[&run].sender.send(&wire::encode_to_actor(&run, &message)) {
                        broken.push((run, e));
                    }
                }
                Ok(ToLearner::Episode(report)) => {
                    let run = report.origin.actor_run_id.clone();
                    if let Some(actor) = actors.get_mut(&run) {
                        actor.loaded = actor.loaded.max(report.origin.weights_version);
                        actor.shared_sent = 0;
                    }
                    let Ok(answer) = waiter.block_on(link.send_episode(report)) else { return Ok(()) };
                    answers.push((run, answer));
                }
                Err(e) => {
                    malformed += 1;
                    tracing::warn!(error = %e, malformed, "refused a malformed shared-memory message");
                }
            }
        }
        for (run, answer) in answers {
            let message = match answer.blocking_recv() {
                Ok(Ok(ack)) => ToActor::Ack(ack),
                Ok(Err(reason)) => ToActor::Refused(reason),
                Err(_) => return Ok(()),
            };
            if let Some(actor) = actors.get(&run) {
                if let Err(e) = actor.sender.send(&wire::encode_to_actor(&run, &message)) {
                    broken.push((run, e));
                }
            }
        }
        if weights.has_changed().unwrap_or(false) {
            let update = weights.borrow_and_update().clone();
            newest = Some((update.version, update.last, wire::encode_to_actor("", &ToActor::Weights(update))));
        }
        if let Some((version, last, bytes)) = &newest {
            for (run, actor) in actors.iter_mut().filter(|(_, a)| a.sent < *version && (*last || a.loaded >= a.sent)) {
                match actor.sender.send(bytes) {
                    Ok(()) => actor.sent = *version,
                    Err(e) => broken.push((run.clone(), e)),
                }
            }
        }
        for (run, actor) in &mut actors {
            let Some(mailbox) = actor.mailbox.as_ref().filter(|m| !m.is_empty()) else { continue };
            if actor.shared_sent < SHARED_PER_EPISODE {
                match actor.sender.send(&wire::encode_to_actor(run, &ToActor::Shared(mailbox.take()))) {
                    Ok(()) => actor.shared_sent += 1,
                    Err(e) => broken.push((run.clone(), e)),
                }
            }
        }
        // A channel that fails one actor ends that actor's session, not the server.
        for (run, error) in broken.drain(..) {
            if actors.remove(&run).is_some() {
                tracing::warn!(actor = %run, %error, "cannot reach a local actor: it is dropped");
                let _ = link.inbound.blocking_send(Inbound::Left { actor_run_id: run });
            }
        }
        if last_liveness.elapsed() >= Duration::from_secs(1) {
            last_liveness = Instant::now();
            // With no actors there is nothing to check: an idle experiment reads no node files.
            let dead = if actors.is_empty() { Vec::new() } else { dead_actors(&actors) };
            for run in dead {
                tracing::info!(actor = %run, "a local actor died");
                actors.remove(&run);
                let _ = link.inbound.blocking_send(Inbound::Left { actor_run_id: run });
            }
            let _ = inbox.subscriber.update_connections();
        }
    }
    Ok(())
}

/// Whether a live learner on this machine serves `experiment_id` (its shared-memory node).
fn learner_serves(experiment_id: &str) -> bool {
    learner_node(experiment_id).is_some()
}

/// The live [`serve`] node of `experiment_id` on this machine; a restarted learner has a
/// new one.
fn learner_node(experiment_id: &str) -> Option<UniqueNodeId> {
    live_learner_nodes().ok()?.into_iter().find(|(id, _)| id == experiment_id).map(|(_, node)| node)
}

/// The experiment id and node of every live [`serve`] node on this machine.
fn live_learner_nodes() -> Result<Vec<(String, UniqueNodeId)>, ShmError> {
    let mut nodes = Vec::new();
    Node::<S>::list(config(), |state| {
        if let NodeState::Alive(view) = state {
            let name = view.details().as_ref().map(|d| d.name().to_string());
            if let Some(id) = name.and_then(|n| n.strip_prefix(LEARNER_NODE).map(str::to_string)) {
                nodes.push((id, *view.id()));
            }
        }
        CallbackProgression::Continue
    })
    .map_err(fail("the list of iceoryx2 nodes"))?;
    Ok(nodes)
}

/// The prefix of a [`serve`] loop's node name; the experiment's id follows.
const LEARNER_NODE: &str = "ltlzero-learner-";

/// The experiments a learner on this machine serves over shared memory now (a live
/// [`serve`] node each), sorted by id: what `actor run --local` without an experiment
/// chooses from.
pub fn served_experiments() -> Vec<String> {
    let mut ids: Vec<String> = live_learner_nodes().unwrap_or_default().into_iter().map(|(id, _)| id).collect();
    ids.sort();
    ids.dedup();
    ids
}

/// One experiment's [`serve`] loop, on a thread of its own (ports are not `Send`).
pub struct ShmServer {
    stop: ServeStop,
    thread: std::thread::JoinHandle<Result<(), ShmError>>,
}

impl ShmServer {
    /// Starts serving `experiment_id`'s local actors: it subscribes at once, and serves
    /// once the loop's link is sent on the returned channel (a dropped channel ends it).
    pub fn start(experiment_id: &str) -> std::io::Result<(ShmServer, std::sync::mpsc::Sender<ExperimentLink>)> {
        let stop = ServeStop::new(experiment_id);
        let (link_tx, link_rx) = std::sync::mpsc::channel();
        let thread = {
            let (id, stop) = (experiment_id.to_string(), stop.clone());
            std::thread::Builder::new().name("shm".into()).spawn(move || {
                let served = serve(&id, link_rx, stop);
                if let Err(e) = &served {
                    tracing::warn!(experiment = %id, error = %e, "local actors cannot reach this experiment");
                }
                served
            })?
        };
        Ok((ShmServer { stop, thread }, link_tx))
    }

    /// Asks the loop to end, without waiting: a learner with many experiments asks every
    /// server first, so that they end together.
    pub fn request_stop(&self) {
        self.stop.request();
    }

    /// Ends the loop and waits for it.
    pub fn stop(self) -> Result<(), ShmError> {
        self.stop.request();
        self.thread.join().map_err(|_| ShmError { what: "server thread".into(), reason: "panicked".into() })?
    }
}

/// Removes what dead nodes (processes that ended without cleaning up) left behind: once
/// per process that serves experiments, before it does, and once more as it ends.
pub fn clean_up_dead_nodes() {
    let mut dead = 0;
    let _ = Node::<S>::list(config(), |state| {
        if let NodeState::Dead(view) = state {
            dead += 1;
            let _ = view.try_remove_stale_resources();
        }
        CallbackProgression::Continue
    });
    if dead > 0 {
        tracing::info!(nodes = dead, "removed what dead shared-memory nodes left behind");
    }
}

/// Actors whose node iceoryx2 reports dead (the process ended without cleaning up).
fn dead_actors(actors: &HashMap<String, LocalActor>) -> Vec<String> {
    let mut dead = Vec::new();
    let _ = Node::<S>::list(config(), |state| {
        if let NodeState::Dead(view) = state {
            if let Some(name) = view.details().as_ref().map(|d| d.name().to_string()) {
                if let Some(run) = name.strip_prefix("ltlzero-actor-") {
                    if actors.contains_key(run) {
                        dead.push(run.to_string());
                    }
                }
            }
            let _ = view.try_remove_stale_resources();
        }
        CallbackProgression::Continue
    });
    dead
}

/// An actor's end of the shared-memory data plane.
pub struct ShmActorLink {
    _node: Node<S>,
    outbox: Sender,
    inbox: Receiver,
    experiment_id: String,
    actor_run_id: String,
    /// The learner node that welcomed this actor (if the node list could be read), and
    /// when the link last checked that it lives: a dead or restarted learner ends the
    /// link at once instead of after the actor's silence timeout.
    learner: Option<UniqueNodeId>,
    learner_checked: Instant,
}

impl ShmActorLink {
    pub fn open(experiment_id: &str, actor_run_id: &str) -> Result<ShmActorLink, ShmError> {
        let node = node(&format!("ltlzero-actor-{actor_run_id}"))?;
        let inbox = Receiver::new(&node, experiment_id, to_actor(&actor_channel(actor_run_id)))?;
        let outbox = Sender::new(&node, experiment_id, TO_LEARNER)?;
        Ok(ShmActorLink {
            _node: node,
            outbox,
            inbox,
            experiment_id: experiment_id.to_string(),
            actor_run_id: actor_run_id.to_string(),
            learner: None,
            learner_checked: Instant::now(),
        })
    }

    /// The join handshake: repeated until welcomed (the first messages may meet no
    /// subscriber) or `patience` has passed. Then, with no learner serving the experiment
    /// on this machine (a mistyped id, a learner not started yet), the link has no
    /// experiment; with one, it is busy or stuck: a transient failure.
    fn join_within(&mut self, request: &JoinRequest, patience: Duration) -> Result<Welcome, LinkError> {
        let bytes = wire::encode_to_learner(&ToLearner::Join(request.clone()));
        let deadline = Instant::now() + patience;
        let mut wait = FIRST_JOIN_REPEAT;
        while Instant::now() < deadline {
            self.outbox.send(&bytes)?;
            let left = deadline.saturating_duration_since(Instant::now());
            let answer = self.next(left.min(wait))?;
            wait = (wait * 2).min(JOIN_REPEAT);
            match answer {
                Some(ToActor::Welcome(welcome)) => {
                    self.learner = learner_node(&self.experiment_id);
                    return Ok(*welcome);
                }
                Some(ToActor::Refused(reason)) => return Err(LinkError::Refused(reason)),
                Some(ToActor::Ended(reason)) => return Err(LinkError::Ended(reason)),
                _ => {}
            }
        }
        if !learner_serves(&self.experiment_id) {
            return Err(LinkError::NoExperiment(format!(
                "no learner on this machine serves experiment `{}`",
                self.experiment_id
            )));
        }
        Err(LinkError::Transient(format!("the learner did not answer on shared memory within {patience:?}")))
    }

    fn next(&mut self, timeout: Duration) -> Result<Option<ToActor>, ShmError> {
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let Some(message) = self.inbox.receive_with(left, wire::decode_to_actor)? else {
                if left.is_zero() {
                    return Ok(None);
                }
                continue;
            };
            match message {
                Ok((to, message)) if to.is_empty() || to == self.actor_run_id => return Ok(Some(message)),
                Ok(_) => {}
                Err(e) => tracing::warn!(error = %e, "refused a malformed message from the learner"),
            }
        }
    }
}

impl From<ShmError> for LinkError {
    fn from(e: ShmError) -> LinkError {
        LinkError::Transient(e.to_string())
    }
}

impl ActorLink for ShmActorLink {
    fn join(&mut self, request: &JoinRequest) -> Result<Welcome, LinkError> {
        self.join_within(request, JOIN_PATIENCE)
    }

    fn send(&mut self, report: EpisodeReport) -> Result<(), LinkError> {
        Ok(self.outbox.send(&wire::encode_to_learner(&ToLearner::Episode(Box::new(report))))?)
    }

    /// Waiting (`timeout` > 0) with nothing heard, it checks at most once a second that
    /// the learner that welcomed it still lives.
    fn recv(&mut self, timeout: Duration) -> Result<Option<ToActor>, LinkError> {
        let message = self.next(timeout)?;
        if message.is_none() && !timeout.is_zero() && self.learner_checked.elapsed() >= LEARNER_CHECK {
            self.learner_checked = Instant::now();
            // Only a list that could be read says the learner is gone.
            let (id, welcomed) = (&self.experiment_id, self.learner);
            let gone = |nodes: Vec<(String, UniqueNodeId)>| !nodes.iter().any(|(i, n)| i == id && Some(*n) == welcomed);
            if welcomed.is_some() && live_learner_nodes().is_ok_and(gone) {
                return Err(LinkError::Transient(format!(
                    "the learner serving `{}` on this machine has ended or restarted",
                    self.experiment_id
                )));
            }
        }
        Ok(message)
    }
}

/// How often a waiting actor checks that its learner still lives.
const LEARNER_CHECK: Duration = Duration::from_secs(1);

/// The benchmark's channel and its way back, with the buffer of the episodes' channel.
const BENCH: Ends<'static> = Ends { tail: "bench", publishers: 1, buffer: TO_LEARNER_BUFFER };
const BENCH_BACK: Ends<'static> = Ends { tail: "bench-back", ..BENCH };

/// One end of the benchmark's byte channel (`ltlzero/<name>/bench`), on the same
/// primitives as the data plane.
pub struct BenchEnd {
    _node: Node<S>,
    sender: Sender,
    receiver: Receiver,
    name: String,
}

impl BenchEnd {
    pub fn sender(name: &str) -> Result<BenchEnd, ShmError> {
        let node = node(&format!("ltlzero-bench-tx-{name}"))?;
        let sender = Sender::new(&node, name, BENCH)?;
        let receiver = Receiver::new(&node, name, BENCH_BACK)?;
        Ok(BenchEnd { _node: node, sender, receiver, name: name.into() })
    }

    pub fn receiver(name: &str) -> Result<BenchEnd, ShmError> {
        let node = node(&format!("ltlzero-bench-rx-{name}"))?;
        let receiver = Receiver::new(&node, name, BENCH)?;
        let sender = Sender::new(&node, name, BENCH_BACK)?;
        Ok(BenchEnd { _node: node, sender, receiver, name: name.into() })
    }

    /// Sender side: repeats a hello until the receiver answers (see the module doc).
    pub fn handshake(&self) -> Result<(), ShmError> {
        let (sender, receiver) = (&self.sender, &self.receiver);
        for _ in 0..1000 {
            sender.send(b"hello")?;
            if receiver.receive(Duration::from_millis(10))?.is_some() {
                return Ok(());
            }
        }
        Err(ShmError { what: format!("bench {}", self.name), reason: "no answer to the handshake".into() })
    }

    /// Receiver side: waits for a hello, answers it, and drops any repeats.
    pub fn answer_handshake(&self) -> Result<(), ShmError> {
        let (sender, receiver) = (&self.sender, &self.receiver);
        loop {
            if let Some(bytes) = receiver.receive(Duration::from_secs(10))? {
                if bytes == b"hello" {
                    break;
                }
            }
        }
        sender.send(b"ack")?;
        Ok(())
    }

    pub fn send(&self, bytes: &[u8]) -> Result<(), ShmError> {
        self.sender.send(bytes)
    }

    /// The next message that is not a late hello, waiting on the event.
    pub fn receive_one(&self) -> Result<Vec<u8>, ShmError> {
        let receiver = &self.receiver;
        loop {
            if let Some(bytes) = receiver.receive(Duration::from_secs(10))? {
                if bytes != b"hello" {
                    return Ok(bytes);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Nodes (and so services) live under the tmpfs root, where iceoryx2's file syncs cost
    /// no disk wait.
    #[test]
    fn iceoryx2_keeps_its_files_on_tmpfs() {
        if !std::path::Path::new("/dev/shm").is_dir() {
            return;
        }
        let _node = node(&format!("ltlzero-test-{}", std::process::id())).unwrap();
        assert_eq!(config().global.root_path().as_bytes(), TMPFS_ROOT.as_bytes());
        let nodes = std::fs::read_dir(std::path::Path::new(TMPFS_ROOT).join("nodes")).unwrap();
        assert!(nodes.count() > 0, "the node's files are under {TMPFS_ROOT}");
    }

    /// A learner loop stand-in: welcomes every join (counting them) with the current
    /// weights, slowly, and acknowledges every episode.
    fn answering_loop(
        id: &str,
    ) -> (ExperimentLink, tokio::sync::watch::Sender<WeightsUpdate>, std::thread::JoinHandle<usize>) {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../cases/sequential_delivery_0.toml");
        let case = crate::world::Case::load(&path).unwrap();
        let spec = ExperimentSpec {
            experiment_id: id.into(),
            case_toml: case.source.clone(),
            case_name: case.name.clone(),
            config: crate::method::config::RunConfig::build(&case, &[]).unwrap(),
        };
        let first = WeightsUpdate { version: 0, safetensors: Arc::new(vec![0; 8]), last: false };
        let (weights_tx, weights) = tokio::sync::watch::channel(first);
        let (inbound, mut rx) = tokio::sync::mpsc::channel(16);
        let current = weights_tx.subscribe();
        let mailboxes = super::super::mailbox::Mailboxes::default();
        let opening = mailboxes.clone();
        let answering = std::thread::spawn(move || {
            let mut joins = 0;
            while let Some(message) = rx.blocking_recv() {
                match message {
                    Inbound::Join { reply, request } => {
                        joins += 1;
                        opening.open(&request.actor_run_id);
                        // A slow first answer: the actor repeats its join meanwhile
                        // (at 5, 15, 35, 75 and 155 ms; the next, at 255 ms, comes after
                        // the welcome).
                        std::thread::sleep(JOIN_REPEAT * 2);
                        let weights = current.borrow().clone();
                        let welcome = Welcome { spec: spec.clone(), weights, starts: vec![1], snapshot: Vec::new() };
                        let _ = reply.send(Ok(welcome));
                    }
                    Inbound::Episode { report, reply, .. } => {
                        let ack = Ack {
                            sequence: report.origin.sequence,
                            next_start: Some(1),
                            stop: false,
                            weights_version: current.borrow().version,
                            accepted: true,
                            shared: Vec::new(),
                        };
                        let _ = reply.send(Ok(ack));
                    }
                    Inbound::Left { .. } => {}
                }
            }
            joins
        });
        let budget = InboundBudget::new(InboundBudget::DEFAULT_BYTES);
        (ExperimentLink { experiment_id: id.into(), inbound, budget, weights, mailboxes }, weights_tx, answering)
    }

    /// Every message waiting for the actor, until none comes for a while.
    fn drain(link: &mut ShmActorLink) -> Vec<ToActor> {
        std::iter::from_fn(|| link.next(Duration::from_millis(300)).unwrap()).collect()
    }

    /// A server in front of an [`answering_loop`], and an actor it has welcomed.
    struct Served {
        id: String,
        actor: ShmActorLink,
        weights_tx: tokio::sync::watch::Sender<WeightsUpdate>,
        stop: ServeStop,
        server: std::thread::JoinHandle<Result<(), ShmError>>,
        answering: std::thread::JoinHandle<usize>,
        mailboxes: super::super::mailbox::Mailboxes,
    }

    impl Served {
        fn start(id: &str) -> Served {
            let (link, weights_tx, answering) = answering_loop(id);
            let mailboxes = link.mailboxes.clone();
            let stop = ServeStop::new(id);
            let (link_tx, link_rx) = std::sync::mpsc::channel();
            link_tx.send(link).unwrap();
            let server = {
                let (id, stop) = (id.to_string(), stop.clone());
                std::thread::spawn(move || serve(&id, link_rx, stop))
            };
            let mut actor = ShmActorLink::open(id, "a-1").unwrap();
            let request = JoinRequest { experiment_id: Some(id.into()), actor_run_id: "a-1".into() };
            let welcome = actor.join(&request).unwrap();
            assert_eq!(welcome.weights.version, 0);
            Served { id: id.into(), actor, weights_tx, stop, server, answering, mailboxes }
        }

        fn publish(&self, version: u64, last: bool) {
            self.weights_tx
                .send(WeightsUpdate { version, safetensors: Arc::new(vec![version as u8; 8]), last })
                .unwrap();
        }

        /// An episode of the welcomed actor, played with `weights_version`.
        fn episode(&self, weights_version: u64) -> EpisodeReport {
            let mut report = crate::transport::bench::episode_of(100, 0, 0);
            report.origin = EpisodeOrigin {
                experiment_id: self.id.clone(),
                actor_run_id: "a-1".into(),
                sequence: 0,
                weights_version,
            };
            report
        }

        /// Stops the server; the joins the loop saw.
        fn end(self) -> usize {
            self.stop.request();
            self.server.join().unwrap().unwrap();
            self.answering.join().unwrap()
        }
    }

    /// The weights versions among `messages`, with whether each is the last.
    fn versions(messages: &[ToActor]) -> Vec<(u64, bool)> {
        messages
            .iter()
            .filter_map(|m| if let ToActor::Weights(w) = m { Some((w.version, w.last)) } else { None })
            .collect()
    }

    /// An actor that plays a long episode is sent one weights update, not one per version
    /// published meanwhile: its queue stays within [`TO_ACTOR_BUFFER`] (a full one would
    /// hold up every actor), and it never loads stale weights. Joins repeated while the
    /// learner was slow to answer get one welcome.
    #[test]
    fn a_busy_local_actor_gets_one_welcome_and_only_the_newest_weights() {
        let mut served = Served::start(&format!("weights-{}", std::process::id()));
        assert!(drain(&mut served.actor).is_empty(), "one welcome for the repeated joins");
        // The learner publishes five versions while the actor plays with version 0.
        for version in 1..=5 {
            served.publish(version, false);
            std::thread::sleep(Duration::from_millis(60));
        }
        let (played_with_0, played_with_1) = (served.episode(0), served.episode(1));
        // Only the first of them was sent.
        assert_eq!(versions(&drain(&mut served.actor)), vec![(1, false)]);
        // An episode played before loading it does not bring the next one.
        served.actor.send(played_with_0).unwrap();
        let answer = drain(&mut served.actor);
        assert!(matches!(answer.as_slice(), [ToActor::Ack(_)]), "{answer:?}");
        // One played with it brings the newest.
        served.actor.send(played_with_1).unwrap();
        assert_eq!(versions(&drain(&mut served.actor)), vec![(5, false)]);
        assert_eq!(served.end(), 1, "the loop saw one join");
    }

    /// The experiment's last weights reach an actor at once, even one that has not loaded
    /// the update before them: they end its session, which should not wait for an episode.
    #[test]
    fn the_last_weights_reach_a_busy_actor_at_once() {
        let mut served = Served::start(&format!("last-{}", std::process::id()));
        served.publish(1, false);
        assert_eq!(versions(&drain(&mut served.actor)), vec![(1, false)]);
        served.publish(2, true);
        assert_eq!(versions(&drain(&mut served.actor)), vec![(2, true)]);
        served.end();
    }

    /// Other actors' statistics reach an actor in the middle of an episode, not with its
    /// next acknowledgement, [`SHARED_PER_EPISODE`] messages at most between two of its
    /// episodes (its queue must keep room for its acknowledgements); the rest waits.
    #[test]
    fn shared_statistics_reach_a_busy_actor_before_its_next_episode() {
        use crate::transport::mailbox::{keys_of, report_of};
        let mut served = Served::start(&format!("shared-{}", std::process::id()));
        let mailbox = served.mailboxes.get("a-1").expect("opened at the join");
        let report = |key| report_of([key]);
        let keys = |messages: &[ToActor]| -> Vec<Vec<u64>> {
            messages.iter().filter_map(|m| if let ToActor::Shared(r) = m { Some(keys_of(r)) } else { None }).collect()
        };
        for key in 1..=SHARED_PER_EPISODE as u64 {
            mailbox.post(report(key));
            assert_eq!(keys(&drain(&mut served.actor)), vec![vec![key]], "delivered while it plays");
        }
        mailbox.post(report(10));
        mailbox.post(report(11));
        assert!(drain(&mut served.actor).is_empty(), "no more until its next episode");
        served.actor.send(served.episode(0)).unwrap();
        let answer = drain(&mut served.actor);
        assert!(matches!(answer.first(), Some(ToActor::Ack(_))), "{answer:?}");
        assert_eq!(keys(&answer), vec![vec![10, 11]], "then what waited, in one message");
        served.end();
    }

    /// A stop request wakes the server's wait on its inbox: it need not wait out its idle
    /// wake-up (which made every local run end up to 50 ms late).
    #[test]
    fn a_stop_request_wakes_the_server() {
        let id = format!("stop-{}", std::process::id());
        let node = node(&format!("ltlzero-learner-{id}")).unwrap();
        let inbox = Receiver::new(&node, &id, TO_LEARNER).unwrap();
        let stop = ServeStop::new(&id);
        stop.request();
        let mut events = 0;
        inbox.listener.timed_wait(|_| events += 1, Duration::from_secs(10)).unwrap();
        assert_eq!(events, 1);
        assert!(stop.requested());
    }

    /// A local actor given an experiment no learner here serves (a typo) is told so,
    /// instead of retrying as if the learner were busy.
    #[test]
    fn joining_an_experiment_no_learner_serves_says_so() {
        let id = format!("absent-{}", std::process::id());
        let mut link = ShmActorLink::open(&id, "a-1").unwrap();
        let request = JoinRequest { experiment_id: Some(id.clone()), actor_run_id: "a-1".into() };
        match link.join_within(&request, Duration::from_millis(300)) {
            Err(LinkError::NoExperiment(reason)) => assert!(reason.contains(&id), "{reason}"),
            other => panic!("expected no experiment, got {other:?}"),
        }
    }
}
