//! `learner bench chaos`: a seeded soak of faults against a serving learner.
//!
//! `learner serve` runs with remote actors over gRPC (each in its own network namespace)
//! and local actors over shared memory, training one experiment after another, while a
//! schedule drawn from the seed SIGKILLs actors, SIGKILLs and restarts the learner, cuts
//! and restores actors' links, and fills the learner's disk (a small tmpfs) and frees it.
//! Every actor writes the episodes the learner acknowledged (`--acknowledged`). At the end
//! everything is stopped as a person would (SIGTERM), and the soak checks what must hold:
//! every acknowledged episode is in its experiment's log, no log is damaged, the last
//! experiment reached its target, no process or shared-memory file is left, the learner's
//! memory stayed under a bound, and no log shows a panic. It prints what it did, how long
//! each recovery took, and what held; it fails if anything did not.
//!
//! [`hosts`] makes the namespaces and the disk; [`audit`] reads what is checked.

mod audit;
mod hosts;

use crate::stats::median;
use anyhow::{Context, bail};
use hosts::{Hosts, SmallDisk};
use ltlzero::transport::grpc::{ClientOptions, LearnerClient};
use ltlzero::transport::protocol::{ExperimentState, ExperimentStatus, StartRequest};
use rand::{Rng, SeedableRng};
use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// What `learner bench chaos` was asked for.
pub struct ChaosOptions {
    pub minutes: f64,
    pub seed: u64,
    pub case: PathBuf,
    pub remote_actors: usize,
    pub local_actors: usize,
    pub settings: Vec<(String, String)>,
    pub disk_mib: u64,
    /// How long the last experiment may take to reach its target after the schedule.
    pub settle_seconds: f64,
    pub max_resident_mib: f64,
    pub work_dir: PathBuf,
}

const TOKEN: &str = "chaos-soak-token";
/// Every experiment's settings, under the user's `--set`: a stochastic world, and a target
/// it reaches in a few minutes of training, with no time budget to stop it first.
const SETTINGS: [(&str, &str); 4] =
    [("slip", "0.8"), ("horizon", "100"), ("target_fraction", "0.95"), ("max_seconds", "3600")];
const PORT: u16 = 50051;
/// Seconds between two actor kills: uniform in this range.
const ACTOR_KILL_GAP: (f64, f64) = (10.0, 30.0);
/// How long a link stays cut, and a disk full.
const CUT_SECONDS: (f64, f64) = (10.0, 25.0);
const FULL_SECONDS: f64 = 20.0;
/// How long SIGTERM may take to end a process before it counts as a failure.
const TERM_PATIENCE: Duration = Duration::from_secs(30);

/// A fault that is undone later: a cut link (of this actor slot) or the full disk.
#[derive(Clone, Copy, Debug)]
enum Undo {
    Link(usize),
    Disk,
}

#[derive(Clone, Copy, Debug)]
enum Fault {
    KillActor(usize),
    KillLearner,
    Cut { actor: usize, seconds: f64 },
    FillDisk,
}

/// The faults and their times (seconds from the start): an actor kill every 10–30 s, and
/// one learner kill and one link cut per four minutes and one full disk per twenty (at
/// least one of each), spread over slots of their own so that their recoveries can be
/// told apart.
fn schedule(seconds: f64, remote: usize, actors: usize, seed: u64, can_cut: bool, can_fill: bool) -> Vec<(f64, Fault)> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut faults = Vec::new();
    let mut t = rng.random_range(ACTOR_KILL_GAP.0..ACTOR_KILL_GAP.1);
    while t < seconds {
        faults.push((t, Fault::KillActor(rng.random_range(0..actors))));
        t += rng.random_range(ACTOR_KILL_GAP.0..ACTOR_KILL_GAP.1);
    }
    let per = |minutes: f64| ((seconds / 60.0 / minutes).round() as usize).max(1);
    let mut major = vec![Fault::KillLearner; per(4.0)];
    if can_cut && remote > 0 {
        for _ in 0..per(4.0) {
            let seconds = rng.random_range(CUT_SECONDS.0..CUT_SECONDS.1);
            major.push(Fault::Cut { actor: rng.random_range(0..remote), seconds });
        }
    }
    if can_fill {
        major.extend(std::iter::repeat_n(Fault::FillDisk, per(20.0)));
    }
    // Shuffled into equal slots, each fault in its slot's middle half.
    for i in (1..major.len()).rev() {
        major.swap(i, rng.random_range(0..=i));
    }
    let slot = seconds / major.len() as f64;
    for (i, fault) in major.into_iter().enumerate() {
        faults.push(((i as f64 + rng.random_range(0.25..0.75)) * slot, fault));
    }
    faults.sort_by(|a, b| a.0.total_cmp(&b.0));
    faults
}

/// One actor process slot: respawned whenever it is killed or exits.
struct ActorSlot {
    name: String,
    /// Its namespace's link number, for a remote actor.
    remote: Option<usize>,
    child: Option<Child>,
    acknowledged: PathBuf,
    log: PathBuf,
}

impl ActorSlot {
    fn acknowledged_bytes(&self) -> u64 {
        std::fs::metadata(&self.acknowledged).map_or(0, |m| m.len())
    }
}

/// A recovery being waited for: what it follows, since when, and the mark it must pass.
enum Recovery {
    /// A killed actor's replacement has an episode acknowledged.
    Actor { slot: usize, since: f64, bytes: u64 },
    /// The restarted learner answers its control plane, then acknowledges an episode.
    Learner { since: f64, serving: Option<f64>, bytes: u64 },
    /// A restored link's actor has an episode acknowledged.
    Link { slot: usize, since: f64, bytes: u64 },
    /// The full disk pauses the experiment; once freed, episodes are acknowledged again.
    Disk { since: f64, paused: Option<f64>, freed: Option<(f64, u64)> },
}

/// Recovery times, by fault.
#[derive(Default)]
struct Recoveries {
    actor: Vec<f64>,
    learner_serving: Vec<f64>,
    learner_training: Vec<f64>,
    link: Vec<f64>,
    disk_paused: Vec<f64>,
    disk_resumed: Vec<f64>,
}

struct Soak<'a> {
    options: &'a ChaosOptions,
    began: Instant,
    binary: PathBuf,
    hosts: Option<Hosts>,
    disk: Option<SmallDisk>,
    data: PathBuf,
    learner: Option<Child>,
    learner_logs: Vec<PathBuf>,
    actors: Vec<ActorSlot>,
    runtime: tokio::runtime::Runtime,
    control: ClientOptions,
    peak_learner_mib: f64,
    peak_actor_mib: f64,
    counts: [usize; 4],
    recoveries: Recoveries,
    waiting: Vec<Recovery>,
    problems: Vec<String>,
    /// Episodes found in the logs audited so far, and those experiments.
    logged: HashSet<audit::EpisodeId>,
    audited: HashSet<String>,
    /// Ended experiments to audit, with when they ended.
    ended: Vec<(String, f64)>,
    /// The experiments this soak started: a local actor may also join another learner's
    /// on this machine, whose acknowledgements are not this soak's to audit.
    started_ids: HashSet<String>,
}

impl Soak<'_> {
    fn now(&self) -> f64 {
        self.began.elapsed().as_secs_f64()
    }

    fn say(&self, what: impl std::fmt::Display) {
        println!("{:>8.1} s  {what}", self.now());
    }

    fn experiment_dir(&self, id: &str) -> PathBuf {
        self.data.join("experiments").join(id)
    }

    /// Reads the log of `id` into the audit, and removes the experiment's directory when
    /// it has ended (`remove`): an office-world experiment leaves about 30 MiB, and the soak
    /// runs dozens on a small disk that only its fill fault may fill.
    fn audit(&mut self, id: &str, remove: bool) {
        if !self.audited.insert(id.to_string()) {
            return;
        }
        let dir = self.experiment_dir(id);
        if let Err(e) = audit::logged(&dir, &mut self.logged) {
            self.problems.push(format!("damaged log: {e:#}"));
        } else if remove {
            let _ = std::fs::remove_dir_all(&dir);
        }
    }

    fn spawn_learner(&mut self) -> anyhow::Result<()> {
        let log = self.options.work_dir.join(format!("learner-{}.log", self.learner_logs.len()));
        let mut command = match &self.hosts {
            Some(hosts) => hosts.command(&hosts.learner_namespace(), &self.binary),
            None => Command::new(&self.binary),
        };
        let listen = if self.hosts.is_some() { format!("0.0.0.0:{PORT}") } else { format!("127.0.0.1:{PORT}") };
        command
            .args(["serve", "--listen", &listen, "--checkpoint-seconds", "5", "--data-dir"])
            .arg(&self.data)
            .env("LTLZERO_TOKEN", TOKEN);
        self.learner = Some(spawn(command, &log)?);
        self.learner_logs.push(log);
        Ok(())
    }

    fn spawn_actor(&mut self, slot: usize) -> anyhow::Result<()> {
        let actor = &self.actors[slot];
        let mut command = match (&self.hosts, actor.remote) {
            (Some(hosts), Some(k)) => hosts.command(&hosts.actor_namespace(k), &self.binary),
            _ => Command::new(&self.binary),
        };
        command.arg("actor");
        match actor.remote {
            Some(k) if self.hosts.is_some() => command.args(["--learner", &format!("http://198.18.{k}.1:{PORT}")]),
            Some(_) => command.args(["--learner", &format!("http://127.0.0.1:{PORT}")]),
            None => command.arg("--local"),
        };
        command
            .arg("--acknowledged")
            .arg(&actor.acknowledged)
            .env("LTLZERO_TOKEN", TOKEN)
            .env("RAYON_NUM_THREADS", "1");
        let child = spawn(command, &actor.log)?;
        self.actors[slot].child = Some(child);
        Ok(())
    }

    fn acknowledged_bytes(&self) -> u64 {
        self.actors.iter().map(ActorSlot::acknowledged_bytes).sum()
    }

    /// A control call with a deadline; `None` while the learner does not answer.
    fn call<T>(&self, call: impl AsyncFnOnce(&mut LearnerClient) -> anyhow::Result<T>) -> Option<T> {
        self.runtime.block_on(async {
            let answer = async {
                let mut client = LearnerClient::connect(&self.control).await?;
                call(&mut client).await
            };
            tokio::time::timeout(Duration::from_secs(5), answer).await.ok()?.ok()
        })
    }

    fn status(&self, id: &str) -> Option<ExperimentStatus> {
        self.call(async |c| Ok(c.status(Some(id)).await?)).and_then(|all| all.into_iter().next())
    }

    fn start_experiment(&self) -> Option<String> {
        let case = ltlzero::world::Case::load(&self.options.case).ok()?;
        let mut settings: Vec<(String, String)> = SETTINGS
            .iter()
            .filter(|(key, _)| !self.options.settings.iter().any(|(k, _)| k == key))
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        settings.extend(self.options.settings.iter().cloned());
        let request = StartRequest { case_toml: case.source, case_name: case.name, settings };
        self.call(async |c| Ok(c.start(&request).await?))
    }

    /// Inflicts `fault`; returns what must be undone, and when.
    fn inflict(&mut self, fault: Fault) -> anyhow::Result<Option<(f64, Undo)>> {
        let now = self.now();
        match fault {
            Fault::KillActor(slot) => {
                if let Some(mut child) = self.actors[slot].child.take() {
                    let pid = child.id();
                    let _ = child.kill();
                    let _ = child.wait();
                    self.say(format!("SIGKILL {} (pid {pid})", self.actors[slot].name));
                }
                self.counts[0] += 1;
                let bytes = self.actors[slot].acknowledged_bytes();
                self.spawn_actor(slot)?;
                self.waiting.push(Recovery::Actor { slot, since: now, bytes });
            }
            Fault::KillLearner => {
                if let Some(mut child) = self.learner.take() {
                    let pid = child.id();
                    let _ = child.kill();
                    let _ = child.wait();
                    self.say(format!("SIGKILL learner (pid {pid}); restarting it"));
                }
                self.counts[1] += 1;
                let bytes = self.acknowledged_bytes();
                self.spawn_learner()?;
                self.waiting.push(Recovery::Learner { since: now, serving: None, bytes });
            }
            Fault::Cut { actor, seconds } => {
                let hosts = self.hosts.as_ref().expect("cuts are scheduled with namespaces");
                hosts.set_link(actor + 1, false)?;
                self.counts[2] += 1;
                self.say(format!("cut the link of {} for {seconds:.0} s", self.actors[actor].name));
                return Ok(Some((now + seconds, Undo::Link(actor))));
            }
            Fault::FillDisk => {
                let disk = self.disk.as_ref().expect("fills are scheduled with a small disk");
                let bytes = disk.fill()?;
                self.counts[3] += 1;
                self.say(format!(
                    "filled the learner's disk ({:.1} MiB more) for {FULL_SECONDS:.0} s",
                    bytes as f64 / 1048576.0
                ));
                self.waiting.push(Recovery::Disk { since: now, paused: None, freed: None });
                return Ok(Some((now + FULL_SECONDS, Undo::Disk)));
            }
        }
        Ok(None)
    }

    /// Restores a cut link or frees the disk.
    fn restore(&mut self, undo: Undo) -> anyhow::Result<()> {
        let now = self.now();
        match undo {
            Undo::Disk => {
                self.disk.as_ref().expect("filled").free()?;
                self.say("freed the disk");
                let bytes = self.acknowledged_bytes();
                for recovery in &mut self.waiting {
                    if let Recovery::Disk { freed: freed @ None, .. } = recovery {
                        *freed = Some((now, bytes));
                    }
                }
            }
            Undo::Link(slot) => {
                self.hosts.as_ref().expect("cut").set_link(slot + 1, true)?;
                self.say(format!("restored the link of {}", self.actors[slot].name));
                let bytes = self.actors[slot].acknowledged_bytes();
                self.waiting.push(Recovery::Link { slot, since: now, bytes });
            }
        }
        Ok(())
    }

    /// Settles the recoveries that have happened, given the experiment's status.
    fn check_recoveries(&mut self, status: Option<&ExperimentStatus>) {
        let now = self.now();
        let total = self.acknowledged_bytes();
        let answered = status.is_some();
        let paused = status.is_some_and(|s| s.reason.contains("waiting for disk space"));
        let mut waiting = std::mem::take(&mut self.waiting);
        waiting.retain_mut(|recovery| match recovery {
            Recovery::Actor { slot, since, bytes } => {
                let done = self.actors[*slot].acknowledged_bytes() > *bytes;
                if done {
                    self.recoveries.actor.push(now - *since);
                }
                !done
            }
            Recovery::Learner { since, serving, bytes } => {
                if serving.is_none() && answered {
                    *serving = Some(now - *since);
                }
                let done = serving.is_some() && total > *bytes;
                if let (true, Some(serving)) = (done, serving) {
                    self.recoveries.learner_serving.push(*serving);
                    self.recoveries.learner_training.push(now - *since);
                }
                !done
            }
            Recovery::Link { slot, since, bytes } => {
                let done = self.actors[*slot].acknowledged_bytes() > *bytes;
                if done {
                    self.recoveries.link.push(now - *since);
                }
                !done
            }
            Recovery::Disk { since, paused: seen, freed } => {
                if seen.is_none() && paused {
                    *seen = Some(now - *since);
                }
                let done = matches!(freed, Some((_, bytes)) if total > *bytes);
                if let (true, Some((at, _))) = (done, freed) {
                    self.recoveries.disk_paused.extend(*seen);
                    self.recoveries.disk_resumed.push(now - *at);
                    if seen.is_none() {
                        self.problems.push("the full disk never showed as a pause in the experiment's status".into());
                    }
                }
                !done
            }
        });
        self.waiting = waiting;
    }

    fn sample_memory(&mut self) {
        if let Some(mib) = self.learner.as_ref().and_then(|c| audit::resident_mib(c.id())) {
            self.peak_learner_mib = self.peak_learner_mib.max(mib);
        }
        for actor in &self.actors {
            if let Some(mib) = actor.child.as_ref().and_then(|c| audit::resident_mib(c.id())) {
                self.peak_actor_mib = self.peak_actor_mib.max(mib);
            }
        }
    }

    /// Respawns processes that ended by themselves (a crash, or a refusal).
    fn respawn_exited(&mut self) -> anyhow::Result<()> {
        for slot in 0..self.actors.len() {
            let exited = self.actors[slot].child.as_mut().and_then(|c| c.try_wait().ok().flatten());
            if let Some(status) = exited {
                self.problems.push(format!("{} exited by itself ({status})", self.actors[slot].name));
                self.say(format!("{} exited by itself ({status}); starting it again", self.actors[slot].name));
                self.spawn_actor(slot)?;
            }
        }
        if let Some(status) = self.learner.as_mut().and_then(|c| c.try_wait().ok().flatten()) {
            self.problems.push(format!("the learner exited by itself ({status})"));
            self.say(format!("the learner exited by itself ({status}); starting it again"));
            self.spawn_learner()?;
        }
        Ok(())
    }

    /// SIGTERM, then waits; a process still there after [`TERM_PATIENCE`] is a problem.
    fn terminate(&mut self, mut child: Child, what: &str) -> f64 {
        let began = Instant::now();
        // SAFETY: kill has no memory-safety preconditions; the pid is our unreaped child.
        unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
        while began.elapsed() < TERM_PATIENCE {
            if let Ok(Some(_)) = child.try_wait() {
                return began.elapsed().as_secs_f64();
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        self.problems.push(format!("{what} did not end within {TERM_PATIENCE:?} of SIGTERM"));
        let _ = child.kill();
        let _ = child.wait();
        began.elapsed().as_secs_f64()
    }
}

/// Spawns `command` with stderr appended to `log`; it dies with this process.
fn spawn(mut command: Command, log: &Path) -> anyhow::Result<Child> {
    let err = std::fs::OpenOptions::new().create(true).append(true).open(log)?;
    command.stdin(Stdio::null()).stdout(Stdio::null()).stderr(err);
    crate::children::die_with_this_process(&mut command);
    command.spawn().with_context(|| format!("cannot start {:?}", command.get_program()))
}

fn summary(values: &[f64]) -> String {
    if values.is_empty() {
        return "-".into();
    }
    let max = values.iter().copied().fold(f64::NAN, f64::max);
    format!("{:.1} s / {:.1} s", median(values), max)
}

pub fn run(options: &ChaosOptions) -> anyhow::Result<()> {
    if options.remote_actors + options.local_actors == 0 {
        bail!("--remote-actors and --local-actors are both 0: nothing would play");
    }
    let _ = std::fs::remove_dir_all(&options.work_dir);
    std::fs::create_dir_all(&options.work_dir)
        .with_context(|| format!("{}: cannot create", options.work_dir.display()))?;
    let seconds = options.minutes * 60.0;
    let hosts = Hosts::make(options.remote_actors)
        .map_err(|e| println!("link cuts skipped: no network namespaces ({e:#}); remote actors use loopback"))
        .ok();
    let disk = SmallDisk::mount(&options.work_dir.join("disk"), options.disk_mib)
        .map_err(|e| println!("full disk skipped: no tmpfs ({e:#}); the data directory is on the work disk"))
        .ok();
    let data = options.work_dir.join("disk").join("data");
    let shm_before = audit::shared_memory_files();
    let control_host = if hosts.is_some() { "198.18.0.1" } else { "127.0.0.1" };
    let mut control = ClientOptions::new(format!("http://{control_host}:{PORT}"));
    control.token = Some(TOKEN.into());
    let mut actors = Vec::new();
    for k in 0..options.remote_actors + options.local_actors {
        let remote = (k < options.remote_actors).then_some(k + 1);
        let name = match remote {
            Some(n) => format!("remote actor {n}"),
            None => format!("local actor {}", k - options.remote_actors + 1),
        };
        let file = |what: &str| options.work_dir.join(format!("actor{k}.{what}"));
        actors.push(ActorSlot { name, remote, child: None, acknowledged: file("acknowledged"), log: file("log") });
    }
    let faults = schedule(seconds, options.remote_actors, actors.len(), options.seed, hosts.is_some(), disk.is_some());
    let mut soak = Soak {
        options,
        began: Instant::now(),
        binary: std::env::current_exe().context("cannot find this executable")?,
        hosts,
        disk,
        data,
        learner: None,
        learner_logs: Vec::new(),
        actors,
        runtime: tokio::runtime::Builder::new_current_thread().enable_all().build()?,
        control,
        peak_learner_mib: 0.0,
        peak_actor_mib: 0.0,
        counts: [0; 4],
        recoveries: Recoveries::default(),
        waiting: Vec::new(),
        problems: Vec::new(),
        logged: HashSet::new(),
        audited: HashSet::new(),
        ended: Vec::new(),
        started_ids: HashSet::new(),
    };
    println!(
        "chaos soak: {:.1} min, seed {}, {} remote and {} local actors, {} faults scheduled; work in {}",
        options.minutes,
        options.seed,
        options.remote_actors,
        options.local_actors,
        faults.len(),
        options.work_dir.display()
    );
    soak.spawn_learner()?;
    for slot in 0..soak.actors.len() {
        soak.spawn_actor(slot)?;
    }
    let mut faults = faults.into_iter().peekable();
    let mut restores: Vec<(f64, Undo)> = Vec::new();
    let (mut experiment, mut started, mut solved) = (None::<String>, 0usize, 0usize);
    let mut last_poll = f64::NEG_INFINITY;
    let mut solved_last = false;
    loop {
        let now = soak.now();
        while let Some(&(at, fault)) = faults.peek() {
            if at > now {
                break;
            }
            faults.next();
            restores.extend(soak.inflict(fault)?);
        }
        let (due, later): (Vec<_>, Vec<_>) = restores.iter().partition(|(at, _)| *at <= now);
        restores = later;
        for (_, undo) in due {
            soak.restore(undo)?;
        }
        soak.respawn_exited()?;
        if now - last_poll >= 1.0 {
            last_poll = now;
            soak.sample_memory();
            // The learner gives space back too (its episode log shrinks as it is compacted):
            // a full disk is kept full until it is freed.
            if restores.iter().any(|(_, undo)| matches!(undo, Undo::Disk)) {
                soak.disk.as_ref().expect("filled").fill()?;
            }
            // An actor records an acknowledgement after it arrives: audit a little later.
            let (due, later): (Vec<_>, Vec<_>) = soak.ended.drain(..).partition(|(_, at)| now - at >= 5.0);
            soak.ended = later;
            for (id, _) in due {
                soak.audit(&id, true);
            }
            let status = experiment.as_deref().and_then(|id| soak.status(id));
            soak.check_recoveries(status.as_ref());
            match (&experiment, &status) {
                (None, _) => {
                    experiment = soak.start_experiment();
                    if let Some(id) = &experiment {
                        started += 1;
                        soak.started_ids.insert(id.clone());
                        soak.say(format!("started experiment {id}"));
                    }
                }
                (Some(id), Some(s)) if s.state != ExperimentState::Running => {
                    let ended =
                        format!("experiment {id} ended: {} ({}), {} episodes", s.state.name(), s.reason, s.episodes);
                    soak.say(&ended);
                    solved_last = s.state == ExperimentState::Solved;
                    soak.ended.push((id.clone(), now));
                    if solved_last {
                        solved += 1;
                    } else {
                        soak.problems.push(ended);
                    }
                    experiment = None;
                    // Not while a fault is still to be undone: its recovery is part of the soak.
                    if now >= seconds && restores.is_empty() {
                        break;
                    }
                    solved_last = false;
                }
                _ => {}
            }
        }
        let schedule_done = faults.peek().is_none() && restores.is_empty();
        if schedule_done && now >= seconds + options.settle_seconds {
            soak.problems.push(format!(
                "the last experiment did not reach its target within {:.0} s of the schedule's end",
                options.settle_seconds
            ));
            break;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let settled = soak.now();
    // Once more, for the recoveries the last poll did not see.
    let status = experiment.as_deref().and_then(|id| soak.status(id));
    soak.check_recoveries(status.as_ref());
    for recovery in &soak.waiting {
        let what = match recovery {
            Recovery::Actor { slot, .. } => format!("{} after its kill", soak.actors[*slot].name),
            Recovery::Learner { .. } => "the learner after its kill".into(),
            Recovery::Link { slot, .. } => format!("{} after its link returned", soak.actors[*slot].name),
            Recovery::Disk { .. } => "the experiment after the disk was freed".into(),
        };
        soak.problems.push(format!("no recovery seen: {what}"));
    }

    // The end, as a person makes it: the actors, then the learner, by SIGTERM.
    let mut actor_ends = Vec::new();
    for slot in 0..soak.actors.len() {
        if let Some(child) = soak.actors[slot].child.take() {
            let name = soak.actors[slot].name.clone();
            actor_ends.push(soak.terminate(child, &name));
        }
    }
    let learner_end = match soak.learner.take() {
        Some(child) => soak.terminate(child, "the learner"),
        None => f64::NAN,
    };

    let files: Vec<PathBuf> = soak.actors.iter().map(|a| a.acknowledged.clone()).collect();
    let (mut acknowledged, broken_lines) = audit::acknowledged(&files);
    let all = acknowledged.len();
    acknowledged.retain(|(experiment, ..)| soak.started_ids.contains(experiment));
    let foreign = all - acknowledged.len();
    let left_to_audit: Vec<String> = std::fs::read_dir(soak.data.join("experiments"))
        .map(|entries| entries.flatten().map(|e| e.file_name().to_string_lossy().into_owned()).collect())
        .unwrap_or_default();
    for id in left_to_audit {
        soak.audit(&id, false);
    }
    let missing: Vec<_> = acknowledged.iter().filter(|id| !soak.logged.contains(*id)).collect();
    if let Some((e, r, s)) = missing.first() {
        soak.problems.push(format!(
            "{} acknowledged episodes are not in their logs (the first: experiment {e}, actor {r}, sequence {s})",
            missing.len()
        ));
    }
    let left: Vec<_> = audit::shared_memory_files().difference(&shm_before).cloned().collect();
    if let Some(first) = left.first() {
        soak.problems.push(format!(
            "{} shared-memory files were left behind (the first: {})",
            left.len(),
            first.display()
        ));
    }
    let logs: Vec<PathBuf> = soak.learner_logs.iter().chain(soak.actors.iter().map(|a| &a.log)).cloned().collect();
    let panics = audit::panics(&logs);
    soak.problems.extend(panics.iter().map(|p| format!("panic: {p}")));
    if soak.peak_learner_mib > options.max_resident_mib {
        soak.problems.push(format!(
            "the learner's resident memory reached {:.0} MiB, over the bound of {:.0} MiB",
            soak.peak_learner_mib, options.max_resident_mib
        ));
    }
    if !solved_last {
        soak.problems.push("the last experiment did not reach its target".into());
    }

    let r = &soak.recoveries;
    println!();
    println!("{:<14} {:>5}  recovery (median / max)", "fault", "count");
    println!("{:<14} {:>5}  an episode acknowledged again {}", "actor kills", soak.counts[0], summary(&r.actor));
    println!(
        "{:<14} {:>5}  serving again {}, an episode acknowledged again {}",
        "learner kills",
        soak.counts[1],
        summary(&r.learner_serving),
        summary(&r.learner_training)
    );
    println!(
        "{:<14} {:>5}  the actor's episodes acknowledged again {} after the link returned",
        "link cuts",
        soak.counts[2],
        summary(&r.link)
    );
    println!(
        "{:<14} {:>5}  paused (in ctl status) {} after filling; acknowledging again {} after freeing",
        "full disks",
        soak.counts[3],
        summary(&r.disk_paused),
        summary(&r.disk_resumed)
    );
    println!(
        "experiments: {started} started, {solved} reached their target; the soak ended at {settled:.0} s ({:.0} s after the schedule)",
        settled - seconds
    );
    println!("SIGTERM: the learner ended in {learner_end:.2} s, the actors in {} (median / max)", summary(&actor_ends));
    println!("peak resident memory: learner {:.0} MiB, an actor {:.0} MiB", soak.peak_learner_mib, soak.peak_actor_mib);
    println!(
        "acknowledged episodes in their logs: {} of {} ({} lines cut short by kills, not counted); {} episodes logged",
        acknowledged.len() - missing.len(),
        acknowledged.len(),
        broken_lines,
        soak.logged.len()
    );
    if foreign > 0 {
        println!(
            "{foreign} acknowledgements of experiments this soak did not start (another learner here), not audited"
        );
    }
    println!("shared-memory files left: {}; panics in {} logs: {}", left.len(), logs.len(), panics.len());
    if acknowledged.is_empty() {
        soak.problems.push("no episode was acknowledged at all".into());
    }
    drop(soak.hosts.take());
    drop(soak.disk.take());
    if soak.problems.is_empty() {
        println!("every invariant held");
        Ok(())
    } else {
        for problem in &soak.problems {
            println!("FAILED: {problem}");
        }
        bail!("{} invariants did not hold (see above)", soak.problems.len())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Twenty minutes give what the soak promises: at least 50 actor kills, 5 learner
    /// kills, 5 cuts and a full disk; the same seed gives the same schedule.
    #[test]
    fn a_twenty_minute_schedule_has_every_fault_the_bar_asks_for() {
        let faults = schedule(1200.0, 2, 3, 7, true, true);
        let count = |f: fn(&Fault) -> bool| faults.iter().filter(|(_, x)| f(x)).count();
        assert!(count(|f| matches!(f, Fault::KillActor(_))) >= 50);
        assert_eq!(count(|f| matches!(f, Fault::KillLearner)), 5);
        assert_eq!(count(|f| matches!(f, Fault::Cut { .. })), 5);
        assert_eq!(count(|f| matches!(f, Fault::FillDisk)), 1);
        assert!(faults.windows(2).all(|w| w[0].0 <= w[1].0) && faults.iter().all(|(t, _)| *t < 1200.0));
        let again = schedule(1200.0, 2, 3, 7, true, true);
        assert_eq!(format!("{faults:?}"), format!("{again:?}"));
        let short = schedule(120.0, 2, 3, 7, false, false);
        assert!(short.iter().all(|(_, f)| matches!(f, Fault::KillActor(_) | Fault::KillLearner)));
    }
}
