//! `learner bench`: speed figures as medians of repeated runs, printed, never asserted.

pub mod dqn;
mod scrape;
pub mod service;

use crate::cli::PresetArg;
use crate::jobs::cases::{load_case, paper_cases};
use crate::stats::median;
use ltlzero::dfa::Dfa;
use ltlzero::encoding::{Encoder, EncodingShape, TaskEncoding};
use ltlzero::method::config::{ANSWERS_PER_MOVE, Preset, SearchConfig};
use ltlzero::method::search::{Search, SearchTree, UniformLeaf};
use ltlzero::method::simulator::Simulator;
use ltlzero::method::training;
use ltlzero::network::{ACTIONS, Architecture, Example, NetworkConfig, PolicyValueNet};
use ltlzero::product::Product;
use rand::SeedableRng;
use std::path::Path;
use std::time::Instant;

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
    let cases: Vec<_> = paper_cases(dir)?.into_iter().map(|(_, case)| case).collect();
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
    let cases: Vec<_> = paper_cases(dir)?.into_iter().map(|(_, case)| case).collect();
    println!(
        "MCTS search steps per second, one core, uniform priors; {simulations} simulations × {repeat} runs per case;"
    );
    println!("asking the simulator every simulated move, and reusing its answers (K = {ANSWERS_PER_MOVE})");
    println!(
        "{:<24} {:>5} {:>14} {:>14} {:>14} {:>8}",
        "case", "T", "ask Msteps/s", "min–max", "reuse Msteps/s", "ratio"
    );
    let mut all = Vec::new();
    let mut ratios = Vec::new();
    for case in &cases {
        let product = Product::of_case(case)?;
        let horizon = case.horizon;
        if horizon < 2 || product.world().starts().is_empty() {
            println!("{:<24} skipped: no move to search (T = {horizon}) or no start", case.name);
            continue;
        }
        // The two rules alternate run by run, so the machine's drift falls on both.
        let (mut ask, mut reuse) = (Vec::new(), Vec::new());
        for run in 0..repeat.max(1) {
            for (answers_per_move, rates) in [(None, &mut ask), (Some(ANSWERS_PER_MOVE), &mut reuse)] {
                let config = SearchConfig { answers_per_move, ..SearchConfig::default() };
                let mut tree = SearchTree::new(&product, horizon, false);
                let mut search = Search::new(&product, case.semantics, &config);
                let mut simulator = Simulator::new(config.answers_per_move);
                let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(run as u64);
                let starts = product.world().starts();
                let started = Instant::now();
                for i in 0..simulations {
                    let root = product.start(starts[i % starts.len()]);
                    search.simulate(&mut tree, &mut simulator, root, horizon - 1, &mut UniformLeaf(0.6), &mut rng)?;
                }
                rates.push(search.steps as f64 / started.elapsed().as_secs_f64() / 1e6);
            }
        }
        ask.sort_by(f64::total_cmp);
        let (middle, reused) = (median(&ask), median(&reuse));
        all.push(middle);
        ratios.push(reused / middle);
        println!(
            "{:<24} {:>5} {:>14.2} {:>7.2}–{:<6.2} {:>14.2} {:>7.2}×",
            case.name,
            horizon,
            middle,
            ask[0],
            ask[ask.len() - 1],
            reused,
            reused / middle
        );
    }
    println!(
        "median over cases: {:.2} M steps/s asking; reusing, {:.2}× that (median of the ratios)",
        median(&all),
        median(&ratios)
    );
    Ok(())
}

pub fn network(case: &Path, repeat: usize) -> anyhow::Result<()> {
    let case = load_case(case)?;
    let product = Product::of_case(&case)?;
    let encoder = Encoder::new(&product, true, TaskEncoding::Atoms);
    let shape = encoder.shape();
    println!(
        "network forward on {} ({}×{}×{} input), {} threads, {repeat} runs; µs (median / p90)",
        case.name,
        shape.channels,
        shape.height,
        shape.width,
        std::env::var("RAYON_NUM_THREADS").unwrap_or_else(|_| "default".into())
    );
    for architecture in [Architecture::Paper, Architecture::ValueIteration] {
        println!("{architecture:?}:");
        network_with(shape, &NetworkConfig { architecture, ..NetworkConfig::default() }, repeat)?;
    }
    Ok(())
}

/// [`network`]'s figures for one configuration.
fn network_with(shape: EncodingShape, config: &NetworkConfig, repeat: usize) -> anyhow::Result<()> {
    let mut net = PolicyValueNet::new(shape, config, 0)?;
    if net.answers_every_cell() {
        let input = vec![0.5f32; shape.len()];
        let (median, p90) = time_us(repeat, || {
            std::hint::black_box(net.predict_every_cell(&input).expect("shapes fit"));
        });
        println!("  every cell of one context: {median:>9.1} / {p90:>9.1}");
    }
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
    let cases: Vec<_> = paper_cases(dir)?.into_iter().map(|(_, case)| case).collect();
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
        let task = config.training.network.task;
        let mut generator = EpisodeGenerator::new(&product, config.horizon, config.semantics, search, task, seed);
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
