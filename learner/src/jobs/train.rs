//! Training a run of ours: train, evaluate and save it — in this process (`--actors 0`),
//! or with a learner loop here and actor processes over shared memory. `learner train`
//! and the paper suite run it.

use super::cases::load_case;
use crate::cli::{TaskArgs, TrainArgs};
use crate::experiment::{self, INITIAL_WEIGHTS, LoopOptions, SpecFile};
use crate::run_dir::{RunConfig, RunParts, Summary, read_json, remove_present, write_json, write_run};
use anyhow::{Context, ensure};
use indicatif::ProgressBar;
use ltlzero::method::training::{EpisodeRecord, train_from};
use ltlzero::transfer::TransferredNetwork;
use ltlzero::transport::protocol::ExperimentState;
use ltlzero::transport::shm::ShmServer;
use ltlzero::world::Case;
use std::io::Write;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Validated `train` flags.
pub struct TrainRequest {
    case: Case,
    pub(crate) config: RunConfig,
    pub(crate) out: PathBuf,
    pub(crate) json: bool,
    pub(crate) online_runs: usize,
    actors: usize,
    /// The weights the network starts from (`--init`), as safetensors bytes.
    initial: Option<Vec<u8>>,
    /// No progress bar or progress log (when a caller shows its own).
    quiet: bool,
}

impl TrainRequest {
    pub fn new(args: &TrainArgs) -> anyhow::Result<TrainRequest> {
        let TrainArgs {
            task,
            seed,
            preset,
            max_episodes,
            max_seconds,
            target,
            out,
            settings,
            json,
            online_runs,
            actors,
            init,
        } = args;
        task.check()?;
        let TaskArgs { case, slip, horizon } = task;
        if let Some(s) = max_seconds {
            ensure!(*s > 0.0, "--max-seconds {s}: must be positive");
        }
        if let Some(f) = target {
            ensure!(*f > 0.0 && *f <= 1.0, "--target {f}: a fraction of the optimum in (0, 1]");
        }
        let actors = crate::cli::local_actors_flag(*actors)?;
        ensure!(actors == 0 || *online_runs == 0, "--online-runs needs the single-process trainer (--actors 0)");
        let case = load_case(case)?;
        // The flags are settings too, applied before --set.
        let mut all = vec![("preset".to_string(), crate::cli::preset_name(*preset).to_string())];
        let flags = [
            ("slip", slip.map(|v| v.to_string())),
            ("horizon", horizon.map(|v| v.to_string())),
            ("seed", Some(seed.to_string())),
            ("max_episodes", max_episodes.map(|v| v.to_string())),
            ("max_seconds", max_seconds.map(|v| v.to_string())),
            ("target_fraction", target.map(|v| v.to_string())),
        ];
        all.extend(flags.into_iter().filter_map(|(k, v)| Some((k.to_string(), v?))));
        all.extend(settings.iter().cloned());
        let mut config = RunConfig::build(&case, &all).map_err(|e| anyhow::anyhow!("invalid settings: {e}"))?;
        let initial = init.as_deref().map(|dir| start_from(dir, &case, &mut config)).transpose()?;
        let out = out.clone().unwrap_or_else(|| {
            PathBuf::from("runs").join(format!(
                "{}-{}-p{}-T{}-s{}",
                case.name,
                config.preset.name(),
                config.slip,
                config.horizon,
                config.training.seed
            ))
        });
        Ok(TrainRequest { case, config, out, json: *json, online_runs: *online_runs, actors, initial, quiet: false })
    }

    /// The same request without progress output.
    pub(crate) fn quiet(self) -> TrainRequest {
        TrainRequest { quiet: true, ..self }
    }
}

/// The weights of the network of the run in `dir`, for `case`, with the network settings
/// that read them put into `config`; refused, saying why, where they cannot read the case.
fn start_from(dir: &std::path::Path, case: &Case, config: &mut RunConfig) -> anyhow::Result<Vec<u8>> {
    let trained = TransferredNetwork::load(dir, case, Some(config.slip), Some(config.horizon))?;
    let time_aware = trained.training.search.time_aware;
    ensure!(
        time_aware == config.training.search.time_aware,
        "--init {}: its network {} the time left and this run's would not (search.time_aware = {time_aware} there)",
        dir.display(),
        if time_aware { "reads" } else { "does not read" }
    );
    let network = &mut config.training.network;
    let (learning_rate, l2) = (network.learning_rate, network.l2);
    *network = trained.training.network.clone();
    (network.learning_rate, network.l2) = (learning_rate, l2);
    config.started_from = Some(dir.display().to_string());
    Ok(trained.net.to_bytes()?)
}

fn progress_bar(max_episodes: usize) -> ProgressBar {
    super::progress::bar(max_episodes as u64, "{spinner} episode {pos}/{len} {elapsed_precise} {msg}")
}

/// Reports progress on the bar, or (without a terminal) as a log line every 5 s.
struct Progress {
    bar: ProgressBar,
    last_log: f64,
    max_seconds: f64,
}

impl Progress {
    fn new(training: &ltlzero::method::config::TrainingConfig, quiet: bool) -> Progress {
        let bar = if quiet { ProgressBar::hidden() } else { progress_bar(training.max_episodes) };
        Progress { bar, last_log: if quiet { f64::INFINITY } else { 0.0 }, max_seconds: training.max_seconds }
    }

    /// The line: successful episodes, the policy's exact success beside the optimum (where
    /// known), episodes a second and the time budget left.
    fn show(&mut self, episodes: u64, successful: u64, exact: Option<f64>, optimum: Option<f64>, seconds: f64) {
        self.bar.set_position(episodes);
        let exact = match (exact, optimum) {
            (Some(e), Some(o)) => format!(", policy {:.1}% (optimum {:.1}%)", 100.0 * e, 100.0 * o),
            (Some(e), None) => format!(", policy {:.1}%", 100.0 * e),
            _ => String::new(),
        };
        let rate = episodes as f64 / seconds.max(1e-3);
        let left = (self.max_seconds - seconds).max(0.0);
        let left = if self.max_seconds.is_finite() { format!(", {left:.0} s left") } else { String::new() };
        self.bar.set_message(format!("{successful} successful{exact}, {rate:.1} episodes/s{left}"));
        if self.bar.is_hidden() && seconds - self.last_log >= 5.0 {
            self.last_log = seconds;
            tracing::info!(episode = episodes, successful, seconds = format!("{seconds:.1}"), "training{exact}{left}");
        }
    }
}

/// Trains as requested and writes the run directory.
pub fn train_and_save(request: &TrainRequest) -> anyhow::Result<Summary> {
    if request.actors == 0 { run_here(request) } else { run_with_actors(request) }
}

fn run_here(request: &TrainRequest) -> anyhow::Result<Summary> {
    let TrainRequest { case, config, out, online_runs, quiet, initial, .. } = request;
    let product = config.product(case)?;
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create the run directory", out.display()))?;
    let mut metrics = std::io::BufWriter::new(
        std::fs::File::create(out.join("metrics.jsonl")).with_context(|| format!("{}: cannot write", out.display()))?,
    );
    let mut progress = Progress::new(&config.training, *quiet);
    let mut successes = 0;
    let mut write_error = None;
    let (model, outcome) = train_from(
        &product,
        config.horizon,
        config.semantics,
        &config.training,
        initial.as_deref(),
        &mut |record: &EpisodeRecord| {
            successes += u64::from(record.success);
            progress.show(record.episode as u64, successes, record.success_exact, None, record.seconds);
            if let Err(e) = serde_json::to_writer(&mut metrics, record)
                .map_err(anyhow::Error::from)
                .and_then(|()| Ok(writeln!(metrics)?))
            {
                write_error.get_or_insert(e);
            }
        },
    )?;
    progress.bar.finish_and_clear();
    if let Some(e) = write_error {
        return Err(e.context(format!("{}: cannot write metrics.jsonl", out.display())));
    }
    metrics.flush()?;
    write_run(out, &RunParts::trained_here(case, config, &product, &model, &outcome), *online_runs)
}

/// What a local run concludes once every actor process has exited. Actors leave as soon
/// as the end is broadcast, which is before the loop has judged the policy, written the run
/// files and posted the end: it gets `grace` to end, and as long as it takes once it is
/// writing the end; an experiment still running then has lost its actors.
fn once_actors_left(
    handle: &experiment::ExperimentHandle,
    grace: Duration,
) -> anyhow::Result<ltlzero::transport::protocol::ExperimentStatus> {
    let mut status = handle.status_within(grace);
    while status.state == ExperimentState::Running && handle.ending() {
        status = handle.status_within(Duration::from_secs(1));
    }
    if status.state != ExperimentState::Running {
        return Ok(status);
    }
    handle.request_stop();
    Err(anyhow::anyhow!("every actor exited before training ended (run with LTLZERO_ACTOR_LOG=info)"))
}

/// Child processes that are killed when dropped (also when training fails).
pub(crate) struct Children(pub(crate) Vec<Child>);

impl Drop for Children {
    fn drop(&mut self) {
        for child in &mut self.0 {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

/// Starts `count` local actor processes of `experiment_id` over shared memory, one core each.
fn spawn_local_actors(experiment_id: &str, count: usize) -> anyhow::Result<Children> {
    // This executable runs the actor too (a hidden subcommand): no version skew.
    let binary = std::env::current_exe().context("cannot find this executable to start actors")?;
    let mut children = Children(Vec::new());
    for _ in 0..count {
        let mut command = Command::new(&binary);
        command
            .args(["actor", "--local", "--experiment", experiment_id, "--exit-when-done"])
            .env("RAYON_NUM_THREADS", "1")
            .env("RUST_LOG", std::env::var("LTLZERO_ACTOR_LOG").unwrap_or_else(|_| "warn".into()))
            .stdin(Stdio::null())
            .stdout(Stdio::null());
        crate::children::die_with_this_process(&mut command);
        let child = command.spawn().with_context(|| format!("cannot start an actor ({})", binary.display()))?;
        children.0.push(child);
    }
    Ok(children)
}

/// Sets the flag on Ctrl-C or SIGTERM.
fn on_interrupt(flag: Arc<AtomicBool>) {
    std::thread::spawn(move || {
        let runtime = tokio::runtime::Builder::new_current_thread().enable_io().build().expect("a runtime");
        runtime.block_on(crate::signals::stop_signal());
        flag.store(true, Ordering::SeqCst);
    });
}

/// An experiment whose learner loop runs in this process, with local actor processes
/// over shared memory: what `train --actors N` and `bench scaling` run.
pub(crate) struct LocalRun {
    pub(crate) handle: experiment::ExperimentHandle,
    pub(crate) children: Children,
    shm: ShmServer,
}

impl LocalRun {
    /// Launches the experiment in `dir`, its shared-memory server and `actors` actors.
    pub(crate) fn start(dir: &std::path::Path, spec: SpecFile, actors: usize) -> anyhow::Result<LocalRun> {
        let id = spec.experiment_id.clone();
        // The server subscribes and the actors start while the loop opens.
        ltlzero::transport::shm::clean_up_dead_nodes();
        let (shm, link_tx) = ShmServer::start(&id)?;
        let children = spawn_local_actors(&id, actors)?;
        let handle = experiment::launch(dir, spec, LoopOptions::default())?;
        let _ = link_tx.send(handle.link.clone());
        Ok(LocalRun { handle, children, shm })
    }

    /// Ends it all: actors get `grace` to exit after their `stop` acknowledgement and are
    /// killed then; the experiment is stopped if still running, checkpointed, its loop and
    /// the shared-memory server ended.
    pub(crate) fn finish(mut self, grace: Duration) -> anyhow::Result<()> {
        let deadline = Instant::now() + grace;
        while Instant::now() < deadline && self.children.0.iter_mut().any(|c| matches!(c.try_wait(), Ok(None))) {
            std::thread::sleep(Duration::from_millis(2));
        }
        drop(self.children);
        let shm = self.shm.stop();
        self.handle.request_stop();
        self.handle.shutdown();
        Ok(shm?)
    }
}

fn run_with_actors(request: &TrainRequest) -> anyhow::Result<Summary> {
    let TrainRequest { case, config, out, actors, quiet, initial, .. } = request;
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create the run directory", out.display()))?;
    // A fresh run: no log, checkpoint or initial weights of an earlier run in this directory.
    let earlier = ["episodes.log", "checkpoint", "checkpoint.old", "metrics.jsonl", "summary.json", INITIAL_WEIGHTS];
    remove_present(out, &earlier)?;
    if let Some(weights) = initial {
        let path = out.join(INITIAL_WEIGHTS);
        std::fs::write(&path, weights).with_context(|| format!("{}: cannot write", path.display()))?;
    }
    let experiment_id = format!("{}-{:08x}", case.name.replace('_', "-"), rand::random::<u32>());
    let spec = SpecFile {
        experiment_id: experiment_id.clone(),
        case_name: case.name.clone(),
        case_toml: case.source.clone(),
        config: config.clone(),
    };
    write_json(out, "spec.json", &spec)?;
    let mut run = LocalRun::start(out, spec, *actors)?;
    let interrupted = Arc::new(AtomicBool::new(false));
    on_interrupt(interrupted.clone());
    let handle = &run.handle;
    if !quiet {
        tracing::info!(experiment = %experiment_id, actors, "training with local actors over shared memory");
    }
    let mut progress = Progress::new(&config.training, *quiet);
    let started = Instant::now();
    let result = loop {
        let status = handle.status_within(Duration::from_millis(20));
        let optimum = Some(status.optimum);
        progress.show(status.episodes, status.successful_episodes, Some(status.success_exact), optimum, status.seconds);
        if status.state != ExperimentState::Running {
            break Ok(status);
        }
        // Said and asked once: the run goes on until its loop sees the stop, which an
        // evaluation of a big world can hold up for minutes.
        if interrupted.swap(false, Ordering::SeqCst) {
            tracing::warn!("interrupted: stopping the experiment");
            handle.request_stop();
        }
        let exited = run.children.0.iter_mut().filter_map(|c| c.try_wait().ok().flatten()).count();
        if exited == run.children.0.len() && started.elapsed() > Duration::from_secs(1) {
            break once_actors_left(handle, Duration::from_secs(5));
        }
    };
    progress.bar.finish_and_clear();
    run.finish(Duration::from_secs(5))?;
    let status = result?;
    anyhow::ensure!(status.state != ExperimentState::Failed, "training failed: {}", status.reason);
    // A train run never resumes (it starts afresh), so its checkpoint (the merged statistics,
    // tens of MB on a 50×50 map) is dead weight; the compacted episode log stays.
    remove_present(out, &["checkpoint", "checkpoint.old"])?;
    read_json(out, "summary.json")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiment::tests::experiment;

    /// Actors leave as soon as the end is broadcast, before the loop has posted it: a run
    /// whose actors have all gone succeeds once the end arrives (it used to fail at once),
    /// and fails only if the experiment goes on without them.
    #[test]
    fn a_run_whose_actors_left_before_the_end_was_posted_succeeds() {
        let (handle, dir) = experiment("left-at-the-end", true);
        std::thread::scope(|scope| {
            scope.spawn(|| {
                std::thread::sleep(Duration::from_millis(200));
                handle.request_stop();
            });
            let status = once_actors_left(&handle, Duration::from_secs(10)).unwrap();
            assert_eq!(status.state, ExperimentState::Stopped);
        });
        handle.shutdown();
        let (handle, other) = experiment("left-while-running", true);
        let error = once_actors_left(&handle, Duration::from_millis(100)).unwrap_err();
        assert!(error.to_string().contains("every actor exited"), "{error}");
        assert_eq!(handle.status_within(Duration::from_secs(10)).state, ExperimentState::Stopped, "and it is stopped");
        handle.shutdown();
        for dir in [dir, other] {
            let _ = std::fs::remove_dir_all(dir);
        }
    }
}
