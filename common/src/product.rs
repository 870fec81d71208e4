//! The product of a grid world and the minimal DFA of its formula.
//!
//! A [`ProductState`] is a world state (cell and unlock progress) with the DFA state after
//! reading the letters of every state visited so far, the current one included. The DFA is
//! built over the letters this world can emit only. Time-aware callers add the remaining
//! steps with [`TimedProductState`].

use crate::dfa::{Dfa, DfaState, TranslateError, atom_order};
use crate::letter::Letter;
use crate::world::{Case, CellIndex, MoverSight, World, WorldState};
use serde::{Deserialize, Serialize};

/// How a trajectory of at most T states is judged.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Semantics {
    /// The run succeeds, and stops, as soon as the trace so far satisfies the formula.
    /// This is what the paper's evaluation does and what its figures report.
    #[default]
    FirstAcceptance,
    /// The whole trace of T states must satisfy the formula.
    EndOfHorizon,
}

impl Semantics {
    pub fn name(self) -> &'static str {
        match self {
            Semantics::FirstAcceptance => "first-acceptance",
            Semantics::EndOfHorizon => "end-of-horizon",
        }
    }
}

impl std::str::FromStr for Semantics {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "first-acceptance" => Ok(Semantics::FirstAcceptance),
            "end-of-horizon" => Ok(Semantics::EndOfHorizon),
            other => Err(format!("unknown semantics `{other}`: expected first-acceptance or end-of-horizon")),
        }
    }
}

/// A state of the product MDP.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct ProductState {
    pub world: WorldState,
    pub dfa: DfaState,
}

/// A product state with the number of steps (moves) still allowed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct TimedProductState {
    pub state: ProductState,
    pub remaining: u32,
}

/// What a product state means for a run that is in it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Status {
    /// The run goes on.
    Running,
    /// The run has succeeded and ends.
    Succeeded,
    /// The run has failed and ends.
    Failed,
}

/// The product MDP of a world and a formula.
#[derive(Clone, Debug)]
pub struct Product {
    world: World,
    dfa: Dfa,
    /// Letter index in the DFA's alphabet of every world state.
    letter: Vec<u32>,
    /// What the search's node keys see of movers ([`Product::key_index`]).
    sight: Option<MoverSight>,
}

impl Product {
    /// The product of a case's world and formula.
    pub fn of_case(case: &Case) -> Result<Product, TranslateError> {
        Product::new(case.world.clone(), &case.formula)
    }

    pub fn new(world: World, formula: &crate::ltlf::Formula) -> Result<Product, TranslateError> {
        let atoms = atom_order(formula);
        // World label id → atom bit, for the labels the formula mentions.
        let bit: Vec<Option<usize>> = world.labels().iter().map(|l| atoms.iter().position(|a| a == l)).collect();
        let letters: Vec<Letter> = (0..world.states() as WorldState)
            .map(|s| {
                let labels = world.state_labels(s);
                bit.iter()
                    .enumerate()
                    .filter(|&(id, b)| b.is_some() && labels >> id & 1 == 1)
                    .fold(Letter::EMPTY, |l, (_, b)| l.with(b.expect("filtered")))
            })
            .collect();
        let dfa = Dfa::for_letters(formula, letters.iter().copied())?;
        let letter = letters.iter().map(|&l| dfa.letter_index(l).expect("alphabet built from these") as u32).collect();
        Ok(Product { world, dfa, letter, sight: None })
    }

    pub fn world(&self) -> &World {
        &self.world
    }

    pub fn dfa(&self) -> &Dfa {
        &self.dfa
    }

    /// Number of product states (world states × DFA states).
    pub fn states(&self) -> usize {
        self.world.states() * self.dfa.states()
    }

    /// Dense index of a product state, in `0..states()`.
    #[inline]
    pub fn index(&self, state: ProductState) -> usize {
        state.world as usize * self.dfa.states() + state.dfa as usize
    }

    /// This product with the search's node keys forgetting movers farther than `sight`
    /// moves from the robot (`search.mover_sight`, [`MoverSight`]); `None`, or a world
    /// without movers, keeps every state apart.
    pub fn with_mover_sight(mut self, sight: Option<u32>) -> Product {
        self.sight =
            sight.filter(|_| !self.world.movers().is_empty()).map(|d| MoverSight::new(&self.world, d as usize));
        self
    }

    /// The dense index the search keys `state` by: [`Product::index`] of the state as
    /// its mover sight sees it. The solver, the frontier and the simulator's answers keep
    /// exact indices.
    #[inline]
    pub fn key_index(&self, state: ProductState) -> usize {
        match &self.sight {
            Some(sight) => self.index(ProductState { world: sight.seen(&self.world, state.world), dfa: state.dfa }),
            None => self.index(state),
        }
    }

    /// The product state with dense index `index`.
    pub fn state_at(&self, index: usize) -> ProductState {
        let q = self.dfa.states();
        ProductState { world: (index / q) as WorldState, dfa: (index % q) as DfaState }
    }

    /// The product state of a run starting in `cell`: the start's letter already read,
    /// every mover on its first listed start ([`World::initial_state`]).
    pub fn start(&self, cell: CellIndex) -> ProductState {
        self.first_state(self.world.initial_state(cell))
    }

    /// The distribution of a run's first product state when the robot starts in `cell`:
    /// one state, unless movers start on cells drawn at random.
    pub fn starts_from(&self, cell: CellIndex) -> Vec<(ProductState, f64)> {
        self.world.initial_states(cell).into_iter().map(|(w, p)| (self.first_state(w), p)).collect()
    }

    /// Draws a run's first product state when the robot starts in `cell`.
    pub fn sample_start(&self, cell: CellIndex, rng: &mut impl rand::Rng) -> ProductState {
        self.first_state(self.world.sample_initial_state(cell, rng))
    }

    fn first_state(&self, world: WorldState) -> ProductState {
        ProductState { world, dfa: self.dfa.step(self.dfa.initial(), self.letter[world as usize] as usize) }
    }

    /// The product state after the world moved to `next`.
    #[inline]
    pub fn advance(&self, state: ProductState, next: WorldState) -> ProductState {
        ProductState { world: next, dfa: self.dfa.step(state.dfa, self.letter[next as usize] as usize) }
    }

    /// The index in the DFA's alphabet of the letter a world state emits.
    #[inline]
    pub(crate) fn letter_index(&self, state: WorldState) -> usize {
        self.letter[state as usize] as usize
    }

    /// The letter (over the DFA's atoms) a world state emits.
    pub fn letter(&self, state: WorldState) -> Letter {
        self.dfa.letters()[self.letter[state as usize] as usize]
    }

    /// What `state` means for a run, before the horizon is reached.
    #[inline]
    pub fn status(&self, state: ProductState, semantics: Semantics) -> Status {
        let q = state.dfa;
        match semantics {
            Semantics::FirstAcceptance if self.dfa.is_accepting(q) => Status::Succeeded,
            Semantics::EndOfHorizon if Some(q) == self.dfa.accepting_sink() => Status::Succeeded,
            _ if Some(q) == self.dfa.rejecting_sink() => Status::Failed,
            _ => Status::Running,
        }
    }

    /// Whether a run that reached the horizon in `state` succeeded.
    #[inline]
    pub fn succeeds_at_horizon(&self, state: ProductState) -> bool {
        self.dfa.is_accepting(state.dfa)
    }

    /// How a run in `state` with `moves_left` moves left stands: `Some(success)` once it is
    /// over (accepted or rejected under `semantics`, or out of moves, judged by the trace so
    /// far), `None` while it goes on. Every rollout, episode and search ends by this.
    #[inline]
    pub fn run_outcome(&self, state: ProductState, semantics: Semantics, moves_left: usize) -> Option<bool> {
        match self.status(state, semantics) {
            Status::Succeeded => Some(true),
            Status::Failed => Some(false),
            Status::Running if moves_left == 0 => Some(self.succeeds_at_horizon(state)),
            Status::Running => None,
        }
    }
}
