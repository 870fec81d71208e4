//! One experiment's learner loop: it takes joins and episodes from the transports in
//! batches (one durable log write, then the acknowledgements), merges every actor's
//! search statistics into one tree, trains the network, broadcasts versioned weights,
//! has the policy extracted from the merged statistics judged beside it (`judging`), and
//! applies the stopping rule. It runs on its own thread; transports reach it through an
//! [`ExperimentLink`].
//!
//! The experiment's directory holds `spec.json`, the episode log `episodes.log`, the
//! latest `checkpoint/`, and — once it has ended — the same run files `learner train`
//! writes (summary.json, policy.json, network.safetensors, config.json, case.toml). A
//! local `learner train --init` also leaves [`INITIAL_WEIGHTS`] there: the network starts
//! from them until a checkpoint exists.

mod checkpoint;
mod disk;
mod handle;
mod judging;
mod log;
#[cfg(test)]
pub(crate) mod tests;

use crate::run_dir::{self, RunConfig};
use anyhow::Context;
use checkpoint::{Checkpoint, CheckpointState};
use disk::{PendingLines, Stall};
pub use handle::{CoursePoint, EpisodeView, ExperimentHandle, launch};
use handle::{Shutdown, StatusBoard};
use judging::{JudgingBeside, Taken};
use log::EpisodeLog;
use ltlzero::method::config::Backup;
use ltlzero::method::judging::{Counts, PolicySnapshot};
use ltlzero::method::policy::PolicyTable;
use ltlzero::method::search::{NodeDelta, SWEEP_PASSES, SearchTree, check_value_ranges};
use ltlzero::method::training::{Learning, StopReason};
use ltlzero::product::Product;
use ltlzero::transport::mailbox::{Mailbox, Mailboxes, SHARED_NODES};
use ltlzero::transport::protocol::*;
use ltlzero::world::{Case, CellIndex};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::{mpsc, watch};

/// Episodes an actor may have under way at once (the starts it holds).
pub const CREDITS: usize = 4;
// A local actor's queue holds its acknowledgements and the rest (welcome, weights, shared statistics).
const _: () =
    assert!(CREDITS + ltlzero::transport::shm::TO_ACTOR_BESIDES_ACKS <= ltlzero::transport::shm::TO_ACTOR_BUFFER);
/// Evaluations beyond the schedule take at most 1/this of the time...
const SPARE_EVALUATION_SHARE: u32 = 20;
/// ...and those on it start no sooner than this many times the last one's length after
/// it ended: the referee, beside the loop, takes at most a quarter of the time.
const DUE_EVALUATION_PACE: u32 = 3;
/// Messages waiting for the learner loop, across all actors; senders wait beyond it.
const INBOUND_CAPACITY: usize = 1024;
/// How long a loop with nothing to do waits for a message: with actors, whose silence it
/// notices ([`SILENT_ACTOR`])...
const ACTIVE_NAP: Duration = Duration::from_millis(100);
/// ...and with none.
const IDLE_NAP: Duration = Duration::from_secs(1);
/// Training steps the loop may owe before it takes no more episodes until it has caught
/// up: the samples-per-insert ratio holds, and actors, whose acknowledgements wait, slow
/// down to the learner's pace.
const MAX_TRAINING_BACKLOG: f64 = 8.0;

/// How often the loop checkpoints and publishes weights.
#[derive(Clone, Debug)]
pub struct LoopOptions {
    pub checkpoint_every: Duration,
    pub publish_every: Duration,
    /// Bytes of decoded episodes that may wait for the loop ([`InboundBudget`]).
    pub inbound_bytes: usize,
}

impl Default for LoopOptions {
    fn default() -> Self {
        LoopOptions {
            checkpoint_every: Duration::from_secs(30),
            publish_every: Duration::from_millis(200),
            inbound_bytes: InboundBudget::DEFAULT_BYTES,
        }
    }
}

/// `spec.json`: what the experiment is.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SpecFile {
    pub experiment_id: String,
    pub case_name: String,
    pub case_toml: String,
    pub config: RunConfig,
}

impl SpecFile {
    pub fn spec(&self) -> ExperimentSpec {
        ExperimentSpec {
            experiment_id: self.experiment_id.clone(),
            case_toml: self.case_toml.clone(),
            case_name: self.case_name.clone(),
            config: self.config.clone(),
        }
    }
}

/// What the learner knows of one actor run.
struct ActorRecord {
    episodes: u64,
    lag_sum: u64,
    lag_min: u64,
    lag_max: u64,
    last_seen: Instant,
    /// Starts handed out and not yet played back.
    starts: Vec<CellIndex>,
    /// Other actors' statistics, delivered by its transport or its next acknowledgement.
    shared: Arc<Mailbox>,
    /// Its connection ended: nothing more is forwarded to it.
    left: bool,
}

/// An actor not heard from for this long gets nothing forwarded: it may have died without
/// its transport seeing the connection end.
const SILENT_ACTOR: Duration = Duration::from_secs(30);
/// An actor not heard from for this long is forgotten and its starts handed out again: a run
/// killed between its join and its episode stream sends no `Left`, and every reconnect is a
/// new run, so records would otherwise pile up (and every status lists them).
const FORGOTTEN_ACTOR: Duration = Duration::from_secs(600);

/// The most actor runs an experiment holds a record and a mailbox for (those heard from in
/// the last [`FORGOTTEN_ACTOR`]): past it a join is refused by name, so that a flood of
/// joins under fresh run ids cannot grow the learner's memory without end.
pub const MAX_ACTORS: usize = 4096;

/// An episode waiting to be logged, with its reply and its share of the inbound budget.
type HeldEpisode = (Box<EpisodeReport>, tokio::sync::oneshot::Sender<Result<Ack, String>>, Reserved);

struct Engine {
    id: String,
    dir: PathBuf,
    spec: SpecFile,
    case: Case,
    product: Arc<Product>,
    learning: Learning,
    /// Every actor's statistics, merged.
    tree: SearchTree,
    log: EpisodeLog,
    /// metrics.jsonl: one `EpisodeRecord` per episode, as the single-process trainer writes.
    metrics: PendingLines,
    /// Episodes not yet durable (the disk is full), in arrival order, unacknowledged.
    held: Vec<HeldEpisode>,
    /// Set while writes fail for want of space ([`disk`]).
    stall: Option<Stall>,
    /// A checkpoint was due but could not be written.
    checkpoint_owed: bool,
    last_loss: Option<f32>,
    last_exact: Option<f64>,
    options: LoopOptions,
    weights_version: u64,
    weights_tx: Option<watch::Sender<WeightsUpdate>>,
    /// Every joined actor's statistics from the others, which the transports deliver.
    mailboxes: Mailboxes,
    actors: HashMap<String, ActorRecord>,
    /// Actor runs that joined in this process.
    joined: usize,
    dropped: u64,
    state: ExperimentState,
    reason: String,
    /// Training seconds before this process (from the checkpoint).
    seconds_before: f64,
    /// When this process began to set the learning up (after the product): that setup
    /// counts, as the single-process trainer's does.
    started: Instant,
    /// The training seconds at the end, once it has ended: the time to solve, which
    /// excludes writing the final checkpoint and run files (as the single-process
    /// trainer's excludes writing its files).
    ended_seconds: Option<f64>,
    last_checkpoint: Instant,
    /// The episode log records the last checkpoint covers.
    checkpointed_log: Option<u64>,
    /// The experiment has ended; its checkpoint and run files are still to be written.
    end_unwritten: bool,
    /// The newest episode played, until the loop posts it for the dashboard.
    newest_episode: Option<EpisodeView>,
    /// A run of the policy at the newest evaluation, not yet posted.
    policy_playback: Option<EpisodeView>,
    last_publish: Instant,
    trained_since_publish: bool,
    /// When the last evaluation ended, and how long it took.
    evaluation_timing: Option<(Instant, Duration)>,
    /// The evaluation being judged beside the loop, if any...
    judging: Option<JudgingBeside>,
    /// ...which wakes the loop when its verdict is in.
    verdict_ready: Arc<tokio::sync::Notify>,
    /// The snapshot whose verdict ended the experiment: its policy is the run's...
    final_snapshot: Option<PolicySnapshot>,
    /// ...and the counts of the policy last judged.
    last_judged: Option<Counts>,
    /// Episode and search-step counts a few seconds ago, for rates.
    rate_mark: (Instant, u64, u64),
    rates: (f64, f64),
}

/// The largest value a node's mean backup may have under `config`'s rewards.
fn value_bound(config: &RunConfig) -> f32 {
    let search = &config.training.search;
    [1.0, search.success_reward, search.failure_value, search.unknown_leaf_value]
        .into_iter()
        .fold(0.0, |m, v| m.max(v.abs()))
}

/// The origin of every episode in an experiment directory's log, in order, read without
/// changing it. A log whose middle is damaged is an error; a torn tail (a batch never
/// acknowledged) is left out.
pub fn logged_episodes(dir: &Path) -> anyhow::Result<Vec<EpisodeOrigin>> {
    let records = EpisodeLog::read(&dir.join("episodes.log"))?;
    Ok(records.into_iter().map(|(report, _)| report.origin).collect())
}

/// The weights an experiment's network starts from, when its directory has them.
pub const INITIAL_WEIGHTS: &str = "initial.safetensors";

fn parse_case(spec: &SpecFile) -> anyhow::Result<Case> {
    Case::parse(&spec.case_toml, &format!("{}.toml", spec.case_name), &spec.case_name).map_err(anyhow::Error::new)
}

impl Engine {
    fn open(dir: &Path, spec: SpecFile, options: LoopOptions) -> anyhow::Result<Engine> {
        let case = parse_case(&spec)?;
        let config = &spec.config;
        let product = config.product(&case)?;
        let started = Instant::now();
        let mut learning = Learning::new(&product, config.horizon, config.semantics, &config.training)?;
        let mut tree = SearchTree::new(&product, config.horizon, config.training.search.time_aware);
        let checkpoint = Checkpoint::read(dir)?;
        let mut engine_state = (0u64, 0.0, 0u64, ExperimentState::Running, String::new(), 0u64);
        if let Some(c) = checkpoint {
            learning.trainer.net.load_bytes(&c.network)?;
            learning.trainer.net.load_optimizer_bytes(&c.optimizer)?;
            check_value_ranges(&c.statistics, value_bound(config))
                .and_then(|()| tree.merge(&c.statistics))
                .map_err(|e| anyhow::anyhow!("{}: checkpoint statistics: {e}", dir.display()))?;
            let s = c.state;
            learning
                .restore(&product, s.learning, c.buffer)
                .map_err(|e| anyhow::anyhow!("{}: checkpoint: {e}", dir.display()))?;
            if !(s.seconds.is_finite() && s.seconds >= 0.0) {
                anyhow::bail!("{}: checkpoint: {} seconds of training", dir.display(), s.seconds);
            }
            engine_state = (s.weights_version, s.seconds, s.dropped_episodes, s.state, s.reason, s.log_records);
        } else if dir.join(INITIAL_WEIGHTS).exists() {
            let path = dir.join(INITIAL_WEIGHTS);
            let bytes = ltlzero::saved_run::read_bytes_capped(&path, ltlzero::saved_run::MAX_RUN_FILE_BYTES)?;
            learning.trainer.net.load_bytes(&bytes).with_context(|| format!("{}", path.display()))?;
        }
        let (weights_version, seconds_before, dropped, state, reason, log_records) = engine_state;
        let (log, replay) = EpisodeLog::open(&dir.join("episodes.log"), log_records)?;
        if !replay.is_empty() {
            tracing::info!(experiment = %spec.experiment_id, episodes = replay.len(), "replaying the log after the checkpoint");
        }
        let metrics_path = dir.join("metrics.jsonl");
        let metrics = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&metrics_path)
            .with_context(|| format!("{}: cannot open", metrics_path.display()))?;
        let now = Instant::now();
        let mut engine = Engine {
            newest_episode: None,
            policy_playback: None,
            metrics: PendingLines::new(metrics),
            held: Vec::new(),
            stall: None,
            checkpoint_owed: false,
            last_loss: None,
            last_exact: None,
            id: spec.experiment_id.clone(),
            dir: dir.to_path_buf(),
            spec,
            case,
            product: Arc::new(product),
            learning,
            tree,
            log,
            options,
            weights_version,
            weights_tx: None,
            mailboxes: Mailboxes::default(),
            actors: HashMap::new(),
            joined: 0,
            dropped,
            state,
            reason,
            seconds_before,
            started,
            ended_seconds: (state != ExperimentState::Running).then_some(seconds_before),
            last_checkpoint: now,
            checkpointed_log: None,
            end_unwritten: false,
            last_publish: now,
            trained_since_publish: false,
            evaluation_timing: None,
            judging: None,
            verdict_ready: Arc::default(),
            final_snapshot: None,
            last_judged: None,
            rate_mark: (now, 0, 0),
            rates: (0.0, 0.0),
        };
        if engine.log.records() < log_records {
            anyhow::bail!(
                "{}: the checkpoint includes {log_records} records of the episode log, which has only {}",
                dir.display(),
                engine.log.records()
            );
        }
        // Replayed records were checked before they were logged; a log from elsewhere is
        // checked again rather than trusted.
        for (i, (report, accepted)) in replay.iter().enumerate() {
            engine.check(report).map_err(|e| anyhow::anyhow!("episode log, record {i} after the checkpoint: {e}"))?;
            engine.count(report, *accepted, &report.statistics).context("episode log")?;
        }
        // Rates count from here: the restored counts are not this process's work.
        let s = &engine.learning.state;
        engine.rate_mark = (Instant::now(), s.episodes as u64, s.search_steps);
        Ok(engine)
    }

    /// The learner's seconds so far, over every process (without what the referee did in
    /// place: the optimum, the end's last verdict; its checks beside the loop count).
    fn seconds(&self) -> f64 {
        let here = || self.learning.learning_seconds(self.started.elapsed().as_secs_f64());
        self.ended_seconds.unwrap_or_else(|| self.seconds_before + here())
    }

    fn weights(&self) -> anyhow::Result<WeightsUpdate> {
        Ok(WeightsUpdate {
            version: self.weights_version,
            safetensors: Arc::new(self.learning.trainer.net.to_bytes()?),
            last: self.state != ExperimentState::Running,
        })
    }

    fn run(
        mut self,
        mut inbound: mpsc::Receiver<Inbound>,
        status: &StatusBoard,
        stop: &AtomicBool,
        shutdown: &Shutdown,
    ) {
        let runtime = tokio::runtime::Builder::new_current_thread().enable_time().build().expect("a runtime");
        tracing::info!(experiment = %self.id, case = %self.spec.case_name, "experiment loop started");
        while !shutdown.requested() {
            let running = self.state == ExperimentState::Running;
            let busy = running && self.learning.training_due();
            let mut batch = Vec::new();
            if running && self.learning.training_backlog() >= MAX_TRAINING_BACKLOG {
                // Train first (in `step`); what waits stays in the bounded channel.
            } else if busy {
                if let Ok(message) = inbound.try_recv() {
                    batch.push(message);
                }
            } else {
                // With no actor to forget, an idle loop wakes once a second (for its clocks:
                // checkpoints, time budgets); hundreds of idle experiments then cost no CPU.
                let nap = if self.actors.is_empty() { IDLE_NAP } else { ACTIVE_NAP };
                let verdict_ready = self.verdict_ready.clone();
                let wait = async {
                    tokio::select! {
                        message = inbound.recv() => Some(message),
                        () = shutdown.wake.notified() => None,
                        () = verdict_ready.notified() => None,
                        () = tokio::time::sleep(nap) => None,
                    }
                };
                match runtime.block_on(wait) {
                    Some(Some(message)) => batch.push(message),
                    Some(None) => break,
                    None => {}
                }
            }
            while !batch.is_empty() && batch.len() < 256 {
                match inbound.try_recv() {
                    Ok(message) => batch.push(message),
                    Err(_) => break,
                }
            }
            let idle = inbound.is_empty();
            // While the disk is full, writes are tried once every `disk::RETRY_EVERY`.
            let may_write = self.stall.as_mut().is_none_or(Stall::begin_try);
            let mut done = self.step(batch, stop.load(Ordering::SeqCst), idle, may_write);
            if done.is_ok() && self.end_unwritten && may_write {
                status.post_ending();
                done = self.write_end(&mut inbound);
            }
            if self.stall.as_ref().is_some_and(Stall::recovered) {
                let paused = self.stall.take().map_or(0.0, |s| s.since.elapsed().as_secs_f64());
                tracing::info!(experiment = %self.id, paused_seconds = paused, "disk space is back: the experiment goes on");
            }
            if let Err(e) = done {
                tracing::error!(experiment = %self.id, error = format!("{e:#}"), "the experiment failed");
                self.state = ExperimentState::Failed;
                self.reason = format!("{e:#}");
            }
            status.post(self.status());
            if let Some(view) = self.newest_episode.take() {
                status.post_episode(view);
            }
            if let Some(view) = self.policy_playback.take() {
                status.post_playback(view);
            }
        }
        // An ended experiment was checkpointed as it ended: nothing has changed since,
        // unless episodes were logged after the end.
        let unchanged = self.state != ExperimentState::Running && self.checkpointed_log == Some(self.log.records());
        if let Err(e) = if unchanged { Ok(()) } else { self.checkpoint() } {
            tracing::error!(experiment = %self.id, error = format!("{e:#}"), "cannot write the final checkpoint");
        }
        tracing::info!(experiment = %self.id, "experiment loop ended");
    }

    /// Handles a batch, then does one unit of work: a training step, an evaluation, a
    /// weights broadcast, a checkpoint, as they are due.
    fn step(&mut self, batch: Vec<Inbound>, stop_requested: bool, idle: bool, may_write: bool) -> anyhow::Result<()> {
        self.handle(batch, may_write)?;
        self.forget_silent_actors(Instant::now());
        if self.state != ExperimentState::Running {
            return Ok(());
        }
        // A verdict first: a policy that met the target ends the run at its snapshot's
        // time, though the budget ran out since.
        if let Some(verdict) = self.judging.as_ref().and_then(JudgingBeside::try_take) {
            self.judging = None;
            if let Some(reason) = self.take_verdict(verdict?) {
                return self.finish(Some(reason));
            }
        }
        if stop_requested {
            return self.finish(None);
        }
        if let Some(reason) = self.learning.exhausted(self.seconds()) {
            return self.finish(Some(reason));
        }
        if let Some(loss) = self.learning.train_due(&self.product, 1)? {
            self.trained_since_publish = true;
            self.last_loss = Some(loss);
        }
        if self.trained_since_publish && self.last_publish.elapsed() >= self.options.publish_every {
            self.publish()?;
        }
        let due = self.learning.evaluation_due() && self.evaluation_paced(DUE_EVALUATION_PACE);
        if self.judging.is_none() && (due || (idle && self.spare_evaluation_due())) {
            self.sweep();
            let snapshot = self.learning.snapshot(self.product.clone(), &self.tree)?;
            self.judging = Some(JudgingBeside::start(snapshot, self.seconds(), self.verdict_ready.clone())?);
        }
        if may_write && (self.checkpoint_owed || self.last_checkpoint.elapsed() >= self.options.checkpoint_every) {
            let written = self.checkpoint();
            self.checkpoint_owed = !self.durable(written)?;
        }
        Ok(())
    }

    /// `Ok(true)` if a write passed; `Ok(false)` if it failed for want of space, which
    /// stalls the loop until a retry passes; any other failure is the experiment's.
    fn durable(&mut self, written: anyhow::Result<()>) -> anyhow::Result<bool> {
        match written {
            Ok(()) => Ok(true),
            Err(e) if disk::out_of_space(&e) => {
                let reason = format!("{e:#}");
                if self.stall.is_none() {
                    tracing::warn!(experiment = %self.id, %reason, "the disk is full: the experiment pauses until it has space");
                }
                self.stall.get_or_insert_with(|| Stall::new(reason.clone())).fail(reason);
                Ok(false)
            }
            Err(e) => Err(e),
        }
    }

    /// Forgets the actors not heard from in [`FORGOTTEN_ACTOR`] by `now`, releasing their starts.
    fn forget_silent_actors(&mut self, now: Instant) {
        let (learning, mailboxes, id) = (&mut self.learning, &self.mailboxes, &self.id);
        self.actors.retain(|run, actor| {
            let heard = now.saturating_duration_since(actor.last_seen) < FORGOTTEN_ACTOR;
            if !heard {
                tracing::info!(experiment = %id, actor = %run, starts = actor.starts.len(), "forgot a silent actor");
                actor.starts.drain(..).for_each(|start| learning.release(start));
                mailboxes.close(run);
            }
            heard
        });
    }

    /// Whether the loop, with nothing waiting, should evaluate before the schedule (which
    /// counts episodes, as the single-process trainer's does): the actors play meanwhile,
    /// so an earlier evaluation notices a solved task sooner, and costs them little as
    /// long as evaluations take at most 1/[`SPARE_EVALUATION_SHARE`] of the loop's time.
    fn spare_evaluation_due(&self) -> bool {
        self.learning.unevaluated() && self.evaluation_paced(SPARE_EVALUATION_SHARE)
    }

    /// Whether `pace` times the last evaluation's length has passed since it ended.
    fn evaluation_paced(&self, pace: u32) -> bool {
        self.evaluation_timing.is_none_or(|(ended, took)| ended.elapsed() >= took * pace)
    }

    fn publish(&mut self) -> anyhow::Result<()> {
        self.weights_version = self.weights_version.saturating_add(1);
        self.last_publish = Instant::now();
        self.trained_since_publish = false;
        let update = self.weights()?;
        if let Some(tx) = &self.weights_tx {
            let _ = tx.send(update);
        }
        Ok(())
    }

    /// With Bellman backups, sweeps the tree before a policy is read off it: the
    /// learner's work, not the referee's.
    fn sweep(&mut self) {
        let search = &self.spec.config.training.search;
        if search.backup == Backup::Bellman {
            let clock = Instant::now();
            self.tree.sweep(search.success_reward, search.failure_value, SWEEP_PASSES);
            self.learning.state.seconds_training += clock.elapsed().as_secs_f64();
        }
    }

    /// Takes in a verdict from beside the loop; returns why to stop if it meets the goal,
    /// and then keeps its snapshot as the run's end.
    fn take_verdict(&mut self, Taken { seconds_at, snapshot, judged }: Taken) -> Option<StopReason> {
        self.evaluation_timing = Some((Instant::now(), Duration::from_secs_f64(judged.seconds)));
        let done = self.learning.conclude_snapshot(&snapshot, judged);
        self.last_judged = Some(snapshot.counts);
        self.verdict_posted();
        if done.is_some() {
            self.ended_seconds = Some(seconds_at);
            self.final_snapshot = Some(snapshot);
        }
        done
    }

    /// The newest verdict for the metrics and the dashboard.
    fn verdict_posted(&mut self) {
        self.last_exact = Some(self.learning.state.success_exact);
        self.policy_playback = self
            .learning
            .playback()
            .map(|run| EpisodeView::of_rollout(&self.product, run, self.learning.state.episodes));
    }

    fn handle(&mut self, batch: Vec<Inbound>, may_write: bool) -> anyhow::Result<()> {
        for message in batch {
            match message {
                Inbound::Join { request, reply } => {
                    let _ = reply.send(self.join(&request));
                }
                Inbound::Episode { report, reply, reserved } => match self.check(&report) {
                    Ok(()) => self.held.push((report, reply, reserved)),
                    Err(reason) => {
                        tracing::warn!(experiment = %self.id, actor = %report.origin.actor_run_id, %reason, "refused an episode");
                        let _ = reply.send(Err(reason));
                    }
                },
                Inbound::Left { actor_run_id } => {
                    if let Some(actor) = self.actors.get_mut(&actor_run_id) {
                        tracing::info!(experiment = %self.id, actor = %actor_run_id, "actor left");
                        for start in std::mem::take(&mut actor.starts) {
                            self.learning.release(start);
                        }
                        actor.left = true;
                        self.mailboxes.close(&actor_run_id);
                    }
                }
            }
        }
        if self.held.is_empty() {
            return Ok(());
        }
        // Durable first, then acknowledged. After the end an episode counts for nothing (its
        // acknowledgement says stop), so it is not logged: a resume would count it.
        if self.state == ExperimentState::Running {
            if !may_write {
                return Ok(());
            }
            // Metrics first: while its lines cannot be written, no more are made.
            let flushed = self.flush_metrics();
            if !self.durable(flushed)? {
                return Ok(());
            }
            let records: Vec<_> = self.held.iter().map(|(r, ..)| (r.as_ref(), self.accepts(r))).collect();
            let appended = self.log.append(&records);
            if !self.durable(appended)? {
                return Ok(());
            }
        }
        for (mut report, reply, reserved) in std::mem::take(&mut self.held) {
            let ack = self.ingest(&mut report)?;
            // Merged: the report's memory and budget go back before the actor hears.
            drop((report, reserved));
            let _ = reply.send(Ok(ack));
        }
        Ok(())
    }

    fn join(&mut self, request: &JoinRequest) -> Result<Welcome, JoinRefusal> {
        check_run_id(&request.actor_run_id).map_err(JoinRefusal::Refused)?;
        if self.state != ExperimentState::Running {
            return Err(JoinRefusal::Ended(format!("experiment {} has ended ({})", self.id, self.state.name())));
        }
        let weights = self.weights().map_err(|e| JoinRefusal::Refused(e.to_string()))?;
        let snapshot = self.snapshot();
        // A repeated join (the shared-memory handshake repeats until welcomed) gets the
        // same starts: the actor plays those of whichever copy reached it. The snapshot is
        // fresh and the mailbox starts over after it: if the actor took an earlier copy, it
        // misses what was merged in between, but never absorbs anything twice.
        if let Some(actor) = self.actors.get_mut(&request.actor_run_id).filter(|a| !a.left) {
            actor.last_seen = Instant::now();
            actor.shared = self.mailboxes.open(&request.actor_run_id);
            return Ok(Welcome { spec: self.spec.spec(), weights, starts: actor.starts.clone(), snapshot });
        }
        if self.actors.len() >= MAX_ACTORS {
            return Err(JoinRefusal::Refused(format!(
                "experiment {} already holds {MAX_ACTORS} actor runs, the most it takes (runs silent for {} s \
                 are forgotten)",
                self.id,
                FORGOTTEN_ACTOR.as_secs()
            )));
        }
        let starts: Vec<CellIndex> = (0..CREDITS).filter_map(|_| self.learning.next_start()).collect();
        tracing::info!(experiment = %self.id, actor = %request.actor_run_id, "actor joined");
        self.joined += 1;
        self.actors.insert(
            request.actor_run_id.clone(),
            ActorRecord {
                episodes: 0,
                lag_sum: 0,
                lag_min: u64::MAX,
                lag_max: 0,
                last_seen: Instant::now(),
                starts: starts.clone(),
                shared: self.mailboxes.open(&request.actor_run_id),
                left: false,
            },
        );
        Ok(Welcome { spec: self.spec.spec(), weights, starts, snapshot })
    }

    /// The merged statistics a joining actor starts from (`training.share_statistics`),
    /// at most [`SHARED_NODES`] of them, the oldest first.
    fn snapshot(&self) -> Vec<NodeDelta> {
        if !self.spec.config.training.share_statistics {
            return Vec::new();
        }
        self.tree.oldest(SHARED_NODES)
    }

    /// Whether an episode fits this experiment: its id, states, times and policy sizes.
    fn check(&self, report: &EpisodeReport) -> Result<(), String> {
        check_run_id(&report.origin.actor_run_id)?;
        if report.origin.experiment_id != self.id {
            return Err(format!("episode for experiment `{}` sent to `{}`", report.origin.experiment_id, self.id));
        }
        if !self.learning.starts().contains(&report.episode.start) {
            return Err(format!("start {} is not a start of this experiment", report.episode.start));
        }
        let horizon = self.spec.config.horizon;
        if report.episode.steps.len() >= horizon {
            return Err(format!("{} steps at horizon {horizon}", report.episode.steps.len()));
        }
        for (i, step) in report.episode.steps.iter().enumerate() {
            step.check(&self.product, horizon).map_err(|e| format!("step {i}: {e}"))?;
        }
        // Checked before the episode is logged: a logged episode always merges, so a resume
        // replays it as it was taken.
        self.tree
            .check(&report.statistics)
            .and_then(|()| check_value_ranges(&report.statistics, value_bound(&self.spec.config)))
            .map_err(|e| format!("statistics: {e}"))
    }

    /// Whether an episode is trained on: its weights are at most
    /// `training.max_policy_lag` versions old. Either way it counts as played and its
    /// statistics are merged (they are what the search found, whatever guided it).
    fn accepts(&self, report: &EpisodeReport) -> bool {
        self.weights_version.saturating_sub(report.origin.weights_version) <= self.spec.config.training.max_policy_lag
    }

    /// Counts an episode, live or replayed from the log, and merges its statistics
    /// (checked before it was logged).
    fn count(&mut self, report: &EpisodeReport, accepted: bool, statistics: &[NodeDelta]) -> anyhow::Result<()> {
        if !accepted {
            self.dropped += 1;
        }
        self.learning.record(&report.episode, accepted);
        self.tree.merge(statistics).map_err(|e| anyhow::anyhow!("checked statistics did not merge: {e}"))?;
        Ok(())
    }

    /// Counts an episode, merges its statistics (and queues them for the other actors),
    /// and answers with the next start and what the others reported meanwhile.
    fn ingest(&mut self, report: &mut EpisodeReport) -> anyhow::Result<Ack> {
        let statistics = std::mem::take(&mut report.statistics);
        let origin = &report.origin;
        let lag = self.weights_version.saturating_sub(origin.weights_version);
        let label = crate::telemetry::ExperimentLabel { experiment: self.id.clone() };
        crate::telemetry::INSTRUMENTS.policy_lag.get_or_create(&label).observe(lag as f64);
        let accepted = self.state == ExperimentState::Running && self.accepts(report);
        if self.state == ExperimentState::Running {
            self.count(report, accepted, &statistics)?;
            self.share(&origin.actor_run_id, statistics);
            self.write_metrics_line(report)?;
            self.newest_episode = Some(EpisodeView::of(&self.product, &report.episode, &origin.actor_run_id));
        }
        let running = self.state == ExperimentState::Running;
        let next_start = if running { self.learning.next_start() } else { None };
        let mut shared = Vec::new();
        if let Some(actor) = self.actors.get_mut(&origin.actor_run_id) {
            shared = actor.shared.take();
            if let Some(i) = actor.starts.iter().position(|&s| s == report.episode.start) {
                actor.starts.swap_remove(i);
            }
            actor.starts.extend(next_start);
            actor.episodes += 1;
            actor.lag_sum += lag;
            actor.lag_min = actor.lag_min.min(lag);
            actor.lag_max = actor.lag_max.max(lag);
            actor.last_seen = Instant::now();
        } else if let Some(start) = next_start {
            // An actor that never joined in this process (the learner restarted): it will
            // join again once it sees the stream end; keep the start accounted for.
            self.learning.release(start);
        }
        Ok(Ack {
            sequence: origin.sequence,
            next_start,
            stop: !running,
            weights_version: self.weights_version,
            accepted,
            shared,
        })
    }

    /// Posts `statistics` from `from` to every other actor that has not left and was heard
    /// from lately (`training.share_statistics`); a silent actor's mailbox is emptied.
    fn share(&mut self, from: &str, statistics: Vec<NodeDelta>) {
        if !self.spec.config.training.share_statistics || statistics.is_empty() {
            return;
        }
        let statistics = Arc::new(statistics);
        for (id, actor) in &mut self.actors {
            if id == from {
                continue;
            }
            if actor.left || actor.last_seen.elapsed() > SILENT_ACTOR {
                actor.shared.take();
            } else if actor.shared.post(statistics.clone()) > 0 {
                tracing::debug!(experiment = %self.id, actor = %id, "the actor lags: old shared statistics dropped");
            }
        }
    }

    fn finish(&mut self, reason: Option<StopReason>) -> anyhow::Result<()> {
        // The learner's time ends here (or when the snapshot whose verdict ends it was
        // taken); the referee's last word comes once the actors have heard (`write_end`).
        if self.final_snapshot.is_none() {
            self.ended_seconds = Some(self.seconds());
        }
        (self.state, self.reason) = match reason {
            Some(r) if r.met() => (ExperimentState::Solved, r.name().to_string()),
            Some(r) => (ExperimentState::Stopped, r.name().to_string()),
            None => (ExperimentState::Stopped, StopReason::Stopped.name().to_string()),
        };
        tracing::info!(
            experiment = %self.id,
            state = self.state.name(),
            reason = %self.reason,
            episodes = self.learning.state.episodes,
            "experiment ended"
        );
        self.publish()?;
        self.end_unwritten = true;
        Ok(())
    }

    /// After the end, the referee's last word on the policy the run ends with, unless a
    /// verdict ended it: the verdict under way (which ends the run at its target if it met
    /// it), then one in place if episodes or training steps came since the last. Nothing to
    /// do when tried again (nothing counts after the end).
    fn judge_the_end(&mut self) -> anyhow::Result<()> {
        if let Some(judging) = self.judging.take() {
            if let Some(reason) = self.take_verdict(judging.wait()?) {
                (self.state, self.reason) = (ExperimentState::Solved, reason.name().to_string());
                tracing::info!(experiment = %self.id, reason = %self.reason, "the policy had met its target before the end");
            }
        }
        let (s, now) = (&self.learning.state, self.learning.counts());
        let changed = s.last_evaluation != s.episodes || self.last_judged.is_some_and(|judged| judged != now);
        if self.final_snapshot.is_none() && changed && !self.learning.valid_starts().is_empty() {
            self.sweep();
            self.learning.evaluate(&self.product, &self.tree)?;
            self.last_judged = Some(now);
            self.verdict_posted();
        }
        tracing::info!(experiment = %self.id, success_exact = self.learning.state.success_exact, "the run's policy judged");
        Ok(())
    }

    /// After the end: answers what waits for the loop first, so that the transports pass
    /// the end on at once (the shared-memory server forwards the last weights only once
    /// its episodes are answered), then has the policy judged (seconds on a 100×100 map,
    /// which the actors no longer wait for) and writes the final checkpoint and the
    /// run files, which takes a while on a large tree (about 0.2 s on the office world).
    fn write_end(&mut self, inbound: &mut mpsc::Receiver<Inbound>) -> anyhow::Result<()> {
        self.handle(std::iter::from_fn(|| inbound.try_recv().ok()).collect(), true)?;
        self.judge_the_end()?;
        let written = self.checkpoint().and_then(|()| self.write_run());
        // Without space, the end is written again on the next try.
        self.end_unwritten = !self.durable(written)?;
        Ok(())
    }

    /// The run files, as `learner train` writes them.
    fn write_run(&self) -> anyhow::Result<()> {
        // A run its verdict ended saves what was judged, and reports the search and the
        // simulator calls until its snapshot; its episodes are all those played (the log
        // and metrics.jsonl hold each).
        let extracted;
        let (table, net, counts) = match &self.final_snapshot {
            Some(snapshot) => (&snapshot.table, &snapshot.net, snapshot.counts),
            None => {
                extracted = PolicyTable::from_tree(&self.tree, self.spec.config.training.search.extraction);
                (&extracted, &self.learning.trainer.net, self.learning.counts())
            }
        };
        let s = &self.learning.state;
        let outcome = ltlzero::method::training::TrainingOutcome {
            episodes: s.episodes,
            successful_episodes: s.successful_episodes,
            train_seconds: self.seconds(),
            search_steps: counts.search_steps,
            simulator_calls: counts.simulator_calls,
            // The actors play throughout: their episodes take the whole run.
            seconds_episodes: self.seconds(),
            seconds_training: s.seconds_training,
            seconds_evaluation: s.seconds_evaluation,
            stop_reason: StopReason::from_name(&self.reason).unwrap_or(StopReason::Stopped),
            success_exact: s.success_exact,
            scoring: s.scoring,
            optimum: self.learning.optimum(),
            valid_starts: self.learning.valid_starts().to_vec(),
        };
        let parts = run_dir::RunParts {
            case: &self.case,
            config: &self.spec.config,
            product: &self.product,
            tree: &self.tree,
            table,
            net,
            encoder: self.learning.encoder(),
            outcome: &outcome,
            actors: self.joined,
        };
        run_dir::write_run(&self.dir, &parts, 0).map(|_| ())
    }

    /// One line of metrics.jsonl per episode, with the loss and evaluation since the last.
    fn write_metrics_line(&mut self, report: &EpisodeReport) -> anyhow::Result<()> {
        let record = ltlzero::method::training::EpisodeRecord {
            episode: self.learning.state.episodes,
            start: report.episode.start,
            success: report.episode.success,
            steps: report.episode.steps.len(),
            search_steps: report.episode.search_steps,
            simulator_calls: report.episode.simulator_calls,
            expansions: report.episode.expansions,
            loss: self.last_loss.take(),
            success_exact: self.last_exact.take(),
            seconds: self.seconds(),
        };
        self.metrics.push(&serde_json::to_vec(&record)?);
        Ok(())
    }

    fn flush_metrics(&mut self) -> anyhow::Result<()> {
        self.metrics.flush().with_context(|| format!("experiment {}: metrics.jsonl", self.id))
    }

    fn checkpoint(&mut self) -> anyhow::Result<()> {
        let started = Instant::now();
        self.flush_metrics()?;
        let checkpoint = Checkpoint {
            state: CheckpointState {
                learning: self.learning.state.clone(),
                weights_version: self.weights_version,
                log_records: self.log.records(),
                seconds: self.seconds(),
                dropped_episodes: self.dropped,
                state: self.state,
                reason: self.reason.clone(),
            },
            network: self.learning.trainer.net.to_bytes()?,
            optimizer: self.learning.trainer.net.optimizer_bytes()?,
            statistics: self.tree.snapshot(),
            buffer: self.learning.buffer().cloned().collect(),
        };
        checkpoint.write(&self.dir).with_context(|| format!("experiment {}: checkpoint", self.id))?;
        self.last_checkpoint = Instant::now();
        self.checkpointed_log = Some(self.log.records());
        // The log stays whole without compaction, only larger: a failure is not the
        // checkpoint's.
        if let Err(e) = self.log.compact(self.log.records()) {
            tracing::warn!(experiment = %self.id, error = format!("{e:#}"), "cannot compact the episode log");
        }
        crate::telemetry::INSTRUMENTS.checkpoint_seconds.observe(started.elapsed().as_secs_f64());
        Ok(())
    }

    fn status(&mut self) -> ExperimentStatus {
        let s = &self.learning.state;
        let (mark, episodes, steps) = self.rate_mark;
        let elapsed = mark.elapsed().as_secs_f64();
        if elapsed >= 2.0 {
            self.rates = ((s.episodes as u64 - episodes) as f64 / elapsed, (s.search_steps - steps) as f64 / elapsed);
            self.rate_mark = (Instant::now(), s.episodes as u64, s.search_steps);
        }
        let (fill, capacity) = self.learning.trainer.fill();
        let recent = Duration::from_secs(10);
        ExperimentStatus {
            experiment_id: self.id.clone(),
            case_name: self.spec.case_name.clone(),
            state: self.state,
            reason: match &self.stall {
                Some(stall) if self.state == ExperimentState::Running => stall.describe(),
                _ => self.reason.clone(),
            },
            episodes: s.episodes as u64,
            successful_episodes: s.successful_episodes as u64,
            success_exact: s.success_exact,
            optimum: self.learning.optimum(),
            weights_version: self.weights_version,
            actors: self.actors.values().filter(|a| a.last_seen.elapsed() < recent).count() as u32,
            episodes_per_second: self.rates.0,
            search_steps_per_second: self.rates.1,
            dropped_episodes: self.dropped,
            buffer_fill: fill as u64,
            buffer_capacity: capacity as u64,
            training_steps: s.training_steps,
            seconds: self.seconds(),
            actor_details: self
                .actors
                .iter()
                .map(|(id, a)| ActorStatus {
                    actor_run_id: id.clone(),
                    episodes: a.episodes,
                    lag_min: if a.episodes == 0 { 0 } else { a.lag_min },
                    lag_avg: a.lag_sum as f64 / a.episodes.max(1) as f64,
                    lag_max: a.lag_max,
                    idle_seconds: a.last_seen.elapsed().as_secs_f64(),
                })
                .collect(),
        }
    }
}
