//! `learner bench`: speed figures as medians of repeated runs, printed, never asserted.

use super::{load_case, load_case_dir};
use crate::cli::PresetArg;
use ltlzero::dfa::Dfa;
use ltlzero::encoding::Encoder;
use ltlzero::method::config::{Preset, SearchConfig};
use ltlzero::method::search::{Search, SearchTree, UniformLeaf};
use ltlzero::method::training;
use ltlzero::network::{ACTIONS, Example, NetworkConfig, PolicyValueNet};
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
    medians.sort_by(f64::total_cmp);
    println!(
        "slowest formula median: {:.1} µs; median of medians: {:.1} µs",
        medians.last().copied().unwrap_or(0.0),
        medians[medians.len() / 2]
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
        let median = rates[rates.len() / 2];
        all.push(median);
        println!("{:<24} {:>5} {:>14.2} {:>7.2}–{:.2}", case.name, horizon, median, rates[0], rates[rates.len() - 1]);
    }
    all.sort_by(f64::total_cmp);
    println!("median over cases: {:.2} M steps/s", all[all.len() / 2]);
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

pub fn train(
    dir: &Path,
    slip: f64,
    horizon: Option<usize>,
    preset: PresetArg,
    seeds: u64,
    max_seconds: f64,
) -> anyhow::Result<()> {
    anyhow::ensure!((0.0..=1.0).contains(&slip), "--slip {slip}: not a probability in [0, 1]");
    anyhow::ensure!(
        horizon.is_none_or(|t| t >= 1),
        "--horizon: a horizon counts the states of a trajectory and is at least 1"
    );
    let preset = Preset::from(preset);
    let cases = load_case_dir(dir)?;
    println!(
        "training from scratch, {} preset, p = {slip}, seeds 0..{seeds}, budget {max_seconds} s, RAYON_NUM_THREADS={}",
        preset.name(),
        std::env::var("RAYON_NUM_THREADS").unwrap_or_else(|_| "default".into())
    );
    println!(
        "{:<24} {:>4} {:>9} {:>9} {:>9} {:>8} {:>8} {:>9}",
        "case", "T", "optimum", "min exact", "min ratio", "episodes", "median s", "max s"
    );
    for case in &cases {
        let horizon =
            horizon.or(if slip >= 1.0 { case.paper.deterministic_horizon } else { None }).unwrap_or(case.horizon);
        let product = Product::new(case.world.clone().with_slip(slip), &case.formula)?;
        let mut seconds = Vec::new();
        let mut episodes = Vec::new();
        let (mut min_exact, mut min_ratio, mut optimum) = (f64::INFINITY, f64::INFINITY, 0.0);
        for seed in 0..seeds.max(1) {
            let mut config = preset.config(slip);
            config.seed = seed;
            config.max_seconds = max_seconds;
            let (_, outcome) = training::train(&product, horizon, case.semantics, &config, &mut |_| {})?;
            seconds.push(outcome.train_seconds);
            episodes.push(outcome.episodes);
            optimum = outcome.optimum;
            min_exact = min_exact.min(outcome.success_exact);
            min_ratio =
                min_ratio.min(if outcome.optimum > 0.0 { outcome.success_exact / outcome.optimum } else { 0.0 });
        }
        seconds.sort_by(f64::total_cmp);
        episodes.sort_unstable();
        println!(
            "{:<24} {:>4} {:>8.2}% {:>8.2}% {:>9.3} {:>8} {:>8.2} {:>9.2}",
            case.name,
            horizon,
            100.0 * optimum,
            100.0 * min_exact,
            min_ratio,
            episodes[episodes.len() / 2],
            seconds[seconds.len() / 2],
            seconds[seconds.len() - 1]
        );
    }
    Ok(())
}
