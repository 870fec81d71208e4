//! The policy/value network (paper Sec. 4.1), in candle on the CPU.
//!
//! Default architecture, the paper's: Conv2D(32, 2×2, same) → Conv2D(8, 2×2, same) →
//! Dense(32) → Dense(16) → a policy head (softmax over the four moves) and a value head
//! (sigmoid), ReLU between layers. Input: the [`encoding`](crate::encoding) of a product
//! state. Loss (Eq. 4.1): `(r − v)² − πᵀ log p + c‖θ‖²`, minimised with Adam.
//!
//! candle's CPU random generator cannot be seeded, so weights are initialised here from a
//! seeded generator: the same seed gives the same network.

use crate::encoding::EncodingShape;
use candle_core::{DType, Device, Module, Tensor, Var};
use candle_nn::{Conv2d, Conv2dConfig, Linear, VarBuilder, VarMap};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Number of policy outputs: the four moves.
pub const ACTIONS: usize = 4;

/// The threads candle's CPU kernels use: `RAYON_NUM_THREADS`, or the physical cores.
/// Without the variable candle counts the cores again for every matrix product (reading
/// /proc/cpuinfo), which is why the binaries set it once at start to this number.
pub fn cpu_threads() -> usize {
    candle_core::utils::get_num_threads()
}

/// Layer sizes and optimiser settings; the defaults are the paper's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NetworkConfig {
    /// Filters of the first and second 2×2 convolution.
    pub conv_filters: [usize; 2],
    /// Widths of the two dense layers.
    pub dense: [usize; 2],
    /// Adam's learning rate.
    pub learning_rate: f64,
    /// c in Eq. 4.1: the L2 penalty on every weight.
    pub l2: f64,
}

impl Default for NetworkConfig {
    fn default() -> Self {
        NetworkConfig { conv_filters: [32, 8], dense: [32, 16], learning_rate: 1e-3, l2: 1e-4 }
    }
}

/// A network failure: shapes that do not fit, or weights that cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum NetworkError {
    #[error(transparent)]
    Candle(#[from] candle_core::Error),
    #[error("weights do not fit this network: {0}")]
    Incompatible(String),
    #[error(transparent)]
    Io(#[from] std::io::Error),
}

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
    shape: EncodingShape,
    varmap: VarMap,
    conv: [Conv2d; 2],
    dense: [Linear; 2],
    policy: Linear,
    value: Linear,
    optimizer: Adam,
    l2: f64,
    device: Device,
}

impl PolicyValueNet {
    /// A freshly initialised network for inputs of `shape`.
    pub fn new(shape: EncodingShape, config: &NetworkConfig, seed: u64) -> Result<PolicyValueNet, NetworkError> {
        let device = Device::Cpu;
        let varmap = VarMap::new();
        let vb = VarBuilder::from_varmap(&varmap, DType::F32, &device);
        // Only the kernels and biases of these layers are used: `same_conv` applies them.
        let conv_config = Conv2dConfig::default();
        let [f1, f2] = config.conv_filters;
        let [d1, d2] = config.dense;
        let conv = [
            candle_nn::conv2d(shape.channels, f1, 2, conv_config, vb.pp("conv1"))?,
            candle_nn::conv2d(f1, f2, 2, conv_config, vb.pp("conv2"))?,
        ];
        let flat = f2 * shape.height * shape.width;
        let dense = [candle_nn::linear(flat, d1, vb.pp("dense1"))?, candle_nn::linear(d1, d2, vb.pp("dense2"))?];
        let policy = candle_nn::linear(d2, ACTIONS, vb.pp("policy"))?;
        let value = candle_nn::linear(d2, 1, vb.pp("value"))?;
        reinitialise(&varmap, seed)?;
        let mut net = PolicyValueNet {
            shape,
            varmap,
            conv,
            dense,
            policy,
            value,
            optimizer: Adam { learning_rate: config.learning_rate, step: 0, moments: Vec::new() },
            l2: config.l2,
            device,
        };
        net.optimizer.moments = net
            .named_vars()
            .into_iter()
            .map(|(name, var)| {
                let zeros = var.as_tensor().zeros_like()?;
                Ok((name, var, zeros.clone(), zeros))
            })
            .collect::<Result<_, NetworkError>>()?;
        Ok(net)
    }

    pub fn shape(&self) -> EncodingShape {
        self.shape
    }

    /// Policy logits `[B, 4]` and value logits `[B]` for inputs `[B, C, H, W]`.
    fn forward(&self, input: &Tensor) -> Result<(Tensor, Tensor), NetworkError> {
        let x = same_conv(&self.conv[0], input)?.relu()?;
        let x = same_conv(&self.conv[1], &x)?.relu()?;
        let x = x.flatten_from(1)?;
        let x = self.dense[0].forward(&x)?.relu()?;
        let x = self.dense[1].forward(&x)?.relu()?;
        Ok((self.policy.forward(&x)?, self.value.forward(&x)?.squeeze(1)?))
    }

    fn batch(&self, inputs: &[f32], count: usize) -> Result<Tensor, NetworkError> {
        let EncodingShape { channels, height, width } = self.shape;
        if inputs.len() != count * self.shape.len() {
            return Err(NetworkError::Incompatible(format!(
                "{} input values for {count} states of {channels}×{height}×{width}",
                inputs.len()
            )));
        }
        Ok(Tensor::from_slice(inputs, (count, channels, height, width), &self.device)?)
    }

    /// Predictions for `count` encoded states laid end to end in `inputs`.
    pub fn predict(&self, inputs: &[f32], count: usize) -> Result<Vec<Prediction>, NetworkError> {
        let (policy, value) = self.forward(&self.batch(inputs, count)?)?;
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
        let (policy, value) = self.forward(&self.batch(&inputs, n)?)?;
        let targets = Tensor::from_vec(targets, (n, ACTIONS), &self.device)?;
        let rewards = Tensor::from_vec(rewards, n, &self.device)?;
        let value_loss = (candle_nn::ops::sigmoid(&value)? - rewards)?.sqr()?.mean_all()?;
        let policy_loss = (candle_nn::ops::log_softmax(&policy, 1)? * targets)?.sum(1)?.mean_all()?.neg()?;
        let mut l2 = Tensor::zeros((), DType::F32, &self.device)?;
        for var in self.varmap.all_vars() {
            l2 = (l2 + var.as_tensor().sqr()?.sum_all()?)?;
        }
        Ok(((value_loss + policy_loss)? + (l2 * self.l2)?)?)
    }

    /// One Adam step on a minibatch; returns the loss before the step.
    pub fn train_step(&mut self, examples: &[&Example]) -> Result<f32, NetworkError> {
        let loss = self.loss(examples)?;
        self.optimizer.backward_step(&loss)?;
        Ok(loss.to_scalar::<f32>()?)
    }

    /// Adam's state (step count and moments) as safetensors bytes, for checkpoints.
    pub fn optimizer_bytes(&self) -> Result<Vec<u8>, NetworkError> {
        let mut tensors = Vec::new();
        for (name, _, m, v) in &self.optimizer.moments {
            tensors.push((format!("m.{name}"), m.clone()));
            tensors.push((format!("v.{name}"), v.clone()));
        }
        let metadata = std::collections::HashMap::from([("step".to_string(), self.optimizer.step.to_string())]);
        safetensors::tensor::serialize(tensors, Some(metadata)).map_err(|e| NetworkError::Incompatible(e.to_string()))
    }

    /// Restores Adam's state written by [`Self::optimizer_bytes`] of a network of this shape.
    pub fn load_optimizer_bytes(&mut self, bytes: &[u8]) -> Result<(), NetworkError> {
        let incompatible = |m: String| NetworkError::Incompatible(m);
        let (_, metadata) = safetensors::SafeTensors::read_metadata(bytes).map_err(|e| incompatible(e.to_string()))?;
        let step = metadata
            .metadata()
            .as_ref()
            .and_then(|m| m.get("step"))
            .and_then(|s| s.parse().ok())
            .ok_or_else(|| incompatible("optimizer state without a step count".into()))?;
        let loaded = candle_core::safetensors::load_buffer(bytes, &self.device)?;
        let mut moments = Vec::new();
        for (name, var, m, _) in &self.optimizer.moments {
            let get = |prefix: &str| -> Result<Tensor, NetworkError> {
                let t = loaded
                    .get(&format!("{prefix}.{name}"))
                    .ok_or_else(|| incompatible(format!("no `{prefix}.{name}`")))?;
                if t.dims() != m.dims() {
                    return Err(incompatible(format!("`{prefix}.{name}` is {:?}, expected {:?}", t.dims(), m.dims())));
                }
                Ok(t.clone())
            };
            moments.push((name.clone(), var.clone(), get("m")?, get("v")?));
        }
        self.optimizer.moments = moments;
        self.optimizer.step = step;
        Ok(())
    }

    /// The weights as safetensors bytes (bit-exact round trip through [`Self::load_bytes`]).
    pub fn to_bytes(&self) -> Result<Vec<u8>, NetworkError> {
        let tensors: Vec<(String, Tensor)> =
            self.named_vars().into_iter().map(|(k, v)| (k, v.as_tensor().clone())).collect();
        safetensors::tensor::serialize(tensors, None).map_err(|e| NetworkError::Incompatible(e.to_string()))
    }

    /// Replaces the weights with safetensors bytes from a network of the same shape.
    pub fn load_bytes(&mut self, bytes: &[u8]) -> Result<(), NetworkError> {
        let loaded = candle_core::safetensors::load_buffer(bytes, &self.device)?;
        let vars = self.named_vars();
        if loaded.len() != vars.len() {
            return Err(NetworkError::Incompatible(format!("{} tensors for {} variables", loaded.len(), vars.len())));
        }
        for (name, var) in vars {
            let tensor = loaded.get(&name).ok_or_else(|| NetworkError::Incompatible(format!("no tensor `{name}`")))?;
            if tensor.dims() != var.dims() {
                return Err(NetworkError::Incompatible(format!(
                    "`{name}` is {:?}, expected {:?}",
                    tensor.dims(),
                    var.dims()
                )));
            }
            var.set(tensor)?;
        }
        Ok(())
    }

    pub fn save(&self, path: &std::path::Path) -> Result<(), NetworkError> {
        Ok(std::fs::write(path, self.to_bytes()?)?)
    }

    pub fn load(&mut self, path: &std::path::Path) -> Result<(), NetworkError> {
        self.load_bytes(&std::fs::read(path)?)
    }

    fn named_vars(&self) -> Vec<(String, Var)> {
        let data = self.varmap.data().lock().expect("no panics while holding the varmap lock");
        let mut vars: Vec<(String, Var)> = data.iter().map(|(k, v)| (k.clone(), v.clone())).collect();
        vars.sort_by(|a, b| a.0.cmp(&b.0));
        vars
    }
}

/// TensorFlow's "same" 2×2 convolution, `[B, C, H, W]` → `[B, O, H, W]`: output (y, x) sees
/// inputs (y..y+2, x..x+2), zero past the bottom and right edges. Computed as one matrix
/// product of the kernel with the four shifted copies of the input: on these small maps
/// twice as fast as candle's CPU conv2d at batch 1, and a training step 2.6 times
/// (`learner bench network`), and differentiable like it. The kernel keeps `Conv2d`'s layout `[O, C, 2, 2]`.
fn same_conv(conv: &Conv2d, x: &Tensor) -> candle_core::Result<Tensor> {
    let (batch, channels, height, width) = x.dims4()?;
    let padded = x.pad_with_zeros(2, 0, 1)?.pad_with_zeros(3, 0, 1)?;
    let shifted = [(0, 0), (0, 1), (1, 0), (1, 1)]
        .into_iter()
        .map(|(dy, dx)| padded.narrow(2, dy, height)?.narrow(3, dx, width))
        .collect::<candle_core::Result<Vec<_>>>()?;
    // [B, C, 4, H, W]: patch row c·4 + 2·dy + dx, the kernel's own order.
    let patches = Tensor::stack(&shifted, 2)?.reshape((batch, channels * 4, height * width))?;
    let kernel = conv.weight();
    let filters = kernel.dim(0)?;
    let out = kernel.reshape((filters, channels * 4))?.broadcast_matmul(&patches)?;
    let out = match conv.bias() {
        Some(bias) => out.broadcast_add(&bias.reshape((1, filters, 1))?)?,
        None => out,
    };
    out.reshape((batch, filters, height, width))
}

/// Re-draws every variable from a seeded generator: weights uniform in ±sqrt(6/fan_in)
/// (He), biases zero.
fn reinitialise(varmap: &VarMap, seed: u64) -> Result<(), NetworkError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let data = varmap.data().lock().expect("no panics while holding the varmap lock");
    let mut names: Vec<&String> = data.keys().collect();
    names.sort();
    for name in names {
        let var = &data[name];
        let dims = var.dims().to_vec();
        let count: usize = dims.iter().product();
        let values: Vec<f32> = if name.ends_with("bias") {
            vec![0.0; count]
        } else {
            let fan_in: usize = dims[1..].iter().product::<usize>().max(1);
            let bound = (6.0 / fan_in as f64).sqrt() as f32;
            (0..count).map(|_| rng.random_range(-bound..bound)).collect()
        };
        var.set(&Tensor::from_vec(values, dims, &Device::Cpu)?)?;
    }
    Ok(())
}

/// Adam (Kingma & Ba) with the usual constants. candle-nn's AdamW keeps its moments
/// private; checkpoints need them, so the few lines of the update are here.
struct Adam {
    learning_rate: f64,
    step: u64,
    /// Per variable, in name order: the name, the variable, and the first and second moments.
    moments: Vec<(String, Var, Tensor, Tensor)>,
}

impl Adam {
    const BETA1: f64 = 0.9;
    const BETA2: f64 = 0.999;
    const EPSILON: f64 = 1e-8;

    fn backward_step(&mut self, loss: &Tensor) -> Result<(), NetworkError> {
        let grads = loss.backward()?;
        self.step += 1;
        let t = self.step as i32;
        let (scale1, scale2) = (1.0 / (1.0 - Self::BETA1.powi(t)), 1.0 / (1.0 - Self::BETA2.powi(t)));
        for (_, var, m, v) in &mut self.moments {
            let Some(g) = grads.get(var.as_tensor()) else { continue };
            *m = ((&*m * Self::BETA1)? + (g * (1.0 - Self::BETA1))?)?;
            *v = ((&*v * Self::BETA2)? + (g.sqr()? * (1.0 - Self::BETA2))?)?;
            let update = ((&*m * (self.learning_rate * scale1))? / ((&*v * scale2)?.sqrt()? + Self::EPSILON)?)?;
            var.set(&var.as_tensor().sub(&update)?)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shape() -> EncodingShape {
        EncodingShape { channels: 3, height: 4, width: 5 }
    }

    /// Guards the hand-arranged convolution against candle's own: padding 1 and keeping
    /// the last H×W outputs is the same "same" 2×2 convolution.
    #[test]
    fn same_conv_matches_candles_conv2d() {
        let varmap = VarMap::new();
        let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
        let config = Conv2dConfig { padding: 1, ..Conv2dConfig::default() };
        let conv = candle_nn::conv2d(3, 6, 2, config, vb.pp("c")).unwrap();
        reinitialise(&varmap, 5).unwrap();
        let bias = Tensor::arange(0f32, 6.0, &Device::Cpu).unwrap();
        varmap.data().lock().unwrap()["c.bias"].set(&bias).unwrap();
        let input: Vec<f32> = (0..2 * 3 * 4 * 5).map(|i| ((i * 37 % 11) as f32 - 5.0) / 3.0).collect();
        let x = Tensor::from_vec(input, (2, 3, 4, 5), &Device::Cpu).unwrap();
        let theirs = conv.forward(&x).unwrap().narrow(2, 1, 4).unwrap().narrow(3, 1, 5).unwrap();
        let ours = same_conv(&conv, &x).unwrap();
        assert_eq!(ours.dims(), theirs.dims());
        let gap = (ours - theirs).unwrap().abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
        assert!(gap < 1e-5, "largest difference {gap}");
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

    #[test]
    fn incompatible_weights_are_refused() {
        let a = PolicyValueNet::new(shape(), &NetworkConfig::default(), 1).unwrap();
        let other = EncodingShape { channels: 4, ..shape() };
        let mut b = PolicyValueNet::new(other, &NetworkConfig::default(), 1).unwrap();
        assert!(matches!(b.load_bytes(&a.to_bytes().unwrap()), Err(NetworkError::Incompatible(_))));
    }
}
