//! Minimisation of a complete DFA by partition refinement (Moore), then a canonical
//! renumbering: states in breadth-first order from the initial state, letters in order.

use super::translate::Work;
use super::{Dfa, TranslateError};
use crate::letter::Letter;
use std::collections::HashMap;

/// Minimises the DFA given by `delta` (row-major, `states × letters`) whose every state is
/// reachable from `initial`. Each round of refinement is charged to `work`: a round costs
/// a pass over the table, and there can be as many rounds as states.
pub(super) fn minimize(
    atoms: Vec<String>,
    letters: Vec<Letter>,
    initial: u32,
    accepting: Vec<bool>,
    delta: Vec<u32>,
    work: &mut Work,
) -> Result<Dfa, TranslateError> {
    let width = letters.len();
    let n = accepting.len();
    // class[q]: the block of q; refine until the number of blocks stops growing.
    let mut class: Vec<u32> = accepting.iter().map(|&a| a as u32).collect();
    let mut blocks = count_distinct(&class);
    loop {
        work.charge(delta.len() + n)?;
        let mut signatures: HashMap<Vec<u32>, u32> = HashMap::new();
        let refined: Vec<u32> = (0..n)
            .map(|q| {
                let mut signature = Vec::with_capacity(width + 1);
                signature.push(class[q]);
                signature.extend(delta[q * width..(q + 1) * width].iter().map(|&t| class[t as usize]));
                let next_id = signatures.len() as u32;
                *signatures.entry(signature).or_insert(next_id)
            })
            .collect();
        let refined_blocks = signatures.len();
        class = refined;
        if refined_blocks == blocks {
            break;
        }
        blocks = refined_blocks;
    }

    // Renumber blocks breadth-first from the initial state's block.
    let representative: Vec<usize> = {
        let mut rep = vec![usize::MAX; blocks];
        for q in (0..n).rev() {
            rep[class[q] as usize] = q;
        }
        rep
    };
    let mut number = vec![u32::MAX; blocks];
    let mut order = vec![class[initial as usize]];
    number[order[0] as usize] = 0;
    let mut i = 0;
    while i < order.len() {
        let q = representative[order[i] as usize];
        for &t in &delta[q * width..(q + 1) * width] {
            let b = class[t as usize];
            if number[b as usize] == u32::MAX {
                number[b as usize] = order.len() as u32;
                order.push(b);
            }
        }
        i += 1;
    }
    let mut new_delta = Vec::with_capacity(blocks * width);
    let mut new_accepting = Vec::with_capacity(blocks);
    for &b in &order {
        let q = representative[b as usize];
        new_accepting.push(accepting[q]);
        new_delta.extend(delta[q * width..(q + 1) * width].iter().map(|&t| number[class[t as usize] as usize]));
    }
    Ok(Dfa::from_parts(atoms, letters, 0, new_accepting, new_delta))
}

fn count_distinct(values: &[u32]) -> usize {
    let mut seen: Vec<u32> = values.to_vec();
    seen.sort_unstable();
    seen.dedup();
    seen.len()
}
