//! An experiment as the hub holds it: the handle to its loop's thread (status, stop,
//! shutdown) and the launch that opens the engine and starts the thread.

use super::*;
use ltlzero::method::node_index::reserved_entries;

/// The request to end an experiment's loop, which also wakes it from waiting for messages.
#[derive(Default)]
pub(super) struct Shutdown {
    flag: AtomicBool,
    /// Also a stop request's wake-up.
    pub(super) wake: tokio::sync::Notify,
}

impl Shutdown {
    pub(super) fn request(&self) {
        self.flag.store(true, Ordering::SeqCst);
        // A permit is kept if the loop is not waiting yet, so the wake-up is never lost.
        self.wake.notify_one();
    }

    pub(super) fn requested(&self) -> bool {
        self.flag.load(Ordering::SeqCst)
    }
}

/// One moment of an experiment's course: what the dashboard's chart draws.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CoursePoint {
    /// Training seconds so far.
    pub seconds: f64,
    pub episodes: u64,
    /// The extracted policy's exact success at the last evaluation.
    pub success_exact: f64,
    pub episodes_per_second: f64,
}

/// A run as the dashboard draws it: the cells it visited, in order.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EpisodeView {
    /// (row, column) of the start and of every later cell.
    pub cells: Vec<[usize; 2]>,
    pub moves: usize,
    pub success: bool,
    /// The actor's run id, or what else played it.
    pub played_by: String,
}

impl EpisodeView {
    /// An episode an actor played.
    pub fn of(product: &Product, episode: &ltlzero::method::episode::Episode, actor: &str) -> EpisodeView {
        let mut cells: Vec<[usize; 2]> = episode.steps.iter().map(|s| position(product, s.state.world)).collect();
        if cells.is_empty() {
            let p = product.world().position(episode.start);
            cells.push([p.row, p.col]);
        }
        EpisodeView { cells, moves: episode.steps.len(), success: episode.success, played_by: actor.to_string() }
    }

    /// A sampled run of the extracted policy, played by the learner at an evaluation.
    pub fn of_rollout(product: &Product, run: &ltlzero::method::policy::Rollout, episodes: usize) -> EpisodeView {
        let cells = run.states.iter().map(|s| position(product, s.world)).collect();
        let played_by = format!("the policy after {episodes} episodes");
        EpisodeView { cells, moves: run.actions.len(), success: run.success, played_by }
    }
}

/// (row, column) of a world state's cell.
fn position(product: &Product, state: ltlzero::world::WorldState) -> [usize; 2] {
    let p = product.world().position(product.world().cell_of(state));
    [p.row, p.col]
}

/// An experiment's course since this learner started it or resumed it: a point a second
/// at most, thinned to every other point whenever it reaches [`Course::MAX_POINTS`], so
/// that it stays small however long the experiment runs.
#[derive(Default)]
struct Course {
    points: Vec<CoursePoint>,
    last: Option<Instant>,
    /// Seconds between points, doubled at each thinning.
    spacing: f64,
}

impl Course {
    const MAX_POINTS: usize = 512;

    fn record(&mut self, status: &ExperimentStatus) {
        let spacing = self.spacing.max(1.0);
        let due = self.last.is_none_or(|t| t.elapsed().as_secs_f64() >= spacing);
        let changed =
            self.points.last().is_none_or(|p| p.episodes != status.episodes || p.success_exact != status.success_exact);
        // Every change is due once the experiment has ended: its last point is its result.
        if !changed || !(due || status.state != ExperimentState::Running) {
            return;
        }
        self.last = Some(Instant::now());
        self.points.push(CoursePoint {
            seconds: status.seconds,
            episodes: status.episodes,
            success_exact: status.success_exact,
            episodes_per_second: status.episodes_per_second,
        });
        if self.points.len() >= Self::MAX_POINTS {
            let kept: Vec<CoursePoint> = self.points.iter().step_by(2).cloned().collect();
            self.points = kept;
            self.spacing = spacing * 2.0;
        }
    }
}

/// The loop's latest status and course, and a wake-up for whoever waits for the
/// experiment to end.
pub(super) struct StatusBoard {
    status: Mutex<ExperimentStatus>,
    course: Mutex<Course>,
    newest_episode: Mutex<Option<EpisodeView>>,
    policy_playback: Mutex<Option<EpisodeView>>,
    ended: std::sync::Condvar,
    /// The experiment has ended and the loop is writing its end (the policy's last
    /// verdict, the checkpoint, the run files), which it posts when done.
    ending: AtomicBool,
}

impl StatusBoard {
    fn new(status: ExperimentStatus) -> StatusBoard {
        let mut course = Course::default();
        course.record(&status);
        StatusBoard {
            status: Mutex::new(status),
            course: Mutex::new(course),
            newest_episode: Mutex::new(None),
            policy_playback: Mutex::new(None),
            ended: std::sync::Condvar::new(),
            ending: AtomicBool::new(false),
        }
    }

    pub(super) fn post_ending(&self) {
        self.ending.store(true, Ordering::SeqCst);
    }

    pub(super) fn post_episode(&self, view: EpisodeView) {
        *self.newest_episode.lock().expect("episode lock") = Some(view);
    }

    pub(super) fn post_playback(&self, view: EpisodeView) {
        *self.policy_playback.lock().expect("playback lock") = Some(view);
    }

    pub(super) fn post(&self, status: ExperimentStatus) {
        let ended = status.state != ExperimentState::Running;
        self.course.lock().expect("course lock").record(&status);
        *self.status.lock().expect("status lock") = status;
        if ended {
            self.ended.notify_all();
        }
    }
}

/// A running (or ended) experiment, as the hub holds it.
pub struct ExperimentHandle {
    pub link: ExperimentLink,
    /// (product state, time) entries its tables hold: what it weighs in the learner's
    /// memory budget.
    pub table_entries: usize,
    status: Arc<StatusBoard>,
    stop: Arc<AtomicBool>,
    shutdown: Arc<Shutdown>,
    thread: Mutex<Option<std::thread::JoinHandle<()>>>,
}

impl ExperimentHandle {
    /// Whether the experiment has ended and its end is being written (on a 100×100 map the
    /// policy's last verdict takes minutes), to be posted as the status once it is.
    pub fn ending(&self) -> bool {
        self.status.ending.load(Ordering::SeqCst)
    }

    pub fn status(&self) -> ExperimentStatus {
        let mut status = self.status.status.lock().expect("status lock").clone();
        let ended = self.thread.lock().expect("thread lock").as_ref().is_none_or(|t| t.is_finished());
        if ended && status.state == ExperimentState::Running && !self.shutdown.requested() {
            status.state = ExperimentState::Failed;
            status.reason = "the experiment loop ended unexpectedly (see the learner's log)".into();
        }
        status
    }

    /// The newest episode this learner took in, if any.
    pub fn newest_episode(&self) -> Option<EpisodeView> {
        self.status.newest_episode.lock().expect("episode lock").clone()
    }

    /// A sampled run of the policy at the last evaluation, if one has been made.
    pub fn policy_playback(&self) -> Option<EpisodeView> {
        self.status.policy_playback.lock().expect("playback lock").clone()
    }

    /// The experiment's course since this learner launched it, oldest first.
    pub fn course(&self) -> Vec<CoursePoint> {
        self.status.course.lock().expect("course lock").points.clone()
    }

    /// The status as soon as the experiment has ended, or after `timeout` while it runs.
    /// The loop signals its end; a loop that died without ending the experiment is seen
    /// within a tenth of a second.
    pub fn status_within(&self, timeout: Duration) -> ExperimentStatus {
        let deadline = Instant::now() + timeout;
        loop {
            let status = self.status();
            let left = deadline.saturating_duration_since(Instant::now());
            if status.state != ExperimentState::Running || left.is_zero() {
                return status;
            }
            let running = self.status.status.lock().expect("status lock");
            let slice = left.min(Duration::from_millis(100));
            let waited = self.status.ended.wait_timeout_while(running, slice, |s| s.state == ExperimentState::Running);
            drop(waited.expect("status lock"));
        }
    }

    /// Asks the loop to end the experiment (state `stopped`), waking it if it waits.
    pub fn request_stop(&self) {
        self.stop.store(true, Ordering::SeqCst);
        self.shutdown.wake.notify_one();
    }

    /// Asks the loop to checkpoint and end, without waiting: a learner with many
    /// experiments asks them all first, so that they end together.
    pub fn request_shutdown(&self) {
        self.shutdown.request();
    }

    /// Checkpoints and ends the loop without ending the experiment (it resumes when the
    /// learner restarts).
    pub fn shutdown(&self) {
        self.shutdown.request();
        if let Some(thread) = self.thread.lock().expect("thread lock").take() {
            let _ = thread.join();
        }
    }
}

/// Starts (or resumes, when `dir` holds a log or checkpoint) the experiment in `dir`.
pub fn launch(dir: &Path, spec: SpecFile, options: LoopOptions) -> anyhow::Result<ExperimentHandle> {
    let (inbound_tx, inbound) = mpsc::channel(INBOUND_CAPACITY);
    let budget = InboundBudget::new(options.inbound_bytes);
    let mut engine = Engine::open(dir, spec, options)?;
    let table_entries = reserved_entries(engine.product.states().saturating_mul(engine.spec.config.horizon));
    let (weights_tx, weights_rx) = watch::channel(engine.weights()?);
    engine.weights_tx = Some(weights_tx);
    let status = Arc::new(StatusBoard::new(engine.status()));
    let stop = Arc::new(AtomicBool::new(false));
    let shutdown = Arc::new(Shutdown::default());
    let link = ExperimentLink {
        experiment_id: engine.id.clone(),
        inbound: inbound_tx,
        budget,
        weights: weights_rx,
        mailboxes: engine.mailboxes.clone(),
    };
    let thread = {
        let (status, stop, shutdown) = (status.clone(), stop.clone(), shutdown.clone());
        std::thread::Builder::new()
            .name(format!("experiment-{}", engine.id))
            .spawn(move || engine.run(inbound, &status, &stop, &shutdown))?
    };
    Ok(ExperimentHandle { link, table_entries, status, stop, shutdown, thread: Mutex::new(Some(thread)) })
}
