//! Episodes and weights as protobuf bytes (proto/ltlzero.proto), checked on the way in:
//! a receiver gets a typed error, never a panic, for anything malformed.

use crate::method::episode::{Episode, EpisodeStep};
use crate::network::ACTIONS;
use crate::product::ProductState;
use prost::Message;
use sha2::{Digest, Sha256};

/// The generated protobuf types; nothing outside this module names them.
mod pb {
    include!(concat!(env!("OUT_DIR"), "/ltlzero.v1.rs"));
}

/// Who sent an episode, and with which weights.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct EpisodeOrigin {
    pub experiment_id: String,
    pub actor_run_id: String,
    pub sequence: u64,
    pub weights_version: u64,
}

/// Why received bytes were refused.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum WireError {
    #[error("not a valid {message} message: {reason}")]
    Decode { message: &'static str, reason: String },
    #[error("step {step}: {reason}")]
    BadStep { step: usize, reason: String },
    #[error("weights version {version}: the checksum does not match the bytes")]
    Checksum { version: u64 },
}

/// The protobuf bytes of an episode.
pub fn encode_episode(origin: &EpisodeOrigin, episode: &Episode) -> Vec<u8> {
    pb::Episode {
        experiment_id: origin.experiment_id.clone(),
        actor_run_id: origin.actor_run_id.clone(),
        sequence: origin.sequence,
        weights_version: origin.weights_version,
        start: episode.start as u32,
        steps: episode
            .steps
            .iter()
            .map(|s| pb::EpisodeStep {
                state: Some(pb::ProductState { world: s.state.world, dfa: s.state.dfa }),
                remaining: s.remaining,
                policy: s.policy.to_vec(),
            })
            .collect(),
        success: episode.success,
        search_steps: episode.search_steps,
    }
    .encode_to_vec()
}

/// An episode from protobuf bytes. Each step must have a state and a policy of four
/// finite, non-negative probabilities summing to 1 (within 1e-3). Whether the states
/// exist in the receiver's product is the receiver's check.
pub fn decode_episode(bytes: &[u8]) -> Result<(EpisodeOrigin, Episode), WireError> {
    let message =
        pb::Episode::decode(bytes).map_err(|e| WireError::Decode { message: "Episode", reason: e.to_string() })?;
    let steps = message
        .steps
        .into_iter()
        .enumerate()
        .map(|(i, s)| {
            let bad = |reason: String| WireError::BadStep { step: i, reason };
            let state = s.state.ok_or_else(|| bad("no state".into()))?;
            let policy: [f32; ACTIONS] = s
                .policy
                .as_slice()
                .try_into()
                .map_err(|_| bad(format!("{} policy entries, expected {ACTIONS}", s.policy.len())))?;
            if policy.iter().any(|p| !p.is_finite() || *p < 0.0) {
                return Err(bad(format!("policy {policy:?} is not a distribution")));
            }
            if (policy.iter().sum::<f32>() - 1.0).abs() > 1e-3 {
                return Err(bad(format!("policy {policy:?} does not sum to 1")));
            }
            Ok(EpisodeStep {
                state: ProductState { world: state.world, dfa: state.dfa },
                remaining: s.remaining,
                policy,
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let origin = EpisodeOrigin {
        experiment_id: message.experiment_id,
        actor_run_id: message.actor_run_id,
        sequence: message.sequence,
        weights_version: message.weights_version,
    };
    let episode =
        Episode { start: message.start as usize, steps, success: message.success, search_steps: message.search_steps };
    Ok((origin, episode))
}

/// The protobuf bytes of a weights update, with the SHA-256 of the weights.
pub fn encode_weights(version: u64, safetensors: &[u8]) -> Vec<u8> {
    pb::Weights { version, safetensors: safetensors.to_vec(), sha256: Sha256::digest(safetensors).to_vec() }
        .encode_to_vec()
}

/// A weights update from protobuf bytes: (version, safetensors bytes), checksum verified.
pub fn decode_weights(bytes: &[u8]) -> Result<(u64, Vec<u8>), WireError> {
    let message =
        pb::Weights::decode(bytes).map_err(|e| WireError::Decode { message: "Weights", reason: e.to_string() })?;
    if Sha256::digest(&message.safetensors).as_slice() != message.sha256.as_slice() {
        return Err(WireError::Checksum { version: message.version });
    }
    Ok((message.version, message.safetensors))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn episode() -> Episode {
        let step = |w, r, policy| EpisodeStep { state: ProductState { world: w, dfa: 1 }, remaining: r, policy };
        Episode {
            start: 7,
            steps: vec![step(7, 4, [0.25; 4]), step(8, 3, [0.0, 1.0, 0.0, 0.0])],
            success: true,
            search_steps: 812,
        }
    }

    fn origin() -> EpisodeOrigin {
        EpisodeOrigin { experiment_id: "e1".into(), actor_run_id: "a-42".into(), sequence: 3, weights_version: 9 }
    }

    #[test]
    fn episodes_round_trip() {
        let bytes = encode_episode(&origin(), &episode());
        assert_eq!(decode_episode(&bytes).unwrap(), (origin(), episode()));
    }

    #[test]
    fn malformed_episodes_are_refused_with_the_step() {
        let mut bad = episode();
        bad.steps[1].policy = [f32::NAN, 1.0, 0.0, 0.0];
        let e = decode_episode(&encode_episode(&origin(), &bad)).unwrap_err();
        assert!(matches!(e, WireError::BadStep { step: 1, .. }), "{e}");
        bad.steps[1].policy = [0.5, 0.6, 0.0, 0.0];
        assert!(decode_episode(&encode_episode(&origin(), &bad)).unwrap_err().to_string().contains("sum to 1"));
        let e = decode_episode(&[0xff, 0xff, 0xff]).unwrap_err();
        assert!(matches!(e, WireError::Decode { message: "Episode", .. }), "{e}");
        // A policy of the wrong length, written with the raw message type.
        let short = pb::Episode {
            steps: vec![pb::EpisodeStep {
                state: Some(pb::ProductState { world: 0, dfa: 0 }),
                remaining: 1,
                policy: vec![1.0],
            }],
            ..Default::default()
        }
        .encode_to_vec();
        assert!(decode_episode(&short).unwrap_err().to_string().contains("1 policy entries, expected 4"));
    }

    #[test]
    fn weights_round_trip_and_corruption_is_caught() {
        let weights = b"safetensors bytes".to_vec();
        let bytes = encode_weights(5, &weights);
        assert_eq!(decode_weights(&bytes).unwrap(), (5, weights.clone()));
        let mut tampered = pb::Weights::decode(bytes.as_slice()).unwrap();
        tampered.safetensors[0] ^= 1;
        assert_eq!(decode_weights(&tampered.encode_to_vec()).unwrap_err(), WireError::Checksum { version: 5 });
    }
}
