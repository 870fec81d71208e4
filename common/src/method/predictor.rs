//! Asking the network about product states, for the search's leaves and for the policies
//! that fall back on it.
//!
//! The paper's network reads one encoded state per answer. A network that answers every
//! cell at once (the value-iteration network) is asked once per context — the automaton
//! state, the unlock progress and the movers, all that differs between states on the same cell — and
//! its answers for the whole map are kept: on a 50×50 map a search that expands a
//! hundred thousand leaves then costs a handful of forward passes, and no leaf is encoded.

use crate::encoding::Encoder;
use crate::network::{NetworkError, PolicyValueNet, Prediction};
use crate::product::{Product, ProductState};
use std::collections::HashMap;

/// The most contexts whose answers are kept at once (each holds one prediction per cell);
/// past it the kept answers are dropped and asked again as needed.
const MAX_CONTEXTS: usize = 256;

/// The network's answers about one product's states.
pub struct Predictor<'a> {
    net: &'a PolicyValueNet,
    encoder: &'a Encoder,
    product: &'a Product,
    /// The horizon the network's time input is scaled by.
    horizon: usize,
    buffer: Vec<f32>,
    /// Per context (the world state with the robot on cell 0: unlock progress and movers)
    /// and automaton state: the answer at every cell.
    maps: HashMap<(u32, u32), Vec<Prediction>>,
}

impl<'a> Predictor<'a> {
    pub fn new(net: &'a PolicyValueNet, encoder: &'a Encoder, product: &'a Product, horizon: usize) -> Self {
        Predictor { net, encoder, product, horizon, buffer: vec![0.0; encoder.shape().len()], maps: HashMap::new() }
    }

    pub fn product(&self) -> &'a Product {
        self.product
    }

    /// The horizon the network's time input is scaled by.
    pub fn horizon(&self) -> usize {
        self.horizon
    }

    /// The network's answer in `state` with `remaining` moves left.
    pub fn predict(&mut self, state: ProductState, remaining: usize) -> Result<Prediction, NetworkError> {
        let world = self.product.world();
        if !self.net.answers_every_cell() {
            self.encoder.encode(self.product, state, (remaining, self.horizon), &mut self.buffer);
            return Ok(self.net.predict(&self.buffer, 1)?[0]);
        }
        let key = (world.with_robot_on(state.world, 0), state.dfa);
        if !self.maps.contains_key(&key) {
            if self.maps.len() == MAX_CONTEXTS {
                self.maps.clear();
            }
            self.encoder.encode(self.product, state, (remaining, self.horizon), &mut self.buffer);
            self.maps.insert(key, self.net.predict_every_cell(&self.buffer)?);
        }
        Ok(self.maps[&key][world.cell_of(state.world)])
    }

    /// The answers to `queries` of (state, moves left): in one batch for the paper's
    /// network, from the kept maps for one that answers every cell.
    pub fn predict_all(&mut self, queries: &[(ProductState, usize)]) -> Result<Vec<Prediction>, NetworkError> {
        if self.net.answers_every_cell() {
            return queries.iter().map(|&(state, remaining)| self.predict(state, remaining)).collect();
        }
        let len = self.encoder.shape().len();
        let mut inputs = vec![0.0; len * queries.len()];
        for (&(state, remaining), input) in queries.iter().zip(inputs.chunks_mut(len)) {
            self.encoder.encode(self.product, state, (remaining, self.horizon), input);
        }
        self.net.predict(&inputs, queries.len())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::encoding::TaskEncoding;
    use crate::ltlf::parse;
    use crate::network::{Architecture, NetworkConfig};
    use crate::world::{CellSpec, World};

    /// Guards the kept maps: asked once per context, the value-iteration network answers in
    /// every state exactly what it answers when asked about that state alone, across
    /// automaton states and times left.
    #[test]
    fn kept_answers_are_the_networks_answers_in_every_state() {
        let mut cells = vec![CellSpec::default(); 20];
        cells[19].labels = vec![0];
        cells[7].labels = vec![1];
        cells[6].wall = true;
        let world = World::new(4, 5, cells, vec!["a".into(), "b".into()], vec![], 0.8, vec![0]);
        let product = Product::new(world, &parse("F (b & F a)").unwrap()).unwrap();
        let encoder = Encoder::new(&product, true, TaskEncoding::Atoms);
        let config = NetworkConfig { architecture: Architecture::ValueIteration, ..NetworkConfig::default() };
        let net = PolicyValueNet::new(encoder.shape(), &config, 2).unwrap();
        assert!(!net.reads_time(), "the value-iteration network reads no time");
        let mut predictor = Predictor::new(&net, &encoder, &product, 9);
        let mut input = vec![0.0; encoder.shape().len()];
        for i in 0..product.states() {
            let state = product.state_at(i);
            for remaining in [0, 4, 8] {
                encoder.encode(&product, state, (remaining, 9), &mut input);
                let alone = net.predict(&input, 1).unwrap()[0];
                let kept = predictor.predict(state, remaining).unwrap();
                assert!((alone.value - kept.value).abs() < 1e-5, "state {i}");
                assert!(alone.policy.iter().zip(kept.policy).all(|(a, b)| (a - b).abs() < 1e-5), "state {i}");
            }
        }
        assert!(predictor.maps.len() <= product.dfa().states() as usize, "one forward pass per automaton state");
    }
}
