//! The generalization suite's REPORT.md, results.csv and plots, and the bars of the issue
//! on one network for many worlds and tasks, each stated as met, not met or not run.

use super::{FineTune, Part, Results, Scored, pool_name};
use crate::pictures::charts::{Axes, Chart, Legend, Look, Series, write_chart};
use crate::suite::format::{goal_line, pct, seconds};
use anyhow::Context;
use std::fmt::Write as _;
use std::path::Path;

pub fn write(out: &Path, results: &Results, command: &str) -> anyhow::Result<()> {
    std::fs::write(out.join("REPORT.md"), markdown(results, command))
        .with_context(|| format!("{}: cannot write REPORT.md", out.display()))?;
    std::fs::write(out.join("results.csv"), csv(results))
        .with_context(|| format!("{}: cannot write results.csv", out.display()))?;
    for (name, chart) in charts(results) {
        write_chart(&chart, &out.join(name))?;
    }
    Ok(())
}

/// A success beside the optimum, as "62.4% (0.713)"; — when not scored.
fn success(value: Option<f64>, ratio: Option<f64>) -> String {
    match (value, ratio) {
        (Some(v), Some(r)) => format!("{}% ({r:.3})", pct(v)),
        _ => "—".to_string(),
    }
}

/// The online mode's rate with its interval, as "81.0% (74.2–86.1)".
fn online(s: &Scored) -> String {
    match (s.score.online, s.score.online_interval) {
        (Some(rate), Some((low, high))) => format!("{}% ({}–{})", pct(rate), pct(low), pct(high)),
        _ => "—".to_string(),
    }
}

/// The online rate over the optimum, if sampled.
fn online_ratio(s: &Scored) -> Option<f64> {
    let rate = s.score.online?;
    Some(if s.score.optimum > 0.0 { rate / s.score.optimum } else { 0.0 })
}

fn part(results: &Results, part: Part) -> impl Iterator<Item = &Scored> {
    results.scores.iter().filter(move |s| s.part == part)
}

fn mean(values: impl Iterator<Item = f64>) -> Option<f64> {
    let values: Vec<f64> = values.collect();
    (!values.is_empty()).then(|| values.iter().sum::<f64>() / values.len() as f64)
}

fn markdown(results: &Results, command: &str) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "# Generalization: networks on worlds and tasks they never saw\n");
    let _ = writeln!(
        out,
        "Written by `{command}`. Every network is ours with `--preset map` (the value-iteration network on the \
         effect planes); every figure is scored by the referee: a greedy policy (the network alone, no search) \
         and a saved policy exactly, the online mode (a search guided by the network at every step, {} \
         simulations a step) over {} sampled runs with its 95% Wilson interval. Ratios are over each world's own \
         exact optimum.\n",
        results.online_simulations.map_or("each run's own".to_string(), |n| n.to_string()),
        results.online_runs
    );
    office(&mut out, results);
    held_out(&mut out, results);
    fine_tuning(&mut out, &results.fine_tunes);
    paper(&mut out, results);
    craft(&mut out, results);
    bars(&mut out, results);
    let _ = writeln!(
        out,
        "\n## Files\n\n- `results.csv`: one row per network and world.\n- `success-vs-training-worlds.png`, \
         `time-to-target.png`: the plots.\n- `cases/`: every held-out and decorated world, for `learner eval RUN \
         --case` and `learner solve`.\n- `runs/`: every network (`learner eval`, `learner train --init`)."
    );
    out
}

fn office(out: &mut String, results: &Results) {
    let _ = writeln!(out, "## The decorated office (the paper's Sec. 6 example; p = 0.8, T = 150)\n");
    let _ = writeln!(
        out,
        "The office world trained on (`office`), then extra decorations placed at random (`learner decorate`), \
         none sealing a room. *Saved policy*: the office run's table (the network where it has no row), as it \
         would be deployed. `pool-N`: a network pretrained on N generated worlds and never on an office.\n"
    );
    let _ = writeln!(
        out,
        "| world | extra | optimum | saved policy | office: alone | office: online | pool: alone | pool: online |"
    );
    let _ = writeln!(out, "|---|---:|---:|---:|---:|---:|---:|---:|");
    let scores: Vec<&Scored> = part(results, Part::Office).collect();
    for s in scores.iter().filter(|s| s.network == "office") {
        let pool = scores.iter().find(|p| p.network != "office" && p.score.case == s.score.case);
        let _ = writeln!(
            out,
            "| {} | {} | {}% | {} | {} | {} | {} | {} |",
            s.score.case,
            s.extra.unwrap_or(0),
            pct(s.score.optimum),
            success(s.score.saved_policy_exact, s.score.saved_policy_ratio),
            success(s.score.greedy_exact, s.score.greedy_ratio),
            online(s),
            pool.map_or("—".into(), |p| success(p.score.greedy_exact, p.score.greedy_ratio)),
            pool.map_or("—".into(), |p| online(p)),
        );
    }
    let _ = writeln!(out);
}

fn held_out(out: &mut String, results: &Results) {
    let _ = writeln!(out, "## Held-out generated worlds: zero-shot\n");
    let _ = writeln!(
        out,
        "Networks pretrained on pools of generated 12×12 worlds (`learner pretrain --generate`, the families in \
         turn, seeds from 0) and the prior (one episode on one of them: the plan the network starts as), played \
         greedily on worlds of seeds from 1000 they never saw; the largest pool's network online too.\n"
    );
    let largest = results.largest_pool();
    let mut header = "| world | T | optimum |".to_string();
    let mut rule = "|---|---:|---:|".to_string();
    for n in &results.pools {
        let _ = write!(header, " {} alone |", pool_name(*n));
        rule.push_str("---:|");
    }
    let _ = writeln!(out, "{header} {} online |\n{rule}---:|", pool_name(largest));
    let first = pool_name(results.pools.first().copied().unwrap_or(0));
    for s in part(results, Part::HeldOut).filter(|s| s.network == first) {
        let mut row = format!("| {} | {} | {}% |", s.score.case, s.score.horizon, pct(s.score.optimum));
        for n in &results.pools {
            let cell =
                part(results, Part::HeldOut).find(|p| p.network == pool_name(*n) && p.score.case == s.score.case);
            let _ =
                write!(row, " {} |", cell.map_or("—".into(), |c| success(c.score.greedy_exact, c.score.greedy_ratio)));
        }
        let big =
            part(results, Part::HeldOut).find(|p| p.network == pool_name(largest) && p.score.case == s.score.case);
        let _ = writeln!(out, "{row} {} |", big.map_or("—".into(), online));
    }
    let _ = write!(out, "| mean ratio | | |");
    for n in &results.pools {
        let m = mean(
            part(results, Part::HeldOut).filter(|p| p.network == pool_name(*n)).filter_map(|p| p.score.greedy_ratio),
        );
        let _ = write!(out, " {} |", m.map_or("—".into(), |m| format!("{m:.3}")));
    }
    let m = mean(part(results, Part::HeldOut).filter(|p| p.network == pool_name(largest)).filter_map(online_ratio));
    let _ = writeln!(out, " {} |\n", m.map_or("—".into(), |m| format!("{m:.3}")));
    let _ = writeln!(out, "![success against the number of training worlds](success-vs-training-worlds.png)\n");
}

fn fine_tuning(out: &mut String, fine: &[FineTune]) {
    let _ = writeln!(out, "## Fine-tuning against training from scratch\n");
    let _ = writeln!(
        out,
        "`learner train CASE --preset map` from scratch and with `--init` the largest pool's network, each to \
         98% of the optimum or its budget; seconds of training to the target (— where the budget ran out).\n"
    );
    fine_table(out, fine);
    let _ = writeln!(out, "\n![seconds to the target](time-to-target.png)\n");
}

/// Each world's two attempts (at its p, where given), side by side.
fn fine_table(out: &mut String, fine: &[FineTune]) {
    let _ = writeln!(
        out,
        "| world | p | product states | scratch: to 98% | final | pretrained: to 98% | final | speed-up |"
    );
    let _ = writeln!(out, "|---|---:|---:|---:|---:|---:|---:|---:|");
    for f in fine {
        let speed = match (f.scratch.seconds_to_target, f.pretrained.seconds_to_target) {
            (Some(a), Some(b)) if b > 0.0 => format!("{:.2}×", a / b),
            _ => "—".to_string(),
        };
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {:.3} | {} | {:.3} | {speed} |",
            f.case,
            f.slip.map_or("0.8".to_string(), |p| p.to_string()),
            f.product_states,
            seconds(f.scratch.seconds_to_target),
            f.scratch.ratio,
            seconds(f.pretrained.seconds_to_target),
            f.pretrained.ratio
        );
    }
}

/// Seconds to the target summed over `fine`, and how many got there, for one way of training.
fn totals(fine: &[FineTune], attempt: fn(&FineTune) -> &super::Attempt) -> (usize, f64) {
    let reached: Vec<f64> = fine.iter().filter_map(|f| attempt(f).seconds_to_target).collect();
    (reached.len(), reached.iter().sum())
}

fn paper(out: &mut String, results: &Results) {
    let _ = writeln!(
        out,
        "## The paper's cases from one pretrained network
"
    );
    let _ = writeln!(
        out,
        "One network pretrained on every case below (`learner pretrain --case … --preset map`, {}), then each case \
         trained with `learner train CASE --preset map` from scratch and with `--init` that network, at the \
         file's p and at p = 1; seconds of training to 98% of the optimum (at p = 1: to solving it). The \
         pretraining saw each case, so this is fine-tuning on known worlds.\n",
        seconds(results.paper_pretraining_seconds)
    );
    fine_table(out, &results.paper);
    let (n, scratch) = totals(&results.paper, |f| &f.scratch);
    let (m, pretrained) = totals(&results.paper, |f| &f.pretrained);
    let _ = writeln!(
        out,
        "\nAt the target: {n} of {} from scratch in {scratch:.1} s in all; {m} of {} from the pretrained network in \
         {pretrained:.1} s (+ {} of pretraining).\n",
        results.paper.len(),
        results.paper.len(),
        seconds(results.paper_pretraining_seconds)
    );
}

fn craft(out: &mut String, results: &Results) {
    let _ = writeln!(out, "## Unseen tasks: the craft world, one task left out\n");
    let _ = writeln!(
        out,
        "A network pretrained on the other nine craft tasks (same map, other formulas), played greedily on the \
         task left out, beside the prior (one episode on one other craft task): what pretraining adds to the \
         plan the network starts as.\n"
    );
    let _ = writeln!(out, "| task left out | p | T | optimum | pretrained on the other nine | prior |");
    let _ = writeln!(out, "|---|---:|---:|---:|---:|---:|");
    let prior = pool_name(0);
    for s in part(results, Part::Craft).filter(|s| s.network != prior) {
        let before = part(results, Part::Craft)
            .find(|p| p.network == prior && p.score.case == s.score.case && p.score.slip == s.score.slip);
        let _ = writeln!(
            out,
            "| {} | {} | {} | {}% | {} | {} |",
            s.score.case,
            s.score.slip,
            s.score.horizon,
            pct(s.score.optimum),
            success(s.score.greedy_exact, s.score.greedy_ratio),
            before.map_or("—".into(), |p| success(p.score.greedy_exact, p.score.greedy_ratio))
        );
    }
    let _ = writeln!(out);
}

/// The least of `values`, with whether every one clears `bar`.
fn all_at_least(values: &[f64], bar: f64) -> (Option<bool>, Vec<String>) {
    match values.iter().copied().reduce(f64::min) {
        Some(least) => (Some(least >= bar), vec![format!("least {least:.3} over {}", values.len())]),
        None => (None, Vec::new()),
    }
}

fn bars(out: &mut String, results: &Results) {
    let _ = writeln!(out, "## The bars\n");
    for network in ["office".to_string(), pool_name(results.largest_pool())] {
        let scores: Vec<&Scored> = part(results, Part::Office).filter(|s| s.network == network).collect();
        let online: Vec<f64> = scores.iter().filter_map(|s| online_ratio(s)).collect();
        let greedy: Vec<f64> = scores.iter().filter_map(|s| s.score.greedy_ratio).collect();
        let (met, figures) = all_at_least(&online, 0.95);
        goal_line(out, &format!("decorated office, `{network}` online ≥ 0.95 of each optimum"), met, &figures);
        let (met, figures) = all_at_least(&greedy, 0.90);
        goal_line(out, &format!("decorated office, `{network}` alone ≥ 0.90 of each optimum"), met, &figures);
    }
    let largest = pool_name(results.largest_pool());
    let held: Vec<&Scored> = part(results, Part::HeldOut).filter(|s| s.network == largest).collect();
    let greedy: Vec<f64> = held.iter().filter_map(|s| s.score.greedy_ratio).collect();
    let online: Vec<f64> = held.iter().filter_map(|s| online_ratio(s)).collect();
    let (met, figures) = all_at_least(&greedy, 0.90);
    goal_line(out, &format!("held-out generated worlds, `{largest}` alone ≥ 0.90"), met, &figures);
    let (met, figures) = all_at_least(&online, 0.95);
    goal_line(out, &format!("held-out generated worlds, `{largest}` online ≥ 0.95"), met, &figures);
    let speed: Vec<f64> = results
        .fine_tunes
        .iter()
        .map(|f| match (f.scratch.seconds_to_target, f.pretrained.seconds_to_target) {
            (Some(a), Some(b)) if b > 0.0 => a / b,
            // A fine-tuning that never reached the target is no speed-up.
            _ => 0.0,
        })
        .collect();
    let (met, figures) = all_at_least(&speed, 5.0);
    goal_line(out, "fine-tuning reaches 98% at least 5× faster than from scratch", met, &figures);
    let craft: Vec<f64> =
        part(results, Part::Craft).filter(|s| s.network != pool_name(0)).filter_map(|s| s.score.greedy_ratio).collect();
    let (met, mut figures) = all_at_least(&craft, 0.90);
    let prior: Vec<f64> =
        part(results, Part::Craft).filter(|s| s.network == pool_name(0)).filter_map(|s| s.score.greedy_ratio).collect();
    if let Some(least) = prior.iter().copied().reduce(f64::min) {
        figures.push(format!("the prior alone: least {least:.3}"));
    }
    goal_line(out, "craft world, each task left out, zero-shot ≥ 0.90 at p = 1 and p = 0.8", met, &figures);
    let paper = &results.paper;
    let same = paper.iter().all(|f| f.scratch.seconds_to_target.is_none() || f.pretrained.seconds_to_target.is_some());
    let (n, scratch) = totals(paper, |f| &f.scratch);
    let (m, pretrained) = totals(paper, |f| &f.pretrained);
    let figures = vec![
        format!("from scratch {n} of {} at the target, {scratch:.1} s", paper.len()),
        format!(
            "from the pretrained network {m} of {}, {pretrained:.1} s + {} pretraining",
            paper.len(),
            seconds(results.paper_pretraining_seconds)
        ),
    ];
    goal_line(
        out,
        "the paper's cases fine-tuned from one pretrained network reach the target wherever training from scratch does",
        (!paper.is_empty()).then_some(same),
        &figures,
    );
}

fn csv(results: &Results) -> String {
    let mut out = String::from(
        "part,network,training_worlds,case,extra,family,size,slip,horizon,optimum,greedy,greedy_ratio,saved,\
         saved_ratio,online,online_low,online_high,online_runs\n",
    );
    let opt = |x: Option<f64>| x.map_or(String::new(), |x| format!("{x:.6}"));
    for s in &results.scores {
        let z = &s.score;
        let part = match s.part {
            Part::Office => "office",
            Part::HeldOut => "held-out",
            Part::Craft => "craft",
        };
        let _ = writeln!(
            out,
            "{part},{},{},{},{},{},{},{},{},{:.6},{},{},{},{},{},{},{},{}",
            s.network,
            s.training_worlds,
            z.case,
            s.extra.map_or(String::new(), |e| e.to_string()),
            s.family.clone().unwrap_or_default(),
            s.size.map_or(String::new(), |n| n.to_string()),
            z.slip,
            z.horizon,
            z.optimum,
            opt(z.greedy_exact),
            opt(z.greedy_ratio),
            opt(z.saved_policy_exact),
            opt(z.saved_policy_ratio),
            opt(z.online),
            opt(z.online_interval.map(|i| i.0)),
            opt(z.online_interval.map(|i| i.1)),
            z.online_runs
        );
    }
    out
}

fn charts(results: &Results) -> Vec<(String, Chart)> {
    let mut charts = Vec::new();
    let sides: Vec<usize> = {
        let mut s: Vec<usize> = part(results, Part::HeldOut).filter_map(|s| s.size).collect();
        s.sort_unstable();
        s.dedup();
        s
    };
    let series: Vec<Series> = sides
        .iter()
        .enumerate()
        .map(|(i, &side)| Series {
            name: format!("{side}×{side} held out, the network alone (mean ratio)"),
            points: results
                .pools
                .iter()
                .filter_map(|&n| {
                    let m = mean(
                        part(results, Part::HeldOut)
                            .filter(|s| s.size == Some(side) && s.network == pool_name(n))
                            .filter_map(|s| s.score.greedy_ratio),
                    )?;
                    Some((n as f64, 100.0 * m))
                })
                .collect(),
            look: Look::Measured(i),
        })
        .filter(|s| !s.points.is_empty())
        .collect();
    if !series.is_empty() {
        charts.push((
            "success-vs-training-worlds.png".to_string(),
            Chart {
                title: "zero-shot, the network alone, p = 0.8".into(),
                x_label: "generated 12×12 worlds pretrained on".into(),
                y_label: "success (% of each optimum)".into(),
                axes: Axes::Percent,
                series,
                legend: Legend::LowerRight,
            },
        ));
    }
    let points = |reached: &dyn Fn(&FineTune) -> Option<f64>| {
        let mut p: Vec<(f64, f64)> =
            results.fine_tunes.iter().filter_map(|f| Some((f.product_states as f64, reached(f)?.max(1e-3)))).collect();
        p.sort_by(|a, b| a.0.total_cmp(&b.0));
        p
    };
    let series: Vec<Series> = [
        Series {
            name: "from scratch".into(),
            points: points(&|f| f.scratch.seconds_to_target),
            look: Look::Scattered(0),
        },
        Series {
            name: "from the pretrained network".into(),
            points: points(&|f| f.pretrained.seconds_to_target),
            look: Look::Scattered(1),
        },
    ]
    .into_iter()
    .filter(|s| !s.points.is_empty())
    .collect();
    if !series.is_empty() {
        charts.push((
            "time-to-target.png".to_string(),
            Chart {
                title: "seconds to 98% of the optimum, held-out worlds".into(),
                x_label: "product states (world × automaton)".into(),
                y_label: "seconds".into(),
                axes: Axes::LogLog,
                series,
                legend: Legend::UpperLeft,
            },
        ));
    }
    charts
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::suite::generalize::Attempt;
    use ltlzero::transfer::ZeroShot;

    fn scored(part: Part, network: &str, greedy_ratio: f64, online: Option<f64>) -> Scored {
        let optimum = 0.8;
        Scored {
            part,
            network: network.to_string(),
            training_worlds: 9,
            extra: (part == Part::Office).then_some(2),
            family: None,
            size: Some(12),
            score: ZeroShot {
                case: format!("{network}-world"),
                slip: 0.8,
                horizon: 50,
                optimum,
                greedy_exact: Some(greedy_ratio * optimum),
                greedy_ratio: Some(greedy_ratio),
                greedy_sampled: None,
                saved_policy_exact: None,
                saved_policy_ratio: None,
                online: online.map(|r| r * optimum),
                online_interval: online.map(|r| (r * optimum - 0.05, r * optimum + 0.05)),
                online_runs: if online.is_some() { 100 } else { 0 },
            },
        }
    }

    fn attempt(seconds_to_target: Option<f64>) -> Attempt {
        Attempt { seconds_to_target, train_seconds: seconds_to_target.unwrap_or(30.0), episodes: 10, ratio: 0.98 }
    }

    fn fine(case: &str, slip: Option<f64>, scratch: Option<f64>, pretrained: Option<f64>) -> FineTune {
        FineTune {
            case: case.into(),
            slip,
            product_states: 100 * case.len(),
            network: "pool-9".into(),
            scratch: attempt(scratch),
            pretrained: attempt(pretrained),
        }
    }

    fn verdict(report: &str, bar: &str) -> String {
        report.lines().find(|l| l.contains(bar)).unwrap_or_else(|| panic!("no line for {bar} in\n{report}")).to_string()
    }

    #[test]
    fn the_bars_are_met_only_when_every_world_clears_them_and_a_fine_tuning_that_never_got_there_is_no_speed_up() {
        let results = Results {
            scores: vec![
                scored(Part::HeldOut, "pool-9", 0.95, Some(0.97)),
                scored(Part::HeldOut, "pool-9", 0.89, Some(0.99)),
                scored(Part::Craft, "craft-without-1", 0.93, None),
                // The prior is shown beside the pretrained network, not judged.
                scored(Part::Craft, "prior", 0.5, None),
                scored(Part::Office, "office", 0.92, Some(0.96)),
            ],
            fine_tunes: vec![fine("a", None, Some(10.0), Some(1.0)), fine("bb", None, Some(10.0), None)],
            // Where scratch never got there the pretrained network may; never the other way.
            paper: vec![fine("c", Some(1.0), None, Some(1.5)), fine("d", Some(0.8), Some(2.0), Some(1.0))],
            paper_pretraining_seconds: Some(4.0),
            pools: vec![1, 9],
            online_runs: 100,
            online_simulations: None,
        };
        let report = markdown(&results, "learner experiment generalize --quick");
        assert!(
            verdict(&report, "held-out generated worlds, `pool-9` alone").contains("**not met** (least 0.890 over 2)")
        );
        assert!(
            verdict(&report, "held-out generated worlds, `pool-9` online").contains("**met** (least 0.970 over 2)")
        );
        assert!(verdict(&report, "5× faster").contains("**not met** (least 0.000 over 2)"));
        assert!(verdict(&report, "craft world, each task").contains("**met**"));
        assert!(verdict(&report, "decorated office, `office` online").contains("**met** (least 0.960 over 1)"));
        assert!(verdict(&report, "decorated office, `pool-9` alone").contains("not run"));
        assert!(verdict(&report, "| a | 0.8 | 100 |").contains("10.00×"));
        assert!(
            verdict(&report, "wherever training from scratch does").contains(
                "**met** (from scratch 1 of 2 at the target, 2.0 s; from the pretrained network 2 of 2, 2.5 s"
            )
        );
        assert!(report.contains("| c | 1 | 100 | — |"), "{report}");
        assert!(report.contains("| 74.4% (0.930) | — |"), "the prior beside it only where it played the same case");
        let csv = csv(&results);
        assert_eq!(csv.lines().count(), 1 + results.scores.len());
        assert!(csv.lines().nth(1).unwrap().starts_with("held-out,pool-9,9,pool-9-world,"));
    }
}
