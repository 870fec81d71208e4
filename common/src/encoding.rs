//! The network's view of a product state: a multi-channel H×W tensor.
//!
//! This is the one place the encoding is defined. Channels, in order (`C` of them):
//!
//! | channels | content |
//! |---|---|
//! | 1 | agent: 1 at the robot's cell |
//! | 1 | walls: 1 at every wall |
//! | 1 | traps: 1 at every trap |
//! | one per formula atom, in the DFA's atom order | 1 at every cell that emits the atom *in the current unlock progress* (water shows `br` once the bridge is built) |
//! | one per unlock rule and `after` label, then one per rule for "built" | constant 1 when that label has been seen / the rule has fired |
//! | one per DFA state | constant 1 on the plane of the current DFA state |
//! | 1, time-aware only | constant `remaining / horizon` |
//!
//! Values are `f32`, laid out channel-major (`[C][H][W]`), as candle's NCHW wants.

use crate::product::{Product, ProductState};
use crate::world::WorldState;

/// The shape of the encoding of one product's states.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EncodingShape {
    pub channels: usize,
    pub height: usize,
    pub width: usize,
    /// Whether the last channel is the time left (a time-aware encoder's).
    pub time: bool,
}

impl EncodingShape {
    pub fn len(&self) -> usize {
        self.channels * self.height * self.width
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Values in one channel's plane: the map's cells.
    pub fn plane(&self) -> usize {
        self.height * self.width
    }

    /// The channels that describe the map and the automaton rather than the robot or the
    /// clock: all but the agent's (the first) and the time's (the last, if any). They are
    /// the same for every cell the robot could be on.
    pub fn context_channels(&self) -> std::ops::Range<usize> {
        AGENT_CHANNEL + 1..self.channels - usize::from(self.time)
    }

    /// Where the [context channels](Self::context_channels) lie in one encoded state.
    pub fn context_values(&self) -> std::ops::Range<usize> {
        let channels = self.context_channels();
        channels.start * self.plane()..channels.end * self.plane()
    }
}

/// The channel with a 1 at the robot's cell.
pub const AGENT_CHANNEL: usize = 0;
/// The channel with a 1 at every wall.
pub const WALL_CHANNEL: usize = 1;

/// Encodes product states of one product.
#[derive(Clone, Debug)]
pub struct Encoder {
    shape: EncodingShape,
    time_aware: bool,
    /// Channel index of the first atom, unlock, DFA plane.
    atom_base: usize,
    unlock_base: usize,
    dfa_base: usize,
}

impl Encoder {
    pub fn new(product: &Product, time_aware: bool) -> Encoder {
        let world = product.world();
        let atoms = product.dfa().atoms().len();
        let unlock_planes: usize = world.unlocks().iter().map(|u| u.after.len() + 1).sum();
        let atom_base = 3;
        let unlock_base = atom_base + atoms;
        let dfa_base = unlock_base + unlock_planes;
        let channels = dfa_base + product.dfa().states() + usize::from(time_aware);
        Encoder {
            shape: EncodingShape { channels, height: world.rows(), width: world.cols(), time: time_aware },
            time_aware,
            atom_base,
            unlock_base,
            dfa_base,
        }
    }

    /// Whether the time left is part of the input.
    pub fn time_aware(&self) -> bool {
        self.time_aware
    }

    pub fn shape(&self) -> EncodingShape {
        self.shape
    }

    /// Writes the encoding of `state` into `out` (length [`EncodingShape::len`]);
    /// `time` is `(remaining, horizon)` and is read only by time-aware encoders.
    pub fn encode(&self, product: &Product, state: ProductState, time: (usize, usize), out: &mut [f32]) {
        let EncodingShape { height, width, .. } = self.shape;
        let plane = height * width;
        assert_eq!(out.len(), self.shape.len(), "output buffer of the encoding's length");
        out.fill(0.0);
        let world = product.world();
        let progress = world.progress_of(state.world);
        let fill =
            |out: &mut [f32], channel: usize, value: f32| out[channel * plane..(channel + 1) * plane].fill(value);

        out[AGENT_CHANNEL * plane + world.cell_of(state.world)] = 1.0;
        for cell in 0..world.cells() {
            if world.is_wall(cell) {
                out[WALL_CHANNEL * plane + cell] = 1.0;
                continue;
            }
            if world.is_trap(cell) {
                out[2 * plane + cell] = 1.0;
            }
            let here = cell as WorldState * world.progress_states() + progress;
            let letter = product.letter(here);
            for atom in 0..product.dfa().atoms().len() {
                if letter.contains(atom) {
                    out[(self.atom_base + atom) * plane + cell] = 1.0;
                }
            }
        }
        let mut channel = self.unlock_base;
        for (rule, value) in world.unlocks().iter().zip(world.unlock_values(progress)) {
            let built = value == 1 << rule.after.len();
            for bit in 0..rule.after.len() {
                if built || value >> bit & 1 == 1 {
                    fill(out, channel + bit, 1.0);
                }
            }
            if built {
                fill(out, channel + rule.after.len(), 1.0);
            }
            channel += rule.after.len() + 1;
        }
        fill(out, self.dfa_base + state.dfa as usize, 1.0);
        if self.time_aware {
            let (remaining, horizon) = time;
            fill(out, self.shape.channels - 1, remaining as f32 / horizon.max(1) as f32);
        }
    }
}
