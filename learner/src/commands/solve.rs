//! `learner solve`: the exact optimum of case studies at chosen horizons.

use crate::cli::SemanticsArg;
use crate::jobs::cases::load_case;
use anyhow::ensure;
use ltlzero::product::{Product, Semantics};
use ltlzero::solver;
use ltlzero::world::Case;
use serde::Serialize;
use std::path::PathBuf;

/// Which horizons to solve for.
#[derive(Debug, Clone)]
enum Horizons {
    /// The case file's own `horizon`.
    FromFile,
    /// The case file's `[paper] horizons`.
    Paper,
    Listed(Vec<usize>),
}

/// Validated `solve` flags with the cases loaded.
#[derive(Debug)]
pub struct SolveRequest {
    cases: Vec<Case>,
    slip: Option<f64>,
    horizons: Horizons,
    semantics: Option<Semantics>,
}

impl SolveRequest {
    pub fn new(
        paths: &[PathBuf],
        slip: Option<f64>,
        horizon: &[i64],
        paper_horizons: bool,
        semantics: Option<SemanticsArg>,
    ) -> anyhow::Result<SolveRequest> {
        if let Some(p) = slip {
            ensure!((0.0..=1.0).contains(&p), "--slip {p}: not a probability in [0, 1]");
        }
        let horizons = if paper_horizons {
            Horizons::Paper
        } else if horizon.is_empty() {
            Horizons::FromFile
        } else {
            Horizons::Listed(horizon.iter().map(|&t| crate::cli::horizon_flag(t)).collect::<anyhow::Result<_>>()?)
        };
        let semantics = semantics.map(|s| match s {
            SemanticsArg::FirstAcceptance => Semantics::FirstAcceptance,
            SemanticsArg::EndOfHorizon => Semantics::EndOfHorizon,
        });
        let cases = paths.iter().map(|p| load_case(p)).collect::<anyhow::Result<Vec<_>>>()?;
        Ok(SolveRequest { cases, slip, horizons, semantics })
    }
}

#[derive(Serialize)]
struct CaseReport {
    case: String,
    slip: f64,
    semantics: Semantics,
    results: Vec<HorizonReport>,
}

#[derive(Serialize)]
struct HorizonReport {
    horizon: usize,
    /// Mean optimal success over the valid starts (the paper's protocol).
    optimum: f64,
    /// Mean optimal success over all candidate starts, valid or not.
    optimum_over_candidates: f64,
    valid_starts: usize,
    candidate_starts: usize,
}

fn report(case: &Case, request: &SolveRequest) -> anyhow::Result<CaseReport> {
    let world = case.world.clone().with_slip(request.slip.unwrap_or(case.world.slip()));
    let semantics = request.semantics.unwrap_or(case.semantics);
    let product = Product::new(world, &case.formula)?;
    let horizons = match &request.horizons {
        Horizons::FromFile => vec![case.horizon],
        Horizons::Paper => {
            ensure!(!case.paper.horizons.is_empty(), "{}: the case file has no [paper] horizons", case.name);
            case.paper.horizons.clone()
        }
        Horizons::Listed(list) => list.clone(),
    };
    let results = horizons
        .into_iter()
        .map(|horizon| {
            let bar = crate::jobs::progress::bar(horizon as u64, "{bar:30} time layer {pos}/{len} {elapsed_precise}");
            let starts = solver::optimum(&product, horizon, semantics, &mut |_| bar.inc(1))
                .map_err(|e| anyhow::anyhow!("{}: {e}", case.name))?;
            bar.finish_and_clear();
            Ok(HorizonReport {
                horizon,
                optimum: starts.mean_over_valid(),
                optimum_over_candidates: starts.mean_over(product.world().starts()),
                valid_starts: starts.valid().len(),
                candidate_starts: starts.values.len(),
            })
        })
        .collect::<anyhow::Result<_>>()?;
    Ok(CaseReport { case: case.name.clone(), slip: product.world().slip(), semantics, results })
}

pub fn run(request: &SolveRequest, json: bool) -> anyhow::Result<()> {
    let reports = request.cases.iter().map(|c| report(c, request)).collect::<anyhow::Result<Vec<_>>>()?;
    if json {
        for r in &reports {
            if reports.len() == 1 {
                println!("{}", serde_json::to_string_pretty(r)?);
            } else {
                println!("{}", serde_json::to_string(r)?);
            }
        }
        return Ok(());
    }
    println!(
        "{:<24} {:>5}  {:<17} {:>5}  {:>8}  {:>13}  {:>10}",
        "case", "slip", "semantics", "T", "optimum", "valid/starts", "all starts"
    );
    for r in &reports {
        for h in &r.results {
            println!(
                "{:<24} {:>5}  {:<17} {:>5}  {:>8.4}  {:>13}  {:>10.4}",
                r.case,
                r.slip,
                r.semantics.name(),
                h.horizon,
                h.optimum,
                format!("{}/{}", h.valid_starts, h.candidate_starts),
                h.optimum_over_candidates
            );
        }
    }
    Ok(())
}
