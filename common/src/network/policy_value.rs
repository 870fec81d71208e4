//! Ours: the policy/value network of the paper (Sec. 4.1), the trunk with a policy head
//! (softmax over the four moves) and a value head (sigmoid). Loss (Eq. 4.1):
//! `(r − v)² − πᵀ log p + c‖θ‖²`, minimised with Adam. On big maps the trunk and heads
//! can be a [value-iteration network](super::value_iteration) instead, with the same loss.

use super::robot_sweep::RobotSweep;
use super::value_iteration::ValueIteration;
use super::{ACTIONS, Adam, Architecture, NetworkConfig, NetworkError, Trunk, Variables};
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

/// The layers between an encoded state and its policy and value.
enum Body {
    /// The paper's trunk with a policy and a value head.
    Paper {
        trunk: Trunk,
        policy: Linear,
        value: Linear,
    },
    ValueIteration(ValueIteration),
}

/// The policy/value network with its own Adam state.
pub struct PolicyValueNet {
    vars: Variables,
    body: Body,
    optimizer: Adam,
    l2: f64,
}

impl PolicyValueNet {
    /// A freshly initialised network for inputs of `shape`.
    pub fn new(shape: EncodingShape, config: &NetworkConfig, seed: u64) -> Result<PolicyValueNet, NetworkError> {
        let (vars, body) = Variables::new(shape, seed, |vb| {
            Ok(match config.architecture {
                Architecture::Paper => Body::Paper {
                    trunk: Trunk::new(shape, config, vb)?,
                    policy: candle_nn::linear(config.dense[1], ACTIONS, vb.pp("policy"))?,
                    value: candle_nn::linear(config.dense[1], 1, vb.pp("value"))?,
                },
                Architecture::ValueIteration => Body::ValueIteration(ValueIteration::new(shape, config, vb)?),
            })
        })?;
        if let Body::ValueIteration(network) = &body {
            network.start_as_moves()?;
        }
        let optimizer = Adam::new(&vars, config.learning_rate)?;
        Ok(PolicyValueNet { vars, body, optimizer, l2: config.l2 })
    }

    pub fn shape(&self) -> EncodingShape {
        self.vars.shape
    }

    /// Whether one forward pass answers for every cell of a map ([`Self::predict_every_cell`]).
    pub fn answers_every_cell(&self) -> bool {
        matches!(self.body, Body::ValueIteration(_))
    }

    /// Whether the answers depend on the time left (a time-aware input the network reads).
    pub fn reads_time(&self) -> bool {
        self.vars.shape.time && !self.answers_every_cell()
    }

    /// Policy logits `[B, 4]` and value logits `[B]` for `count` encoded states.
    fn forward(&self, inputs: &[f32], count: usize) -> Result<(Tensor, Tensor), NetworkError> {
        match &self.body {
            Body::Paper { trunk, policy, value } => {
                let x = trunk.forward(&self.vars.batch(inputs, count)?)?;
                Ok((policy.forward(&x)?, value.forward(&x)?.squeeze(1)?))
            }
            Body::ValueIteration(network) => network.forward(&self.vars, inputs, count),
        }
    }

    /// Predictions for `count` encoded states laid end to end in `inputs`.
    pub fn predict(&self, inputs: &[f32], count: usize) -> Result<Vec<Prediction>, NetworkError> {
        let (policy, value) = self.forward(inputs, count)?;
        predictions(&policy, &value)
    }

    /// For a network that [answers every cell](Self::answers_every_cell): the prediction
    /// at every cell of the map (index `row · width + column`) in the context of the encoded
    /// state `input`, as if the robot stood there.
    pub fn predict_every_cell(&self, input: &[f32]) -> Result<Vec<Prediction>, NetworkError> {
        let Body::ValueIteration(network) = &self.body else {
            return Err(NetworkError::Incompatible("the paper's network answers one state at a time".into()));
        };
        let outputs = network.every_cell(&self.vars, input)?;
        predictions(&outputs.narrow(1, 0, ACTIONS)?, &outputs.narrow(1, ACTIONS, 1)?.squeeze(1)?)
    }

    /// The paper's network as plain arrays, to answer about the robot on many cells of one
    /// context at the cost of one pass ([`RobotSweep`]; `robot_channel` is the input plane of
    /// the robot's cell); `None` for a network that answers every cell at once anyway.
    pub fn robot_sweep(&self, robot_channel: usize) -> Result<Option<RobotSweep>, NetworkError> {
        let Body::Paper { trunk, policy, value } = &self.body else {
            return Ok(None);
        };
        fn with_bias<'t>(
            weight: &'t Tensor,
            bias: Option<&'t Tensor>,
        ) -> Result<(&'t Tensor, &'t Tensor), NetworkError> {
            Ok((weight, bias.ok_or_else(|| NetworkError::Incompatible("a layer without a bias".into()))?))
        }
        let conv = |i: usize| with_bias(trunk.conv[i].weight(), trunk.conv[i].bias());
        let s = self.vars.shape;
        Ok(Some(RobotSweep::new(
            (s.channels, s.height, s.width),
            robot_channel,
            [conv(0)?, conv(1)?],
            with_bias(trunk.dense[0].weight(), trunk.dense[0].bias())?,
            with_bias(trunk.dense[1].weight(), trunk.dense[1].bias())?,
            with_bias(policy.weight(), policy.bias())?,
            with_bias(value.weight(), value.bias())?,
        )?))
    }

    /// The loss of Eq. 4.1 on a minibatch, as a scalar tensor.
    fn loss(&self, examples: &[&Example]) -> Result<Tensor, NetworkError> {
        let n = examples.len();
        let inputs: Vec<f32> = examples.iter().flat_map(|e| e.input.iter().copied()).collect();
        let targets: Vec<f32> = examples.iter().flat_map(|e| e.policy).collect();
        let rewards: Vec<f32> = examples.iter().map(|e| e.reward).collect();
        let (policy, value) = self.forward(&inputs, n)?;
        let device = &self.vars.device;
        let targets = Tensor::from_vec(targets, (n, ACTIONS), device)?;
        let rewards = Tensor::from_vec(rewards, n, device)?;
        let value_loss = (candle_nn::ops::sigmoid(&value)? - rewards)?.sqr()?.mean_all()?;
        let policy_loss = (candle_nn::ops::log_softmax(&policy, 1)? * targets)?.sum(1)?.mean_all()?.neg()?;
        Ok(((value_loss + policy_loss)? + self.vars.l2_penalty(self.l2)?)?)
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
        self.optimizer.load_bytes(bytes, &self.vars.device)
    }

    /// The weights as safetensors bytes (bit-exact round trip through [`Self::load_bytes`]).
    pub fn to_bytes(&self) -> Result<Vec<u8>, NetworkError> {
        self.vars.to_bytes()
    }

    /// Replaces the weights with safetensors bytes from a network of the same shape.
    pub fn load_bytes(&mut self, bytes: &[u8]) -> Result<(), NetworkError> {
        self.vars.load_bytes(bytes)
    }

    pub fn save(&self, path: &std::path::Path) -> Result<(), NetworkError> {
        Ok(std::fs::write(path, self.to_bytes()?)?)
    }

    pub fn load(&mut self, path: &std::path::Path) -> Result<(), NetworkError> {
        self.load_bytes(&std::fs::read(path)?)
    }
}

/// One state's prediction from its policy and value logits, as [`predictions`] computes it.
pub(super) fn softmax_sigmoid(logits: [f32; ACTIONS], value: f32) -> Prediction {
    let top = logits.iter().fold(f32::NEG_INFINITY, |m, &l| m.max(l));
    let exp = logits.map(|l| (l - top).exp());
    let sum: f32 = exp.iter().sum();
    Prediction { policy: exp.map(|e| e / sum), value: 1.0 / (1.0 + (-value).exp()) }
}

/// Move probabilities and values from policy logits `[B, 4]` and value logits `[B]`.
fn predictions(policy: &Tensor, value: &Tensor) -> Result<Vec<Prediction>, NetworkError> {
    let policy: Vec<Vec<f32>> = candle_nn::ops::softmax(policy, 1)?.to_vec2()?;
    let value: Vec<f32> = candle_nn::ops::sigmoid(value)?.to_vec1()?;
    Ok(policy.into_iter().zip(value).map(|(p, value)| Prediction { policy: [p[0], p[1], p[2], p[3]], value }).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::encoding::TaskEncoding;
    use crate::world::Action;

    fn shape() -> EncodingShape {
        EncodingShape { channels: 3, height: 4, width: 5, time: false, task: TaskEncoding::Atoms }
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

    fn value_iteration(learning_rate: f64) -> NetworkConfig {
        NetworkConfig { architecture: Architecture::ValueIteration, learning_rate, ..Default::default() }
    }

    /// A one-row map of `width` cells encoded as the encoder lays it out: the robot's
    /// plane, the walls' (none), the goal's.
    fn corridor(width: usize, goal: usize, robot: usize) -> Vec<f32> {
        let mut input = vec![0.0; 3 * width];
        input[robot] = 1.0;
        input[2 * width + goal] = 1.0;
        input
    }

    fn corridor_shape(width: usize) -> EncodingShape {
        EncodingShape { channels: 3, height: 1, width, time: false, task: TaskEncoding::Atoms }
    }

    /// What makes it the network for big maps and for many maps: its weights do not
    /// depend on the map's size, and one pass answers what a pass per cell would.
    #[test]
    fn value_iteration_weights_fit_every_map_size_and_answer_every_cell_at_once() {
        let small = PolicyValueNet::new(shape(), &value_iteration(1e-3), 7).unwrap();
        let mut big = PolicyValueNet::new(corridor_shape(11), &value_iteration(1e-3), 8).unwrap();
        big.load_bytes(&small.to_bytes().unwrap()).expect("the same weights for another size");
        assert_eq!(big.to_bytes().unwrap(), small.to_bytes().unwrap());
        let every = big.predict_every_cell(&corridor(11, 3, 0)).unwrap();
        assert_eq!(every.len(), 11);
        let each: Vec<f32> = (0..11).flat_map(|robot| corridor(11, 3, robot)).collect();
        for (cell, (one, all)) in big.predict(&each, 11).unwrap().iter().zip(&every).enumerate() {
            assert!((one.policy.iter().sum::<f32>() - 1.0).abs() < 1e-5);
            assert!(one.policy.iter().zip(all.policy).all(|(a, b)| (a - b).abs() < 1e-5), "cell {cell}");
            assert!((one.value - all.value).abs() < 1e-5, "cell {cell}");
        }
        let paper = PolicyValueNet::new(shape(), &NetworkConfig::default(), 7).unwrap();
        assert!(paper.predict_every_cell(&vec![0.0; shape().len()]).is_err());
    }

    /// The generalisation the paper's network lacks: trained to head for the goal on two
    /// corridors of 8 cells, it heads for the goal on a corridor of 13 it never saw.
    #[test]
    fn value_iteration_heads_for_the_goal_on_a_map_it_never_saw() {
        let mut net = PolicyValueNet::new(corridor_shape(8), &value_iteration(2e-2), 3).unwrap();
        let (right, left) = (Action::Right as usize, Action::Left as usize);
        let mut examples = Vec::new();
        for (goal, robots, action) in [(7, 0..7, right), (0, 1..8, left), (4, 0..4, right), (4, 5..8, left)] {
            for robot in robots {
                let mut policy = [0.0; ACTIONS];
                policy[action] = 1.0;
                examples.push(Example { input: corridor(8, goal, robot), policy, reward: 1.0 });
            }
        }
        let batch: Vec<&Example> = examples.iter().collect();
        for _ in 0..400 {
            net.train_step(&batch).unwrap();
        }
        let mut unseen = PolicyValueNet::new(corridor_shape(13), &value_iteration(2e-2), 4).unwrap();
        unseen.load_bytes(&net.to_bytes().unwrap()).unwrap();
        let answers = unseen.predict_every_cell(&corridor(13, 9, 0)).unwrap();
        let wrong: Vec<usize> = (0..13)
            .filter(|&cell| cell != 9)
            .filter(|&cell| {
                let toward = if cell < 9 { Action::Right } else { Action::Left };
                Action::first_best(&answers[cell].policy) != toward
            })
            .collect();
        assert!(wrong.is_empty(), "cells that do not head for the goal: {wrong:?}");
    }

    #[test]
    fn incompatible_weights_are_refused() {
        let a = PolicyValueNet::new(shape(), &NetworkConfig::default(), 1).unwrap();
        let other = EncodingShape { channels: 4, ..shape() };
        let mut b = PolicyValueNet::new(other, &NetworkConfig::default(), 1).unwrap();
        assert!(matches!(b.load_bytes(&a.to_bytes().unwrap()), Err(NetworkError::Incompatible(_))));
    }
}
