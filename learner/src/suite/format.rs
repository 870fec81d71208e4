//! How the suites' reports write numbers (percentages, durations, counts and sizes) and
//! their goals' verdicts.

use std::fmt::Write as _;

/// A fraction as a percentage with one decimal: 0.9812 → 98.1.
pub fn pct(x: f64) -> String {
    format!("{:.1}", 100.0 * x)
}

/// A policy's success as [`pct`], with its 95% interval in brackets where it was sampled.
pub fn pct_scored(x: f64, scoring: ltlzero::method::training::Scoring) -> String {
    match scoring.interval() {
        Some((low, high)) => format!("{} ({}–{})", pct(x), pct(low), pct(high)),
        None => pct(x),
    }
}

/// A duration: <1 ms, 340 ms, 2.51 s, 118 s; — when there is none.
pub fn seconds(s: Option<f64>) -> String {
    match s {
        Some(s) if s < 0.001 => "<1 ms".to_string(),
        Some(s) if s < 1.0 => format!("{:.0} ms", 1000.0 * s),
        Some(s) if s < 10.0 => format!("{s:.2} s"),
        Some(s) => format!("{s:.0} s"),
        None => "—".to_string(),
    }
}

/// A count of simulator calls: 940, 12.3 k, 4.56 M; — when there is none.
pub fn calls(n: Option<u64>) -> String {
    match n {
        Some(n) if n < 1000 => n.to_string(),
        Some(n) if n < 1_000_000 => format!("{:.1} k", n as f64 / 1e3),
        Some(n) => format!("{:.2} M", n as f64 / 1e6),
        None => "—".to_string(),
    }
}

/// A size in bytes: 820 KB, 14.5 MB, 1.35 GB (powers of 1000); — when there is none.
pub fn bytes(n: Option<u64>) -> String {
    match n {
        Some(n) if n < 1_000_000 => format!("{:.0} KB", n as f64 / 1e3),
        Some(n) if n < 1_000_000_000 => format!("{:.1} MB", n as f64 / 1e6),
        Some(n) => format!("{:.2} GB", n as f64 / 1e9),
        None => "—".to_string(),
    }
}

/// A goal's line: met, not met, or not run (`None`), with the figures behind the verdict.
pub fn goal_line(out: &mut String, text: &str, met: Option<bool>, figures: &[String]) {
    let verdict = match met {
        Some(true) => "**met**",
        Some(false) => "**not met**",
        None => "not run",
    };
    let figures = if figures.is_empty() { String::new() } else { format!(" ({})", figures.join("; ")) };
    let _ = writeln!(out, "- {text}: {verdict}{figures}.");
}
