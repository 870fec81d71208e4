//! `learner bench`: speed figures as medians of repeated runs, printed, never asserted.

pub mod dqn;

use crate::cli::PresetArg;
use crate::jobs::cases::{load_case, load_case_dir};
use crate::stats::median;
use anyhow::Context;
use ltlzero::dfa::Dfa;
use ltlzero::encoding::Encoder;
use ltlzero::method::config::{Preset, SearchConfig};
use ltlzero::method::search::{Search, SearchTree, UniformLeaf};
use ltlzero::method::training;
use ltlzero::network::{ACTIONS, Example, NetworkConfig, PolicyValueNet};
use ltlzero::product::Product;
use rand::SeedableRng;
use std::path::Path;
use std::time::{Duration, Instant};

/// Median and 90th percentile, in microseconds, of `repeat` runs of `f`.
fn time_us(repeat: usize, mut f: impl FnMut()) -> (f64, f64) {
    let mut samples: Vec<f64> = (0..repeat.max(1))
        .map(|_| {
            let start = Instant::now();
            f();
            start.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    samples.sort_by(f64::total_cmp);
    let at = |q: f64| samples[((samples.len() - 1) as f64 * q).round() as usize];
    (at(0.5), at(0.9))
}

pub fn translate(dir: &Path, repeat: usize) -> anyhow::Result<()> {
    let cases = load_case_dir(dir)?;
    println!("LTLf → minimal DFA, {repeat} runs each; times in µs (median / p90)");
    println!("{:<24} {:>6} {:>18} {:>22}", "case", "states", "all 2^AP letters", "world's letters+product");
    let mut medians = Vec::new();
    for case in &cases {
        let full = Dfa::from_formula(&case.formula)?;
        let (full_median, full_p90) = time_us(repeat, || {
            std::hint::black_box(Dfa::from_formula(&case.formula).expect("translated once already"));
        });
        let (product_median, product_p90) = time_us(repeat, || {
            std::hint::black_box(Product::of_case(case).expect("translated once already"));
        });
        medians.push(full_median);
        println!(
            "{:<24} {:>6} {:>9.1} / {:>6.1} {:>13.1} / {:>6.1}",
            case.name,
            full.states(),
            full_median,
            full_p90,
            product_median,
            product_p90
        );
    }
    println!(
        "slowest formula median: {:.1} µs; median of medians: {:.1} µs",
        medians.iter().copied().fold(0.0, f64::max),
        median(&medians)
    );
    Ok(())
}

pub fn search(dir: &Path, simulations: usize, repeat: usize) -> anyhow::Result<()> {
    let cases = load_case_dir(dir)?;
    let config = SearchConfig::default();
    println!(
        "MCTS search steps per second, one core, uniform priors; {simulations} simulations × {repeat} runs per case"
    );
    println!("{:<24} {:>5} {:>14} {:>14}", "case", "T", "median Msteps/s", "min–max");
    let mut all = Vec::new();
    for case in &cases {
        let product = Product::of_case(case)?;
        let horizon = case.horizon;
        if horizon < 2 || product.world().starts().is_empty() {
            println!("{:<24} skipped: no move to search (T = {horizon}) or no start", case.name);
            continue;
        }
        let mut rates: Vec<f64> = Vec::new();
        for run in 0..repeat.max(1) {
            let mut tree = SearchTree::new(&product, horizon, false);
            let mut search = Search::new(&product, case.semantics, &config);
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(run as u64);
            let starts = product.world().starts();
            let started = Instant::now();
            for i in 0..simulations {
                let root = product.start(starts[i % starts.len()]);
                search.simulate(&mut tree, root, horizon - 1, &mut UniformLeaf(0.6), &mut rng)?;
            }
            rates.push(search.steps as f64 / started.elapsed().as_secs_f64() / 1e6);
        }
        rates.sort_by(f64::total_cmp);
        let middle = median(&rates);
        all.push(middle);
        println!("{:<24} {:>5} {:>14.2} {:>7.2}–{:.2}", case.name, horizon, middle, rates[0], rates[rates.len() - 1]);
    }
    println!("median over cases: {:.2} M steps/s", median(&all));
    Ok(())
}

pub fn network(case: &Path, repeat: usize) -> anyhow::Result<()> {
    let case = load_case(case)?;
    let product = Product::of_case(&case)?;
    let encoder = Encoder::new(&product, true);
    let shape = encoder.shape();
    let mut net = PolicyValueNet::new(shape, &NetworkConfig::default(), 0)?;
    println!(
        "network forward on {} ({}×{}×{} input), {} threads, {repeat} runs; µs (median / p90)",
        case.name,
        shape.channels,
        shape.height,
        shape.width,
        std::env::var("RAYON_NUM_THREADS").unwrap_or_else(|_| "default".into())
    );
    for batch in [1usize, 64] {
        let input = vec![0.5f32; batch * shape.len()];
        let (median, p90) = time_us(repeat, || {
            std::hint::black_box(net.predict(&input, batch).expect("shapes fit"));
        });
        println!(
            "  forward, batch {batch:>2}: {median:>9.1} / {p90:>9.1}   ({:.1} µs per state)",
            median / batch as f64
        );
    }
    let examples: Vec<Example> = (0..32)
        .map(|i| Example {
            input: vec![(i % 2) as f32; shape.len()],
            policy: [1.0 / ACTIONS as f32; ACTIONS],
            reward: (i % 2) as f32,
        })
        .collect();
    let batch: Vec<&Example> = examples.iter().collect();
    let (median, p90) = time_us(repeat / 4 + 1, || {
        net.train_step(&batch).expect("shapes fit");
    });
    println!("  training step, batch 32: {median:>9.1} / {p90:>9.1}");
    Ok(())
}

/// Where `bench train` trains.
#[derive(Clone, Copy)]
pub enum Trainer {
    /// The single-process trainer, in this process.
    Here,
    /// Each run as its own `learner train --actors N` process.
    OwnProcess { actors: usize },
}

impl Trainer {
    fn label(self) -> String {
        match self {
            Trainer::Here => "0-here".into(),
            Trainer::OwnProcess { actors } => actors.to_string(),
        }
    }
}

/// What one trainer's runs of one case gave.
#[derive(Default)]
struct CaseRuns {
    seconds: Vec<f64>,
    episodes: Vec<usize>,
    optimum: f64,
    min_exact: f64,
    min_ratio: f64,
}

impl CaseRuns {
    fn median_seconds(&self) -> f64 {
        median(&self.seconds)
    }
}

/// Trains every case from scratch with each trainer, seeds 0..N, the trainers taking
/// turns at every seed (so that a slow spell of the machine hits them alike).
pub fn train(
    dir: &Path,
    slip: f64,
    horizon: Option<usize>,
    preset: PresetArg,
    seeds: u64,
    max_seconds: f64,
    trainers: &[Trainer],
) -> anyhow::Result<()> {
    anyhow::ensure!((0.0..=1.0).contains(&slip), "--slip {slip}: not a probability in [0, 1]");
    if let Some(t) = horizon {
        crate::cli::horizon_flag(t as i64)?;
    }
    anyhow::ensure!(!trainers.is_empty(), "--actors: give at least one count");
    let preset = Preset::from(preset);
    let cases = load_case_dir(dir)?;
    println!(
        "training from scratch, {} preset, p = {slip}, seeds 0..{seeds}, budget {max_seconds} s, RAYON_NUM_THREADS={}; \
         actors per run: {} (\"0-here\": the single-process trainer in this process; else a `learner train` process per run)",
        preset.name(),
        std::env::var("RAYON_NUM_THREADS").unwrap_or_else(|_| "default".into()),
        trainers.iter().map(|t| t.label()).collect::<Vec<_>>().join(", ")
    );
    println!(
        "{:<24} {:>4} {:>7} {:>9} {:>9} {:>9} {:>8} {:>8} {:>9}",
        "case", "T", "actors", "optimum", "min exact", "min ratio", "episodes", "median s", "max s"
    );
    let mut sums = vec![0.0; trainers.len()];
    for case in &cases {
        let horizon =
            horizon.or(if slip >= 1.0 { case.paper.deterministic_horizon } else { None }).unwrap_or(case.horizon);
        let product = Product::new(case.world.clone().with_slip(slip), &case.formula)?;
        let mut all: Vec<CaseRuns> = trainers
            .iter()
            .map(|_| CaseRuns { min_exact: f64::INFINITY, min_ratio: f64::INFINITY, ..Default::default() })
            .collect();
        for seed in 0..seeds.max(1) {
            for (trainer, runs) in trainers.iter().zip(&mut all) {
                let (train_seconds, episodes, optimum, exact) = match *trainer {
                    Trainer::Here => {
                        let mut config = preset.config(slip);
                        config.seed = seed;
                        config.max_seconds = max_seconds;
                        let (_, outcome) = training::train(&product, horizon, case.semantics, &config, &mut |_| {})?;
                        (outcome.train_seconds, outcome.episodes, outcome.optimum, outcome.success_exact)
                    }
                    Trainer::OwnProcess { actors } => {
                        let summary = train_in_own_process(case, preset, slip, horizon, seed, max_seconds, actors)?;
                        (summary.train_seconds, summary.episodes, summary.optimum, summary.success_exact)
                    }
                };
                runs.seconds.push(train_seconds);
                runs.episodes.push(episodes);
                runs.optimum = optimum;
                runs.min_exact = runs.min_exact.min(exact);
                runs.min_ratio = runs.min_ratio.min(if optimum > 0.0 { exact / optimum } else { 0.0 });
            }
        }
        let medians: Vec<f64> = all.iter().map(CaseRuns::median_seconds).collect();
        for (((trainer, runs), &median), sum) in trainers.iter().zip(&mut all).zip(&medians).zip(&mut sums) {
            runs.episodes.sort_unstable();
            *sum += median;
            println!(
                "{:<24} {:>4} {:>7} {:>8.2}% {:>8.2}% {:>9.3} {:>8} {:>8.3} {:>9.3}",
                case.name,
                horizon,
                trainer.label(),
                100.0 * runs.optimum,
                100.0 * runs.min_exact,
                runs.min_ratio,
                runs.episodes[runs.episodes.len() / 2],
                median,
                runs.seconds.iter().copied().fold(0.0, f64::max)
            );
        }
        for (trainer, median) in trainers.iter().zip(&medians).skip(1) {
            println!(
                "{:<24} median s with {} actors / with {}: {:.2}",
                "",
                trainer.label(),
                trainers[0].label(),
                median / medians[0].max(1e-9)
            );
        }
    }
    for (trainer, sum) in trainers.iter().zip(&sums) {
        println!("all cases, actors {}: {sum:.3} s (the sum of the medians)", trainer.label());
    }
    Ok(())
}

/// One `learner train --actors N` run of this executable, its summary.
fn train_in_own_process(
    case: &ltlzero::world::Case,
    preset: Preset,
    slip: f64,
    horizon: usize,
    seed: u64,
    max_seconds: f64,
    actors: usize,
) -> anyhow::Result<crate::run_dir::Summary> {
    let out = std::env::temp_dir().join(format!("ltlzero-bench-{}-{}-{seed}", std::process::id(), case.name));
    let file = out.with_extension("toml");
    std::fs::write(&file, &case.source)?;
    let mut command = std::process::Command::new(std::env::current_exe()?);
    if actor::thread_count_chosen_here() {
        // The run picks its threads as a person's run would, not as this process did.
        command.env_remove("RAYON_NUM_THREADS");
    }
    let run = command
        .arg("train")
        .arg(&file)
        .args(["--preset", preset.name(), "--slip", &slip.to_string(), "--horizon", &horizon.to_string()])
        .args(["--seed", &seed.to_string(), "--max-seconds", &max_seconds.to_string()])
        .args(["--actors", &actors.to_string(), "--json", "--out"])
        .arg(&out)
        .stderr(std::process::Stdio::null())
        .output()?;
    anyhow::ensure!(run.status.success(), "{}: `learner train --actors {actors}` failed", case.name);
    let _ = std::fs::remove_dir_all(&out);
    let _ = std::fs::remove_file(&file);
    Ok(serde_json::from_slice(&run.stdout)?)
}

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
/// usual credits), training and evaluation off: the ingest path alone.
pub fn ingest(episodes: usize, actors: usize, repeat: usize) -> anyhow::Result<()> {
    use crate::experiment::{self, LoopOptions, SpecFile};
    use ltlzero::method::config::RunConfig;
    use ltlzero::method::episode::{Episode, EpisodeStep};
    use ltlzero::method::search::NodeDelta;
    use ltlzero::transport::protocol::*;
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
    let config = RunConfig::build(&case, &settings).map_err(anyhow::Error::msg)?;
    let product = config.product(&case)?;
    let mut rates = Vec::new();
    for round in 0..repeat.max(1) {
        let dir = std::env::temp_dir().join(format!("ltlzero-ingest-{}-{round}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir)?;
        let spec = SpecFile {
            experiment_id: format!("ingest{round}"),
            case_name: case.name.clone(),
            case_toml: case.source.clone(),
            config: config.clone(),
        };
        let handle = experiment::launch(&dir, spec, LoopOptions::default())?;
        let runtime = tokio::runtime::Runtime::new()?;
        let per_actor = episodes / actors.max(1);
        let seconds = runtime.block_on(async {
            let started = Instant::now();
            let mut tasks = Vec::new();
            for a in 0..actors.max(1) {
                let link = handle.link.clone();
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
            anyhow::Ok(started.elapsed().as_secs_f64())
        })?;
        // After the loop has ended, the status holds its last batch too.
        handle.shutdown();
        let done = handle.status().episodes;
        let _ = std::fs::remove_dir_all(&dir);
        anyhow::ensure!(done as usize == per_actor * actors.max(1), "{done} episodes counted");
        let rate = done as f64 / seconds;
        println!("round {round}: {done} episodes in {seconds:.2} s: {rate:.0} episodes/s");
        rates.push(rate);
    }
    println!(
        "ingest: median {:.0} episodes/s ({actors} simulated actors, 5-step episodes with 5 statistics nodes, log synced per batch)",
        median(&rates)
    );
    Ok(())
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

/// An actor's speed on identical work: `episodes` episodes of `case` as `actor run` plays
/// them (the run's search settings, a fixed network's priors, the tree's own gains taken
/// every `statistics_every`-th episode), by one generator alone, then by `parallel`
/// generators at once, each on its own thread with the same seed. The work is the same
/// from build to build, so two builds compare on it; the parallel ratio is what the cores
/// lose to each other (memory, caches) with no learner and no sharing.
pub fn episodes(
    case: &Path,
    episodes: usize,
    parallel: usize,
    repeat: usize,
    overrides: &[(String, String)],
) -> anyhow::Result<()> {
    use ltlzero::method::config::RunConfig;
    use ltlzero::method::episode::EpisodeGenerator;
    anyhow::ensure!(episodes > 0, "--episodes 0: no episode to time");
    let case = load_case(case)?;
    let mut settings = vec![("slip".to_string(), "0.8".to_string())];
    settings.extend(overrides.iter().cloned());
    let config = RunConfig::build(&case, &settings).map_err(|e| anyhow::anyhow!("invalid settings: {e}"))?;
    let product = config.product(&case)?;
    let starts = product.world().starts().to_vec();
    anyhow::ensure!(!starts.is_empty() && config.horizon >= 2, "{}: no start or no move to search", case.name);
    let report_every = config.training.statistics_every.max(1);
    // Seconds and search steps of one generator's `episodes` episodes.
    let play = |seed: u64| -> anyhow::Result<(f64, u64)> {
        let search = config.training.search.clone();
        let backup = search.backup;
        let mut generator = EpisodeGenerator::new(&product, config.horizon, config.semantics, search, seed);
        generator.tree_mut().track_deltas(backup);
        let net = PolicyValueNet::new(generator.encoder().shape(), &config.training.network, seed)?;
        let started = Instant::now();
        let mut steps = 0;
        for i in 0..episodes {
            steps += generator.run(starts[i % starts.len()], &net)?.search_steps;
            if (i + 1) % report_every == 0 {
                std::hint::black_box(generator.tree_mut().take_deltas());
            }
        }
        Ok((started.elapsed().as_secs_f64(), steps))
    };
    let parallel = parallel.max(1);
    println!(
        "{}, slip {}: {episodes} episodes as an actor plays them, alone and {parallel} at once, {} runs",
        case.name,
        config.slip,
        repeat.max(1)
    );
    let (mut alone, mut together, mut ratios) = (Vec::new(), Vec::new(), Vec::new());
    for run in 0..repeat.max(1) {
        let seed = run as u64;
        let (seconds, steps) = play(seed)?;
        let started = Instant::now();
        let runs: Vec<anyhow::Result<(f64, u64)>> = std::thread::scope(|scope| {
            let handles: Vec<_> = (0..parallel).map(|_| scope.spawn(|| play(seed))).collect();
            handles.into_iter().map(|h| h.join().expect("a generator thread panicked")).collect()
        });
        let wall = started.elapsed().as_secs_f64();
        for r in runs {
            r?;
        }
        let (one, many) = (episodes as f64 / seconds, (parallel * episodes) as f64 / wall);
        println!(
            "run {run}: {one:.1} episodes/s ({:.2} M search steps/s) alone, {many:.1} episodes/s with {parallel} at once: {:.2}×",
            steps as f64 / seconds / 1e6,
            many / one
        );
        alone.push(one);
        together.push(many);
        ratios.push(many / one);
    }
    println!(
        "median: {:.1} episodes/s alone, {:.1} with {parallel} at once; median ratio {:.2}×",
        median(&alone),
        median(&together),
        median(&ratios)
    );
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

#[cfg(test)]
mod tests {
    use super::median;

    #[test]
    fn the_median_of_an_even_count_is_the_mean_of_the_middle_two() {
        assert_eq!(median(&[1.61, 1.85]), 1.73);
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), 2.5);
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
    }
}
