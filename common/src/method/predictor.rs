//! Asking the network about product states, for the search's leaves and for the policies
//! that fall back on it.
//!
//! The paper's network reads one encoded state per answer. A network that answers every
//! cell at once (the value-iteration network) is asked once per context — the automaton
//! state, the unlock progress and the movers, all that differs between states on the same cell — and
//! its answers for the whole map are kept: on a 50×50 map a search that expands a
//! hundred thousand leaves then costs a handful of forward passes, and no leaf is encoded.
//! The paper's network answers a batch (a policy's fallback) the same way at the cost of
//! one pass per context and a little per state ([`RobotSweep`]).

use crate::encoding::{AGENT_CHANNEL, Encoder};
use crate::network::{NetworkError, PolicyValueNet, Prediction, RobotFree, RobotSweep};
use crate::product::{Product, ProductState};
use std::collections::{HashMap, HashSet};

/// The most contexts whose answers are kept at once (each holds one prediction per cell);
/// past it the kept answers are dropped and asked again as needed.
const MAX_CONTEXTS: usize = 256;
/// The most bytes of robot-free maps kept at once for the paper's network (a 100×100 map's
/// takes 1.3 MB); past it they are dropped and computed again as needed.
const ROBOT_FREE_BYTES: usize = 128 << 20;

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
    /// The paper's network as plain arrays, made at its first batch...
    sweep: Option<RobotSweep>,
    /// ...and per context (as `maps`, and the time left where the network reads it) the
    /// map without the robot, with the bytes they hold.
    robot_free: HashMap<(u32, u32, usize), RobotFree>,
    robot_free_bytes: usize,
}

impl<'a> Predictor<'a> {
    pub fn new(net: &'a PolicyValueNet, encoder: &'a Encoder, product: &'a Product, horizon: usize) -> Self {
        Predictor {
            net,
            encoder,
            product,
            horizon,
            buffer: vec![0.0; encoder.shape().len()],
            maps: HashMap::new(),
            sweep: None,
            robot_free: HashMap::new(),
            robot_free_bytes: 0,
        }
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

    /// The answers to `queries` of (state, moves left), from the kept maps: for the paper's
    /// network its maps without the robot, for one that answers every cell its answers.
    pub fn predict_all(&mut self, queries: &[(ProductState, usize)]) -> Result<Vec<Prediction>, NetworkError> {
        if self.net.answers_every_cell() {
            return queries.iter().map(|&(state, remaining)| self.predict(state, remaining)).collect();
        }
        self.make_sweep()?;
        let Some(sweep) = self.sweep.as_ref() else {
            return Err(NetworkError::Incompatible("a network that answers every cell, and does not".into()));
        };
        let world = self.product.world();
        let reads_time = self.net.reads_time();
        let mut answers = Vec::with_capacity(queries.len());
        for &(state, remaining) in queries {
            let key = (world.with_robot_on(state.world, 0), state.dfa, if reads_time { remaining } else { 0 });
            if !self.robot_free.contains_key(&key) {
                self.encoder.encode(self.product, state, (remaining, self.horizon), &mut self.buffer);
                let free = sweep.context(&self.buffer);
                if self.robot_free_bytes + free.bytes() > ROBOT_FREE_BYTES {
                    (self.robot_free, self.robot_free_bytes) = (HashMap::new(), 0);
                }
                self.robot_free_bytes += free.bytes();
                self.robot_free.insert(key, free);
            }
            answers.push(sweep.predict(&self.robot_free[&key], world.cell_of(state.world)));
        }
        Ok(answers)
    }

    /// The multiplications [`Self::predict_all`] takes to answer about every one of `states`
    /// at each of `times` times left: a full pass per context and a little per query
    /// ([`RobotSweep::work`]). `None` for a network that answers every cell at once.
    pub fn batch_work(&mut self, states: &[ProductState], times: usize) -> Result<Option<usize>, NetworkError> {
        self.make_sweep()?;
        let Some(sweep) = self.sweep.as_ref() else { return Ok(None) };
        let (per_context, per_query) = sweep.work();
        let world = self.product.world();
        let contexts = states.iter().map(|s| (world.with_robot_on(s.world, 0), s.dfa)).collect::<HashSet<_>>().len();
        let work = contexts.saturating_mul(per_context).saturating_add(states.len().saturating_mul(per_query));
        Ok(Some(work.saturating_mul(times)))
    }

    /// The paper network's sweep, made once, at the first batch or estimate.
    fn make_sweep(&mut self) -> Result<(), NetworkError> {
        if self.sweep.is_none() && !self.net.answers_every_cell() {
            self.sweep = self.net.robot_sweep(AGENT_CHANNEL)?;
        }
        Ok(())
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

    /// Guards the robot-free maps: in a batch the paper's network answers in every state,
    /// at every time left, what its full pass answers about that state alone — the robot on
    /// the map's edges and beside walls included, with biases a few training steps made.
    #[test]
    fn the_paper_networks_batch_answers_are_its_answers_state_by_state() {
        let mut cells = vec![CellSpec::default(); 30];
        cells[29].labels = vec![0];
        cells[8].labels = vec![1];
        cells[7].wall = true;
        cells[14].trap = true;
        let world = World::new(5, 6, cells, vec!["a".into(), "b".into()], vec![], 0.8, vec![0]);
        let product = Product::new(world, &parse("F (b & F a)").unwrap()).unwrap();
        let encoder = Encoder::new(&product, true, TaskEncoding::Atoms);
        let mut net = PolicyValueNet::new(encoder.shape(), &NetworkConfig::default(), 3).unwrap();
        let examples: Vec<crate::network::Example> = (0..6)
            .map(|i| {
                let mut input = vec![0.0; encoder.shape().len()];
                encoder.encode(&product, product.state_at(i * 5), (i, 9), &mut input);
                crate::network::Example { input, policy: [0.7, 0.1, 0.1, 0.1], reward: (i % 2) as f32 }
            })
            .collect();
        for _ in 0..3 {
            net.train_step(&examples.iter().collect::<Vec<_>>()).unwrap();
        }
        assert!(net.reads_time());
        let mut predictor = Predictor::new(&net, &encoder, &product, 9);
        let queries: Vec<(ProductState, usize)> =
            (0..product.states()).flat_map(|i| [0, 4, 8].map(|remaining| (product.state_at(i), remaining))).collect();
        let batch = predictor.predict_all(&queries).unwrap();
        let mut input = vec![0.0; encoder.shape().len()];
        for (&(state, remaining), kept) in queries.iter().zip(&batch) {
            encoder.encode(&product, state, (remaining, 9), &mut input);
            let alone = net.predict(&input, 1).unwrap()[0];
            assert!((alone.value - kept.value).abs() < 1e-5, "{state:?} {remaining}: {alone:?} {kept:?}");
            assert!(alone.policy.iter().zip(kept.policy).all(|(a, b)| (a - b).abs() < 1e-5), "{state:?} {remaining}");
        }
        let contexts = product.dfa().states() as usize * 3;
        assert!(predictor.robot_free.len() <= contexts, "one full pass per context");
    }
}
