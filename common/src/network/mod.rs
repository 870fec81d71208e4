//! The networks, in candle on the CPU: ours, the policy/value network of the paper
//! (Sec. 4.1, [`PolicyValueNet`]), and the deep Q-learning peer's [`QNetwork`], which shares
//! its trunk so that the comparison is between methods, not architectures.
//!
//! The trunk, the paper's by default: Conv2D(32, 2×2, same) → Conv2D(8, 2×2, same) →
//! Dense(32) → Dense(16), ReLU between layers. Input: the [`encoding`](crate::encoding) of a
//! product state. Its dense layers tie the weights to one map's size, and it answers for one
//! state per forward pass; for big maps ours can instead be a
//! [value-iteration network](value_iteration) (`network.architecture = "value-iteration"`),
//! whose weights fit every map and which answers for every cell of a map at once.
//!
//! candle's CPU random generator cannot be seeded, so weights are initialised here from a
//! seeded generator: the same seed gives the same network.

mod policy_value;
mod q;
mod robot_sweep;
mod value_iteration;

pub use policy_value::{Example, PolicyValueNet, Prediction};
pub use q::{QNetwork, success_probability};
pub use robot_sweep::{RobotFree, RobotSweep};

use crate::encoding::{EncodingShape, TaskEncoding};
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
    /// Which network ours is (the peers always use the paper's trunk).
    pub architecture: Architecture,
    /// What its input says about the task: the formula's atoms (the paper's) or what each
    /// cell does to the automaton.
    pub task: TaskEncoding,
    /// Filters of the first and second 2×2 convolution (the paper's trunk).
    pub conv_filters: [usize; 2],
    /// Widths of the two dense layers (the paper's trunk).
    pub dense: [usize; 2],
    /// Value iteration: width of the per-cell layer that reads the map into a reward.
    pub vi_hidden: usize,
    /// Value iteration: Q channels, each a learned move (a distribution over the 3×3
    /// neighbourhood); the first four start as the four moves, so at least 4.
    pub vi_channels: usize,
    /// Value iteration: the sweeps over the map; 0 means rows + columns, enough for a
    /// value to cross it.
    pub vi_iterations: usize,
    /// Value iteration: the discount of each sweep, below 1 so that the sweeps contract.
    pub vi_discount: f64,
    /// Adam's learning rate.
    pub learning_rate: f64,
    /// c in Eq. 4.1: the L2 penalty on every weight.
    pub l2: f64,
}

impl Default for NetworkConfig {
    fn default() -> Self {
        NetworkConfig {
            architecture: Architecture::Paper,
            task: TaskEncoding::Atoms,
            conv_filters: [32, 8],
            dense: [32, 16],
            vi_hidden: 32,
            vi_channels: 4,
            vi_iterations: 0,
            vi_discount: 0.98,
            learning_rate: 1e-3,
            l2: 1e-4,
        }
    }
}

/// Our network's architecture.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Architecture {
    /// The paper's: two small convolutions and two dense layers over the whole encoding.
    #[default]
    Paper,
    /// A value-iteration network over the map (see [`value_iteration`]).
    ValueIteration,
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
    /// The referee cannot even find the optimum (callers validate products first).
    #[error(transparent)]
    Unscorable(#[from] crate::solver::LayersTooLarge),
}

/// A network's variables, named, on the CPU, for inputs of one shape: what is saved,
/// loaded, copied, penalised and optimised, whatever the layers.
struct Variables {
    shape: EncodingShape,
    varmap: VarMap,
    device: Device,
}

impl Variables {
    /// Variables for inputs of `shape`: `layers` declares them (through the builder) and
    /// returns the layers that use them; then every one is drawn from `seed`.
    fn new<L>(
        shape: EncodingShape,
        seed: u64,
        layers: impl FnOnce(&VarBuilder) -> candle_core::Result<L>,
    ) -> Result<(Variables, L), NetworkError> {
        let device = Device::Cpu;
        let varmap = VarMap::new();
        let vb = VarBuilder::from_varmap(&varmap, DType::F32, &device);
        let layers = layers(&vb)?;
        reinitialise(&varmap, seed)?;
        Ok((Variables { shape, varmap, device }, layers))
    }

    /// Checks that `inputs` holds `count` encoded states of this shape.
    fn check(&self, inputs: &[f32], count: usize) -> Result<(), NetworkError> {
        let EncodingShape { channels, height, width, .. } = self.shape;
        if inputs.len() != count * self.shape.len() {
            return Err(NetworkError::Incompatible(format!(
                "{} input values for {count} states of {channels}×{height}×{width}",
                inputs.len()
            )));
        }
        Ok(())
    }

    /// `count` encoded states laid end to end in `inputs`, as a `[B, C, H, W]` tensor.
    fn batch(&self, inputs: &[f32], count: usize) -> Result<Tensor, NetworkError> {
        self.check(inputs, count)?;
        let EncodingShape { channels, height, width, .. } = self.shape;
        Ok(Tensor::from_slice(inputs, (count, channels, height, width), &self.device)?)
    }

    /// `c‖θ‖²` over every variable, trunk and heads.
    fn l2_penalty(&self, c: f64) -> Result<Tensor, NetworkError> {
        let mut l2 = Tensor::zeros((), DType::F32, &self.device)?;
        for var in self.varmap.all_vars() {
            l2 = (l2 + var.as_tensor().sqr()?.sum_all()?)?;
        }
        Ok((l2 * c)?)
    }

    /// Every variable, sorted by name.
    fn named_vars(&self) -> Vec<(String, Var)> {
        let data = self.varmap.data().lock().expect("no panics while holding the varmap lock");
        let mut vars: Vec<(String, Var)> = data.iter().map(|(k, v)| (k.clone(), v.clone())).collect();
        vars.sort_by(|a, b| a.0.cmp(&b.0));
        vars
    }

    /// The weights as safetensors bytes (bit-exact round trip through [`Self::load_bytes`]).
    fn to_bytes(&self) -> Result<Vec<u8>, NetworkError> {
        let tensors: Vec<(String, Tensor)> =
            self.named_vars().into_iter().map(|(k, v)| (k, v.as_tensor().clone())).collect();
        safetensors::tensor::serialize(tensors, None).map_err(|e| NetworkError::Incompatible(e.to_string()))
    }

    /// Replaces the weights with safetensors bytes from a network of the same shape.
    fn load_bytes(&self, bytes: &[u8]) -> Result<(), NetworkError> {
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

    /// Copies every weight of `other`, variables of the same shape and layers.
    fn copy_from(&self, other: &Variables) -> Result<(), NetworkError> {
        for ((name, var), (_, theirs)) in self.named_vars().into_iter().zip(other.named_vars()) {
            if var.dims() != theirs.dims() {
                return Err(NetworkError::Incompatible(format!("`{name}` differs in shape")));
            }
            var.set(theirs.as_tensor())?;
        }
        Ok(())
    }
}

/// The paper's layers, shared by ours and the Q network: two "same" 2×2 convolutions and
/// two dense layers, from an encoded state to `dense[1]` features.
struct Trunk {
    conv: [Conv2d; 2],
    dense: [Linear; 2],
}

impl Trunk {
    /// The layers for inputs of `shape`, their variables named as in the paper's network.
    fn new(shape: EncodingShape, config: &NetworkConfig, vb: &VarBuilder) -> candle_core::Result<Trunk> {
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
        Ok(Trunk { conv, dense })
    }

    /// Features `[B, dense[1]]` for inputs `[B, C, H, W]`.
    fn forward(&self, input: &Tensor) -> candle_core::Result<Tensor> {
        let x = same_conv(&self.conv[0], input)?.relu()?;
        let x = same_conv(&self.conv[1], &x)?.relu()?;
        let x = x.flatten_from(1)?;
        let x = self.dense[0].forward(&x)?.relu()?;
        self.dense[1].forward(&x)?.relu()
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

    /// Zero moments for every one of `variables`.
    fn new(variables: &Variables, learning_rate: f64) -> Result<Adam, NetworkError> {
        let moments = variables
            .named_vars()
            .into_iter()
            .map(|(name, var)| {
                let zeros = var.as_tensor().zeros_like()?;
                Ok((name, var, zeros.clone(), zeros))
            })
            .collect::<Result<_, NetworkError>>()?;
        Ok(Adam { learning_rate, step: 0, moments })
    }

    /// Adam's state (step count and moments) as safetensors bytes, for checkpoints.
    fn to_bytes(&self) -> Result<Vec<u8>, NetworkError> {
        let mut tensors = Vec::new();
        for (name, _, m, v) in &self.moments {
            tensors.push((format!("m.{name}"), m.clone()));
            tensors.push((format!("v.{name}"), v.clone()));
        }
        let metadata = std::collections::HashMap::from([("step".to_string(), self.step.to_string())]);
        safetensors::tensor::serialize(tensors, Some(metadata)).map_err(|e| NetworkError::Incompatible(e.to_string()))
    }

    /// Restores Adam's state written by [`Self::to_bytes`] for the same variables.
    fn load_bytes(&mut self, bytes: &[u8], device: &Device) -> Result<(), NetworkError> {
        let incompatible = |m: String| NetworkError::Incompatible(m);
        let (_, metadata) = safetensors::SafeTensors::read_metadata(bytes).map_err(|e| incompatible(e.to_string()))?;
        let step = metadata
            .metadata()
            .as_ref()
            .and_then(|m| m.get("step"))
            .and_then(|s| s.parse().ok())
            .ok_or_else(|| incompatible("optimizer state without a step count".into()))?;
        let loaded = candle_core::safetensors::load_buffer(bytes, device)?;
        let mut moments = Vec::new();
        for (name, var, m, _) in &self.moments {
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
        self.moments = moments;
        self.step = step;
        Ok(())
    }

    fn backward_step(&mut self, loss: &Tensor) -> Result<(), NetworkError> {
        let grads = loss.backward()?;
        self.step += 1;
        let t = self.step as i32;
        let (scale1, scale2) = (1.0 / (1.0 - Self::BETA1.powi(t)), 1.0 / (1.0 - Self::BETA2.powi(t)));
        for (_, var, m, v) in &mut self.moments {
            let Some(g) = grads.get(var.as_tensor()) else { continue };
            // candle 0.11 detaches every gradient but a variable's own: the L2 term's
            // `2·θ·grad` keeps its graph, and the moments, built from it step after step,
            // would hold every step's graph (600 KB a step on the office world).
            let g = &g.detach();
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
}
