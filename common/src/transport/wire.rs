//! The protocol's messages ([`super::protocol`]) to and from the protobuf types of
//! proto/ltlzero.proto, checked on the way in: a receiver gets a typed error, never a
//! panic, for anything malformed. The gRPC transport uses the conversions; shared memory
//! carries the encoded bytes of the envelopes.

use super::protocol::*;
use crate::method::config::RunConfig;
use crate::method::episode::{Episode, EpisodeStep};
use crate::method::search::{Expansion, NodeDelta, Successor};
use crate::network::ACTIONS;
use crate::product::ProductState;
use prost::Message;
use sha2::{Digest, Sha256};
use std::sync::Arc;

/// The generated protobuf types and services; nothing outside `transport` names them.
#[allow(clippy::all)]
pub(super) mod pb {
    include!(concat!(env!("OUT_DIR"), "/ltlzero.v1.rs"));
    /// The file descriptor set, for gRPC server reflection.
    pub const DESCRIPTOR: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/ltlzero_descriptor.bin"));
}

/// Why received bytes were refused.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum WireError {
    #[error("not a valid {message} message: {reason}")]
    Decode { message: &'static str, reason: String },
    #[error("step {step}: {reason}")]
    BadStep { step: usize, reason: String },
    #[error("statistics of node {key}: {reason}")]
    BadStatistics { key: u64, reason: String },
    #[error("weights version {version}: the checksum does not match the bytes")]
    Checksum { version: u64 },
    #[error("{message}: missing `{field}`")]
    Missing { message: &'static str, field: &'static str },
    #[error("experiment configuration: {0}")]
    Config(String),
}

fn decode_error(message: &'static str) -> impl Fn(prost::DecodeError) -> WireError {
    move |e| WireError::Decode { message, reason: e.to_string() }
}

const SUCCESS_TARGET: u64 = u64::MAX;
const FAILURE_TARGET: u64 = u64::MAX - 1;

pub(super) fn episode_to_pb(report: &EpisodeReport) -> pb::Episode {
    let EpisodeReport { origin, episode, statistics } = report;
    pb::Episode {
        experiment_id: origin.experiment_id.clone(),
        actor_run_id: origin.actor_run_id.clone(),
        sequence: origin.sequence,
        weights_version: origin.weights_version,
        start: episode.start as u32,
        step_states: state_bytes(&episode.steps).into(),
        step_policy: policy_bytes(&episode.steps).into(),
        success: episode.success,
        search_steps: episode.search_steps,
        simulator_calls: episode.simulator_calls,
        expansions: episode.expansions,
        statistics: Some(deltas_to_pb(statistics.iter())),
    }
}

/// Bytes per step of `step_states`: world state, DFA state, moves left.
const STATE_BYTES: usize = 12;
/// Bytes per step of `step_policy`.
const POLICY_BYTES: usize = ACTIONS * 4;

/// The steps' states as little-endian u32 triples. Written into a zeroed buffer, a step
/// to a chunk, not pushed: pushes check the capacity at every word, and encoding and
/// decoding the steps were a quarter of the gRPC data plane's time.
fn state_bytes(steps: &[EpisodeStep]) -> Vec<u8> {
    let mut bytes = vec![0; steps.len() * STATE_BYTES];
    for (chunk, step) in bytes.chunks_exact_mut(STATE_BYTES).zip(steps) {
        write_words(chunk, [step.state.world, step.state.dfa, step.remaining]);
    }
    bytes
}

/// The steps' policies as little-endian f32s, four per step.
fn policy_bytes(steps: &[EpisodeStep]) -> Vec<u8> {
    let mut bytes = vec![0; steps.len() * POLICY_BYTES];
    for (chunk, step) in bytes.chunks_exact_mut(POLICY_BYTES).zip(steps) {
        write_words(chunk, step.policy.map(f32::to_bits));
    }
    bytes
}

/// `words` as little-endian bytes into `chunk`, which holds exactly them.
fn write_words<const N: usize>(chunk: &mut [u8], words: [u32; N]) {
    for (bytes, word) in chunk.chunks_exact_mut(4).zip(words) {
        bytes.copy_from_slice(&word.to_le_bytes());
    }
}

/// Whether `policy` is four finite, non-negative probabilities summing to 1 (within
/// 1e-3). Without short cuts, so that a step's test is a few vector instructions.
fn is_distribution(policy: &[f32; ACTIONS]) -> bool {
    in_range(policy) & ((policy.iter().sum::<f32>() - 1.0).abs() <= 1e-3)
}

/// Whether every entry of `policy` is finite and non-negative.
fn in_range(policy: &[f32; ACTIONS]) -> bool {
    policy.iter().fold(true, |ok, p| ok & p.is_finite() & (*p >= 0.0))
}

/// Each step must have a state and a policy of four finite, non-negative probabilities
/// summing to 1 (within 1e-3); statistics must have four entries per action field, finite
/// values and actions below four. Whether states and keys exist in the receiver's product
/// is the receiver's check.
pub(super) fn episode_from_pb(message: pb::Episode) -> Result<EpisodeReport, WireError> {
    if message.step_states.len() % STATE_BYTES != 0 {
        return Err(WireError::BadStep {
            step: message.step_states.len() / STATE_BYTES,
            reason: format!("{} state bytes: not {STATE_BYTES} per step", message.step_states.len()),
        });
    }
    let steps = message.step_states.len() / STATE_BYTES;
    if message.step_policy.len() != steps * POLICY_BYTES {
        return Err(WireError::BadStep {
            step: steps.min(message.step_policy.len() / POLICY_BYTES),
            reason: format!(
                "{} policy bytes for {steps} steps, expected {POLICY_BYTES} per step: the columns differ in length",
                message.step_policy.len()
            ),
        });
    }
    let columns = message.step_states.chunks_exact(STATE_BYTES).zip(message.step_policy.chunks_exact(POLICY_BYTES));
    let steps: Vec<EpisodeStep> = columns
        .map(|(state, policy)| {
            let [world, dfa, remaining] = words(state, 0);
            EpisodeStep { state: ProductState { world, dfa }, remaining, policy: words(policy, 0).map(f32::from_bits) }
        })
        .collect();
    // Checked once decoded: a tight loop of its own, which a valid episode runs through.
    if let Some(i) = steps.iter().position(|step| !is_distribution(&step.policy)) {
        let policy = steps[i].policy;
        let reason = if !in_range(&policy) {
            format!("policy {policy:?} is not a distribution")
        } else {
            format!("policy {policy:?} does not sum to 1")
        };
        return Err(WireError::BadStep { step: i, reason });
    }
    let statistics = deltas_from_pb(message.statistics.unwrap_or_default())?;
    Ok(EpisodeReport {
        origin: EpisodeOrigin {
            experiment_id: message.experiment_id,
            actor_run_id: message.actor_run_id,
            sequence: message.sequence,
            weights_version: message.weights_version,
        },
        episode: Episode {
            start: message.start as usize,
            steps,
            success: message.success,
            search_steps: message.search_steps,
            simulator_calls: message.simulator_calls,
            expansions: message.expansions,
        },
        statistics,
    })
}

/// The protobuf bytes of an episode report (the append-only log's records).
pub fn encode_episode(report: &EpisodeReport) -> Vec<u8> {
    episode_to_pb(report).encode_to_vec()
}

pub fn decode_episode(bytes: &[u8]) -> Result<EpisodeReport, WireError> {
    episode_from_pb(pb::Episode::decode(bytes).map_err(decode_error("Episode"))?)
}

/// Search statistics as bytes (a checkpoint of the merged tree).
pub fn encode_statistics(nodes: &[NodeDelta]) -> Vec<u8> {
    pb::Statistics { nodes: Some(deltas_to_pb(nodes.iter())) }.encode_to_vec()
}

pub fn decode_statistics(bytes: &[u8]) -> Result<Vec<NodeDelta>, WireError> {
    deltas_from_pb(pb::Statistics::decode(bytes).map_err(decode_error("Statistics"))?.nodes.unwrap_or_default())
}

/// Bytes per successor in `NodeDeltas.successors`: action u8, target u64, count u32.
const SUCCESSOR_BYTES: usize = 13;

/// Whether every action's visits are the counts of its successors (Bellman backups), so
/// that the visits column can be left out.
fn visits_are_successor_counts(d: &NodeDelta) -> bool {
    let mut counted = [0u32; ACTIONS];
    d.successors.iter().for_each(|&(action, _, n)| counted[action] = counted[action].saturating_add(n));
    counted == d.visits
}

/// The columns of `nodes` (a slice's iterator, or several reports' chained).
fn deltas_to_pb<'a>(nodes: impl Iterator<Item = &'a NodeDelta> + Clone) -> pb::NodeDeltas {
    let count = nodes.clone().count();
    let expanded = nodes.clone().filter(|d| d.expansion.is_some()).count();
    let with_visits = !nodes.clone().all(visits_are_successor_counts);
    let with_values = nodes.clone().any(|d| d.value_sum.iter().any(|&v| v != 0.0));
    let mut pb = pb::NodeDeltas {
        key: Vec::with_capacity(count * 8),
        expanded: Vec::with_capacity(count),
        prior: Vec::with_capacity(expanded * 16),
        leaf_value: Vec::with_capacity(expanded * 4),
        visits: Vec::with_capacity(if with_visits { count * 16 } else { 0 }),
        value_sum: Vec::with_capacity(if with_values { count * 16 } else { 0 }),
        successor_count: Vec::with_capacity(count * 4),
        successors: Vec::with_capacity(nodes.clone().map(|d| d.successors.len()).sum::<usize>() * SUCCESSOR_BYTES),
    };
    for d in nodes {
        pb.key.extend_from_slice(&d.key.to_le_bytes());
        pb.expanded.push(u8::from(d.expansion.is_some()));
        if let Some(e) = &d.expansion {
            e.prior.iter().for_each(|v| pb.prior.extend_from_slice(&v.to_le_bytes()));
            pb.leaf_value.extend_from_slice(&e.leaf_value.to_le_bytes());
        }
        if with_visits {
            d.visits.iter().for_each(|v| pb.visits.extend_from_slice(&v.to_le_bytes()));
        }
        if with_values {
            d.value_sum.iter().for_each(|v| pb.value_sum.extend_from_slice(&v.to_le_bytes()));
        }
        pb.successor_count.extend_from_slice(&(d.successors.len() as u32).to_le_bytes());
        for &(action, target, count) in &d.successors {
            let target = match target {
                Successor::Node(key) => key,
                Successor::Success => SUCCESS_TARGET,
                Successor::Failure => FAILURE_TARGET,
            };
            pb.successors.push(action as u8);
            pb.successors.extend_from_slice(&target.to_le_bytes());
            pb.successors.extend_from_slice(&count.to_le_bytes());
        }
    }
    pb
}

/// Reads `N` little-endian 4-byte words at entry `i` of a column. Inlined: it decodes
/// every step of every episode, where as a call it cost the gRPC data plane about a
/// tenth of its rate (`learner bench transport`).
#[inline]
fn words<const N: usize>(column: &[u8], i: usize) -> [u32; N] {
    std::array::from_fn(|k| u32::from_le_bytes(column[(i * N + k) * 4..(i * N + k) * 4 + 4].try_into().expect("4")))
}

fn u64_at(column: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(column[at..at + 8].try_into().expect("8 bytes"))
}

/// Every column must hold whole entries for the same nodes (the optional ones may be
/// empty); values must be finite, actions below four and the successor counts must add up
/// to the successors given.
fn deltas_from_pb(pb: pb::NodeDeltas) -> Result<Vec<NodeDelta>, WireError> {
    let nodes = pb.key.len() / 8;
    let column_error = |reason: String| WireError::BadStatistics { key: 0, reason };
    if let Some(flag) = pb.expanded.iter().find(|&&flag| flag > 1) {
        return Err(column_error(format!("expanded flag {flag}, expected 0 or 1")));
    }
    let expanded = pb.expanded.iter().filter(|&&flag| flag == 1).count();
    let optional = |len: usize, width: usize| if len == 0 { 0 } else { nodes * width };
    let columns = [
        ("key", pb.key.len(), nodes * 8, "8 per node"),
        ("expanded", pb.expanded.len(), nodes, "1 per node"),
        ("prior", pb.prior.len(), expanded * 16, "16 per expanded node"),
        ("leaf_value", pb.leaf_value.len(), expanded * 4, "4 per expanded node"),
        ("visits", pb.visits.len(), optional(pb.visits.len(), 16), "none or 16 per node"),
        ("value_sum", pb.value_sum.len(), optional(pb.value_sum.len(), 16), "none or 16 per node"),
        ("successor_count", pb.successor_count.len(), nodes * 4, "4 per node"),
    ];
    if let Some((name, len, _, expected)) = columns.iter().find(|(_, len, wanted, _)| len != wanted) {
        return Err(column_error(format!(
            "{len} bytes of {name} for {nodes} nodes ({expanded} expanded), expected {expected}"
        )));
    }
    let given = pb.successors.len() / SUCCESSOR_BYTES;
    let counted: usize = (0..nodes).map(|i| words::<1>(&pb.successor_count, i)[0] as usize).sum();
    if pb.successors.len() % SUCCESSOR_BYTES != 0 || counted != given {
        return Err(column_error(format!(
            "{} bytes of successors, {SUCCESSOR_BYTES} per successor, for {counted} counted successors",
            pb.successors.len()
        )));
    }
    let mut decoded = Vec::with_capacity(nodes);
    let (mut next, mut next_expanded) = (0, 0);
    for i in 0..nodes {
        let key = u64_at(&pb.key, i * 8);
        let bad = |reason: String| WireError::BadStatistics { key, reason };
        let expansion = (pb.expanded[i] == 1).then(|| {
            let e = Expansion {
                prior: words::<ACTIONS>(&pb.prior, next_expanded).map(f32::from_bits),
                leaf_value: f32::from_bits(words::<1>(&pb.leaf_value, next_expanded)[0]),
            };
            next_expanded += 1;
            e
        });
        let value_sum = if pb.value_sum.is_empty() {
            [0.0; ACTIONS]
        } else {
            words::<ACTIONS>(&pb.value_sum, i).map(f32::from_bits)
        };
        let expansion_values = expansion.iter().flat_map(|e| e.prior.iter().chain([&e.leaf_value]));
        if !expansion_values.chain(&value_sum).all(|v| v.is_finite()) {
            return Err(bad("a value is not finite".into()));
        }
        let count = words::<1>(&pb.successor_count, i)[0] as usize;
        let mut successors = Vec::with_capacity(count);
        for at in (next..next + count).map(|s| s * SUCCESSOR_BYTES) {
            let action = pb.successors[at] as usize;
            if action >= ACTIONS {
                return Err(bad(format!("action {action} does not exist")));
            }
            let target = match u64_at(&pb.successors, at + 1) {
                SUCCESS_TARGET => Successor::Success,
                FAILURE_TARGET => Successor::Failure,
                key => Successor::Node(key),
            };
            successors.push((action, target, words::<1>(&pb.successors[at + 9..at + 13], 0)[0]));
        }
        next += count;
        let mut delta = NodeDelta { key, expansion, visits: [0; ACTIONS], value_sum, successors };
        if pb.visits.is_empty() {
            for &(action, _, n) in &delta.successors {
                delta.visits[action] = delta.visits[action].saturating_add(n);
            }
        } else {
            delta.visits = words::<ACTIONS>(&pb.visits, i);
        }
        decoded.push(delta);
    }
    Ok(decoded)
}

pub(super) fn weights_to_pb(weights: &WeightsUpdate) -> pb::Weights {
    pb::Weights {
        version: weights.version,
        safetensors: weights.safetensors.to_vec(),
        sha256: Sha256::digest(weights.safetensors.as_slice()).to_vec(),
        last: weights.last,
    }
}

pub(super) fn weights_from_pb(message: pb::Weights) -> Result<WeightsUpdate, WireError> {
    if Sha256::digest(&message.safetensors).as_slice() != message.sha256.as_slice() {
        return Err(WireError::Checksum { version: message.version });
    }
    Ok(WeightsUpdate { version: message.version, safetensors: Arc::new(message.safetensors), last: message.last })
}

pub(super) fn spec_to_pb(spec: &ExperimentSpec) -> pb::ExperimentSpec {
    pb::ExperimentSpec {
        experiment_id: spec.experiment_id.clone(),
        case_toml: spec.case_toml.clone(),
        case_name: spec.case_name.clone(),
        config_json: serde_json::to_string(&spec.config).expect("a configuration serialises"),
    }
}

pub(super) fn spec_from_pb(message: pb::ExperimentSpec) -> Result<ExperimentSpec, WireError> {
    let config: RunConfig = serde_json::from_str(&message.config_json).map_err(|e| WireError::Config(e.to_string()))?;
    config.validate().map_err(WireError::Config)?;
    Ok(ExperimentSpec {
        experiment_id: message.experiment_id,
        case_toml: message.case_toml,
        case_name: message.case_name,
        config,
    })
}

pub(super) fn welcome_to_pb(welcome: &Welcome) -> pb::JoinReply {
    pb::JoinReply {
        spec: Some(spec_to_pb(&welcome.spec)),
        weights: Some(weights_to_pb(&welcome.weights)),
        starts: welcome.starts.iter().map(|&s| s as u32).collect(),
        snapshot: (!welcome.snapshot.is_empty()).then(|| deltas_to_pb(welcome.snapshot.iter())),
    }
}

pub(super) fn welcome_from_pb(message: pb::JoinReply) -> Result<Welcome, WireError> {
    let missing = |field| WireError::Missing { message: "JoinReply", field };
    Ok(Welcome {
        spec: spec_from_pb(message.spec.ok_or_else(|| missing("spec"))?)?,
        weights: weights_from_pb(message.weights.ok_or_else(|| missing("weights"))?)?,
        starts: message.starts.into_iter().map(|s| s as usize).collect(),
        snapshot: statistics_from_pb(message.snapshot, "welcome"),
    })
}

pub(super) fn ack_to_pb(ack: &Ack) -> pb::Ack {
    pb::Ack {
        sequence: ack.sequence,
        next_start: ack.next_start.map(|s| s as u32),
        stop: ack.stop,
        weights_version: ack.weights_version,
        accepted: ack.accepted,
        shared: reports_to_pb(&ack.shared),
    }
}

/// Other actors' reports as one list (none for no reports).
fn reports_to_pb(reports: &[Arc<Vec<NodeDelta>>]) -> Option<pb::NodeDeltas> {
    (!reports.is_empty()).then(|| deltas_to_pb(reports.iter().flat_map(|report| report.iter())))
}

/// [`reports_to_pb`] undone, as one report (none for an empty or malformed list).
fn reports_from_pb(message: Option<pb::NodeDeltas>, carrier: &str) -> Vec<Arc<Vec<NodeDelta>>> {
    let nodes = statistics_from_pb(message, carrier);
    if nodes.is_empty() { Vec::new() } else { vec![Arc::new(nodes)] }
}

pub(super) fn shared_to_pb(reports: &[Arc<Vec<NodeDelta>>]) -> pb::Shared {
    pb::Shared { statistics: reports_to_pb(reports) }
}

pub(super) fn shared_from_pb(message: pb::Shared) -> Vec<Arc<Vec<NodeDelta>>> {
    reports_from_pb(message.statistics, "shared statistics message")
}

/// Statistics another actor found, decoded; a malformed list is logged and left out: it
/// only speeds the actor's search up, while the rest of the message (a credit, the stop
/// flag, the welcome) must arrive.
fn statistics_from_pb(message: Option<pb::NodeDeltas>, carrier: &str) -> Vec<NodeDelta> {
    match message.map(deltas_from_pb) {
        Some(Ok(nodes)) => nodes,
        Some(Err(e)) => {
            tracing::warn!(error = %e, "left out malformed shared statistics from a {carrier}");
            Vec::new()
        }
        None => Vec::new(),
    }
}

pub(super) fn ack_from_pb(message: pb::Ack) -> Ack {
    let shared = reports_from_pb(message.shared, "acknowledgement");
    Ack {
        sequence: message.sequence,
        next_start: message.next_start.map(|s| s as usize),
        stop: message.stop,
        weights_version: message.weights_version,
        accepted: message.accepted,
        shared,
    }
}

pub(super) fn join_to_pb(join: &JoinRequest) -> pb::JoinRequest {
    pb::JoinRequest {
        experiment_id: join.experiment_id.clone().unwrap_or_default(),
        actor_run_id: join.actor_run_id.clone(),
    }
}

pub(super) fn join_from_pb(message: pb::JoinRequest) -> JoinRequest {
    JoinRequest {
        experiment_id: Some(message.experiment_id).filter(|id| !id.is_empty()),
        actor_run_id: message.actor_run_id,
    }
}

/// The bytes an actor publishes over shared memory.
pub fn encode_to_learner(message: &ToLearner) -> Vec<u8> {
    use pb::actor_envelope::Kind;
    let kind = match message {
        ToLearner::Join(join) => Kind::Join(join_to_pb(join)),
        ToLearner::Episode(report) => Kind::Episode(episode_to_pb(report)),
    };
    pb::ActorEnvelope { kind: Some(kind) }.encode_to_vec()
}

pub fn decode_to_learner(bytes: &[u8]) -> Result<ToLearner, WireError> {
    use pb::actor_envelope::Kind;
    let message = pb::ActorEnvelope::decode(bytes).map_err(decode_error("ActorEnvelope"))?;
    match message.kind.ok_or(WireError::Missing { message: "ActorEnvelope", field: "kind" })? {
        Kind::Join(join) => Ok(ToLearner::Join(join_from_pb(join))),
        Kind::Episode(episode) => Ok(ToLearner::Episode(Box::new(episode_from_pb(episode)?))),
    }
}

/// The bytes a learner publishes to one actor (`actor_run_id`) or, empty, to all.
pub fn encode_to_actor(actor_run_id: &str, message: &ToActor) -> Vec<u8> {
    use pb::learner_envelope::Kind;
    let kind = match message {
        ToActor::Welcome(welcome) => Kind::Welcome(welcome_to_pb(welcome)),
        ToActor::Ack(ack) => Kind::Ack(ack_to_pb(ack)),
        ToActor::Weights(weights) => Kind::Weights(weights_to_pb(weights)),
        ToActor::Shared(reports) => Kind::Shared(shared_to_pb(reports)),
        ToActor::Refused(reason) => Kind::Refused(reason.clone()),
        ToActor::Ended(reason) => Kind::Ended(reason.clone()),
    };
    pb::LearnerEnvelope { actor_run_id: actor_run_id.to_string(), kind: Some(kind) }.encode_to_vec()
}

/// The addressee and the message.
pub fn decode_to_actor(bytes: &[u8]) -> Result<(String, ToActor), WireError> {
    use pb::learner_envelope::Kind;
    let message = pb::LearnerEnvelope::decode(bytes).map_err(decode_error("LearnerEnvelope"))?;
    let kind = message.kind.ok_or(WireError::Missing { message: "LearnerEnvelope", field: "kind" })?;
    let decoded = match kind {
        Kind::Welcome(welcome) => ToActor::Welcome(Box::new(welcome_from_pb(welcome)?)),
        Kind::Ack(ack) => ToActor::Ack(ack_from_pb(ack)),
        Kind::Weights(weights) => ToActor::Weights(weights_from_pb(weights)?),
        Kind::Shared(shared) => ToActor::Shared(shared_from_pb(shared)),
        Kind::Refused(reason) => ToActor::Refused(reason),
        Kind::Ended(reason) => ToActor::Ended(reason),
    };
    Ok((message.actor_run_id, decoded))
}

pub(super) fn status_to_pb(s: &ExperimentStatus) -> pb::ExperimentStatus {
    pb::ExperimentStatus {
        experiment_id: s.experiment_id.clone(),
        case_name: s.case_name.clone(),
        state: s.state.name().to_string(),
        reason: s.reason.clone(),
        episodes: s.episodes,
        successful_episodes: s.successful_episodes,
        success_exact: s.success_exact,
        optimum: s.optimum,
        weights_version: s.weights_version,
        actors: s.actors,
        episodes_per_second: s.episodes_per_second,
        search_steps_per_second: s.search_steps_per_second,
        dropped_episodes: s.dropped_episodes,
        buffer_fill: s.buffer_fill,
        buffer_capacity: s.buffer_capacity,
        seconds: s.seconds,
        training_steps: s.training_steps,
        actor_details: s
            .actor_details
            .iter()
            .map(|a| pb::ActorStatus {
                actor_run_id: a.actor_run_id.clone(),
                episodes: a.episodes,
                lag_min: a.lag_min,
                lag_avg: a.lag_avg,
                lag_max: a.lag_max,
                idle_seconds: a.idle_seconds,
            })
            .collect(),
    }
}

pub(super) fn status_from_pb(s: pb::ExperimentStatus) -> Result<ExperimentStatus, WireError> {
    let state = ExperimentState::parse(&s.state)
        .ok_or_else(|| WireError::Config(format!("unknown experiment state `{}`", s.state)))?;
    Ok(ExperimentStatus {
        experiment_id: s.experiment_id,
        case_name: s.case_name,
        state,
        reason: s.reason,
        episodes: s.episodes,
        successful_episodes: s.successful_episodes,
        success_exact: s.success_exact,
        optimum: s.optimum,
        weights_version: s.weights_version,
        actors: s.actors,
        episodes_per_second: s.episodes_per_second,
        search_steps_per_second: s.search_steps_per_second,
        dropped_episodes: s.dropped_episodes,
        buffer_fill: s.buffer_fill,
        buffer_capacity: s.buffer_capacity,
        training_steps: s.training_steps,
        seconds: s.seconds,
        actor_details: s
            .actor_details
            .into_iter()
            .map(|a| ActorStatus {
                actor_run_id: a.actor_run_id,
                episodes: a.episodes,
                lag_min: a.lag_min,
                lag_avg: a.lag_avg,
                lag_max: a.lag_max,
                idle_seconds: a.idle_seconds,
            })
            .collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report() -> EpisodeReport {
        let step = |w, r, policy| EpisodeStep { state: ProductState { world: w, dfa: 1 }, remaining: r, policy };
        EpisodeReport {
            origin: EpisodeOrigin {
                experiment_id: "e1".into(),
                actor_run_id: "a-42".into(),
                sequence: 3,
                weights_version: 9,
            },
            episode: Episode {
                start: 7,
                steps: vec![step(7, 4, [0.25; 4]), step(8, 3, [0.0, 1.0, 0.0, 0.0])],
                success: true,
                search_steps: 812,
                simulator_calls: 95,
                expansions: 31,
            },
            statistics: vec![NodeDelta {
                key: 12,
                expansion: Some(Expansion { prior: [0.25; 4], leaf_value: 0.6 }),
                visits: [1, 2, 0, 0],
                value_sum: [0.5, 1.0, 0.0, 0.0],
                successors: vec![(1, Successor::Node(40), 2), (0, Successor::Success, 1), (0, Successor::Failure, 3)],
            }],
        }
    }

    #[test]
    fn episodes_round_trip() {
        assert_eq!(decode_episode(&encode_episode(&report())).unwrap(), report());
        let envelope = encode_to_learner(&ToLearner::Episode(Box::new(report())));
        assert_eq!(decode_to_learner(&envelope).unwrap(), ToLearner::Episode(Box::new(report())));
    }

    /// Several reports forwarded with one acknowledgement arrive as one list, in order;
    /// an acknowledgement without them carries no statistics field at all.
    #[test]
    fn acknowledgements_carry_the_shared_statistics() {
        let mut other = report().statistics;
        other[0].key = 13;
        other[0].expansion = None;
        let mut ack = Ack {
            sequence: 4,
            next_start: Some(2),
            stop: false,
            weights_version: 7,
            accepted: true,
            shared: vec![Arc::new(report().statistics), Arc::new(other.clone())],
        };
        let (to, decoded) = decode_to_actor(&encode_to_actor("a-1", &ToActor::Ack(ack.clone()))).unwrap();
        assert_eq!(to, "a-1");
        let ToActor::Ack(decoded) = decoded else { panic!("an acknowledgement") };
        let expected: Vec<NodeDelta> = report().statistics.into_iter().chain(other).collect();
        assert_eq!(decoded.shared, vec![Arc::new(expected)]);
        ack.shared.clear();
        assert_eq!(ack_to_pb(&ack).shared, None);
        assert_eq!(ack_from_pb(ack_to_pb(&ack)), ack);
        // Malformed shared statistics are left out; the credit still arrives.
        let mut bad = ack_to_pb(&ack);
        bad.shared = Some(pb::NodeDeltas { key: vec![0; 5], ..Default::default() });
        assert_eq!(ack_from_pb(bad), ack);
    }

    /// Statistics pushed on their own arrive like an acknowledgement's: one list, in order;
    /// a malformed list arrives as nothing to absorb.
    #[test]
    fn shared_statistics_travel_on_their_own() {
        let mut other = report().statistics;
        other[0].key = 13;
        let reports = vec![Arc::new(report().statistics), Arc::new(other.clone())];
        let (to, decoded) = decode_to_actor(&encode_to_actor("a-1", &ToActor::Shared(reports))).unwrap();
        assert_eq!(to, "a-1");
        let expected: Vec<NodeDelta> = report().statistics.into_iter().chain(other).collect();
        assert_eq!(decoded, ToActor::Shared(vec![Arc::new(expected)]));
        let bad = pb::Shared { statistics: Some(pb::NodeDeltas { key: vec![0; 5], ..Default::default() }) };
        assert!(shared_from_pb(bad).is_empty());
    }

    /// A welcome's snapshot arrives whole; a malformed one is left out while the welcome
    /// (its spec, weights and credits) still arrives.
    #[test]
    fn welcomes_carry_the_snapshot() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../cases/sequential_delivery_0.toml");
        let case = crate::world::Case::load(&path).unwrap();
        let welcome = Welcome {
            spec: ExperimentSpec {
                experiment_id: "e1".into(),
                case_toml: case.source.clone(),
                case_name: case.name.clone(),
                config: RunConfig::build(&case, &[]).unwrap(),
            },
            weights: WeightsUpdate { version: 3, safetensors: Arc::new(vec![1, 2, 3]), last: false },
            starts: vec![4, 5],
            snapshot: report().statistics,
        };
        let (_, decoded) =
            decode_to_actor(&encode_to_actor("a-1", &ToActor::Welcome(Box::new(welcome.clone())))).unwrap();
        assert_eq!(decoded, ToActor::Welcome(Box::new(welcome.clone())));
        let mut bad = welcome_to_pb(&welcome);
        bad.snapshot = Some(pb::NodeDeltas { key: vec![0; 5], ..Default::default() });
        assert_eq!(welcome_from_pb(bad).unwrap(), Welcome { snapshot: Vec::new(), ..welcome });
    }

    #[test]
    fn malformed_episodes_are_refused_with_the_step() {
        let mut bad = report();
        bad.episode.steps[1].policy = [f32::NAN, 1.0, 0.0, 0.0];
        let e = decode_episode(&encode_episode(&bad)).unwrap_err();
        assert!(matches!(e, WireError::BadStep { step: 1, .. }), "{e}");
        bad.episode.steps[1].policy = [0.5, 0.6, 0.0, 0.0];
        assert!(decode_episode(&encode_episode(&bad)).unwrap_err().to_string().contains("sum to 1"));
        // Summing to 1 does not make a negative entry a probability.
        bad.episode.steps[1].policy = [-0.5, 1.5, 0.0, 0.0];
        let e = decode_episode(&encode_episode(&bad)).unwrap_err().to_string();
        assert!(e.contains("not a distribution"), "{e}");
        let e = decode_episode(&[0xff, 0xff, 0xff]).unwrap_err();
        assert!(matches!(e, WireError::Decode { message: "Episode", .. }), "{e}");
        // Columns of the wrong lengths, written with the raw message type.
        let short = pb::Episode {
            step_states: vec![0; STATE_BYTES].into(),
            step_policy: 1.0f32.to_le_bytes().to_vec().into(),
            ..Default::default()
        };
        let e = decode_episode(&short.encode_to_vec()).unwrap_err().to_string();
        assert!(e.contains("4 policy bytes for 1 steps, expected 16 per step"), "{e}");
        let ragged =
            pb::Episode { step_states: vec![0; STATE_BYTES + 5].into(), step_policy: vec![0; 16].into(), ..short };
        assert!(decode_episode(&ragged.encode_to_vec()).unwrap_err().to_string().contains("17 state bytes"));
        // Statistics columns that do not line up.
        let mut columns = deltas_to_pb(report().statistics.iter());
        columns.visits.pop();
        let e = deltas_from_pb(columns).unwrap_err().to_string();
        assert!(e.contains("bytes of visits for 1 nodes"), "{e}");
        let mut columns = deltas_to_pb(report().statistics.iter());
        columns.successor_count[0] += 1;
        let e = deltas_from_pb(columns).unwrap_err().to_string();
        assert!(e.contains("counted successors"), "{e}");
        let mut stats = report();
        stats.statistics[0].value_sum[2] = f32::INFINITY;
        let e = decode_episode(&encode_episode(&stats)).unwrap_err();
        assert!(matches!(e, WireError::BadStatistics { key: 12, .. }), "{e}");
    }

    /// Bellman deltas leave out the visits (their successor counts) and the all-zero
    /// values, and a node's expansion travels only in the report after it: the columns
    /// shrink and decoding restores every field.
    #[test]
    fn statistics_leave_out_what_they_imply() {
        let bellman = |key, expansion| NodeDelta {
            key,
            expansion,
            visits: [3, 0, 1, 0],
            value_sum: [0.0; ACTIONS],
            successors: vec![(0, Successor::Node(7), 2), (0, Successor::Failure, 1), (2, Successor::Success, 1)],
        };
        let nodes =
            vec![bellman(5, Some(Expansion { prior: [0.1, 0.2, 0.3, 0.4], leaf_value: 0.6 })), bellman(6, None)];
        let columns = deltas_to_pb(nodes.iter());
        assert!(columns.visits.is_empty() && columns.value_sum.is_empty());
        assert_eq!((columns.expanded.as_slice(), columns.prior.len(), columns.leaf_value.len()), (&[1, 0][..], 16, 4));
        assert_eq!(decode_statistics(&encode_statistics(&nodes)).unwrap(), nodes);
        // Mean backups: visits without successors and values are sent.
        let mut mean = nodes.clone();
        mean[1].successors.clear();
        mean[1].value_sum = [1.5, 0.0, 0.5, 0.0];
        let columns = deltas_to_pb(mean.iter());
        assert_eq!((columns.visits.len(), columns.value_sum.len()), (32, 32));
        assert_eq!(decode_statistics(&encode_statistics(&mean)).unwrap(), mean);
        // An expanded flag without its prior, or a flag that is neither 0 nor 1.
        let mut columns = deltas_to_pb(nodes.iter());
        columns.expanded[1] = 1;
        let e = deltas_from_pb(columns).unwrap_err().to_string();
        assert!(e.contains("16 bytes of prior for 2 nodes (2 expanded), expected 16 per expanded node"), "{e}");
        let mut columns = deltas_to_pb(nodes.iter());
        columns.expanded[0] = 2;
        assert!(deltas_from_pb(columns).unwrap_err().to_string().contains("expanded flag 2"));
    }

    #[test]
    fn weights_round_trip_and_corruption_is_caught() {
        // The last weights: the experiment's end travels with them.
        let weights = WeightsUpdate { version: 5, safetensors: Arc::new(b"safetensors bytes".to_vec()), last: true };
        let bytes = encode_to_actor("", &ToActor::Weights(weights.clone()));
        assert_eq!(decode_to_actor(&bytes).unwrap(), (String::new(), ToActor::Weights(weights.clone())));
        let mut tampered = weights_to_pb(&weights);
        tampered.safetensors[0] ^= 1;
        assert_eq!(weights_from_pb(tampered).unwrap_err(), WireError::Checksum { version: 5 });
    }
}
