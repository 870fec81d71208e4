//! `learner bench transport`, `ingest` and `scaling`: the service's figures (the transports
//! alone, the learner loop's ingest path, and local actors over shared memory).

use crate::jobs::cases::load_case;
use crate::stats::median;
use anyhow::Context;
use std::path::Path;
use std::time::{Duration, Instant};

pub fn transport(repeat: usize, json: bool) -> anyhow::Result<()> {
    use ltlzero::transport::bench::{self, Figures};
    let runs: [(&str, usize, usize); 4] =
        [("iceoryx2", 10_000, 50_000), ("iceoryx2", 1 << 20, 2_000), ("gRPC", 10_000, 20_000), ("gRPC", 1 << 20, 200)];
    if !json {
        println!(
            "{:<9} {:>9} {:>12} {:>10} {:>10} {:>10}",
            "transport", "message", "messages/s", "MB/s", "p50 µs", "p99 µs"
        );
    }
    for (transport, bytes, count) in runs {
        let mut all: Vec<Figures> = Vec::new();
        for _ in 0..repeat.max(1) {
            let figures = match transport {
                "iceoryx2" => bench::shm(bytes, count, 1000)?,
                _ => bench::grpc(bytes, count, 1000).map_err(|e| anyhow::anyhow!("gRPC benchmark: {e}"))?,
            };
            all.push(figures);
        }
        let of = |f: fn(&Figures) -> f64| median(&all.iter().map(f).collect::<Vec<_>>());
        let m = Figures {
            messages_per_second: of(|f| f.messages_per_second),
            megabytes_per_second: of(|f| f.megabytes_per_second),
            latency_p50_us: of(|f| f.latency_p50_us),
            latency_p99_us: of(|f| f.latency_p99_us),
            ..all[0].clone()
        };
        if json {
            println!("{}", serde_json::to_string(&m)?);
        } else {
            // The size actually sent (gRPC: the encoded episode).
            let size = format!("{:.1} KB", m.message_bytes as f64 / 1000.0);
            println!(
                "{:<9} {:>9} {:>12.0} {:>10.0} {:>10.1} {:>10.1}",
                m.transport, size, m.messages_per_second, m.megabytes_per_second, m.latency_p50_us, m.latency_p99_us
            );
        }
    }
    println!("(medians of {repeat}; latency: one-way, messages sent 0.5 ms apart, the receiver asleep on its event)");
    Ok(())
}

/// Feeds the learner loop small episodes from `actors` simulated actors (each with the
/// usual credits), training and evaluation off: the ingest path alone, through a real
/// hub. With `scrape_hz` > 0, every round runs twice, alone and with `/metrics` fetched
/// over HTTP that many times a second, and the ratio of the medians is printed: what
/// watching costs the loop.
pub fn ingest(episodes: usize, actors: usize, repeat: usize, scrape_hz: f64) -> anyhow::Result<()> {
    anyhow::ensure!(
        (0.0..=1000.0).contains(&scrape_hz),
        "--scrape-hz {scrape_hz}: from 0 (no scraping) to 1000 a second"
    );
    let case = load_case(Path::new("cases/office_world.toml"))?;
    let settings: Vec<(String, String)> = [
        ("slip", "0.8"),
        ("horizon", "100"),
        ("train_steps_per_episode", "0"),
        ("evaluate_every", "0"),
        ("max_episodes", "1000000000"),
        ("max_seconds", "1000000"),
    ]
    .iter()
    .map(|(k, v)| (k.to_string(), v.to_string()))
    .collect();
    let (mut alone, mut scraped) = (Vec::new(), Vec::new());
    for round in 0..repeat.max(1) {
        // Alone first in even rounds, scraped first in odd ones: a warm-up favours neither.
        let modes: &[bool] = match (scrape_hz > 0.0, round % 2) {
            (false, _) => &[false],
            (true, 0) => &[false, true],
            (true, _) => &[true, false],
        };
        for &scrape in modes {
            let rate = ingest_round(&case, &settings, episodes, actors, scrape.then_some(scrape_hz))?;
            let how = if scrape { format!(", /metrics scraped {scrape_hz} times a second") } else { String::new() };
            println!("round {round}: {rate:.0} episodes/s{how}");
            if scrape { scraped.push(rate) } else { alone.push(rate) }
        }
    }
    println!(
        "ingest: median {:.0} episodes/s ({actors} simulated actors, 5-step episodes with 5 statistics nodes, log synced per batch)",
        median(&alone)
    );
    if !scraped.is_empty() {
        let with = median(&scraped);
        println!(
            "ingest with /metrics scraped {scrape_hz} times a second: median {with:.0} episodes/s, {:.3} of the rate alone",
            with / median(&alone)
        );
        super::scrape::cost(&case, &settings, scrape_hz)?;
    }
    Ok(())
}

/// A hub in a fresh temporary directory with one experiment of `case` started: the hub,
/// the experiment's id and the directory (the caller removes it).
pub(super) fn bench_hub(
    case: &ltlzero::world::Case,
    settings: &[(String, String)],
) -> anyhow::Result<(std::sync::Arc<crate::hub::LearnerHub>, String, std::path::PathBuf)> {
    use crate::experiment::LoopOptions;
    use crate::hub::{HubLimits, LearnerHub};
    use ltlzero::transport::grpc::Hub;
    use ltlzero::transport::protocol::StartRequest;
    let dir = std::env::temp_dir().join(format!("ltlzero-ingest-{}-{}", std::process::id(), rand::random::<u32>()));
    let limits = HubLimits { experiments: 1, starting: 1, table_entries: usize::MAX };
    let hub = std::sync::Arc::new(LearnerHub::open(dir.clone(), LoopOptions::default(), limits)?);
    let request =
        StartRequest { case_toml: case.source.clone(), case_name: case.name.clone(), settings: settings.to_vec() };
    let id = hub.start(request).map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok((hub, id, dir))
}

/// One round of [`ingest`]: episodes/s, with a scraper at `scrape_hz` if given.
fn ingest_round(
    case: &ltlzero::world::Case,
    settings: &[(String, String)],
    episodes: usize,
    actors: usize,
    scrape_hz: Option<f64>,
) -> anyhow::Result<f64> {
    use ltlzero::method::episode::{Episode, EpisodeStep};
    use ltlzero::method::search::NodeDelta;
    use ltlzero::transport::grpc::Hub;
    use ltlzero::transport::protocol::*;
    let (hub, id, dir) = bench_hub(case, settings)?;
    let link = hub.route(Some(&id)).map_err(|e| anyhow::anyhow!("{e}"))?;
    let product = ltlzero::product::Product::of_case(case)?;
    let runtime = tokio::runtime::Runtime::new()?;
    let per_actor = episodes / actors.max(1);
    let seconds = runtime.block_on(async {
        let stop_scraping = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let scraper = match scrape_hz {
            Some(hz) => {
                let address = super::scrape::serve_metrics(hub.clone()).await?;
                let stop = stop_scraping.clone();
                Some(std::thread::spawn(move || super::scrape::scrape(address, hz, &stop)))
            }
            None => None,
        };
        let started = Instant::now();
        let mut tasks = Vec::new();
        for a in 0..actors.max(1) {
            let link = link.clone();
            let first = product.start(0);
            tasks.push(tokio::spawn(async move {
                let run = format!("sim{a}");
                let (reply, answer) = tokio::sync::oneshot::channel();
                let join = JoinRequest { experiment_id: None, actor_run_id: run.clone() };
                link.inbound.send(Inbound::Join { request: join, reply }).await.ok()?;
                let welcome = answer.await.ok()?.ok()?;
                let mut starts: Vec<usize> = welcome.starts;
                let mut pending = std::collections::VecDeque::new();
                for sequence in 0..per_actor as u64 {
                    while starts.is_empty() {
                        let answer: tokio::sync::oneshot::Receiver<Result<Ack, String>> = pending.pop_front()?;
                        starts.extend(answer.await.ok()?.ok()?.next_start);
                    }
                    let start = starts.pop().expect("a credit");
                    let state = ltlzero::product::ProductState { world: first.world, dfa: first.dfa };
                    let step = EpisodeStep { state, remaining: 5, policy: [0.25; 4] };
                    let delta = NodeDelta {
                        key: 0,
                        expansion: Some(ltlzero::method::search::Expansion { prior: [0.25; 4], leaf_value: 0.5 }),
                        visits: [1, 0, 0, 0],
                        value_sum: [0.5, 0.0, 0.0, 0.0],
                        successors: Vec::new(),
                    };
                    let report = EpisodeReport {
                        origin: EpisodeOrigin {
                            experiment_id: link.experiment_id.clone(),
                            actor_run_id: run.clone(),
                            sequence,
                            weights_version: 0,
                        },
                        episode: Episode {
                            start,
                            steps: vec![step; 5],
                            success: false,
                            search_steps: 100,
                            simulator_calls: 10,
                            expansions: 5,
                        },
                        statistics: vec![delta; 5],
                    };
                    pending.push_back(link.send_episode(Box::new(report)).await.ok()?);
                }
                for answer in pending {
                    answer.await.ok()?.ok()?;
                }
                Some(())
            }));
        }
        for task in tasks {
            task.await?.ok_or_else(|| anyhow::anyhow!("a simulated actor was refused"))?;
        }
        let seconds = started.elapsed().as_secs_f64();
        stop_scraping.store(true, std::sync::atomic::Ordering::Relaxed);
        if let Some(scraper) = scraper {
            let scrapes = scraper.join().map_err(|_| anyhow::anyhow!("the scraper panicked"))??;
            anyhow::ensure!(scrapes > 0, "the scraper fetched /metrics no time");
        }
        anyhow::Ok(seconds)
    })?;
    // After the loop has ended, the status holds its last batch too.
    hub.shutdown();
    let done = hub.status(Some(&id)).map_err(|e| anyhow::anyhow!("{e}"))?[0].episodes;
    let _ = std::fs::remove_dir_all(&dir);
    anyhow::ensure!(done as usize == per_actor * actors.max(1), "{done} episodes counted");
    Ok(done as f64 / seconds)
}

/// One measurement of `bench scaling`: per second, over the measured window.
struct Throughput {
    episodes: f64,
    steps: f64,
    /// Nodes expanded (network evaluations) per episode that ended in the window.
    expansions: f64,
    /// CPU seconds the actor processes used per second (Linux only).
    actor_cores: Option<f64>,
    /// CPU milliseconds this process (the learner, and the benchmark's polling) used per
    /// episode (Linux only).
    learner_ms_per_episode: Option<f64>,
}

/// What a run had done at one moment: for the rates between two moments.
#[derive(Clone, Copy)]
struct Mark {
    at: Instant,
    episodes: u64,
    /// The experiment's clock, which the metrics log's records carry.
    seconds: f64,
    cpu: Option<f64>,
    /// This process's CPU seconds so far.
    own_cpu: Option<f64>,
}

impl Mark {
    fn take(run: &crate::jobs::train::LocalRun, pids: &[u32]) -> Mark {
        let status = run.handle.status();
        Mark {
            at: Instant::now(),
            episodes: status.episodes,
            seconds: status.seconds,
            cpu: cpu_seconds(pids),
            own_cpu: cpu_seconds(&[std::process::id()]),
        }
    }

    /// The rates from `self` to `end`, the search steps read from the run's metrics log.
    fn to(self, end: Mark, metrics: &Path) -> anyhow::Result<Throughput> {
        let elapsed = (end.at - self.at).as_secs_f64().max(1e-9);
        let ended = episodes_between(metrics, self.seconds, end.seconds)?;
        let episodes = end.episodes - self.episodes;
        Ok(Throughput {
            episodes: episodes as f64 / elapsed,
            steps: ended.iter().map(|r| r.search_steps).sum::<u64>() as f64 / elapsed,
            expansions: ended.iter().map(|r| r.expansions).sum::<u64>() as f64 / ended.len().max(1) as f64,
            actor_cores: self.cpu.zip(end.cpu).map(|(a, b)| (b - a) / elapsed),
            learner_ms_per_episode: self.own_cpu.zip(end.own_cpu).map(|(a, b)| 1e3 * (b - a) / episodes.max(1) as f64),
        })
    }
}

/// The disk a finished run's episode log takes (compacted by its final checkpoint): per
/// episode, and an hour at `episodes_per_second`.
fn print_log_size(what: &str, dir: &Path, episodes_per_second: f64) -> anyhow::Result<()> {
    let logged = crate::experiment::logged_episodes(dir)?.len().max(1) as f64;
    let path = dir.join("episodes.log");
    let bytes = std::fs::metadata(&path).with_context(|| format!("{}", path.display()))?.len() as f64;
    println!(
        "{what}: episode log {:.1} KB per episode once compacted ({logged} episodes), {:.1} MB an hour at {episodes_per_second:.1} episodes/s",
        bytes / logged / 1e3,
        bytes / logged * episodes_per_second * 3600.0 / 1e6
    );
    Ok(())
}

/// The CPU seconds (user and system) the processes have used so far, from /proc; `None`
/// where it cannot be read.
fn cpu_seconds(pids: &[u32]) -> Option<f64> {
    // SAFETY: sysconf only reads a constant of the system.
    let ticks_per_second = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    let mut total = 0.0;
    for pid in pids {
        let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
        // Fields after the command name (in parentheses, which may hold spaces): utime and
        // stime are the 12th and 13th.
        let fields: Vec<&str> = stat.rsplit_once(')')?.1.split_whitespace().collect();
        let ticks: f64 = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
        total += ticks / ticks_per_second;
    }
    (ticks_per_second > 0.0).then_some(total)
}

/// The records of the episodes in a metrics log that ended between two experiment times
/// (seconds).
fn episodes_between(
    metrics: &Path,
    from: f64,
    to: f64,
) -> anyhow::Result<Vec<ltlzero::method::training::EpisodeRecord>> {
    let text = std::fs::read_to_string(metrics).with_context(|| format!("{}: cannot read", metrics.display()))?;
    let mut ended = Vec::new();
    for line in text.lines() {
        let record: ltlzero::method::training::EpisodeRecord = serde_json::from_str(line)?;
        if record.seconds > from && record.seconds <= to {
            ended.push(record);
        }
    }
    Ok(ended)
}

/// Episodes/s with 1 and 2 local actor processes, alternating, in one run.
///
/// A one-actor run is measured from its `warm_up`-th second to `seconds`. The two-actor
/// run of the same round is measured twice: over the same episodes (from the count the
/// one-actor window started at to the count it ended at), and over the same seconds.
/// Actors share their search statistics, so at a given second two actors' trees hold
/// twice the episodes of one actor's, and each simulation there runs deeper before it
/// reaches a new leaf: an episode costs more search steps. Over the same episodes both
/// runs search trees of the same size, and do the same work per episode (the printed
/// search steps per episode show it). The warm-up keeps out what is not throughput:
/// process start-up, and the first episodes, in which two actors whose reports have not
/// crossed yet both expand (evaluate) the same new nodes.
pub fn scaling(
    case: &Path,
    warm_up: f64,
    seconds: f64,
    repeat: usize,
    overrides: &[(String, String)],
) -> anyhow::Result<()> {
    use crate::experiment::SpecFile;
    use ltlzero::method::config::RunConfig;
    let as_duration = |flag: &str, s: f64| {
        Duration::try_from_secs_f64(s).map_err(|_| anyhow::anyhow!("{flag} {s}: not a duration in seconds"))
    };
    let (warm_up, window) = (as_duration("--warm-up", warm_up)?, as_duration("--seconds", seconds)?);
    anyhow::ensure!(window > warm_up, "--seconds {seconds}: more than the {warm_up:?} warm-up, please");
    let case = load_case(case)?;
    let mut settings: Vec<(String, String)> = [("slip", "0.8"), ("target_fraction", "1"), ("max_seconds", "100000")]
        .iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect();
    settings.extend(overrides.iter().cloned());
    let config = RunConfig::build(&case, &settings).map_err(|e| anyhow::anyhow!("invalid settings: {e}"))?;
    // One measurement per round: one actor, two over the same episodes, two over the same seconds.
    let mut measured: [Vec<Throughput>; 3] = [Vec::new(), Vec::new(), Vec::new()];
    for round in 0..repeat.max(1) {
        let mut episodes = (0, 0);
        for actors in [1usize, 2] {
            let dir = std::env::temp_dir().join(format!("ltlzero-scaling-{}-{round}-{actors}", std::process::id()));
            let _ = std::fs::remove_dir_all(&dir);
            std::fs::create_dir_all(&dir)?;
            let id = format!("scaling-{:08x}", rand::random::<u32>());
            let spec = SpecFile {
                experiment_id: id.clone(),
                case_name: case.name.clone(),
                case_toml: case.source.clone(),
                config: config.clone(),
            };
            let run = crate::jobs::train::LocalRun::start(&dir, spec, actors)?;
            let pids: Vec<u32> = run.children.0.iter().map(|c| c.id()).collect();
            let started = Instant::now();
            let metrics = dir.join("metrics.jsonl");
            if actors == 1 {
                std::thread::sleep(warm_up);
                let first = Mark::take(&run, &pids);
                std::thread::sleep(window - warm_up);
                let last = Mark::take(&run, &pids);
                run.finish(Duration::ZERO)?;
                episodes = (first.episodes, last.episodes);
                let m = first.to(last, &metrics)?;
                print_throughput(&format!("round {round}, 1 actor"), &m);
                print_log_size(&format!("round {round}, 1 actor"), &dir, m.episodes)?;
                measured[0].push(m);
            } else {
                // Marks at the one-actor window's first and last episode counts and at its seconds.
                let (mut from, mut to, mut first, mut last) = (None, None, None, None);
                let give_up = started + 10 * window;
                while (to.is_none() || last.is_none()) && Instant::now() < give_up {
                    if run.handle.status().state != ltlzero::transport::protocol::ExperimentState::Running {
                        break;
                    }
                    let mark = Mark::take(&run, &pids);
                    let elapsed = mark.at - started;
                    from = from.or((mark.episodes >= episodes.0).then_some(mark));
                    to = to.or((mark.episodes >= episodes.1).then_some(mark));
                    first = first.or((elapsed >= warm_up).then_some(mark));
                    last = last.or((elapsed >= window).then_some(mark));
                    std::thread::sleep(Duration::from_millis(10));
                }
                run.finish(Duration::ZERO)?;
                let (Some(from), Some(to), Some(first), Some(last)) = (from, to, first, last) else {
                    anyhow::bail!(
                        "round {round}: two actors did not reach episode {} and {:?} (the run ended or took {:?})",
                        episodes.1,
                        window,
                        10 * window
                    );
                };
                let same_episodes = from.to(to, &metrics)?;
                let same_seconds = first.to(last, &metrics)?;
                print_throughput(
                    &format!("round {round}, 2 actors, episodes {}–{}", from.episodes, to.episodes),
                    &same_episodes,
                );
                print_throughput(&format!("round {round}, 2 actors, the same seconds"), &same_seconds);
                print_log_size(&format!("round {round}, 2 actors"), &dir, same_seconds.episodes)?;
                measured[1].push(same_episodes);
                measured[2].push(same_seconds);
            }
            let _ = std::fs::remove_dir_all(&dir);
        }
    }
    let of = |i: usize, pick: &dyn Fn(&Throughput) -> f64| median(&measured[i].iter().map(pick).collect::<Vec<_>>());
    let paired = |i: usize, pick: &dyn Fn(&Throughput) -> f64| {
        median(
            &measured[i].iter().zip(&measured[0]).map(|(two, one)| pick(two) / pick(one).max(1e-9)).collect::<Vec<_>>(),
        )
    };
    for (i, over) in [(1, "the same episodes"), (2, "the same seconds")] {
        let compare = |what: &str, unit: f64, pick: &dyn Fn(&Throughput) -> f64| {
            let (one, two) = (of(0, pick), of(i, pick));
            println!(
                "{}, {over}: median {:.2} {what} with 1 actor, {:.2} with 2: {:.2}× (median of the rounds' ratios {:.2}×)",
                case.name,
                one / unit,
                two / unit,
                two / one.max(1e-9),
                paired(i, pick)
            );
        };
        compare("episodes/s", 1.0, &|m| m.episodes);
        compare("M search steps/s", 1e6, &|m| m.steps);
        compare("k search steps per episode", 1e3, &|m| m.steps / m.episodes.max(1e-9));
        compare("expansions per episode", 1.0, &|m| m.expansions);
        if measured[0].iter().chain(&measured[i]).all(|m| m.learner_ms_per_episode.is_some()) {
            compare("learner CPU ms per episode", 1.0, &|m| m.learner_ms_per_episode.unwrap_or(0.0));
        }
        if measured[0].iter().chain(&measured[i]).all(|m| m.actor_cores.is_some()) {
            let cores = |i| of(i, &|m| m.actor_cores.unwrap_or(0.0));
            let per_core = |i| of(i, &|m| m.steps / m.actor_cores.unwrap_or(1.0).max(1e-9));
            println!(
                "{}, {over}: actors busy {:.2} cores with 1 actor, {:.2} with 2; {:.2} M search steps per actor CPU-second with 1, {:.2} M with 2",
                case.name,
                cores(0),
                cores(i),
                per_core(0) / 1e6,
                per_core(i) / 1e6
            );
        }
    }
    Ok(())
}

fn print_throughput(what: &str, m: &Throughput) {
    let cores = m.actor_cores.map_or(String::new(), |c| format!(", actors busy {c:.2} cores"));
    let learner = m.learner_ms_per_episode.map_or(String::new(), |ms| format!(", learner {ms:.2} CPU ms per episode"));
    println!(
        "{what}: {:.1} episodes/s, {:.2} M search steps/s, {:.0} expansions per episode{cores}{learner}",
        m.episodes,
        m.steps / 1e6,
        m.expansions
    );
}
