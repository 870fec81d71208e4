//! The deep Q-learning peer's network: our trunk (with widths of DQN's own) and a Q head,
//! one output per move. The head's outputs are logits of a sigmoid because a move's value
//! here is a (discounted) probability of success: reward 1 on acceptance, 0 otherwise.

use super::{ACTIONS, Adam, NetworkConfig, NetworkError, Trunk, Variables};
use crate::encoding::EncodingShape;
use candle_core::{Module, Tensor};
use candle_nn::Linear;

/// A Q network with its own Adam state.
pub struct QNetwork {
    vars: Variables,
    trunk: Trunk,
    head: Linear,
    optimizer: Adam,
    l2: f64,
}

impl QNetwork {
    /// A freshly initialised network for inputs of `shape`.
    pub fn new(shape: EncodingShape, config: &NetworkConfig, seed: u64) -> Result<QNetwork, NetworkError> {
        let (vars, (trunk, head)) = Variables::new(shape, seed, |vb| {
            Ok((Trunk::new(shape, config, vb)?, candle_nn::linear(config.dense[1], ACTIONS, vb.pp("q"))?))
        })?;
        let optimizer = Adam::new(&vars, config.learning_rate)?;
        Ok(QNetwork { vars, trunk, head, optimizer, l2: config.l2 })
    }

    pub fn shape(&self) -> EncodingShape {
        self.vars.shape
    }

    /// Sets Adam's step size from here on (DQN anneals it over its budget).
    pub fn set_learning_rate(&mut self, learning_rate: f64) {
        self.optimizer.learning_rate = learning_rate;
    }

    /// Q logits `[B, 4]` for inputs `[B, C, H, W]`.
    fn forward(&self, input: &Tensor) -> Result<Tensor, NetworkError> {
        Ok(self.head.forward(&self.trunk.forward(input)?)?)
    }

    /// The logit of each move's value for `count` encoded states laid end to end: moves
    /// are compared on logits, which do not round to equal where probabilities would
    /// (σ of 17 is 1 in f32); [`success_probability`] turns one into a value.
    pub fn q_logits(&self, inputs: &[f32], count: usize) -> Result<Vec<[f32; ACTIONS]>, NetworkError> {
        let q: Vec<Vec<f32>> = self.forward(&self.vars.batch(inputs, count)?)?.to_vec2()?;
        Ok(q.into_iter().map(|q| [q[0], q[1], q[2], q[3]]).collect())
    }

    /// One Adam step on the cross-entropy between Q(s, a) and its target (a probability)
    /// plus `c‖θ‖²`, for a minibatch of encoded states, their moves, their targets and a
    /// fixed logit added to each state's (a prior the network learns the rest from, see
    /// DQN's `progress_prior`; 0 for none); returns the loss before the step.
    /// Cross-entropy on the logit, not the squared error of the sigmoid: the latter's gradient vanishes where the sigmoid saturates, and
    /// every value that sank to 0 stayed there (the office world: 0% after 100,000 steps).
    pub fn train_step(
        &mut self,
        inputs: &[f32],
        actions: &[usize],
        targets: &[f32],
        offsets: &[f32],
    ) -> Result<f32, NetworkError> {
        let n = actions.len();
        if targets.len() != n || offsets.len() != n || actions.iter().any(|&a| a >= ACTIONS) {
            return Err(NetworkError::Incompatible(format!(
                "{n} moves (each < {ACTIONS}) for {} targets and {} offsets",
                targets.len(),
                offsets.len()
            )));
        }
        let device = &self.vars.device;
        let mut chosen = vec![0f32; n * ACTIONS];
        for (i, &a) in actions.iter().enumerate() {
            chosen[i * ACTIONS + a] = 1.0;
        }
        let chosen = Tensor::from_vec(chosen, (n, ACTIONS), device)?;
        let targets = Tensor::from_slice(targets, n, device)?;
        let offsets = Tensor::from_slice(offsets, n, device)?;
        let z = ((self.forward(&self.vars.batch(inputs, n)?)? * chosen)?.sum(1)? + offsets)?;
        // −[y log σ(z) + (1 − y) log(1 − σ(z))] = softplus(z) − y·z, softplus computed stably.
        let softplus = (z.relu()? + (z.abs()?.neg()?.exp()? + 1.0)?.log()?)?;
        let cross_entropy = (softplus - (z * targets)?)?.mean_all()?;
        let loss = (cross_entropy + self.vars.l2_penalty(self.l2)?)?;
        self.optimizer.backward_step(&loss)?;
        Ok(loss.to_scalar::<f32>()?)
    }

    /// Makes this network's weights those of `other` (a target network's refresh).
    pub fn copy_weights_from(&self, other: &QNetwork) -> Result<(), NetworkError> {
        self.vars.copy_from(&other.vars)
    }

    /// The weights as safetensors bytes (bit-exact round trip through [`Self::load_bytes`]).
    pub fn to_bytes(&self) -> Result<Vec<u8>, NetworkError> {
        self.vars.to_bytes()
    }

    /// Replaces the weights with safetensors bytes from a Q network of the same shape.
    pub fn load_bytes(&mut self, bytes: &[u8]) -> Result<(), NetworkError> {
        self.vars.load_bytes(bytes)
    }
}

/// A move's value, in [0, 1], from its logit (the Q head's sigmoid).
pub fn success_probability(logit: f32) -> f32 {
    1.0 / (1.0 + (-logit).exp())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::encoding::TaskEncoding;

    fn shape() -> EncodingShape {
        EncodingShape { channels: 2, height: 3, width: 4, time: false, task: TaskEncoding::Atoms }
    }

    #[test]
    fn training_fits_the_value_of_the_chosen_move_only() {
        let config = NetworkConfig { learning_rate: 1e-2, ..NetworkConfig::default() };
        let mut net = QNetwork::new(shape(), &config, 3).unwrap();
        let inputs: Vec<f32> = [vec![1.0; shape().len()], vec![-1.0; shape().len()]].concat();
        let before = net.q_logits(&inputs, 2).unwrap();
        for _ in 0..300 {
            net.train_step(&inputs, &[2, 0], &[0.9, 0.2], &[0.0; 2]).unwrap();
        }
        let after = net.q_logits(&inputs, 2).unwrap();
        let (fitted, other) = (success_probability(after[0][2]), success_probability(after[1][0]));
        assert!((fitted - 0.9).abs() < 0.05 && (other - 0.2).abs() < 0.05, "{after:?}");
        assert_ne!(before, after);
        assert!(net.train_step(&inputs, &[4, 0], &[1.0, 0.0], &[0.0; 2]).is_err(), "a move past the four is refused");
        assert!(net.train_step(&inputs, &[1, 0], &[1.0, 0.0], &[0.0]).is_err(), "an offset for each state");
    }

    #[test]
    fn a_copy_predicts_as_its_source_and_the_same_seed_gives_the_same_network() {
        let a = QNetwork::new(shape(), &NetworkConfig::default(), 7).unwrap();
        let b = QNetwork::new(shape(), &NetworkConfig::default(), 8).unwrap();
        assert_eq!(
            a.to_bytes().unwrap(),
            QNetwork::new(shape(), &NetworkConfig::default(), 7).unwrap().to_bytes().unwrap()
        );
        let input = vec![0.5; shape().len()];
        assert_ne!(a.q_logits(&input, 1).unwrap(), b.q_logits(&input, 1).unwrap());
        b.copy_weights_from(&a).unwrap();
        assert_eq!(a.q_logits(&input, 1).unwrap(), b.q_logits(&input, 1).unwrap());
    }
}
