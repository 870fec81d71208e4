//! The optimum with two time layers of values instead of the whole time-indexed table,
//! for worlds whose table does not fit: movers multiply a world's states (the office with
//! two people walking has 2.3 million), and a value per (state, time) for T = 150 would
//! take tens of gigabytes.
//!
//! A layer is a value per product state, laid out as the world states are (movers high,
//! then the robot's cell and unlock progress) with the automaton state innermost. Because
//! movers ignore the robot and each other, the expectation over a move factors: the next
//! layer read through the automaton's step, summed over one mover's moves at a time (each
//! a sum over at most five outcomes along contiguous blocks), then over the robot's (at
//! most three) for each action. The sweeps split their blocks over the machine's cores.
//! The same sweep scores a stationary policy exactly (the tabular peers' greedy tables):
//! the given action in place of the best one.

use super::StartValues;
use crate::product::{Product, Semantics, Status};
use crate::world::Action;

/// The most product states the layered solver takes on: it keeps three layers of `f64`,
/// 24 bytes a state, so this stays under a gigabyte.
pub const MAX_LAYERED_STATES: usize = 1 << 25;

/// A product too large even for two layers of values.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error(
    "{states} product states (world states × automaton states): more than the {MAX_LAYERED_STATES} \
     whose values the exact solver can hold; score by sampled runs instead"
)]
pub struct LayersTooLarge {
    pub states: usize,
}

/// Whether the exact solver can hold two layers of values for `product`: the limit past
/// which nothing can be scored exactly, and which every caller checks before allocating.
pub fn check_layers(product: &Product) -> Result<(), LayersTooLarge> {
    match product.states() {
        states if states > MAX_LAYERED_STATES => Err(LayersTooLarge { states }),
        _ => Ok(()),
    }
}

/// The optimal success probability from every candidate start, sweeping backwards with two
/// layers; `on_layer` hears each time index as it is done (for a progress bar).
pub fn optimum_by_layers(
    product: &Product,
    horizon: usize,
    semantics: Semantics,
    on_layer: &mut dyn FnMut(usize),
) -> Result<StartValues, LayersTooLarge> {
    sweep(product, horizon, semantics, None, on_layer)
}

/// The exact success probability from every candidate start of the stationary policy that
/// plays `actions[index]` in the product state of dense index `index`, by the same sweep.
pub fn evaluate_by_layers(
    product: &Product,
    horizon: usize,
    semantics: Semantics,
    actions: &[Action],
) -> Result<StartValues, LayersTooLarge> {
    assert_eq!(actions.len(), product.states(), "one action per product state");
    sweep(product, horizon, semantics, Some(actions), &mut |_| {})
}

/// The backward sweep: each running state's value is its best action's (`policy` `None`)
/// or that of the action `policy` gives it.
fn sweep(
    product: &Product,
    horizon: usize,
    semantics: Semantics,
    policy: Option<&[Action]>,
    on_layer: &mut dyn FnMut(usize),
) -> Result<StartValues, LayersTooLarge> {
    assert!(horizon >= 1, "a trajectory has at least one state");
    check_layers(product)?;
    let states = product.states();
    crate::referee::note_true_model_read();
    let (world, dfa) = (product.world(), product.dfa());
    let q = dfa.states();
    let base = world.base_states() as usize;
    let wall = |w: usize| world.is_wall(world.cell_of((w % base) as u32));
    let robot: Vec<[Vec<(usize, f64)>; 4]> = (0..base)
        .map(|b| {
            if wall(b) {
                return Default::default();
            }
            Action::ALL.map(|a| world.robot_transition(b as u32, a).into_iter().map(|(n, p)| (n as usize, p)).collect())
        })
        .collect();
    let movers: Vec<Vec<Vec<(usize, f64)>>> = (0..world.movers().len())
        .map(|i| {
            (0..world.mover_radix(i))
                .map(|l| world.mover_step(i, l).into_iter().map(|(n, p)| (n as usize, p)).collect())
                .collect()
        })
        .collect();
    let status: Vec<Status> =
        (0..q as u32).map(|s| product.status(crate::product::ProductState { world: 0, dfa: s }, semantics)).collect();
    let at_horizon: Vec<f64> = (0..q as u32)
        .map(|s| f64::from(u8::from(product.succeeds_at_horizon(crate::product::ProductState { world: 0, dfa: s }))))
        .collect();

    let mut now = vec![0.0f64; states];
    let (mut a, mut b) = (vec![0.0f64; states], vec![0.0f64; states]);
    split(&mut now, q, &|first, out| {
        for (k, block) in out.chunks_mut(q).enumerate() {
            if !wall(first + k) {
                block.copy_from_slice(&at_horizon);
            }
        }
    });
    on_layer(horizon - 1);
    for t in (0..horizon - 1).rev() {
        // The next layer as seen from each (next world state, automaton state before it).
        split(&mut a, q, &|first, out| {
            for (k, block) in out.chunks_mut(q).enumerate() {
                let w = first + k;
                if wall(w) {
                    continue;
                }
                let letter = product.letter_index(w as u32);
                for (s, value) in block.iter_mut().enumerate() {
                    *value = now[w * q + dfa.step(s as u32, letter) as usize];
                }
            }
        });
        // Each mover's move, summed along blocks of everything below it.
        let mut low = base * q;
        for steps in &movers {
            let radix = steps.len();
            let source = &a;
            split(&mut b, low, &|first, out| {
                for (k, block) in out.chunks_mut(low).enumerate() {
                    let (high, local) = ((first + k) / radix, (first + k) % radix);
                    block.fill(0.0);
                    for &(next, p) in &steps[local] {
                        let from = &source[(high * radix + next) * low..][..low];
                        for (v, x) in block.iter_mut().zip(from) {
                            *v += p * x;
                        }
                    }
                }
            });
            std::mem::swap(&mut a, &mut b);
            low *= radix;
        }
        // The robot's move: the best action per state, or the policy's.
        let expected = &a;
        split(&mut now, q, &|first, out| {
            for (k, block) in out.chunks_mut(q).enumerate() {
                let w = first + k;
                let (high, robot_state) = (w / base, w % base);
                if wall(robot_state) {
                    continue;
                }
                for (s, value) in block.iter_mut().enumerate() {
                    let worth = |outcomes: &Vec<(usize, f64)>| {
                        outcomes.iter().map(|&(n, p)| p * expected[((high * base + n) * q) + s]).sum::<f64>()
                    };
                    *value = match (status[s], policy) {
                        (Status::Succeeded, _) => 1.0,
                        (Status::Failed, _) => 0.0,
                        (Status::Running, None) => {
                            robot[robot_state].iter().map(worth).fold(f64::NEG_INFINITY, f64::max)
                        }
                        (Status::Running, Some(actions)) => worth(&robot[robot_state][actions[w * q + s] as usize]),
                    };
                }
            }
        });
        on_layer(t);
    }
    let value = |cell| product.starts_from(cell).into_iter().map(|(s, p)| p * now[product.index(s)]).sum();
    Ok(StartValues { values: world.starts().iter().map(|&cell| (cell, value(cell))).collect() })
}

/// Runs `fill(first block, blocks)` over `out` cut into blocks of `block` values, the
/// blocks split evenly between the machine's cores.
fn split(out: &mut [f64], block: usize, fill: &(dyn Fn(usize, &mut [f64]) + Sync)) {
    let blocks = out.len() / block;
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).min(blocks.max(1));
    if threads <= 1 || out.len() < 1 << 14 {
        return fill(0, out);
    }
    let per = blocks.div_ceil(threads);
    std::thread::scope(|scope| {
        for (part, chunk) in out.chunks_mut(per * block).enumerate() {
            scope.spawn(move || fill(part * per, chunk));
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::Case;

    /// A 4×5 room with a wall, a person walking at random and a guard on patrol.
    const PEOPLE: &str = r#"formula = "F a & F b & G !person & G !guard"
horizon = 14
slip = 0.8
map = """
. . . . a
. # # . .
P . . . .
b . . . P
"""
[legend]
a = "a"
b = "b"
P = []

[[mover]]
label = "person"
start = "P"
stay = 0.3

[[mover]]
label = "guard"
start = [[0, 0]]
motion = "patrol"
waypoints = [[0, 3], [3, 3]]
step = 0.7
"#;

    #[test]
    fn two_layers_give_the_whole_tables_optimum_with_movers() {
        let case = Case::parse(PEOPLE, "people.toml", "people").unwrap();
        let product = Product::of_case(&case).unwrap();
        assert_eq!(product.world().states(), 20 * 18 * (18 * 2), "robot × walker × patroller (cell, waypoint)");
        for semantics in [Semantics::FirstAcceptance, Semantics::EndOfHorizon] {
            for horizon in [1, 2, 9, 14] {
                let whole = super::super::solve(&product, horizon, semantics).start_values(&product);
                let mut layers = Vec::new();
                let layered = optimum_by_layers(&product, horizon, semantics, &mut |t| layers.push(t)).unwrap();
                assert_eq!(layers, (0..horizon).rev().collect::<Vec<_>>(), "every layer heard once, last first");
                for ((c, x), (d, y)) in whole.values.iter().zip(&layered.values) {
                    assert_eq!(c, d);
                    assert!((x - y).abs() < 1e-12, "{semantics:?} T = {horizon}, start {c}: {x} vs {y}");
                }
                if horizon == 14 && semantics == Semantics::FirstAcceptance {
                    let mean = layered.mean_over_valid();
                    assert!(mean > 0.05 && mean < 0.95, "people make it hard, not impossible: {mean}");
                }
            }
        }
    }

    /// The tabular peers' greedy tables are scored by this sweep where the whole table does
    /// not fit: it must agree with the policy evaluation over the whole table.
    #[test]
    fn two_layers_score_a_stationary_policy_as_the_whole_table_does() {
        let case = Case::parse(PEOPLE, "people.toml", "people").unwrap();
        let product = Product::of_case(&case).unwrap();
        // A fixed, arbitrary policy: the move by the state's index.
        let actions: Vec<Action> = (0..product.states()).map(|i| Action::ALL[(i * 7 + i / 3) % 4]).collect();
        for semantics in [Semantics::FirstAcceptance, Semantics::EndOfHorizon] {
            for horizon in [1, 3, 14] {
                let starts = product.world().starts().to_vec();
                let whole = super::super::evaluate(&product, horizon, semantics, &starts, &mut |_, s| {
                    actions[product.index(s)]
                });
                let layered = evaluate_by_layers(&product, horizon, semantics, &actions).unwrap();
                let best = optimum_by_layers(&product, horizon, semantics, &mut |_| {}).unwrap();
                for (((c, x), (d, y)), (_, o)) in whole.values.iter().zip(&layered.values).zip(&best.values) {
                    assert_eq!(c, d);
                    assert!((x - y).abs() < 1e-12, "{semantics:?} T = {horizon}, start {c}: {x} vs {y}");
                    assert!(*y <= o + 1e-12, "no policy beats the optimum");
                }
            }
        }
    }

    #[test]
    fn a_product_past_the_limit_is_refused_by_name() {
        // 64×64 cells with one walker: 2^24 world states, the most a world may have, and
        // three automaton states: past what three layers may hold.
        let row = format!("{}\n", ". ".repeat(64));
        let map = format!("a {}{}", &row[2..], row.repeat(63));
        let text = format!(
            "formula = \"F a & G !person\"\nhorizon = 5\nslip = 0.8\nmap = \"\"\"\n{map}\"\"\"\n[legend]\na = \"a\"\n\n\
             [[mover]]\nlabel = \"person\"\nstart = \".\"\n"
        );
        let case = Case::parse(&text, "big.toml", "big").unwrap();
        let product = Product::of_case(&case).unwrap();
        assert_eq!(product.world().states(), 1 << 24);
        let error = optimum_by_layers(&product, 5, Semantics::FirstAcceptance, &mut |_| {}).unwrap_err();
        assert_eq!(error, LayersTooLarge { states: 3 << 24 });
        assert!(error.to_string().contains("score by sampled runs instead"), "{error}");
    }
}
