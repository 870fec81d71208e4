//! `learner bench`: speed figures as medians of repeated runs, printed, never asserted.

use super::load_case_dir;
use ltlzero::dfa::Dfa;
use ltlzero::product::Product;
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
    println!(
        "{:<24} {:>6} {:>18} {:>22}",
        "case", "states", "all 2^AP letters", "world's letters+product"
    );
    let mut medians = Vec::new();
    for case in &cases {
        let full = Dfa::from_formula(&case.formula)?;
        let (full_median, full_p90) = time_us(repeat, || {
            std::hint::black_box(
                Dfa::from_formula(&case.formula).expect("translated once already"),
            );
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
