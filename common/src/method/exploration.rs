//! Where the search explores before any episode has satisfied the task.
//!
//! Until a first success the network has nothing to say, and every new leaf used to be
//! worth the same optimistic constant (`search.unknown_leaf_value`). With time-aware nodes
//! a cell met again one move later is a new node, so that optimism pointed nowhere: on a
//! 50×50 maze with four targets no episode in 132 visited them all. A [`Frontier`] keeps,
//! per product state, the shortest way to acceptance and to something untried (a world
//! state never met, or a move never asked), each tried move taken to lead to its most
//! frequent answer and a move that has ended a run in failure counted longer (searches
//! backwards over the simulator's answers, after every played move). A leaf is worth a
//! known way to acceptance above any untried move, and the nearest untried move above a
//! farther one; the episode plays the move those values rank best, as an R-max learner
//! acts greedily on its optimistic model. After the first success the episodes sample the
//! search's visits and a leaf is worth its discounted chance of success on the answers
//! (`method::calibration`): the distances ignore where slips lead, and as values they
//! misled the policy read off the statistics (docs/measurements.md, "A frontier to explore
//! toward"). Only the counts of the simulator's answers are read, never the true model.

use crate::network::ACTIONS;
use crate::product::{Product, ProductState, Semantics, Status};
use crate::world::{Action, SampledModel, WorldState};

/// The most product states whose distances a frontier keeps (8 bytes each, 16 once
/// calibrated): past it new leaves are worth `unknown_leaf_value`, as without one.
pub const MAX_FRONTIER_STATES: usize = 1 << 21;

/// Per product state, how far it is from acceptance and from what is untried, on the
/// simulator's answers (`u32::MAX`: not reachable).
#[derive(Clone, Debug)]
pub struct Frontier {
    to_goal: Vec<u32>,
    to_untried: Vec<u32>,
    /// Factor per move toward what is untried.
    discount: f32,
    /// The value of a world state never met and of a move never asked.
    untried: f32,
    /// The value of acceptance.
    success: f32,
    /// The value of a state from which nothing known leads anywhere in time.
    failure: f32,
    /// Once a run has succeeded, per product state its chance of success on the answers
    /// and its least number of moves to acceptance (`method::calibration`).
    calibrated: Option<(Vec<f32>, Vec<u32>)>,
}

impl Frontier {
    /// A frontier where nothing has been tried yet, or `None` where the product is too
    /// big to hold one, or the world has movers: its distances are per exact state, which
    /// among movers is seldom met again, and updating them after every move took most of
    /// an episode (a 12×12 rooms world with one person: 206 episodes in 60 s with it, 0.876
    /// of the optimum; 2996 without, 0.950).
    pub fn new(
        product: &Product,
        semantics: Semantics,
        discount: f32,
        untried: f32,
        success: f32,
        failure: f32,
    ) -> Option<Frontier> {
        if product.states() > MAX_FRONTIER_STATES || !product.world().movers().is_empty() {
            return None;
        }
        // A known way to acceptance ranks above every untried move, however far.
        let untried = untried.min(success / 2.0);
        let (to_goal, to_untried) = (0..product.states())
            .map(|i| match end(product, semantics, product.state_at(i)) {
                Some(true) => (0, u32::MAX),
                Some(false) => (u32::MAX, u32::MAX),
                None => (u32::MAX, 0), // a world state never met
            })
            .unzip();
        Some(Frontier { to_goal, to_untried, discount, untried, success, failure, calibrated: None })
    }

    /// The value of `state` with `remaining` moves left. Before a first success: from a
    /// known way to acceptance that fits in them, `success_reward · (1 + d^n) / 2` (above
    /// any untried move, however far); else from an untried move within reach,
    /// `untried · d^m`; else `failure`. Once calibrated: its chance of success where a
    /// way fits, else `failure`, a world state never met included (worth `untried`, it
    /// outranked every known way less likely than that in worlds whose optimum is below
    /// one half).
    pub fn value(&self, product: &Product, state: ProductState, remaining: usize) -> f32 {
        let i = product.index(state);
        if let Some((chance, moves)) = &self.calibrated {
            return match (self.to_goal[i], moves[i]) {
                (0, _) => self.success,
                (_, n) if n as usize <= remaining => chance[i],
                _ => self.failure,
            };
        }
        self.by_distances(self.to_goal[i], self.to_untried[i], remaining)
    }

    /// The value before a first success of `to_goal` moves to acceptance and `to_untried`
    /// to something untried (`u32::MAX`: no way), with `remaining` moves left.
    fn by_distances(&self, to_goal: u32, to_untried: u32, remaining: usize) -> f32 {
        let fits = |distance: u32| distance != u32::MAX && distance as usize <= remaining;
        let near = |distance: u32| self.discount.powi(distance.min(i32::MAX as u32) as i32);
        match (to_goal, to_untried) {
            (0, _) => self.success,
            (n, _) if fits(n) => self.success * (1.0 + near(n)) / 2.0,
            (_, m) if fits(m) => self.untried * near(m),
            _ => self.failure,
        }
    }

    /// The move to play from `state`: the best by the values of its answers' outcomes in
    /// proportion (an untried move is worth `untried`); among equals, the best by the
    /// distances through its most frequent answer as if time were no limit; lowest index
    /// on ties. An R-max learner acts greedily on its optimistic model: the search's own
    /// values are undiscounted, so they rank a wandering way to a promising leaf as high
    /// as the direct one, and episodes that played them ran out of time. Without the
    /// second rank, where no way fits in the moves left (a risky move counts longer than it
    /// takes) every move was worth failure and the tie went to Up: beside hazards the robot
    /// waited against a wall until the horizon. Ranked by the distances alone, the paper's
    /// cases took twice as long (docs/measurements.md).
    pub(crate) fn best_move(
        &self,
        product: &Product,
        semantics: Semantics,
        answers: &SampledModel,
        state: ProductState,
        remaining: usize,
    ) -> Action {
        let row = answers.slot.get(&state.world).copied();
        let worth = Action::ALL.map(|action| {
            let Some((row, (next, length))) =
                row.and_then(|row| Some((row, likely_move(product, semantics, answers, state, row, action)?)))
            else {
                return (self.untried, self.untried);
            };
            let (seen, taken) = &answers.outcomes[row][action as usize];
            let left = remaining.saturating_sub(1);
            let in_proportion = seen
                .iter()
                .map(|&(next, n)| n as f32 * self.value(product, product.advance(state, next), left))
                .sum::<f32>()
                / *taken as f32;
            let i = product.index(next);
            let (to_goal, to_untried) = match end(product, semantics, next) {
                Some(true) => (length, u32::MAX),
                Some(false) => return (in_proportion, self.failure),
                None if !answers.knows(next.world) => (u32::MAX, length),
                None => (length.saturating_add(self.to_goal[i]), length.saturating_add(self.to_untried[i])),
            };
            (in_proportion, self.by_distances(to_goal, to_untried, usize::MAX))
        });
        let best = (0..ACTIONS).fold(0, |best, a| if worth[a] > worth[best] { a } else { best });
        Action::ALL[best]
    }

    /// Values states by their chance of success on `answers` from now on (after a first
    /// success). The distances are no longer read then, and are not brought up to date.
    pub(crate) fn calibrate(&mut self, product: &Product, semantics: Semantics, answers: &SampledModel) {
        let found = super::calibration::calibrate(
            product,
            semantics,
            answers,
            self.failure,
            self.success,
            self.failure,
            self.discount,
        );
        let (chance, moves) = self
            .calibrated
            .get_or_insert_with(|| (vec![self.failure; product.states()], vec![u32::MAX; product.states()]));
        for (k, &state) in found.states.iter().enumerate() {
            let i = product.index(state);
            (chance[i], moves[i]) = (found.chance[k], found.moves_to_goal[k]);
        }
    }

    /// Brings the distances up to date with `answers`. Each tried move is taken to lead to
    /// its most frequent answer and counts 1, or 1 + [`RISK_LENGTH`] if one of its answers
    /// ended the run in failure: two shortest-path searches backwards over the tried moves
    /// (to acceptance, and to an untried move or a world state never met), exact in one
    /// pass, where value iteration from stale optimism took hundreds of sweeps to forget
    /// it.
    pub(crate) fn update(&mut self, product: &Product, semantics: Semantics, answers: &SampledModel) {
        let dfa_states = product.dfa().states();
        let worlds = answers.states_by_row();
        let nodes = worlds.len() * dfa_states;
        let node_state = |node: usize| ProductState { world: worlds[node / dfa_states], dfa: (node % dfa_states) as _ };
        // Per met node (row · dfa_states + q), the nodes whose tried move leads to it and
        // the move's length, and the distances to each kind of source.
        let mut edges: Vec<(u32, u32, u32)> = Vec::with_capacity(nodes * 2);
        let (mut to_goal, mut to_untried) = (vec![u32::MAX; nodes], vec![u32::MAX; nodes]);
        for (row, &world) in worlds.iter().enumerate() {
            for q in 0..dfa_states {
                let state = ProductState { world, dfa: q as _ };
                if end(product, semantics, state).is_some() {
                    continue;
                }
                let node = row * dfa_states + q;
                for action in Action::ALL {
                    let Some((next, length)) = likely_move(product, semantics, answers, state, row, action) else {
                        to_untried[node] = 0;
                        continue;
                    };
                    match (end(product, semantics, next), answers.slot.get(&next.world)) {
                        (Some(true), _) => to_goal[node] = to_goal[node].min(length),
                        (Some(false), _) => {} // the move ends the run in failure
                        (None, None) => to_untried[node] = to_untried[node].min(length),
                        (None, Some(&next_row)) => {
                            edges.push(((next_row * dfa_states + next.dfa as usize) as u32, node as u32, length))
                        }
                    }
                }
            }
        }
        let predecessors = Predecessors::new(nodes, edges);
        predecessors.spread(&mut to_goal);
        predecessors.spread(&mut to_untried);
        for node in 0..nodes {
            let state = node_state(node);
            if end(product, semantics, state).is_none() {
                let i = product.index(state);
                (self.to_goal[i], self.to_untried[i]) = (to_goal[node], to_untried[node]);
            }
        }
    }
}

/// Where a tried move from `state` (met, at `row` of `answers`) leads as the distances
/// count it: to its most frequent answer, in 1 move, or 1 + [`RISK_LENGTH`] if one of its
/// answers ended the run in failure. `None` for a move never asked.
fn likely_move(
    product: &Product,
    semantics: Semantics,
    answers: &SampledModel,
    state: ProductState,
    row: usize,
    action: Action,
) -> Option<(ProductState, u32)> {
    let (seen, taken) = &answers.outcomes[row][action as usize];
    let &(next, _) = seen.iter().max_by_key(|&&(_, n)| n).filter(|_| *taken > 0)?;
    let fails = |&(s, _): &(WorldState, u32)| end(product, semantics, product.advance(state, s)) == Some(false);
    let length = if seen.iter().any(fails) { 1 + RISK_LENGTH } else { 1 };
    Some((product.advance(state, next), length))
}

/// Where a state's value is fixed: `Some(true)` where the run has succeeded or its
/// automaton accepts (the goal of exploring), `Some(false)` where it has failed.
pub(super) fn end(product: &Product, semantics: Semantics, state: ProductState) -> Option<bool> {
    match product.status(state, semantics) {
        Status::Failed => Some(false),
        Status::Succeeded => Some(true),
        Status::Running => product.dfa().is_accepting(state.dfa).then_some(true),
    }
}

/// What a move counts for in the distances when one of its answers ended the run in
/// failure, besides its own 1: a slip beside a hazard is a risk the most frequent answer
/// does not show, and without a price the shortest way ran along the hazards (a 20×20 maze
/// with 12 of them: 40 episodes, none satisfying, all ending on one).
const RISK_LENGTH: u32 = 8;

/// The tried moves backwards, as adjacency lists (compressed rows) with their lengths.
pub(super) struct Predecessors {
    start: Vec<u32>,
    from: Vec<(u32, u32)>,
}

impl Predecessors {
    /// From (node, a node one tried move leads to it from, the move's length) triples.
    pub(super) fn new(nodes: usize, mut edges: Vec<(u32, u32, u32)>) -> Predecessors {
        edges.sort_unstable();
        let mut start = vec![0u32; nodes + 1];
        for &(to, _, _) in &edges {
            start[to as usize + 1] += 1;
        }
        for i in 0..nodes {
            start[i + 1] += start[i];
        }
        Predecessors { start, from: edges.into_iter().map(|(_, from, length)| (from, length)).collect() }
    }

    /// Lowers each node's distance to the least, over its moves, of the move's length plus
    /// the distance where it leads (Dijkstra from the distances already set, with a bucket
    /// per distance: the lengths are small integers).
    pub(super) fn spread(&self, distance: &mut [u32]) {
        let mut buckets: Vec<Vec<u32>> = Vec::new();
        for (node, &d) in distance.iter().enumerate().filter(|&(_, &d)| d != u32::MAX) {
            bucket(&mut buckets, d).push(node as u32);
        }
        let mut d = 0;
        while d < buckets.len() {
            for node in std::mem::take(&mut buckets[d]) {
                if distance[node as usize] != d as u32 {
                    continue; // lowered since it was queued
                }
                let range = self.start[node as usize] as usize..self.start[node as usize + 1] as usize;
                for &(from, length) in &self.from[range] {
                    let through = d as u32 + length;
                    if through < distance[from as usize] {
                        distance[from as usize] = through;
                        bucket(&mut buckets, through).push(from);
                    }
                }
            }
            d += 1;
        }
    }
}

/// The bucket of distance `d`, added if missing.
fn bucket(buckets: &mut Vec<Vec<u32>>, d: u32) -> &mut Vec<u32> {
    if buckets.len() <= d as usize {
        buckets.resize_with(d as usize + 1, Vec::new);
    }
    &mut buckets[d as usize]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ltlf::parse;
    use crate::world::{CellSpec, World};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// A deterministic 1×6 corridor with `g` at the right end.
    fn corridor() -> Product {
        let mut cells = vec![CellSpec::default(); 6];
        cells[5].labels = vec![0];
        let world = World::new(1, 6, cells, vec!["g".into()], vec![], 1.0, vec![0]);
        Product::new(world, &parse("F g").unwrap()).unwrap()
    }

    /// The frontier (discount 0.9, untried moves worth 0.4) once `tried` were each asked.
    fn frontier_after(product: &Product, tried: &[(u32, Action)]) -> Frontier {
        let mut answers = SampledModel::default();
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        for &(cell, action) in tried {
            answers.draw(product.world(), cell, action, 1, &mut rng);
        }
        let mut frontier = Frontier::new(product, Semantics::FirstAcceptance, 0.9, 0.4, 1.0, 0.0).unwrap();
        frontier.update(product, Semantics::FirstAcceptance, &answers);
        frontier
    }

    fn at(product: &Product, cell: u32) -> ProductState {
        product.advance(ProductState { world: cell, dfa: product.dfa().initial() }, cell)
    }

    /// Guards worlds with movers, whose runs a frontier of exact states slowed fifteenfold
    /// and did not guide: they get none, however small.
    #[test]
    fn a_world_with_movers_has_no_frontier() {
        use crate::world::{Motion, Mover};
        let mut cells = vec![CellSpec::default(); 6];
        cells[5].labels = vec![0];
        let walker = Mover { label: 1, starts: vec![0], motion: Motion::RandomWalk { stay: 0.5 } };
        let world = World::new(1, 6, cells, vec!["g".into(), "person".into()], vec![], 1.0, vec![0]);
        let p = Product::new(world.with_movers(vec![walker]).unwrap(), &parse("F g & G !person").unwrap()).unwrap();
        assert!(p.states() < MAX_FRONTIER_STATES);
        assert!(Frontier::new(&p, Semantics::FirstAcceptance, 0.9, 0.4, 1.0, 0.0).is_none());
        assert!(Frontier::new(&corridor(), Semantics::FirstAcceptance, 0.9, 0.4, 1.0, 0.0).is_some());
    }

    #[test]
    fn a_state_is_worth_the_discounted_value_of_the_nearest_untried_move() {
        let p = corridor();
        // Cells 0 and 1 tried in every direction: cell 2 is the nearest never met.
        let tried: Vec<_> = [0, 1].iter().flat_map(|&c| Action::ALL.map(|a| (c, a))).collect();
        let frontier = frontier_after(&p, &tried);
        let (near, far) = (frontier.value(&p, at(&p, 1), 100), frontier.value(&p, at(&p, 0), 100));
        assert!((near - 0.9 * 0.4).abs() < 1e-5, "one move from the untried cell 2: {near}");
        assert!((far - 0.81 * 0.4).abs() < 1e-5, "two moves from it: {far}");
        assert_eq!(frontier.value(&p, at(&p, 3), 100), 0.4, "a cell never met is untried");
    }

    #[test]
    fn a_state_is_worth_more_the_nearer_a_known_way_to_the_goal() {
        let p = corridor();
        // Every move of cells 0..=4 tried: the goal is one move right of cell 4.
        let tried: Vec<_> = (0..5).flat_map(|c| Action::ALL.map(|a| (c, a))).collect();
        let frontier = frontier_after(&p, &tried);
        assert!((frontier.value(&p, at(&p, 4), 100) - 0.95).abs() < 1e-5, "one move from the goal");
        let start = frontier.value(&p, at(&p, 0), 100);
        assert!((start - (1.0 + 0.9f32.powi(5)) / 2.0).abs() < 1e-5, "the goal is 5 moves away: {start}");
    }

    #[test]
    fn a_known_way_to_the_goal_ranks_above_any_untried_move() {
        let p = corridor();
        // Cell 0 fully tried, cell 1 only to the right, cells 2..=4 fully: the goal is
        // known to be 5 moves away, and cell 1 still has untried moves one move away.
        let mut tried: Vec<_> = [0, 2, 3, 4].iter().flat_map(|&c| Action::ALL.map(|a| (c, a))).collect();
        tried.push((1, Action::Right));
        let frontier = frontier_after(&p, &tried);
        let here = frontier.value(&p, at(&p, 1), 100);
        assert!((here - (1.0 + 0.9f32.powi(4)) / 2.0).abs() < 1e-5, "the goal, not the untried moves here: {here}");
        let start = frontier.value(&p, at(&p, 0), 100);
        assert!(start > 0.5, "known acceptance is worth more than any untried move: {start}");
        let late = frontier.value(&p, at(&p, 0), 4);
        assert!(
            (late - 0.4 * 0.9).abs() < 1e-5,
            "with 4 moves left the goal is out of reach, cell 1's moves not: {late}"
        );
        assert_eq!(frontier.value(&p, at(&p, 0), 0), 0.0, "nothing within no move");
    }

    #[test]
    fn the_best_move_heads_for_the_goal_once_it_is_known_and_for_the_untried_before() {
        let p = corridor();
        let mut answers = SampledModel::default();
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let mut frontier = Frontier::new(&p, Semantics::FirstAcceptance, 0.9, 0.4, 1.0, 0.0).unwrap();
        // Only Left tried at cell 2: any other move there is untried, and so worth more.
        answers.draw(p.world(), 2, Action::Left, 1, &mut rng);
        frontier.update(&p, Semantics::FirstAcceptance, &answers);
        assert_ne!(
            frontier.best_move(&p, Semantics::FirstAcceptance, &answers, at(&p, 2), 100),
            Action::Left,
            "an untried move beats a known one"
        );
        for cell in 0..5 {
            for action in Action::ALL {
                answers.draw(p.world(), cell, action, 1, &mut rng);
            }
        }
        frontier.update(&p, Semantics::FirstAcceptance, &answers);
        for cell in 0..5 {
            assert_eq!(
                frontier.best_move(&p, Semantics::FirstAcceptance, &answers, at(&p, cell), 100),
                Action::Right,
                "cell {cell}"
            );
        }
    }

    /// Guards the first success on worlds with hazards beside the way (the paper's
    /// sequential delivery 5 saw none in 5747 episodes): where the known way, each risky
    /// move counted longer, seems not to fit in the moves left, every move is worth
    /// failure, and the tie went to Up, against the wall. (With time to spare the answers'
    /// proportions still rank waiting above a move that may slip onto a hazard, until the
    /// way no longer fits.)
    #[test]
    fn the_best_move_takes_a_risky_way_to_the_goal_rather_than_wait_against_a_wall() {
        // Row 0 free with the goal at its end, row 1 all hazards: every move right may
        // slip down onto one, a move up meets the wall and stays.
        let mut cells = vec![CellSpec::default(); 12];
        cells[5].labels = vec![0];
        cells[6..].iter_mut().for_each(|cell| cell.labels = vec![1]);
        let world = World::new(2, 6, cells, vec!["g".into(), "h".into()], vec![], 0.8, vec![0]);
        let p = Product::new(world, &parse("F g & G !h").unwrap()).unwrap();
        let mut answers = SampledModel::default();
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        for cell in 0..5 {
            for action in Action::ALL {
                answers.draw(p.world(), cell, action, 50, &mut rng);
            }
        }
        let mut frontier = Frontier::new(&p, Semantics::FirstAcceptance, 0.99, 0.4, 1.0, 0.0).unwrap();
        frontier.update(&p, Semantics::FirstAcceptance, &answers);
        for cell in 0..5 {
            for remaining in [8, 4] {
                let best = frontier.best_move(&p, Semantics::FirstAcceptance, &answers, at(&p, cell), remaining);
                assert_eq!(best, Action::Right, "cell {cell}, {remaining} moves left");
            }
        }
    }

    #[test]
    fn once_calibrated_a_state_is_worth_its_chance_in_time_and_nothing_untried_is_worth_more() {
        let p = corridor();
        // Every move of cells 2..=4 tried: the goal is 3 moves from cell 2, and cells 0
        // and 1 never met.
        let tried: Vec<_> = (2..5).flat_map(|c| Action::ALL.map(|a| (c, a))).collect();
        let mut frontier = frontier_after(&p, &tried);
        assert_eq!(frontier.value(&p, at(&p, 0), 100), 0.4, "before: a cell never met is untried");
        let mut answers = SampledModel::default();
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        for &(cell, action) in &tried {
            answers.draw(p.world(), cell, action, 1, &mut rng);
        }
        frontier.calibrate(&p, Semantics::FirstAcceptance, &answers);
        let here = frontier.value(&p, at(&p, 2), 100);
        assert!((here - 0.9f32.powi(3)).abs() < 1e-5, "three certain moves, discounted: {here}");
        assert_eq!(frontier.value(&p, at(&p, 2), 2), 0.0, "the goal is out of reach in two moves");
        assert_eq!(frontier.value(&p, at(&p, 0), 100), 0.0, "after: a cell never met is worth failure");
    }
}
