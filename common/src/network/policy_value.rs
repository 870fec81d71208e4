//! Ours: the policy/value network of the paper (Sec. 4.1), the trunk with a policy head
//! (softmax over the four moves) and a value head (sigmoid). Loss (Eq. 4.1):
//! `(r − v)² − πᵀ log p + c‖θ‖²`, minimised with Adam.

use super::{ACTIONS, Adam, NetworkConfig, NetworkError, Trunk};
use crate::encoding::EncodingShape;
use candle_core::{Module, Tensor};
use candle_nn::Linear;

/// One prediction: move probabilities and the estimated probability of success.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Prediction {
    pub policy: [f32; ACTIONS],
    pub value: f32,
}

/// A training example: an encoded state, the search's policy there, the episode's reward.
#[derive(Clone, Debug, PartialEq)]
pub struct Example {
    pub input: Vec<f32>,
    pub policy: [f32; ACTIONS],
    pub reward: f32,
}

/// The policy/value network with its own Adam state.
pub struct PolicyValueNet {
    trunk: Trunk,
    policy: Linear,
    value: Linear,
    optimizer: Adam,
    l2: f64,
}

impl PolicyValueNet {
    /// A freshly initialised network for inputs of `shape`.
    pub fn new(shape: EncodingShape, config: &NetworkConfig, seed: u64) -> Result<PolicyValueNet, NetworkError> {
        let (trunk, (policy, value)) = Trunk::new(shape, config, seed, |width, vb| {
            Ok((candle_nn::linear(width, ACTIONS, vb.pp("policy"))?, candle_nn::linear(width, 1, vb.pp("value"))?))
        })?;
        let optimizer = Adam::new(&trunk, config.learning_rate)?;
        Ok(PolicyValueNet { trunk, policy, value, optimizer, l2: config.l2 })
    }

    pub fn shape(&self) -> EncodingShape {
        self.trunk.shape
    }

    /// Policy logits `[B, 4]` and value logits `[B]` for inputs `[B, C, H, W]`.
    fn forward(&self, input: &Tensor) -> Result<(Tensor, Tensor), NetworkError> {
        let x = self.trunk.forward(input)?;
        Ok((self.policy.forward(&x)?, self.value.forward(&x)?.squeeze(1)?))
    }

    /// Predictions for `count` encoded states laid end to end in `inputs`.
    pub fn predict(&self, inputs: &[f32], count: usize) -> Result<Vec<Prediction>, NetworkError> {
        let (policy, value) = self.forward(&self.trunk.batch(inputs, count)?)?;
        let policy: Vec<Vec<f32>> = candle_nn::ops::softmax(&policy, 1)?.to_vec2()?;
        let value: Vec<f32> = candle_nn::ops::sigmoid(&value)?.to_vec1()?;
        Ok(policy
            .into_iter()
            .zip(value)
            .map(|(p, value)| Prediction { policy: [p[0], p[1], p[2], p[3]], value })
            .collect())
    }

    /// The loss of Eq. 4.1 on a minibatch, as a scalar tensor.
    fn loss(&self, examples: &[&Example]) -> Result<Tensor, NetworkError> {
        let n = examples.len();
        let inputs: Vec<f32> = examples.iter().flat_map(|e| e.input.iter().copied()).collect();
        let targets: Vec<f32> = examples.iter().flat_map(|e| e.policy).collect();
        let rewards: Vec<f32> = examples.iter().map(|e| e.reward).collect();
        let (policy, value) = self.forward(&self.trunk.batch(&inputs, n)?)?;
        let device = &self.trunk.device;
        let targets = Tensor::from_vec(targets, (n, ACTIONS), device)?;
        let rewards = Tensor::from_vec(rewards, n, device)?;
        let value_loss = (candle_nn::ops::sigmoid(&value)? - rewards)?.sqr()?.mean_all()?;
        let policy_loss = (candle_nn::ops::log_softmax(&policy, 1)? * targets)?.sum(1)?.mean_all()?.neg()?;
        Ok(((value_loss + policy_loss)? + self.trunk.l2_penalty(self.l2)?)?)
    }

    /// One Adam step on a minibatch; returns the loss before the step.
    pub fn train_step(&mut self, examples: &[&Example]) -> Result<f32, NetworkError> {
        let loss = self.loss(examples)?;
        self.optimizer.backward_step(&loss)?;
        Ok(loss.to_scalar::<f32>()?)
    }

    /// Adam's state (step count and moments) as safetensors bytes, for checkpoints.
    pub fn optimizer_bytes(&self) -> Result<Vec<u8>, NetworkError> {
        self.optimizer.to_bytes()
    }

    /// Restores Adam's state written by [`Self::optimizer_bytes`] of a network of this shape.
    pub fn load_optimizer_bytes(&mut self, bytes: &[u8]) -> Result<(), NetworkError> {
        self.optimizer.load_bytes(bytes, &self.trunk.device)
    }

    /// The weights as safetensors bytes (bit-exact round trip through [`Self::load_bytes`]).
    pub fn to_bytes(&self) -> Result<Vec<u8>, NetworkError> {
        self.trunk.to_bytes()
    }

    /// Replaces the weights with safetensors bytes from a network of the same shape.
    pub fn load_bytes(&mut self, bytes: &[u8]) -> Result<(), NetworkError> {
        self.trunk.load_bytes(bytes)
    }

    pub fn save(&self, path: &std::path::Path) -> Result<(), NetworkError> {
        Ok(std::fs::write(path, self.to_bytes()?)?)
    }

    pub fn load(&mut self, path: &std::path::Path) -> Result<(), NetworkError> {
        self.load_bytes(&std::fs::read(path)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shape() -> EncodingShape {
        EncodingShape { channels: 3, height: 4, width: 5 }
    }

    #[test]
    fn same_seed_same_network_and_bytes_round_trip() {
        let a = PolicyValueNet::new(shape(), &NetworkConfig::default(), 7).unwrap();
        let b = PolicyValueNet::new(shape(), &NetworkConfig::default(), 7).unwrap();
        let c = PolicyValueNet::new(shape(), &NetworkConfig::default(), 8).unwrap();
        assert_eq!(a.to_bytes().unwrap(), b.to_bytes().unwrap());
        assert_ne!(a.to_bytes().unwrap(), c.to_bytes().unwrap());
        let mut d = PolicyValueNet::new(shape(), &NetworkConfig::default(), 9).unwrap();
        d.load_bytes(&a.to_bytes().unwrap()).unwrap();
        let input = vec![0.5; shape().len()];
        assert_eq!(d.predict(&input, 1).unwrap(), a.predict(&input, 1).unwrap());
    }

    #[test]
    fn predictions_are_distributions_and_values_probabilities() {
        let net = PolicyValueNet::new(shape(), &NetworkConfig::default(), 1).unwrap();
        let input: Vec<f32> = (0..2 * shape().len()).map(|i| (i % 3) as f32).collect();
        for p in net.predict(&input, 2).unwrap() {
            assert!((p.policy.iter().sum::<f32>() - 1.0).abs() < 1e-5);
            assert!(p.value > 0.0 && p.value < 1.0);
        }
        assert!(net.predict(&input, 3).is_err(), "wrong input length is refused");
    }

    #[test]
    fn training_fits_policy_and_value_targets() {
        let mut net =
            PolicyValueNet::new(shape(), &NetworkConfig { learning_rate: 1e-2, ..Default::default() }, 3).unwrap();
        let example = |x: f32, action: usize, reward: f32| {
            let mut policy = [0.0; ACTIONS];
            policy[action] = 1.0;
            Example { input: vec![x; shape().len()], policy, reward }
        };
        let examples = [example(1.0, 2, 1.0), example(-1.0, 0, 0.0)];
        let batch: Vec<&Example> = examples.iter().collect();
        let first = net.train_step(&batch).unwrap();
        let mut last = first;
        for _ in 0..200 {
            last = net.train_step(&batch).unwrap();
        }
        assert!(last < first * 0.5, "loss {first} → {last}");
        let p = net.predict(&[examples[0].input.clone(), examples[1].input.clone()].concat(), 2).unwrap();
        assert!(p[0].policy[2] > 0.8 && p[0].value > 0.8, "{p:?}");
        assert!(p[1].policy[0] > 0.8 && p[1].value < 0.2, "{p:?}");
    }

    /// A network restored from its weights and optimizer state trains on exactly as the
    /// original does (what a resumed learner relies on).
    #[test]
    fn restored_optimizer_state_continues_the_same_training() {
        let examples = [Example { input: vec![0.3; shape().len()], policy: [0.0, 1.0, 0.0, 0.0], reward: 1.0 }];
        let batch: Vec<&Example> = examples.iter().collect();
        let mut a = PolicyValueNet::new(shape(), &NetworkConfig::default(), 4).unwrap();
        for _ in 0..3 {
            a.train_step(&batch).unwrap();
        }
        let mut b = PolicyValueNet::new(shape(), &NetworkConfig::default(), 5).unwrap();
        b.load_bytes(&a.to_bytes().unwrap()).unwrap();
        b.load_optimizer_bytes(&a.optimizer_bytes().unwrap()).unwrap();
        let mut fresh = PolicyValueNet::new(shape(), &NetworkConfig::default(), 5).unwrap();
        fresh.load_bytes(&a.to_bytes().unwrap()).unwrap();
        a.train_step(&batch).unwrap();
        b.train_step(&batch).unwrap();
        fresh.train_step(&batch).unwrap();
        assert_eq!(a.to_bytes().unwrap(), b.to_bytes().unwrap());
        assert_ne!(a.to_bytes().unwrap(), fresh.to_bytes().unwrap(), "without the moments the step differs");
    }

    /// Guards the leak of 600 KB per training step: Adam's moments must not keep the
    /// gradient's graph (candle leaves a variable's own gradient attached to it).
    #[test]
    fn training_steps_keep_no_graph_in_the_optimizer() {
        let examples = [Example { input: vec![0.3; shape().len()], policy: [0.0, 1.0, 0.0, 0.0], reward: 1.0 }];
        let batch: Vec<&Example> = examples.iter().collect();
        let mut net = PolicyValueNet::new(shape(), &NetworkConfig::default(), 4).unwrap();
        for _ in 0..2 {
            net.train_step(&batch).unwrap();
        }
        for (name, _, m, v) in &net.optimizer.moments {
            assert!(!m.track_op() && !v.track_op(), "the moments of `{name}` hold a graph");
        }
    }

    #[test]
    fn incompatible_weights_are_refused() {
        let a = PolicyValueNet::new(shape(), &NetworkConfig::default(), 1).unwrap();
        let other = EncodingShape { channels: 4, ..shape() };
        let mut b = PolicyValueNet::new(other, &NetworkConfig::default(), 1).unwrap();
        assert!(matches!(b.load_bytes(&a.to_bytes().unwrap()), Err(NetworkError::Incompatible(_))));
    }
}
