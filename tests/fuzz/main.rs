//! `fuzz`: runs the fuzz targets for as long as one likes.
//!
//! cargo build --release --workspace --bins && target/release/fuzz --minutes 10   # every target, 10 min each
//! target/release/fuzz --target formula --inputs 100000
//!
//! Prints, per target, the inputs tried, how many were accepted, the time and the crashes;
//! exits 1 if any input crashed a target or took longer than --slow-seconds (saved under
//! --crash-dir, to become a regression test).

use clap::Parser;
use ltlzero_tests::fuzz::{self, Budget, Fixture, TARGETS};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

#[derive(Parser)]
#[command(
    about = "Fuzz LTLZero's decoders of untrusted input (formulas, case files, settings, wire messages, weights)."
)]
struct Args {
    /// Targets to run (default: all): formula, case, settings, to-learner, to-actor, weights.
    #[arg(long, value_delimiter = ',')]
    target: Vec<String>,
    /// Minutes per target.
    #[arg(long, default_value_t = 1.0)]
    minutes: f64,
    /// Stop a target after this many inputs, if sooner.
    #[arg(long, default_value_t = u64::MAX)]
    inputs: u64,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Where crashing inputs are saved.
    #[arg(long, default_value = "target/fuzz-crashes")]
    crash_dir: PathBuf,
    /// An input slower than this many seconds counts as a failure (and is saved).
    #[arg(long, default_value_t = 2.0)]
    slow_seconds: f64,
    /// The case files whose texts seed the corpus.
    #[arg(long, default_value = "cases")]
    cases: PathBuf,
}

fn main() -> ExitCode {
    let args = Args::parse();
    if !(args.minutes.is_finite() && args.minutes > 0.0 && args.minutes < 1e6) {
        eprintln!("error: --minutes {}: a positive number of minutes", args.minutes);
        return ExitCode::FAILURE;
    }
    let mut chosen = Vec::new();
    for name in &args.target {
        match fuzz::target(name) {
            Some(target) => chosen.push(target),
            None => {
                let known: Vec<&str> = TARGETS.iter().map(|t| t.name).collect();
                eprintln!("error: --target {name}: no such target ({})", known.join(", "));
                return ExitCode::FAILURE;
            }
        }
    }
    if chosen.is_empty() {
        chosen = TARGETS.iter().collect();
    }
    let fixture = Fixture::new(&args.cases);
    let slow = Duration::from_secs_f64(args.slow_seconds);
    let budget = Budget { inputs: args.inputs, time: Duration::from_secs_f64(args.minutes * 60.0), slow };
    println!(
        "{:<12} {:>10} {:>10} {:>9} {:>10} {:>8} {:>6}",
        "target", "inputs", "accepted", "seconds", "inputs/s", "crashes", "slow"
    );
    let mut crashed = false;
    for (i, target) in chosen.iter().enumerate() {
        let report = fuzz::run(target, &fixture, args.seed.wrapping_add(i as u64), budget, Some(&args.crash_dir));
        println!(
            "{:<12} {:>10} {:>10} {:>9.1} {:>10.0} {:>8} {:>6}",
            report.target,
            report.inputs,
            report.accepted,
            report.seconds,
            report.inputs as f64 / report.seconds.max(1e-9),
            report.crashes.len(),
            report.slow.len()
        );
        for crash in &report.crashes {
            let saved = crash.saved.as_ref().map_or(String::new(), |p| format!(" (saved to {})", p.display()));
            println!("  crash: {}{saved}", crash.message.lines().next().unwrap_or(""));
        }
        for (i, (seconds, input)) in report.slow.iter().enumerate() {
            let path = args.crash_dir.join(format!("{}-slow-{i}.bin", report.target));
            let _ = std::fs::write(&path, input);
            println!("  slow: {seconds:.2} s on {} bytes (saved to {})", input.len(), path.display());
        }
        crashed |= !report.crashes.is_empty() || !report.slow.is_empty();
    }
    if crashed { ExitCode::FAILURE } else { ExitCode::SUCCESS }
}
