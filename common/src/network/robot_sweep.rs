//! The paper's network asked about the robot on many cells of one context, cheaply.
//!
//! Two states of one context (automaton state, unlock progress, movers, time left) differ
//! in the network's input only in the robot's plane, and the two 2×2 convolutions spread a
//! change there over the 3×3 cells of the second layer's output above and left of it. So
//! the first dense layer's sum with the robot on a cell is that of the map without the
//! robot plus the change in those nine cells. A policy that falls back on the network asks
//! about most states of a big map: a full pass per state made the exact evaluation of a
//! 100×100 warehouse policy take 80 s, where this costs one full pass per context and a few
//! thousand multiplications per state. The arithmetic is the full pass's, summed in
//! another order: the answers agree to float rounding.

use super::Prediction;
use super::policy_value::softmax_sigmoid;
use candle_core::Tensor;

/// The paper network's weights as plain arrays, for [`RobotSweep::context`] and
/// [`RobotSweep::predict`].
pub struct RobotSweep {
    channels: usize,
    height: usize,
    width: usize,
    /// The input channel that holds the robot's cell.
    robot_channel: usize,
    /// Convolution kernels `[O][C][2][2]` and biases.
    conv: [(Vec<f32>, Vec<f32>); 2],
    filters: [usize; 2],
    /// The first dense layer transposed, `[input][output]`: one input's column is contiguous.
    dense1_t: Vec<f32>,
    dense1_b: Vec<f32>,
    /// `[out][in]` row-major, as candle keeps them.
    dense2: (Vec<f32>, Vec<f32>),
    policy: (Vec<f32>, Vec<f32>),
    value: (Vec<f32>, Vec<f32>),
    widths: [usize; 2],
}

/// What one context's map without the robot computes to: the first convolution before its
/// ReLU, the second after it, and the first dense layer's sum before its ReLU.
pub struct RobotFree {
    conv1: Vec<f32>,
    conv2: Vec<f32>,
    dense1: Vec<f32>,
}

impl RobotFree {
    /// Bytes it holds, for a cache's budget.
    pub fn bytes(&self) -> usize {
        4 * (self.conv1.len() + self.conv2.len() + self.dense1.len())
    }
}

fn flat(t: &Tensor) -> candle_core::Result<Vec<f32>> {
    t.flatten_all()?.to_vec1::<f32>()
}

fn relu(x: f32) -> f32 {
    x.max(0.0)
}

/// `out[o] = b[o] + Σ_i w[o][i] · x[i]` for a row-major `[out][in]` matrix.
fn affine((w, b): &(Vec<f32>, Vec<f32>), x: &[f32]) -> Vec<f32> {
    b.iter()
        .zip(w.chunks_exact(x.len()))
        .map(|(b, row)| b + row.iter().zip(x).map(|(w, x)| w * x).sum::<f32>())
        .collect()
}

impl RobotSweep {
    /// From the trunk's layers and the two heads; `shape` is `[C, H, W]`.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn new(
        (channels, height, width): (usize, usize, usize),
        robot_channel: usize,
        conv: [(&Tensor, &Tensor); 2],
        dense1: (&Tensor, &Tensor),
        dense2: (&Tensor, &Tensor),
        policy: (&Tensor, &Tensor),
        value: (&Tensor, &Tensor),
    ) -> candle_core::Result<RobotSweep> {
        let pair =
            |(w, b): (&Tensor, &Tensor)| -> candle_core::Result<(Vec<f32>, Vec<f32>)> { Ok((flat(w)?, flat(b)?)) };
        let filters = [conv[0].0.dim(0)?, conv[1].0.dim(0)?];
        let widths = [dense1.0.dim(0)?, dense2.0.dim(0)?];
        Ok(RobotSweep {
            channels,
            height,
            width,
            robot_channel,
            conv: [pair(conv[0])?, pair(conv[1])?],
            filters,
            dense1_t: flat(&dense1.0.t()?.contiguous()?)?,
            dense1_b: flat(dense1.1)?,
            dense2: pair(dense2)?,
            policy: pair(policy)?,
            value: pair(value)?,
            widths,
        })
    }

    /// Multiplications of one [`RobotSweep::context`] and of one [`RobotSweep::predict`]:
    /// what a caller weighs before asking about every state of a big map.
    pub fn work(&self) -> (usize, usize) {
        let plane = self.height * self.width;
        let ([f1, f2], [d1, d2]) = (self.filters, self.widths);
        let context = plane * (4 * f1 * self.channels + 4 * f2 * f1 + f2 * d1);
        let state = 9 * f2 * (4 * f1 + d1) + d1 * d2 + 5 * d2;
        (context, state)
    }

    /// One output of a 2×2 "same" convolution at (y, x): `input(c, y', x')` reads the
    /// input, zero past the bottom and right edges.
    fn conv_at(
        &self,
        layer: usize,
        o: usize,
        y: usize,
        x: usize,
        cin: usize,
        input: impl Fn(usize, usize, usize) -> f32,
    ) -> f32 {
        let (w, b) = &self.conv[layer];
        let mut sum = b[o];
        for c in 0..cin {
            let k = &w[(o * cin + c) * 4..(o * cin + c) * 4 + 4];
            for (i, (dy, dx)) in [(0, 0), (0, 1), (1, 0), (1, 1)].into_iter().enumerate() {
                let (yy, xx) = (y + dy, x + dx);
                if yy < self.height && xx < self.width {
                    sum += k[i] * input(c, yy, xx);
                }
            }
        }
        sum
    }

    /// The context of the encoded state `input` (`[C, H, W]`), its robot plane ignored.
    pub fn context(&self, input: &[f32]) -> RobotFree {
        let (h, w, plane) = (self.height, self.width, self.height * self.width);
        let [f1, f2] = self.filters;
        let at =
            |c: usize, y: usize, x: usize| if c == self.robot_channel { 0.0 } else { input[c * plane + y * w + x] };
        let mut conv1 = vec![0.0; f1 * plane];
        for o in 0..f1 {
            for y in 0..h {
                for x in 0..w {
                    conv1[o * plane + y * w + x] = self.conv_at(0, o, y, x, self.channels, at);
                }
            }
        }
        let mut conv2 = vec![0.0; f2 * plane];
        for o in 0..f2 {
            for y in 0..h {
                for x in 0..w {
                    let a1 = |c: usize, yy: usize, xx: usize| relu(conv1[c * plane + yy * w + xx]);
                    conv2[o * plane + y * w + x] = relu(self.conv_at(1, o, y, x, f1, a1));
                }
            }
        }
        let d1 = self.widths[0];
        let mut dense1 = self.dense1_b.clone();
        for (i, &a) in conv2.iter().enumerate() {
            if a != 0.0 {
                dense1.iter_mut().zip(&self.dense1_t[i * d1..(i + 1) * d1]).for_each(|(s, w)| *s += w * a);
            }
        }
        RobotFree { conv1, conv2, dense1 }
    }

    /// The network's answer in `context` with the robot on `cell` (`row · width + column`).
    pub fn predict(&self, context: &RobotFree, cell: usize) -> Prediction {
        let (w, plane) = (self.width, self.height * self.width);
        let (r, c) = (cell / w, cell % w);
        let [f1, f2] = self.filters;
        let kernel1 = &self.conv[0].0;
        // The first layer with the robot: changed where its 2×2 window covers (r, c).
        let a1 = |o: usize, y: usize, x: usize| {
            let mut v = context.conv1[o * plane + y * w + x];
            if (y == r || y + 1 == r) && (x == c || x + 1 == c) {
                v += kernel1[(o * self.channels + self.robot_channel) * 4 + 2 * (r - y) + (c - x)];
            }
            relu(v)
        };
        let mut dense1 = context.dense1.clone();
        let d1 = self.widths[0];
        for y in r.saturating_sub(2)..=r {
            for x in c.saturating_sub(2)..=c {
                for o in 0..f2 {
                    let i = o * plane + y * w + x;
                    let change = relu(self.conv_at(1, o, y, x, f1, a1)) - context.conv2[i];
                    if change != 0.0 {
                        dense1.iter_mut().zip(&self.dense1_t[i * d1..(i + 1) * d1]).for_each(|(s, w)| *s += w * change);
                    }
                }
            }
        }
        let h1: Vec<f32> = dense1.into_iter().map(relu).collect();
        let h2: Vec<f32> = affine(&self.dense2, &h1).into_iter().map(relu).collect();
        let logits = affine(&self.policy, &h2);
        softmax_sigmoid([logits[0], logits[1], logits[2], logits[3]], affine(&self.value, &h2)[0])
    }
}
