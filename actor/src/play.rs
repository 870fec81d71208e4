//! One session of an actor: join, play the experiment's episodes with the weights the
//! learner broadcasts, send each with the statistics it gained and absorb what the other
//! actors gained, until the learner says stop or the link fails.

use anyhow::Context;
use ltlzero::method::config::Backup;
use ltlzero::method::episode::EpisodeGenerator;
use ltlzero::method::search::{NodeDelta, SearchTree};
use ltlzero::network::PolicyValueNet;
use ltlzero::transport::grpc::{ClientOptions, GrpcActorLink};
use ltlzero::transport::protocol::{EpisodeOrigin, EpisodeReport, JoinRequest, ToActor, WeightsUpdate, Welcome};
use ltlzero::transport::shm::{ShmActorLink, served_experiments};
use ltlzero::transport::{ActorLink, LinkError};
use ltlzero::world::Case;
use std::collections::VecDeque;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Where the learner is, and the experiment to join (none: any running one).
pub enum Target {
    Grpc(ClientOptions, Option<String>),
    Local(Option<String>),
}

impl Target {
    pub fn from_args(args: &super::RunArgs) -> anyhow::Result<Target> {
        if args.local {
            return Ok(Target::Local(args.experiment.clone()));
        }
        let url = args.learner.clone().context("give --learner URL or --local")?;
        let mut options = ClientOptions::new(url);
        options.token = args.token.clone();
        options.tls_domain = args.tls_domain.clone();
        if let Some(ca) = &args.tls_ca {
            options.tls_ca_pem = Some(std::fs::read(ca).with_context(|| format!("{}: cannot read", ca.display()))?);
        }
        Ok(Target::Grpc(options, args.experiment.clone()))
    }
}

/// How long an actor with no credit waits for the learner before giving up the link.
const SILENCE: Duration = Duration::from_secs(30);

fn fatal(e: impl std::fmt::Display) -> LinkError {
    LinkError::Refused(e.to_string())
}

/// Connects and joins. Over shared memory without an experiment named, it tries the
/// experiments served on this machine, the newest id first, until one welcomes it (an
/// ended one refuses).
fn join(target: &Target, run_id: &str) -> Result<(Box<dyn ActorLink>, Welcome), LinkError> {
    let request = |experiment_id: Option<String>| JoinRequest { experiment_id, actor_run_id: run_id.to_string() };
    match target {
        Target::Grpc(options, experiment) => {
            let mut link = GrpcActorLink::connect(options)?;
            let welcome = link.join(&request(experiment.clone()))?;
            Ok((Box::new(link), welcome))
        }
        Target::Local(Some(id)) => {
            let mut link = ShmActorLink::open(id, run_id)?;
            let welcome = link.join(&request(Some(id.clone())))?;
            Ok((Box::new(link), welcome))
        }
        Target::Local(None) => {
            for id in served_experiments().into_iter().rev() {
                let mut link = ShmActorLink::open(&id, run_id)?;
                match link.join(&request(Some(id.clone()))) {
                    Ok(welcome) => return Ok((Box::new(link), welcome)),
                    Err(LinkError::Refused(reason) | LinkError::Ended(reason)) => {
                        tracing::debug!(experiment = %id, %reason, "not joined")
                    }
                    Err(e) => return Err(e),
                }
            }
            Err(LinkError::NoExperiment("no running experiment is served on this machine over shared memory".into()))
        }
    }
}

/// `--acknowledged`: the episodes the learner acknowledged as logged, a line each.
pub struct AckAudit {
    file: std::fs::File,
}

impl AckAudit {
    pub fn open(path: &std::path::Path) -> anyhow::Result<AckAudit> {
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .with_context(|| format!("{}: cannot open for appending", path.display()))?;
        Ok(AckAudit { file })
    }

    /// One line per write, so that lines of actors sharing the file do not mix.
    fn record(&mut self, experiment: &str, run_id: &str, sequence: u64) -> Result<(), LinkError> {
        use std::io::Write;
        self.file
            .write_all(format!("{experiment} {run_id} {sequence}\n").as_bytes())
            .map_err(|e| fatal(format!("--acknowledged: {e}")))
    }
}

/// Plays until the experiment ends (`Ok`) or the link fails.
pub fn session(target: &Target, run_id: &str, mut audit: Option<&mut AckAudit>) -> Result<(), LinkError> {
    let (mut link, welcome) = join(target, run_id)?;
    let spec = welcome.spec;
    let config = &spec.config;
    let snapshot = welcome.snapshot.len();
    tracing::info!(experiment = %spec.experiment_id, case = %spec.case_name, actor = run_id, snapshot, "joined");
    let case = Case::parse(&spec.case_toml, &format!("{}.toml", spec.case_name), &spec.case_name).map_err(fatal)?;
    let product = config.product(&case).map_err(fatal)?;
    let seed = rand::random::<u64>();
    let mut generator = EpisodeGenerator::new(
        &product,
        config.horizon,
        config.semantics,
        config.training.search.clone(),
        config.training.network.task,
        seed,
    );
    generator.tree_mut().track_deltas(config.training.search.backup);
    let search = &config.training.search;
    let bellman = (search.backup == Backup::Bellman).then_some((search.success_reward, search.failure_value));
    // What the other actors found before this one joined.
    absorb(generator.tree_mut(), &welcome.snapshot, bellman);
    let net = PolicyValueNet::new(generator.encoder().shape(), &config.training.network, seed).map_err(fatal)?;
    let mut state = State {
        net,
        version: 0,
        starts: welcome.starts.into(),
        stop: false,
        shared: Vec::new(),
        acknowledged: Vec::new(),
    };
    state.load(&welcome.weights)?;
    let mut sequence = 0;
    let mut reports = StatisticsSchedule::new(&config.training);
    loop {
        while let Some(message) = link.recv(Duration::ZERO)? {
            state.apply(message)?;
        }
        if let Some(audit) = audit.as_deref_mut() {
            for sequence in state.acknowledged.drain(..) {
                audit.record(&spec.experiment_id, run_id, sequence)?;
            }
        }
        for report in state.shared.drain(..) {
            absorb(generator.tree_mut(), &report, bellman);
        }
        if state.stop {
            tracing::info!(experiment = %spec.experiment_id, episodes = sequence, "the learner says stop");
            return Ok(());
        }
        if super::stop_requested() {
            return Ok(());
        }
        let Some(start) = state.starts.pop_front() else {
            // Every credit is out: wait for an acknowledgement (backpressure).
            let waiting = Instant::now();
            loop {
                if let Some(message) = link.recv(Duration::from_secs(1))? {
                    state.apply(message)?;
                    break;
                }
                if super::stop_requested() {
                    return Ok(());
                }
                if waiting.elapsed() > SILENCE {
                    return Err(LinkError::Transient(format!("no acknowledgement from the learner in {SILENCE:?}")));
                }
            }
            continue;
        };
        // A start is a cell index the world and search index by: one from a faulty or
        // hostile learner ends the session rather than the process.
        if !product.world().starts().contains(&start) {
            return Err(fatal(format!("the learner handed out cell {start}, which is no start of this case")));
        }
        // What arrives mid-episode: other actors' statistics (pushed, or with an
        // acknowledgement) join the search at once, the rest waits for the episode's end,
        // unless it ends the session.
        let (mut arrived, mut failed) = (Vec::new(), None);
        let played = generator
            .run_unless(start, &state.net, &mut |tree| loop {
                if super::stop_requested() {
                    return true;
                }
                match link.recv(Duration::ZERO) {
                    Ok(Some(mut message)) => {
                        for report in take_shared(&mut message) {
                            absorb(tree, &report, bellman);
                        }
                        let ends = ends_session(&message);
                        arrived.push(message);
                        if ends {
                            return true;
                        }
                    }
                    Ok(None) => return false,
                    Err(e) => {
                        failed = Some(e);
                        return true;
                    }
                }
            })
            .map_err(fatal)?;
        if let Some(e) = failed {
            return Err(e);
        }
        for message in arrived {
            state.apply(message)?;
        }
        let Some(episode) = played else { continue };
        generator.grow_exploration();
        let statistics = if reports.due() { generator.tree_mut().take_deltas() } else { Vec::new() };
        let origin = EpisodeOrigin {
            experiment_id: spec.experiment_id.clone(),
            actor_run_id: run_id.to_string(),
            sequence,
            weights_version: state.version,
        };
        let instruments = &*crate::telemetry::INSTRUMENTS;
        instruments.episodes.inc();
        instruments.successful_episodes.inc_by(u64::from(episode.success));
        instruments.search_steps.inc_by(episode.search_steps);
        instruments.simulator_calls.inc_by(episode.simulator_calls);
        instruments.network_evaluations.inc_by(episode.expansions);
        instruments.weights_version.set(state.version as i64);
        link.send(EpisodeReport { origin, episode, statistics })?;
        sequence += 1;
    }
}

/// The other actors' statistics a message carries, taken out of it.
fn take_shared(message: &mut ToActor) -> Vec<Arc<Vec<NodeDelta>>> {
    match message {
        ToActor::Ack(ack) => std::mem::take(&mut ack.shared),
        ToActor::Shared(reports) => std::mem::take(reports),
        _ => Vec::new(),
    }
}

/// Whether a message ends the session: the experiment's end, or a refusal.
fn ends_session(message: &ToActor) -> bool {
    match message {
        ToActor::Ack(ack) => ack.stop,
        ToActor::Weights(update) => update.last,
        ToActor::Refused(_) | ToActor::Ended(_) => true,
        ToActor::Welcome(_) | ToActor::Shared(_) => false,
    }
}

/// Merges other actors' statistics into this actor's tree. They only speed the search up:
/// a bad report is skipped, not fatal.
fn absorb(tree: &mut SearchTree, report: &[NodeDelta], bellman: Option<(f32, f32)>) {
    match tree.absorb(report, bellman) {
        Ok(0) => {}
        Ok(skipped) => tracing::debug!(skipped, "shared statistics for nodes this actor never saw"),
        Err(e) => tracing::warn!(error = %e, "left out shared statistics"),
    }
}

/// When an episode carries the statistics gained since the previous report: every
/// `statistics_every`-th episode, or the first one `statistics_max_seconds` after it.
/// The batch starts at one episode and grows by one every [`RAMP`] episodes: the learner
/// evaluates a tenth of the episodes apart (at least `evaluate_every`), so early in a run,
/// when evaluations are a few episodes apart, a batch would hide a large part of what an
/// evaluation should see; short runs would then need more episodes to stop.
struct StatisticsSchedule {
    every: usize,
    max_wait: Duration,
    played: usize,
    unreported: usize,
    last_report: Instant,
}

/// Episodes an actor plays before its statistics batch grows by one.
const RAMP: usize = 16;

impl StatisticsSchedule {
    fn new(config: &ltlzero::method::config::TrainingConfig) -> StatisticsSchedule {
        StatisticsSchedule {
            every: config.statistics_every.max(1),
            max_wait: Duration::try_from_secs_f64(config.statistics_max_seconds).unwrap_or(Duration::MAX),
            played: 0,
            unreported: 0,
            last_report: Instant::now(),
        }
    }

    /// Counts an episode; whether it carries the statistics.
    fn due(&mut self) -> bool {
        let batch = self.every.min(1 + self.played / RAMP);
        self.played += 1;
        self.unreported += 1;
        let due = self.unreported >= batch || self.last_report.elapsed() >= self.max_wait;
        if due {
            self.unreported = 0;
            self.last_report = Instant::now();
        }
        due
    }
}

/// What the learner's messages change: the weights, the credits, the stop flag, the
/// statistics to absorb.
struct State {
    net: PolicyValueNet,
    version: u64,
    /// Starts handed out by the learner, one per episode it lets this actor play.
    starts: VecDeque<usize>,
    stop: bool,
    /// Other actors' statistics, forwarded with the acknowledgements, not yet absorbed.
    shared: Vec<Arc<Vec<NodeDelta>>>,
    /// Sequences acknowledged while the experiment ran (so logged), not yet audited.
    acknowledged: Vec<u64>,
}

impl State {
    fn load(&mut self, update: &WeightsUpdate) -> Result<(), LinkError> {
        if update.version >= self.version {
            self.net.load_bytes(&update.safetensors).map_err(fatal)?;
            self.version = update.version;
        }
        Ok(())
    }

    fn apply(&mut self, mut message: ToActor) -> Result<(), LinkError> {
        self.shared.extend(take_shared(&mut message));
        match message {
            ToActor::Ack(ack) => {
                if !ack.stop {
                    self.acknowledged.push(ack.sequence);
                }
                self.starts.extend(ack.next_start);
                self.stop |= ack.stop;
                Ok(())
            }
            // The end travels with the final weights: nothing left to play them in.
            ToActor::Weights(update) if update.last => {
                self.stop = true;
                Ok(())
            }
            ToActor::Weights(update) => self.load(&update),
            ToActor::Refused(reason) => Err(LinkError::Refused(reason)),
            ToActor::Ended(reason) => Err(LinkError::Ended(reason)),
            ToActor::Shared(_) | ToActor::Welcome(_) => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Early episodes each carry their statistics; the batch then grows by one every
    /// `RAMP` episodes up to `statistics_every`, and the delay still forces a report.
    #[test]
    fn statistics_batches_grow_with_the_run() {
        let config = ltlzero::method::config::TrainingConfig {
            statistics_every: 3,
            statistics_max_seconds: 3600.0,
            ..Default::default()
        };
        let mut schedule = StatisticsSchedule::new(&config);
        let due: Vec<bool> = (0..5 * RAMP).map(|_| schedule.due()).collect();
        let reports = |from: usize, to: usize| due[from * RAMP..to * RAMP].iter().filter(|&&d| d).count();
        assert_eq!((reports(0, 1), reports(1, 2), reports(2, 5)), (RAMP, RAMP / 2, RAMP), "batches of 1, 2, then 3");
        let config = ltlzero::method::config::TrainingConfig { statistics_max_seconds: 0.0, ..config };
        let mut schedule = StatisticsSchedule::new(&config);
        schedule.played = 10 * RAMP;
        assert!(schedule.due() && schedule.due(), "the delay forces every report");
    }
}
