//! The network's view of a product state: a multi-channel H×W tensor.
//!
//! This is the one place the encoding is defined. Channels, in order (`C` of them):
//!
//! | channels | content |
//! |---|---|
//! | 1 | agent: 1 at the robot's cell |
//! | 1 | walls: 1 at every wall |
//! | 1 | traps: 1 at every trap |
//! | the task: [`TaskEncoding`] | atoms: one per formula atom, in the DFA's atom order, 1 at every cell that emits the atom *in the current unlock progress* (water shows `br` once the bridge is built); effects: four, 1 at every cell whose letter, read next, takes the automaton to acceptance / nearer to it / farther from it / to rejection |
//! | atoms only: one per unlock rule and `after` label, then one per rule for "built" | constant 1 when that label has been seen / the rule has fired (the effect planes already read each cell's letter in the current progress, so they carry none: their channels are the same for any world) |
//! | atoms: one per DFA state; effects: 1 | atoms: constant 1 on the plane of the current DFA state; effects: constant `1 / (1 + letters still needed)`, 0 where none accepts |
//! | 1, time-aware only | constant `remaining / horizon` |
//!
//! Values are `f32`, laid out channel-major (`[C][H][W]`), as candle's NCHW wants.

use crate::dfa::DfaState;
use crate::product::{Product, ProductState};
use serde::{Deserialize, Serialize};

/// What the network's input says about the task.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TaskEncoding {
    /// A plane per atom of the formula and one per automaton state (the paper's): what
    /// they mean is particular to the formula, and learned for it.
    #[default]
    Atoms,
    /// What entering each cell does to the automaton from its current state, and how far
    /// that state is from acceptance: the same channels, meaning the same, whatever the
    /// formula, so that a cell's worth is a simple function of its planes.
    Effects,
}

/// The effect planes' channels (with [`TaskEncoding::Effects`]): a 1 where entering the
/// cell accepts, takes the automaton nearer to acceptance, farther from it, or rejects.
pub const EFFECT_CHANNELS: std::ops::Range<usize> = TASK_CHANNEL..TASK_CHANNEL + 4;

/// The first of the task's channels (atoms or effects), after the agent, walls and traps.
const TASK_CHANNEL: usize = 3;

/// The shape of the encoding of one product's states.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EncodingShape {
    pub channels: usize,
    pub height: usize,
    pub width: usize,
    /// Whether the last channel is the time left (a time-aware encoder's).
    pub time: bool,
    /// What the channels after the traps say about the task.
    pub task: TaskEncoding,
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
    task: TaskEncoding,
    /// Channel index of the first unlock and DFA plane (the task's start at [`TASK_CHANNEL`]).
    unlock_base: usize,
    dfa_base: usize,
    /// Per automaton state, the letters it still needs to accept ([`Dfa::steps_to_acceptance`](crate::dfa::Dfa::steps_to_acceptance)).
    steps_to_acceptance: Vec<Option<u32>>,
}

impl Encoder {
    pub fn new(product: &Product, time_aware: bool, task: TaskEncoding) -> Encoder {
        let world = product.world();
        let (task_planes, dfa_planes) = match task {
            TaskEncoding::Atoms => (product.dfa().atoms().len(), product.dfa().states()),
            TaskEncoding::Effects => (EFFECT_CHANNELS.len(), 1),
        };
        let unlock_planes: usize = match task {
            TaskEncoding::Atoms => world.unlocks().iter().map(|u| u.after.len() + 1).sum(),
            TaskEncoding::Effects => 0,
        };
        let unlock_base = TASK_CHANNEL + task_planes;
        let dfa_base = unlock_base + unlock_planes;
        let channels = dfa_base + dfa_planes + usize::from(time_aware);
        Encoder {
            shape: EncodingShape { channels, height: world.rows(), width: world.cols(), time: time_aware, task },
            time_aware,
            task,
            unlock_base,
            dfa_base,
            steps_to_acceptance: product.dfa().steps_to_acceptance(),
        }
    }

    /// The effect plane (after the traps) of reading, from `from`, the letter that takes
    /// the automaton to `to`: none where it stays or keeps its distance.
    fn effect(&self, product: &Product, from: DfaState, to: DfaState) -> Option<usize> {
        let dfa = product.dfa();
        let steps = |q: DfaState| self.steps_to_acceptance[q as usize];
        if dfa.is_accepting(to) && !dfa.is_accepting(from) {
            return Some(0);
        }
        match (steps(from), steps(to)) {
            _ if from == to => None,
            (_, None) => Some(3),
            (None, Some(_)) => Some(1),
            (Some(now), Some(next)) if next < now => Some(1),
            (Some(now), Some(next)) if next > now => Some(2),
            _ => None,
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
            let here = world.with_robot_on(state.world, cell);
            match self.task {
                TaskEncoding::Atoms => {
                    let letter = product.letter(here);
                    for atom in 0..product.dfa().atoms().len() {
                        if letter.contains(atom) {
                            out[(TASK_CHANNEL + atom) * plane + cell] = 1.0;
                        }
                    }
                }
                TaskEncoding::Effects => {
                    if let Some(effect) = self.effect(product, state.dfa, product.advance(state, here).dfa) {
                        out[(TASK_CHANNEL + effect) * plane + cell] = 1.0;
                    }
                }
            }
        }
        let mut channel = self.unlock_base;
        let unlocks = if self.task == TaskEncoding::Atoms { world.unlocks() } else { &[] };
        for (rule, value) in unlocks.iter().zip(world.unlock_values(progress)) {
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
        match self.task {
            TaskEncoding::Atoms => fill(out, self.dfa_base + state.dfa as usize, 1.0),
            TaskEncoding::Effects => {
                let steps = self.steps_to_acceptance[state.dfa as usize];
                fill(out, self.dfa_base, steps.map_or(0.0, |s| 1.0 / (1.0 + s as f32)));
            }
        }
        if self.time_aware {
            let (remaining, horizon) = time;
            fill(out, self.shape.channels - 1, remaining as f32 / horizon.max(1) as f32);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ltlf::parse;
    use crate::world::{CellSpec, World};

    /// A corridor `. a b c .` under "a, then b, never c", the robot in cell 0.
    fn corridor() -> Product {
        let mut cells = vec![CellSpec::default(); 5];
        for (cell, label) in [(1, 0), (2, 1), (3, 2)] {
            cells[cell].labels = vec![label];
        }
        let world = World::new(1, 5, cells, vec!["a".into(), "b".into(), "c".into()], vec![], 1.0, vec![0, 4]);
        Product::new(world, &parse("F (a & F b) & G !c").unwrap()).unwrap()
    }

    /// The task's planes of `state` (row per channel from the first after the traps) and
    /// the constant plane that follows the (absent) unlock planes.
    fn task_planes(product: &Product, state: ProductState) -> (Vec<Vec<f32>>, f32) {
        let encoder = Encoder::new(product, false, TaskEncoding::Effects);
        let shape = encoder.shape();
        assert_eq!(shape.channels, TASK_CHANNEL + EFFECT_CHANNELS.len() + 1, "no atom or DFA-state planes");
        let mut out = vec![0.0; shape.len()];
        encoder.encode(product, state, (3, 5), &mut out);
        let planes = out.chunks(shape.plane()).map(<[f32]>::to_vec).collect::<Vec<_>>();
        (planes[EFFECT_CHANNELS].to_vec(), planes[EFFECT_CHANNELS.end][0])
    }

    #[test]
    fn effect_planes_say_what_entering_each_cell_does_to_the_automaton() {
        let product = corridor();
        let start = product.start(0);
        let (effects, distance) = task_planes(&product, start);
        assert_eq!(effects[0], [0.0; 5], "nothing accepts before a");
        assert_eq!(effects[1], [0.0, 1.0, 0.0, 0.0, 0.0], "a brings acceptance nearer; b before a does nothing");
        assert_eq!(effects[2], [0.0; 5], "no letter takes it farther here");
        assert_eq!(effects[3], [0.0, 0.0, 0.0, 1.0, 0.0], "c rejects");
        assert_eq!(distance, 1.0 / 3.0, "two letters (a, b) still needed");

        let after_a = product.advance(start, product.world().initial_state(1));
        let (effects, distance) = task_planes(&product, after_a);
        assert_eq!(effects[0], [0.0, 0.0, 1.0, 0.0, 0.0], "now b accepts");
        assert_eq!(effects[1], [0.0; 5], "a again changes nothing");
        assert_eq!(effects[3], [0.0, 0.0, 0.0, 1.0, 0.0]);
        assert_eq!(distance, 0.5);
    }

    #[test]
    fn effect_planes_have_the_same_channels_whatever_the_formula_and_the_unlock_rules() {
        let mut cells = vec![CellSpec::default(); 5];
        cells[4].labels = vec![0];
        let other = World::new(1, 5, cells, vec!["goal".into()], vec![], 1.0, vec![0]);
        let other = Product::new(other, &parse("F goal").unwrap()).unwrap();
        let shape = |p: &Product, task| Encoder::new(p, true, task).shape();
        assert_eq!(shape(&corridor(), TaskEncoding::Effects), shape(&other, TaskEncoding::Effects));
        assert_ne!(shape(&corridor(), TaskEncoding::Atoms), shape(&other, TaskEncoding::Atoms));
        // The craft world builds a bridge: the atom planes gain its progress, the effect
        // planes read it in every cell's letter already.
        let craft = Product::of_case(
            &crate::world::Case::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../cases/craft_world_9.toml")).unwrap(),
        )
        .unwrap();
        assert!(!craft.world().unlocks().is_empty());
        let (effects, atoms) = (shape(&craft, TaskEncoding::Effects), shape(&craft, TaskEncoding::Atoms));
        assert_eq!(effects.channels, shape(&corridor(), TaskEncoding::Effects).channels);
        assert!(atoms.channels > TASK_CHANNEL + craft.dfa().atoms().len() + craft.dfa().states() + 1);
    }
}
