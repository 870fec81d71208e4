//! `/metrics` of `learner serve`: every experiment's figures, read from the hub at each
//! scrape (so they are exactly what `ctl status` says at that moment), beside the process's
//! own instruments ([`crate::telemetry`]). docs/metrics.md lists every name.

use crate::hub::LearnerHub;
use crate::telemetry::INSTRUMENTS;
use ltlzero::transport::protocol::ExperimentState;
use prometheus_client::collector::Collector;
use prometheus_client::encoding::{DescriptorEncoder, EncodeMetric};
use prometheus_client::metrics::counter::ConstCounter;
use prometheus_client::metrics::gauge::ConstGauge;
use prometheus_client::registry::{Registry, Unit};
use std::sync::Arc;

/// The learner's registry: the hub's experiments and this process's instruments.
pub fn registry(hub: Arc<LearnerHub>) -> Registry {
    let mut registry = Registry::default();
    let instruments = &*INSTRUMENTS;
    registry.register_with_unit(
        "ltlzero_episode_log_sync",
        "Time each durable append to an episode log took (write and sync)",
        Unit::Seconds,
        instruments.log_sync_seconds.clone(),
    );
    registry.register_with_unit(
        "ltlzero_checkpoint_duration",
        "Time each checkpoint took to write, its log's compaction included",
        Unit::Seconds,
        instruments.checkpoint_seconds.clone(),
    );
    registry.register(
        "ltlzero_grpc_requests",
        "gRPC calls by method and answer (refusals are the codes other than ok)",
        instruments.grpc_calls.clone(),
    );
    registry.register(
        "ltlzero_policy_lag_versions",
        "Policy lag of each ingested episode: weights versions between the one it was played with and the newest",
        instruments.policy_lag.clone(),
    );
    registry.register_collector(Box::new(HubCollector { hub }));
    registry
}

/// Reads every experiment's status at each scrape.
struct HubCollector {
    hub: Arc<LearnerHub>,
}

impl std::fmt::Debug for HubCollector {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("HubCollector")
    }
}

/// Prometheus's unit of a fraction: `_ratio`.
fn ratio() -> Unit {
    Unit::Other("ratio".to_string())
}

type Labels = Vec<(&'static str, String)>;

/// One metric family: its descriptor, then a sample per label set.
fn family<M: EncodeMetric>(
    encoder: &mut DescriptorEncoder,
    name: &str,
    help: &str,
    unit: Option<Unit>,
    rows: Vec<(Labels, M)>,
) -> std::fmt::Result {
    let Some(first) = rows.first() else { return Ok(()) };
    let mut metric = encoder.encode_descriptor(name, help, unit.as_ref(), first.1.metric_type())?;
    for (labels, value) in &rows {
        value.encode(metric.encode_family(labels)?)?;
    }
    Ok(())
}

impl Collector for HubCollector {
    fn encode(&self, mut encoder: DescriptorEncoder) -> std::fmt::Result {
        let experiments = self.hub.experiments();
        let rows: Vec<_> = experiments
            .iter()
            .map(|(dir, handle)| {
                let status = handle.status();
                let labels: Labels =
                    vec![("experiment", status.experiment_id.clone()), ("case", status.case_name.clone())];
                (labels, status, dir, handle.link.budget.held())
            })
            .collect();
        let counter = |f: &dyn Fn(&ltlzero::transport::protocol::ExperimentStatus) -> u64| {
            rows.iter().map(|(l, s, _, _)| (l.clone(), ConstCounter::new(f(s)))).collect::<Vec<_>>()
        };
        let gauge = |f: &dyn Fn(&ltlzero::transport::protocol::ExperimentStatus) -> f64| {
            rows.iter().map(|(l, s, _, _)| (l.clone(), ConstGauge::new(f(s)))).collect::<Vec<_>>()
        };
        let e = &mut encoder;
        family(e, "ltlzero_episodes", "Episodes played", None, counter(&|s| s.episodes))?;
        family(
            e,
            "ltlzero_successful_episodes",
            "Episodes that satisfied the task",
            None,
            counter(&|s| s.successful_episodes),
        )?;
        family(e, "ltlzero_training_steps", "Training steps of the network", None, counter(&|s| s.training_steps))?;
        family(
            e,
            "ltlzero_dropped_episodes",
            "Episodes dropped for their policy lag",
            None,
            counter(&|s| s.dropped_episodes),
        )?;
        family(
            e,
            "ltlzero_episodes_per_second",
            "Episodes a second, recently",
            None,
            gauge(&|s| s.episodes_per_second),
        )?;
        family(
            e,
            "ltlzero_search_steps_per_second",
            "Search steps (simulator calls) a second, recently",
            None,
            gauge(&|s| s.search_steps_per_second),
        )?;
        family(
            e,
            "ltlzero_success_exact",
            "The extracted policy's exact success at the last evaluation, mean over valid starts",
            Some(ratio()),
            gauge(&|s| s.success_exact),
        )?;
        family(
            e,
            "ltlzero_optimum",
            "The exact optimum, mean over valid starts",
            Some(ratio()),
            gauge(&|s| s.optimum),
        )?;
        family(
            e,
            "ltlzero_success_to_optimum",
            "The exact success over the optimum",
            Some(ratio()),
            gauge(&|s| if s.optimum > 0.0 { s.success_exact / s.optimum } else { 0.0 }),
        )?;
        family(e, "ltlzero_weights_version", "The newest weights version", None, gauge(&|s| s.weights_version as f64))?;
        family(e, "ltlzero_replay_fill", "Samples in the replay buffer", None, gauge(&|s| s.buffer_fill as f64))?;
        family(
            e,
            "ltlzero_replay_capacity",
            "Samples the replay buffer holds",
            None,
            gauge(&|s| s.buffer_capacity as f64),
        )?;
        family(e, "ltlzero_actors", "Actors heard from in the last 10 s", None, gauge(&|s| f64::from(s.actors)))?;
        family(
            e,
            "ltlzero_training",
            "Training time so far (once ended, until the end)",
            Some(Unit::Seconds),
            gauge(&|s| s.seconds),
        )?;
        let running =
            |s: &ltlzero::transport::protocol::ExperimentStatus| f64::from(s.state == ExperimentState::Running);
        family(
            e,
            "ltlzero_experiment_running",
            "1 while the experiment runs, 0 once it has ended",
            None,
            gauge(&running),
        )?;
        let on_disk = |(labels, _, dir, _): &(Labels, _, &std::path::PathBuf, usize)| {
            let bytes = std::fs::metadata(dir.join("episodes.log")).map_or(0, |m| m.len());
            (labels.clone(), ConstGauge::new(bytes as f64))
        };
        family(
            e,
            "ltlzero_episode_log",
            "Bytes of the episode log",
            Some(Unit::Bytes),
            rows.iter().map(on_disk).collect(),
        )?;
        let age = rows
            .iter()
            .filter_map(|(labels, _, dir, _)| {
                let written = std::fs::metadata(dir.join("checkpoint")).and_then(|m| m.modified()).ok()?;
                Some((labels.clone(), ConstGauge::new(written.elapsed().map_or(0.0, |d| d.as_secs_f64()))))
            })
            .collect();
        family(e, "ltlzero_checkpoint_age", "Time since the last checkpoint was written", Some(Unit::Seconds), age)?;
        let held = rows.iter().map(|(labels, _, _, held)| (labels.clone(), ConstGauge::new(*held as f64))).collect();
        family(
            e,
            "ltlzero_inbound_held",
            "Bytes of received episodes waiting for the experiment's loop",
            Some(Unit::Bytes),
            held,
        )?;
        let lag = rows
            .iter()
            .flat_map(|(labels, status, _, _)| {
                status.actor_details.iter().map(move |a| {
                    let mut labels = labels.clone();
                    labels.push(("actor", a.actor_run_id.clone()));
                    (labels, ConstGauge::new(a.lag_avg))
                })
            })
            .collect();
        family(e, "ltlzero_actor_policy_lag_average_versions", "Each actor's mean policy lag", None, lag)?;
        Ok(())
    }
}
