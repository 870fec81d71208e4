//! The baselines, the paper's experiment runner and the playbacks, through the built
//! `learner` binary.

use ltlzero_tests::{case_path, command, scratch_dir};
use serde_json::Value;
use std::path::Path;
use std::process::Output;

fn run_ok(output: Output, what: &str) -> String {
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{what} failed: {stderr}");
    String::from_utf8(output.stdout).expect("utf-8 output")
}

fn is_png(path: &Path) -> bool {
    std::fs::read(path).is_ok_and(|b| b.starts_with(b"\x89PNG\r\n\x1a\n") && b.len() > 1000)
}

/// Rows of results.csv as maps from the header's names.
fn csv_rows(path: &Path) -> Vec<std::collections::HashMap<String, String>> {
    let text = std::fs::read_to_string(path).expect("results.csv");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("a header").split(',').collect();
    lines.map(|l| header.iter().map(|h| h.to_string()).zip(l.split(',').map(String::from)).collect()).collect()
}

#[test]
fn quick_paper_suite_holds_its_rules_and_a_rerun_skips_finished_cells() {
    let out = scratch_dir("paper-quick");
    let first = run_ok(
        command("learner").args(["experiment", "paper", "--quick", "--out"]).arg(&out).output().unwrap(),
        "experiment paper --quick",
    );
    assert!(first.contains("36 cells (0 already done)"), "{first}");
    let rows = csv_rows(&out.join("results.csv"));
    assert!(rows.len() >= 36, "{} rows", rows.len());
    let number = |row: &std::collections::HashMap<String, String>, key: &str| -> f64 {
        row[key].parse().unwrap_or_else(|_| panic!("{key} = {}", row[key]))
    };
    for row in &rows {
        assert!(number(row, "success_exact") <= number(row, "optimum") + 1e-9, "above the optimum: {row:?}");
        let sampled = number(row, "success_sampled");
        assert!((0.0..=1.0).contains(&sampled), "{row:?}");
    }
    let deterministic_ours: Vec<_> =
        rows.iter().filter(|r| r["slip"] == "1" && r["contender"] == "ours-best").collect();
    assert_eq!(deterministic_ours.len(), 3, "three quick cases at p = 1");
    for row in deterministic_ours {
        assert_eq!(number(row, "success_exact"), 1.0, "ours solves every deterministic case: {row:?}");
        assert!(!row["seconds_to_target"].is_empty(), "{row:?}");
    }
    for contender in ["ours-paper", "csrl", "crm", "model", "dqn"] {
        assert!(rows.iter().any(|r| r["contender"] == contender), "no {contender} rows");
    }
    // The model-based peer, at its training horizons, by its own stopping rule: near the
    // optimum everywhere, with every simulator call counted.
    for row in rows.iter().filter(|r| r["contender"] == "model" && r["horizon"] == r["train_horizon"]) {
        assert!(number(row, "ratio") >= 0.98, "the model-based peer below 98% of the optimum: {row:?}");
        assert!(number(row, "simulator_calls") > 0.0 && !row["calls_to_target"].is_empty(), "{row:?}");
    }
    let report = std::fs::read_to_string(out.join("REPORT.md")).unwrap();
    for heading in [
        "## Deterministic (p = 1)",
        "## Stochastic (p = 0.8)",
        "## Sequential delivery, p = 0.8",
        "## What reaching the target costs (p = 0.8)",
    ] {
        assert!(report.contains(heading), "REPORT.md lacks {heading}");
    }
    assert!(is_png(&out.join("fig5-sequential-delivery.png")));

    let csv = std::fs::read_to_string(out.join("results.csv")).unwrap();
    let second = run_ok(
        command("learner").args(["experiment", "paper", "--quick", "--out"]).arg(&out).output().unwrap(),
        "the rerun",
    );
    assert!(second.contains("36 cells (36 already done)"), "{second}");
    assert!(std::fs::read_to_string(out.join("results.csv")).unwrap() == csv, "a rerun reports other numbers");
}

/// `learner baseline METHOD CASE FLAGS --json --out RUN`: its summary.
fn baseline_summary(method: &str, case: &Path, flags: &[&str], run: &Path) -> Value {
    let summary = run_ok(
        command("learner")
            .args(["baseline", method])
            .arg(case)
            .args(flags)
            .args(["--json", "--out"])
            .arg(run)
            .output()
            .unwrap(),
        &format!("baseline {method}"),
    );
    serde_json::from_str(&summary).unwrap()
}

/// `learner eval RUN --json`: one evaluation per horizon.
fn eval_json(run: &Path) -> Value {
    serde_json::from_str(&run_ok(command("learner").arg("eval").arg(run).arg("--json").output().unwrap(), "eval"))
        .unwrap()
}

#[test]
fn a_baseline_run_is_evaluated_and_played_back() {
    let dir = scratch_dir("baseline-playback");
    let run = dir.join("crm");
    let case = case_path("sequential_delivery_0");
    let summary = baseline_summary("crm", &case, &["--slip", "1", "--horizon", "30", "--steps", "200000"], &run);
    assert_eq!(summary["success_exact"], 1.0, "CRM solves deterministic sequential delivery: {summary}");
    assert_eq!(summary["stop"], "target");

    let eval = eval_json(&run);
    assert_eq!(eval[0]["success_exact"], summary["success_exact"], "eval reads the baseline's policy back");

    let played = run_ok(
        command("learner").arg("playback").arg(&run).args(["--start", "4,4", "--seed", "2"]).output().unwrap(),
        "playback",
    );
    assert!(played.contains("succeeded"), "{played}");
    let gif = std::fs::read(run.join("playback-4-4-s2.gif")).unwrap();
    assert!(gif.starts_with(b"GIF89a"), "an animated GIF");
    assert!(is_png(&run.join("playback-4-4-s2.png")));

    let wall = command("learner").arg("playback").arg(&run).args(["--start", "1,1"]).output().unwrap();
    assert!(!wall.status.success());
    assert!(String::from_utf8_lossy(&wall.stderr).contains("--start 1,1: a wall"));
}

#[test]
fn baselines_with_an_episode_budget_repeat_from_their_seed() {
    let dir = scratch_dir("baseline-seed");
    let case = case_path("sequential_delivery_2");
    let learn = |name: &str, seed: &str| {
        let run = dir.join(name);
        run_ok(
            command("learner")
                .args(["baseline", "csrl"])
                .arg(&case)
                .args(["--slip", "0.8", "--episodes", "3000", "--seed", seed, "--out"])
                .arg(&run)
                .output()
                .unwrap(),
            "baseline csrl",
        );
        let summary: Value = serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
        (std::fs::read_to_string(run.join("policy.json")).unwrap(), summary["steps"].clone())
    };
    assert_eq!(learn("a", "4"), learn("b", "4"));
    assert_ne!(learn("a", "4"), learn("c", "5"), "another seed simulates other steps");
}

/// The model-based peer's time-indexed plan is saved, read back by `eval` (the same exact
/// value, its own estimate beside it) and played back; an episode budget is refused by name.
#[test]
fn a_model_based_run_is_evaluated_and_played_back_with_its_time_indexed_plan() {
    let dir = scratch_dir("model-playback");
    let run = dir.join("model");
    let case = case_path("sequential_delivery_2");
    let summary = baseline_summary("model", &case, &["--slip", "0.8", "--whole-budget"], &run);
    let number = |key: &str| summary[key].as_f64().unwrap_or_else(|| panic!("{key} in {summary}"));
    assert!(number("ratio") >= 0.98, "near the optimum by its own rule: {summary}");
    assert!((number("estimated_value") - number("success_exact")).abs() <= 0.01, "{summary}");
    assert_eq!(summary["stop"], "converged");
    assert!(number("simulator_calls") > 0.0 && number("peak_memory_bytes") > 0.0, "{summary}");
    let policy: Value = serde_json::from_str(&std::fs::read_to_string(run.join("policy.json")).unwrap()).unwrap();
    assert_eq!(policy["time_slots"], summary["horizon"], "a time-indexed plan");

    let eval = eval_json(&run);
    assert_eq!(eval[0]["success_exact"], summary["success_exact"], "eval reads the plan back");
    let played = run_ok(
        command("learner").arg("playback").arg(&run).args(["--start", "4,4", "--seed", "1"]).output().unwrap(),
        "playback",
    );
    assert!(played.contains("moves"), "{played}");

    let episodes =
        command("learner").args(["baseline", "model"]).arg(&case).args(["--episodes", "10"]).output().unwrap();
    assert!(!episodes.status.success());
    assert!(String::from_utf8_lossy(&episodes.stderr).contains("--episodes: the model planner plays no episodes"));
}

#[test]
fn a_dqn_run_saves_its_network_and_eval_and_playback_play_its_greedy_policy() {
    let dir = scratch_dir("dqn-playback");
    let run = dir.join("dqn");
    let case = case_path("sequential_delivery_0");
    let summary =
        baseline_summary("dqn", &case, &["--slip", "1", "--horizon", "30", "--steps", "3000", "--whole-budget"], &run);
    assert_eq!(summary["steps"], 3000, "{summary}");
    assert!(summary["training_steps"].as_u64().is_some_and(|n| n > 0), "{summary}");
    assert!(run.join("network.safetensors").is_file());

    let eval = eval_json(&run);
    assert_eq!(eval[0]["success_exact"], summary["success_exact"], "eval plays the network's greedy policy");
    let played = run_ok(
        command("learner").arg("playback").arg(&run).args(["--start", "4,4", "--seed", "1"]).output().unwrap(),
        "playback",
    );
    assert!(played.contains("moves"), "{played}");

    std::fs::write(run.join("network.safetensors"), b"not weights").unwrap();
    let damaged = command("learner").arg("eval").arg(&run).output().unwrap();
    assert!(!damaged.status.success());
    assert!(String::from_utf8_lossy(&damaged.stderr).contains("network.safetensors"), "refused by name");
}

#[test]
fn scale_suite_scores_every_contender_on_generated_worlds_and_a_rerun_skips_finished_cells() {
    let out = scratch_dir("scale-small");
    let suite = || {
        let mut c = command("learner");
        c.args(["experiment", "scale", "--sizes", "8,10", "--families", "maze", "--seconds", "3", "--actors", "1"]);
        c.arg("--out").arg(&out);
        c
    };
    let first = run_ok(suite().output().unwrap(), "experiment scale");
    assert!(first.contains("10 cells (0 already done)"), "{first}");
    let rows = csv_rows(&out.join("results.csv"));
    assert_eq!(rows.len(), 10, "two worlds × five contenders");
    let number = |row: &std::collections::HashMap<String, String>, key: &str| -> f64 {
        row[key].parse().unwrap_or_else(|_| panic!("{key} = {}", row[key]))
    };
    for row in &rows {
        assert!(number(row, "success_exact") <= number(row, "optimum") + 1e-9, "above the optimum: {row:?}");
        assert!(number(row, "peak_memory_bytes") >= 1e7, "a learner in under 10 MB: {row:?}");
        assert!(number(row, "disk_bytes") > 0.0 && number(row, "simulator_calls") > 0.0, "{row:?}");
        assert!(number(row, "train_seconds") <= 3.0 + 1.0, "past the 3 s budget: {row:?}");
    }
    let states = |size: &str| rows.iter().find(|r| r["size"] == size).map(|r| number(r, "product_states")).unwrap();
    assert!(states("10") > states("8"), "a bigger map has more product states");
    for contender in ["ours-best", "csrl", "crm", "model", "dqn"] {
        assert_eq!(rows.iter().filter(|r| r["contender"] == contender).count(), 2, "{contender}");
    }
    for row in rows.iter().filter(|r| r["contender"] == "model") {
        assert!(number(row, "ratio") >= 0.98, "the model-based peer below 98% of the optimum: {row:?}");
    }
    // The generated worlds are case files every tool reads.
    for name in ["maze-8-s0.toml", "maze-10-s0.toml"] {
        let check = command("learner").arg("check").arg(out.join("cases").join(name)).output().unwrap();
        run_ok(check, name);
    }
    let report = std::fs::read_to_string(out.join("REPORT.md")).unwrap();
    for heading in ["## Success", "## What reaching the target costs", "## Memory and disk", "## Against the goals"] {
        assert!(report.contains(heading), "REPORT.md lacks {heading}");
    }
    for chart in ["success-maze.png", "time-to-target.png", "calls-to-target.png"] {
        assert!(is_png(&out.join(chart)), "{chart}");
    }
    let csv = std::fs::read_to_string(out.join("results.csv")).unwrap();
    let second = run_ok(suite().output().unwrap(), "the rerun");
    assert!(second.contains("10 cells (10 already done)"), "{second}");
    assert!(std::fs::read_to_string(out.join("results.csv")).unwrap() == csv, "a rerun reports other numbers");
}
