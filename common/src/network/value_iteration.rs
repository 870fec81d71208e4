//! The map network: a value-iteration network (Tamar et al., "Value Iteration Networks",
//! 2016) for ours on big maps.
//!
//! The paper's trunk ends in dense layers over the whole map: its weights fit one map size,
//! it must learn every cell's answer on its own, and it answers one state per forward pass.
//! This network instead reads the map and the automaton (every channel but the robot's and
//! the clock's) into a reward per cell, then sweeps a learned Bellman backup over the map:
//! each of its Q channels is a move, a learned distribution over the 3×3 neighbourhood
//! (the slip it has to discover), discounted so that the sweeps contract; a move into a wall
//! or off the map leaves the robot where it is, as the world's rules say. The first four
//! start as the four moves of [`Action::ALL`] (all their weight on the intended neighbour,
//! the reward of entering it, and each the logit of its move): what a move means is part of
//! the task, what it does (the slip) and what a cell is worth are learned. The policy and
//! the value at a cell are read off that cell's Q channels and reward. So
//! - its weights do not depend on the map's size (one network can serve many maps),
//! - what it learns in one corridor holds in every other (the same kernels everywhere), and
//! - one forward pass answers for every cell of a map in one automaton state: the search
//!   asks once per context, not once per leaf (see `method::predictor`).
//!
//! It reads no time: its answers are those of a stationary policy.
//!
//! On the effect planes ([`TaskEncoding::Effects`]) it is a planner with fewer free parts:
//! a cell that changes the automaton's state ends the sweep (what follows is another
//! context) and alone carries reward, starting as the task says (+1 for entering a cell
//! that accepts or brings acceptance nearer, −1 for one that takes it farther or rejects);
//! a move's reward is what its own learned distribution expects; its logits are its Q
//! value times 1 / (1 − γ), with no readout of their own. Before any training its sweeps
//! then plan toward what the automaton needs next and around what it forbids; what
//! training adds is the slip and the worth of each effect. Each of these was measured to
//! matter (docs/measurements.md, "The effect planes").

use super::{ACTIONS, NetworkConfig, NetworkError, Variables};
use crate::encoding::{AGENT_CHANNEL, EFFECT_CHANNELS, EncodingShape, TaskEncoding, WALL_CHANNEL};
use crate::world::Action;
use candle_core::{Tensor, Var};
use candle_nn::{Linear, VarBuilder};

/// Outputs per cell: the four moves' logits and the value's logit.
const OUTPUTS: usize = ACTIONS + 1;

/// The layers of the value-iteration network.
pub(super) struct ValueIteration {
    /// Per cell, context channels → hidden (ReLU) → reward.
    embed: Linear,
    reward: Linear,
    /// The reward's part of each Q channel: a 3×3 kernel on the reward map, `[Q, 9]`, and a bias.
    reward_kernel: Tensor,
    reward_bias: Tensor,
    /// Each Q channel's move: logits of a distribution over the 3×3 neighbourhood, `[Q, 9]`.
    moves: Tensor,
    /// A cell's Q channels and reward → the moves' logits and the value's logit.
    readout: Linear,
    channels: usize,
    /// The walls' channel among a context's.
    wall: usize,
    /// The effect planes among a context's, with what entering such a cell starts as worth.
    effects: Option<std::ops::Range<usize>>,
    iterations: usize,
    discount: f64,
}

impl ValueIteration {
    /// The layers for inputs of `shape`, their variables declared on `vb`.
    pub(super) fn new(shape: EncodingShape, config: &NetworkConfig, vb: &VarBuilder) -> candle_core::Result<Self> {
        let context = shape.context_channels().len();
        if !shape.context_channels().contains(&WALL_CHANNEL) {
            return Err(candle_core::Error::Msg("a value-iteration network needs the walls' channel".into()));
        }
        if config.vi_channels < ACTIONS {
            return Err(candle_core::Error::Msg("a value-iteration network needs a Q channel per move".into()));
        }
        let (hidden, channels) = (config.vi_hidden, config.vi_channels);
        let start = shape.context_channels().start;
        let effects =
            (shape.task == TaskEncoding::Effects).then(|| EFFECT_CHANNELS.start - start..EFFECT_CHANNELS.end - start);
        if effects.is_some() && hidden < EFFECT_CHANNELS.len() {
            return Err(candle_core::Error::Msg(format!(
                "a value-iteration network on the effect planes needs vi_hidden of at least {}",
                EFFECT_CHANNELS.len()
            )));
        }
        let kernel = vb.pp("vi_reward_kernel");
        Ok(ValueIteration {
            embed: candle_nn::linear(context, hidden, vb.pp("vi_embed"))?,
            reward: candle_nn::linear(hidden, 1, vb.pp("vi_reward"))?,
            reward_kernel: kernel.get((channels, 9), "weight")?,
            reward_bias: kernel.get(channels, "bias")?,
            moves: vb.pp("vi_moves").get((channels, 9), "weight")?,
            readout: candle_nn::linear(channels + 1, OUTPUTS, vb.pp("vi_readout"))?,
            channels,
            wall: WALL_CHANNEL - start,
            effects,
            iterations: config.vi_iterations,
            discount: config.vi_discount,
        })
    }

    /// Starts the first four Q channels as the four moves: each looks only at its intended
    /// neighbour (its reward, and its value with most of the weight) and is its move's logit.
    /// Called once the variables are drawn.
    pub(super) fn start_as_moves(&self) -> candle_core::Result<()> {
        let q = self.channels;
        let mut reward_kernel = self.reward_kernel.flatten_all()?.to_vec1::<f32>()?;
        let mut moves = self.moves.flatten_all()?.to_vec1::<f32>()?;
        let mut readout = self.readout.weight().flatten_all()?.to_vec1::<f32>()?;
        for (a, action) in Action::ALL.into_iter().enumerate() {
            let (dy, dx) = action.offset();
            let neighbour = ((1 + dy) * 3 + (1 + dx)) as usize;
            for k in 0..9 {
                reward_kernel[a * 9 + k] = if k == neighbour { 1.0 } else { 0.0 };
                moves[a * 9 + k] = if k == neighbour { 4.0 } else { 0.0 };
            }
            for f in 0..=q {
                readout[a * (q + 1) + f] = if f == a { 1.0 } else { 0.0 };
            }
        }
        let value_row = ACTIONS * (q + 1);
        if self.effects.is_some() {
            // The value's logit starts as the moves' mean chance, from −2 (none) to +2 (sure).
            for f in 0..=q {
                readout[value_row + f] = if f < ACTIONS { 1.0 } else { 0.0 };
            }
        }
        let set = |tensor: &Tensor, values: Vec<f32>| -> candle_core::Result<()> {
            let var = Var::from_tensor(tensor)?;
            var.set(&Tensor::from_vec(values, tensor.dims(), tensor.device())?)
        };
        set(&self.reward_kernel, reward_kernel)?;
        set(&self.moves, moves)?;
        set(self.readout.weight(), readout)?;
        if let Some(effects) = &self.effects {
            // Hidden unit k passes effect plane k on and the reward weighs it by its worth;
            // the other units keep their random weights (to learn from) but start unheard.
            let bias = |layer: &Linear| layer.bias().expect("linear layers here have biases").clone();
            let (embed_bias, reward_bias) = (bias(&self.embed), bias(&self.reward));
            let context = self.embed.weight().dims()[1];
            let mut embed = self.embed.weight().flatten_all()?.to_vec1::<f32>()?;
            let mut hidden_bias = embed_bias.to_vec1::<f32>()?;
            let mut reward = vec![0.0f32; hidden_bias.len()];
            for (k, (channel, worth)) in effects.clone().zip([1.0, 1.0, -1.0, -1.0]).enumerate() {
                embed[k * context..(k + 1) * context].fill(0.0);
                embed[k * context + channel] = 1.0;
                hidden_bias[k] = 0.0;
                reward[k] = worth;
            }
            set(self.embed.weight(), embed)?;
            set(&embed_bias, hidden_bias)?;
            set(self.reward.weight(), reward)?;
            set(&reward_bias, vec![0.0])?;
            let readout_bias = bias(&self.readout);
            let mut outputs = readout_bias.to_vec1::<f32>()?;
            outputs.fill(0.0);
            outputs[ACTIONS] = -2.0;
            set(&readout_bias, outputs)?;
        }
        Ok(())
    }

    /// Every cell's outputs `[U, 5, H·W]` for `U` contexts `[U, C', H, W]`.
    fn maps(&self, contexts: &Tensor) -> candle_core::Result<Tensor> {
        let (count, channels, height, width) = contexts.dims4()?;
        let cells = height * width;
        let per_cell = |layer: &Linear, x: &Tensor| -> candle_core::Result<Tensor> {
            let bias = layer.bias().expect("linear layers here have biases");
            layer.weight().broadcast_matmul(x)?.broadcast_add(&bias.reshape((1, (), 1))?)
        };
        let hidden = per_cell(&self.embed, &contexts.reshape((count, channels, cells))?)?.relu()?;
        let reward = per_cell(&self.reward, &hidden)?.reshape((count, 1, height, width))?;
        let q = self.channels;
        // Cells the robot can enter; a move's weight on any other neighbour (a wall, or
        // past the edge, where the convolution's padding is 0) stays on the robot's cell.
        let free = contexts.narrow(1, self.wall, 1)?.affine(-1.0, 1.0)?;
        // On the effect planes, where entering a cell changes the automaton's state this
        // context's values end: what follows is another context's, which that cell's reward
        // stands for, and only such cells are worth anything (a learned reward elsewhere,
        // summed over every step of a path, would drown the few that matter).
        // There a move's reward is also what its own distribution expects, rather than a
        // kernel of its own: a kernel learned a reward for standing beside a target, which
        // the sweeps summed into a loop there (the greedy policy then never left it).
        let probabilities = candle_nn::ops::softmax(&self.moves, 1)?;
        let (continues, from_reward, reward) = match &self.effects {
            Some(effects) => {
                let ends = contexts.narrow(1, effects.start, effects.len())?.sum_keepdim(1)?;
                let reward = (reward * &ends)?;
                let expected = reward.conv2d(&probabilities.reshape((q, 1, 3, 3))?, 1, 1, 1, 1)?;
                ((&free - ends)?, expected, reward)
            }
            None => {
                let kernel = self.reward_kernel.reshape((q, 1, 3, 3))?;
                let bias = self.reward_bias.reshape((1, q, 1, 1))?;
                (free.clone(), reward.conv2d(&kernel, 1, 1, 1, 1)?.broadcast_add(&bias)?, reward)
            }
        };
        let moves = (probabilities * self.discount)?.reshape((q, 1, 3, 3))?;
        let stays = free.conv2d(&moves, 1, 1, 1, 1)?.affine(-1.0, self.discount)?;
        let iterations = if self.iterations == 0 { height + width } else { self.iterations };
        let mut values = from_reward.clone();
        for _ in 0..iterations {
            let best = values.max_keepdim(1)?;
            let moved = (&best * &continues)?.conv2d(&moves, 1, 1, 1, 1)?;
            values = ((&from_reward + moved)? + stays.broadcast_mul(&best)?)?;
        }
        let features = Tensor::cat(&[values, reward], 1)?.reshape((count, q + 1, cells))?;
        let outputs = per_cell(&self.readout, &features)?;
        if self.effects.is_none() {
            return Ok(outputs);
        }
        // On the effect planes the moves' logits are the plan's own Q values, scaled: a
        // learned readout there learned which move is common (its bias) and mixed the moves'
        // values, and far from any target, where the values of two moves differ by little,
        // that outweighed the plan (measured: the network alone from 0.85 to 0.41 of the
        // optimum on a 12×12 maze, trained on the solver's own moves).
        let plan = (features.narrow(1, 0, ACTIONS)? * self.policy_scale())?;
        Tensor::cat(&[plan, outputs.narrow(1, ACTIONS, 1)?], 1)
    }

    /// What a step's worth of discount is worth as a logit: on the effect planes a Q value
    /// is a discounted chance of success, whose moves differ by about 1 − γ a step, so that
    /// scaled by 1 / (1 − γ) the plan guides the search from the first episode.
    fn policy_scale(&self) -> f64 {
        1.0 / (1.0 - self.discount)
    }

    /// The moves' logits `[B, 4]` and the value's logits `[B]` of `count` encoded states:
    /// one sweep per distinct context among them, read at each state's cell.
    pub(super) fn forward(
        &self,
        vars: &Variables,
        inputs: &[f32],
        count: usize,
    ) -> Result<(Tensor, Tensor), NetworkError> {
        vars.check(inputs, count)?;
        let shape = vars.shape;
        let plane = shape.plane();
        let span = shape.context_values();
        let mut contexts: Vec<&[f32]> = Vec::new();
        let mut rows = Vec::with_capacity(count);
        for input in inputs.chunks(shape.len()).take(count) {
            let context = &input[span.clone()];
            let index = contexts.iter().position(|&c| c == context).unwrap_or_else(|| {
                contexts.push(context);
                contexts.len() - 1
            });
            let agent = &input[AGENT_CHANNEL * plane..(AGENT_CHANNEL + 1) * plane];
            rows.push((index * plane + robot_cell(agent)) as u32);
        }
        let device = &vars.device;
        let tensor = Tensor::from_vec(
            contexts.concat(),
            (contexts.len(), shape.context_channels().len(), shape.height, shape.width),
            device,
        )?;
        let outputs = self.maps(&tensor)?.transpose(1, 2)?.contiguous()?.reshape((contexts.len() * plane, OUTPUTS))?;
        let picked = outputs.index_select(&Tensor::from_vec(rows, count, device)?, 0)?;
        Ok((picked.narrow(1, 0, ACTIONS)?, picked.narrow(1, ACTIONS, 1)?.squeeze(1)?))
    }

    /// The moves' logits and the value's logit at every cell `[H·W, 5]` of the context of
    /// one encoded state (where its robot is does not matter).
    pub(super) fn every_cell(&self, vars: &Variables, input: &[f32]) -> Result<Tensor, NetworkError> {
        vars.check(input, 1)?;
        let shape = vars.shape;
        let context = Tensor::from_slice(
            &input[shape.context_values()],
            (1, shape.context_channels().len(), shape.height, shape.width),
            &vars.device,
        )?;
        Ok(self.maps(&context)?.squeeze(0)?.transpose(0, 1)?.contiguous()?)
    }
}

/// The cell of the largest value of the agent's plane (its one 1).
fn robot_cell(agent: &[f32]) -> usize {
    agent.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).map_or(0, |(cell, _)| cell)
}
