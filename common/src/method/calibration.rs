//! What a product state is worth once the task has been satisfied: its discounted chance
//! of success on the simulator's answers, as their frequencies say.
//!
//! After a first success the frontier's distances are no value to plan with: they take
//! each move to its most frequent answer, and as leaf values they led the extracted policy
//! along hazards. A constant leaf value instead (`search.unknown_leaf_value`) knows nothing
//! of where the goal is, and the tree alone has to carry every way to it. Here each tried
//! move leads to each of its answers in proportion to how often it came, and value
//! iteration gives every met state its best chance of reaching acceptance, each move
//! discounted by the frontier's factor: without it every state a way is known from was
//! worth nearly 1 (a slip into a wall only costs time), the search could not tell a short
//! way from a long one, and on a 50×50 maze the episodes ran out of time (0.53 of the
//! optimum, against 0.97 discounted). An untried move and a world state never met are
//! worth failure: worth the frontier's optimism instead, they outranked every known way
//! less likely than it (docs/measurements.md, "Calibrated values after the first
//! success"). How many moves the goal is at least away, over every answer seen, says
//! whether a chance fits in the moves left. Only the counts of the simulator's answers are
//! read, never the true model.

use super::exploration::{Predecessors, end};
use crate::product::{Product, ProductState, Semantics};
use crate::world::{Action, SampledModel};

/// The most sweeps of value iteration one calibration makes; in the order of the distance
/// to the goal, a slip-free way converges in one and the sweeps stop once no value moves
/// by more than [`TOLERANCE`].
const MAX_SWEEPS: usize = 200;

/// The change of value below which value iteration has converged.
const TOLERANCE: f32 = 1e-4;

/// The met product states with their chance of success and their least number of moves
/// to acceptance (`u32::MAX`: none known).
pub(crate) struct Calibration {
    pub(crate) states: Vec<ProductState>,
    pub(crate) chance: Vec<f32>,
    pub(crate) moves_to_goal: Vec<u32>,
}

/// A tried move as value iteration reads it: the value of its answers that end the run or
/// leave the met states, weighted, and the range of its answers among the met states in
/// the list of (node, probability) pairs.
struct Move {
    fixed: f32,
    answers: std::ops::Range<usize>,
}

/// The chance of success of every met product state (world state met, any automaton
/// state) with the best moves on `answers`' frequencies, each move discounted by
/// `discount`; an untried move and a world state never met worth `untried`, acceptance
/// `success` and failure `failure`.
pub(crate) fn calibrate(
    product: &Product,
    semantics: Semantics,
    answers: &SampledModel,
    untried: f32,
    success: f32,
    failure: f32,
    discount: f32,
) -> Calibration {
    let dfa_states = product.dfa().states();
    let worlds = answers.states_by_row();
    let nodes = worlds.len() * dfa_states;
    let states: Vec<ProductState> = (0..nodes)
        .map(|node| ProductState { world: worlds[node / dfa_states], dfa: (node % dfa_states) as _ })
        .collect();
    let fixed_value = |state: ProductState| end(product, semantics, state).map(|ok| if ok { success } else { failure });
    // Per node, its tried moves (none for an end); the answers among the met states; and,
    // for the least moves to acceptance, every answer backwards with length 1.
    let mut moves: Vec<Vec<Move>> = Vec::with_capacity(nodes);
    let mut open: Vec<bool> = Vec::with_capacity(nodes); // has an untried move
    let mut targets: Vec<(u32, f32)> = Vec::new();
    let mut edges: Vec<(u32, u32, u32)> = Vec::new();
    let mut moves_to_goal = vec![u32::MAX; nodes];
    for (node, &state) in states.iter().enumerate() {
        let (mut tried, mut has_untried) = (Vec::new(), false);
        if fixed_value(state).is_none() {
            let row = node / dfa_states;
            for action in Action::ALL {
                let (seen, taken) = &answers.outcomes[row][action as usize];
                if *taken == 0 {
                    has_untried = true;
                    continue;
                }
                let (mut fixed, begin) = (0.0, targets.len());
                for &(world, count) in seen {
                    let p = count as f32 / *taken as f32;
                    let next = product.advance(state, world);
                    match (end(product, semantics, next), answers.slot.get(&next.world)) {
                        (Some(true), _) => {
                            fixed += p * success;
                            moves_to_goal[node] = 1;
                        }
                        (Some(false), _) => fixed += p * failure,
                        (None, None) => fixed += p * untried,
                        (None, Some(&next_row)) => {
                            let to = (next_row * dfa_states + next.dfa as usize) as u32;
                            targets.push((to, p));
                            edges.push((to, node as u32, 1));
                        }
                    }
                }
                tried.push(Move { fixed, answers: begin..targets.len() });
            }
        }
        moves.push(tried);
        open.push(has_untried);
    }
    Predecessors::new(nodes, edges).spread(&mut moves_to_goal);
    // Value iteration from the least value up (the Bellman operator is monotone, so it
    // climbs to the least fixed point: a loop that reaches nothing is worth nothing),
    // nodes nearest the goal first.
    let mut order: Vec<usize> = (0..nodes).collect();
    order.sort_by_key(|&node| moves_to_goal[node]);
    let (low, high) = (failure.min(success), failure.max(success)); // a setting may swap them
    let mut chance: Vec<f32> = states.iter().map(|&s| fixed_value(s).unwrap_or(failure)).collect();
    for _ in 0..MAX_SWEEPS {
        let mut change = 0.0f32;
        for &node in &order {
            if moves[node].is_empty() && !open[node] {
                continue; // an end, or nothing tried and nothing to try
            }
            let best_tried = moves[node]
                .iter()
                .map(|m| {
                    m.fixed + targets[m.answers.clone()].iter().map(|&(to, p)| p * chance[to as usize]).sum::<f32>()
                })
                .fold(f32::NEG_INFINITY, f32::max)
                * discount;
            // Clamped: the answers' frequencies add up to one only up to rounding, and a
            // leaf value past the rewards is refused as no search could back it up.
            let value = if open[node] { best_tried.max(untried) } else { best_tried }.clamp(low, high);
            change = change.max((value - chance[node]).abs());
            chance[node] = value;
        }
        if change < TOLERANCE {
            break;
        }
    }
    Calibration { states, chance, moves_to_goal }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ltlf::parse;
    use crate::method::search::tests::corridor;
    use crate::world::{CellSpec, World};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn chance_at(p: &Product, c: &Calibration, cell: u32) -> f32 {
        let state = p.advance(ProductState { world: cell, dfa: p.dfa().initial() }, cell);
        c.chance[c.states.iter().position(|&s| s == state).unwrap()]
    }

    #[test]
    fn a_slip_free_way_is_certain_and_its_length_known() {
        let p = corridor();
        let mut answers = SampledModel::default();
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        for cell in 0..3 {
            for action in Action::ALL {
                answers.draw(p.world(), cell, action, 4, &mut rng);
            }
        }
        let c = calibrate(&p, Semantics::FirstAcceptance, &answers, 0.4, 1.0, 0.0, 1.0);
        assert!((chance_at(&p, &c, 1) - 1.0).abs() < 1e-5, "two moves right, no slip: certain");
        let discounted = calibrate(&p, Semantics::FirstAcceptance, &answers, 0.4, 1.0, 0.0, 0.9);
        let (near, far) = (chance_at(&p, &discounted, 2), chance_at(&p, &discounted, 1));
        assert!((near - 0.9).abs() < 1e-5 && (far - 0.81).abs() < 1e-5, "a factor a move: {near}, {far}");
        let at2 = c.states.iter().position(|&s| s.world == 2).unwrap();
        let at1 = c.states.iter().position(|&s| s.world == 1).unwrap();
        assert_eq!((c.moves_to_goal[at2], c.moves_to_goal[at1]), (1, 2));
    }

    #[test]
    fn the_chance_is_the_answers_frequency_of_not_slipping_into_the_hazard() {
        // Two rows: `g` at the top right, hazards all along the bottom. Only a move right
        // from the top middle is tried: it reaches the goal, stays (a slip up into the
        // border) or slips down onto a hazard, and staying tries again.
        let mut cells = vec![CellSpec::default(); 6];
        cells[2].labels = vec![0];
        for cell in &mut cells[3..6] {
            cell.labels = vec![1];
        }
        let world = World::new(2, 3, cells, vec!["g".into(), "h".into()], vec![], 0.8, vec![0]);
        let p = Product::new(world, &parse("!h U g").unwrap()).unwrap();
        let mut answers = SampledModel::default();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        answers.draw(p.world(), 1, Action::Right, 400, &mut rng);
        let c = calibrate(&p, Semantics::FirstAcceptance, &answers, 0.0, 1.0, 0.0, 1.0);
        let (seen, _) = &answers.outcomes[answers.slot[&1]][Action::Right as usize];
        let count = |cell: u32| seen.iter().find(|&&(s, _)| s == cell).map_or(0, |&(_, n)| n) as f32;
        let (goal, hazard) = (count(2), count(4));
        assert!(goal > 0.0 && hazard > 0.0 && count(1) > 0.0, "every answer came: {seen:?}");
        let at1 = chance_at(&p, &c, 1);
        assert!((at1 - goal / (goal + hazard)).abs() < 1e-3, "{at1} against {}", goal / (goal + hazard));
    }

    #[test]
    fn an_untried_move_is_worth_what_it_is_given() {
        let p = corridor();
        let mut answers = SampledModel::default();
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        answers.draw(p.world(), 1, Action::Left, 1, &mut rng); // into the hazard
        let c = calibrate(&p, Semantics::FirstAcceptance, &answers, 0.4, 1.0, 0.0, 1.0);
        assert_eq!(chance_at(&p, &c, 1), 0.4, "three moves never asked at cell 1");
    }
}
