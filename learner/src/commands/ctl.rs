//! `learner ctl`: the gRPC control plane from the command line.

use crate::cli::{CtlArgs, CtlCommand};
use anyhow::Context;
use ltlzero::transport::grpc::{ClientOptions, LearnerClient};
use ltlzero::transport::protocol::{ExperimentState, ExperimentStatus, StartRequest};
use std::time::Duration;

pub fn run(args: &CtlArgs) -> anyhow::Result<()> {
    let mut options = ClientOptions::new(args.learner.clone());
    options.token = args.token.clone();
    options.tls_domain = args.tls_domain.clone();
    if let Some(ca) = &args.tls_ca {
        options.tls_ca_pem = Some(std::fs::read(ca).with_context(|| format!("{}: cannot read", ca.display()))?);
    }
    // The case file is read and checked before the learner is called: its errors name the
    // user's own path, and a missing file is not reported as an unreachable learner.
    let start = match &args.command {
        CtlCommand::Start { case, settings } => {
            // The file travels as read (Case::source), so a remote learner needs no access to it.
            let parsed = ltlzero::world::Case::load(case)?;
            Some(StartRequest { case_toml: parsed.source, case_name: parsed.name, settings: settings.clone() })
        }
        _ => None,
    };
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    runtime.block_on(async {
        let mut client = LearnerClient::connect(&options).await?;
        match &args.command {
            CtlCommand::Start { .. } => {
                let id = client.start(start.as_ref().expect("read above")).await?;
                println!("{id}");
            }
            CtlCommand::Stop { id } => print(&[client.stop(id).await?], false),
            CtlCommand::Status { id, watch, json } => loop {
                let all = client.status(id.as_deref()).await?;
                print(&all, *json);
                if !*watch || all.iter().all(|s| s.state != ExperimentState::Running) {
                    break;
                }
                tokio::time::sleep(Duration::from_secs(1)).await;
            },
            CtlCommand::List { json } => print(&client.list().await?, *json),
        }
        Ok(())
    })
}

fn print(all: &[ExperimentStatus], json: bool) {
    if json {
        for s in all {
            println!("{}", serde_json::to_string(s).expect("a status serialises"));
        }
        return;
    }
    println!(
        "{:<22} {:<22} {:<8} {:>8} {:>8} {:>8} {:>8} {:>6} {:>10} {:>9} {:>8} {:>8}",
        "experiment",
        "case",
        "state",
        "episodes",
        "success",
        "optimum",
        "weights",
        "actors",
        "episodes/s",
        "M steps/s",
        "buffer",
        "dropped"
    );
    for s in all {
        let buffer = 100.0 * s.buffer_fill as f64 / s.buffer_capacity.max(1) as f64;
        println!(
            "{:<22} {:<22} {:<8} {:>8} {:>7.2}% {:>7.2}% {:>8} {:>6} {:>10.1} {:>9.2} {:>7.0}% {:>8}{}",
            s.experiment_id,
            s.case_name,
            s.state.name(),
            s.episodes,
            100.0 * s.success_exact,
            100.0 * s.optimum,
            s.weights_version,
            s.actors,
            s.episodes_per_second,
            s.search_steps_per_second / 1e6,
            buffer,
            s.dropped_episodes,
            if s.reason.is_empty() { String::new() } else { format!("  ({})", s.reason) }
        );
        for a in &s.actor_details {
            println!(
                "    actor {:<24} {:>6} episodes, lag min/avg/max {}/{:.1}/{}, idle {:.1} s",
                a.actor_run_id, a.episodes, a.lag_min, a.lag_avg, a.lag_max, a.idle_seconds
            );
        }
    }
}
