//! The DFA as JSON (a stable interface other tools read) and as Graphviz.
//!
//! JSON: `{"atoms": [...], "states": N, "initial": i, "accepting": [...],
//! "accepting_sink": i|null, "rejecting_sink": i|null, "transitions": [{"from": i, "to": j,
//! "guard": "..."}]}`. A guard is a propositional formula over the atoms in this crate's
//! syntax (`a & !b | c`, `true`), an irredundant sum of products; the guards leaving one
//! state cover every letter of the alphabet exactly once. Transitions are sorted by
//! `from`, then `to`. docs/formats.md documents the same.

use super::{Dfa, MAX_FULL_ALPHABET_ATOMS, TranslateError};
use serde::{Deserialize, Serialize};
use std::fmt::Write;

#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct DfaJson {
    pub atoms: Vec<String>,
    pub states: usize,
    pub initial: u32,
    pub accepting: Vec<u32>,
    pub accepting_sink: Option<u32>,
    pub rejecting_sink: Option<u32>,
    pub transitions: Vec<TransitionJson>,
}

#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct TransitionJson {
    pub from: u32,
    pub to: u32,
    pub guard: String,
}

/// A product term: atoms that must hold (`positive`) and must not (`negative`), as bitmasks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Cube {
    positive: u64,
    negative: u64,
}

/// An irredundant sum-of-products cover of the letters `on` (truth table indexed by
/// letter bits over `atoms`), rendered in this crate's formula syntax.
pub fn guard_cover(on: &[bool], atoms: &[String]) -> String {
    let (cubes, _) = isop(on, on, atoms.len());
    render(&cubes, atoms)
}

/// Minato–Morreale irredundant sum of products of a function between `lower` and `upper`
/// (truth tables over `vars` variables, the top variable in the highest index bit).
/// Returns the cubes and the function they cover.
fn isop(lower: &[bool], upper: &[bool], vars: usize) -> (Vec<Cube>, Vec<bool>) {
    if lower.iter().all(|&b| !b) {
        return (vec![], vec![false; lower.len()]);
    }
    if upper.iter().all(|&b| b) {
        return (vec![Cube { positive: 0, negative: 0 }], vec![true; lower.len()]);
    }
    let v = vars - 1;
    let half = lower.len() / 2;
    let (l0, l1) = lower.split_at(half);
    let (u0, u1) = upper.split_at(half);
    let only0: Vec<bool> = l0.iter().zip(u1).map(|(&l, &u)| l && !u).collect();
    let (c0, r0) = isop(&only0, u0, v);
    let only1: Vec<bool> = l1.iter().zip(u0).map(|(&l, &u)| l && !u).collect();
    let (c1, r1) = isop(&only1, u1, v);
    let rest: Vec<bool> = (0..half).map(|i| (l0[i] && !r0[i]) || (l1[i] && !r1[i])).collect();
    let both: Vec<bool> = u0.iter().zip(u1).map(|(&a, &b)| a && b).collect();
    let (cs, rs) = isop(&rest, &both, v);
    let mut cubes = Vec::with_capacity(c0.len() + c1.len() + cs.len());
    cubes.extend(c0.into_iter().map(|c| Cube { negative: c.negative | 1 << v, ..c }));
    cubes.extend(c1.into_iter().map(|c| Cube { positive: c.positive | 1 << v, ..c }));
    cubes.extend(cs);
    let cover = r0.iter().chain(&r1).enumerate().map(|(i, &r)| r || rs[i % half]).collect();
    (cubes, cover)
}

fn render(cubes: &[Cube], atoms: &[String]) -> String {
    if cubes.is_empty() {
        return "false".into();
    }
    let mut sorted = cubes.to_vec();
    sorted.sort_by_key(|c| {
        ((c.positive | c.negative).count_ones(), (c.positive | c.negative).reverse_bits(), c.negative)
    });
    let terms: Vec<String> = sorted
        .iter()
        .map(|c| {
            let literals: Vec<String> = (0..atoms.len())
                .filter_map(|i| {
                    if c.positive >> i & 1 == 1 {
                        Some(atoms[i].clone())
                    } else if c.negative >> i & 1 == 1 {
                        Some(format!("!{}", atoms[i]))
                    } else {
                        None
                    }
                })
                .collect();
            if literals.is_empty() { "true".into() } else { literals.join(" & ") }
        })
        .collect();
    terms.join(" | ")
}

impl Dfa {
    /// For each state, the targets and the letters (truth tables) leading there.
    fn grouped_transitions(&self) -> Result<Vec<(u32, u32, Vec<bool>)>, TranslateError> {
        if self.atoms.len() > MAX_FULL_ALPHABET_ATOMS {
            return Err(TranslateError::AlphabetTooLarge { count: self.atoms.len() });
        }
        let size = 1usize << self.atoms.len();
        let mut groups = Vec::new();
        for from in 0..self.states() as u32 {
            let mut targets: Vec<(u32, Vec<bool>)> = Vec::new();
            for (index, letter) in self.letters.iter().enumerate() {
                let to = self.step(from, index);
                let slot = match targets.iter().position(|(t, _)| *t == to) {
                    Some(slot) => slot,
                    None => {
                        targets.push((to, vec![false; size]));
                        targets.len() - 1
                    }
                };
                targets[slot].1[letter.0 as usize] = true;
            }
            targets.sort_by_key(|(to, _)| *to);
            groups.extend(targets.into_iter().map(|(to, on)| (from, to, on)));
        }
        Ok(groups)
    }

    /// The automaton in the documented JSON form.
    pub fn to_json(&self) -> Result<DfaJson, TranslateError> {
        let transitions = self
            .grouped_transitions()?
            .into_iter()
            .map(|(from, to, on)| TransitionJson { from, to, guard: guard_cover(&on, &self.atoms) })
            .collect();
        Ok(DfaJson {
            atoms: self.atoms.clone(),
            states: self.states(),
            initial: self.initial,
            accepting: (0..self.states() as u32).filter(|&q| self.is_accepting(q)).collect(),
            accepting_sink: self.accepting_sink,
            rejecting_sink: self.rejecting_sink,
            transitions,
        })
    }

    /// The automaton in Graphviz dot: accepting states double-circled, sinks named.
    pub fn to_dot(&self) -> Result<String, TranslateError> {
        let mut out = String::from("digraph dfa {\n  rankdir=LR;\n  node [shape=circle];\n");
        out.push_str("  start [shape=point];\n");
        for q in 0..self.states() as u32 {
            let shape = if self.is_accepting(q) { "doublecircle" } else { "circle" };
            let note = if Some(q) == self.accepting_sink {
                ", xlabel=\"accepting sink\""
            } else if Some(q) == self.rejecting_sink {
                ", xlabel=\"rejecting sink\""
            } else {
                ""
            };
            writeln!(out, "  {q} [shape={shape}{note}];").expect("write to String");
        }
        writeln!(out, "  start -> {};", self.initial).expect("write to String");
        for (from, to, on) in self.grouped_transitions()? {
            let guard = guard_cover(&on, &self.atoms).replace('"', "\\\"");
            writeln!(out, "  {from} -> {to} [label=\"{guard}\"];").expect("write to String");
        }
        out.push_str("}\n");
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::letter::Letter;
    use crate::ltlf::{Formula, parse, semantics::Evaluator};

    fn atoms(names: &[&str]) -> Vec<String> {
        names.iter().map(|s| s.to_string()).collect()
    }

    /// Whether the guard text holds on `letter`, by the reference evaluator.
    fn guard_holds(guard: &Formula, atoms: &[String], letter: Letter) -> bool {
        Evaluator::new(guard, atoms).holds(&[letter])
    }

    #[test]
    fn guard_cover_is_exact_and_compact() {
        let names = atoms(&["a", "b", "c"]);
        // a | (b & c): 1,3,5,7 (a) and 6 (b&c, no a).
        let on: Vec<bool> = (0..8).map(|i| i & 1 == 1 || i & 6 == 6).collect();
        let text = guard_cover(&on, &names);
        assert_eq!(text, "a | b & c");
        let all = vec![true; 8];
        assert_eq!(guard_cover(&all, &names), "true");
    }

    #[test]
    fn guards_of_each_state_partition_the_alphabet() {
        for formula in [
            "(G !d) & ((!c) U b) & ((!b) U a) & (F G c)",
            "G ! d & F ((m & F (c & F o)) | (c & F (m & F o)))",
            "a U (b R X c)",
        ] {
            let dfa = Dfa::from_formula(&parse(formula).unwrap()).unwrap();
            let json = dfa.to_json().unwrap();
            for from in 0..json.states as u32 {
                for letter in dfa.letters() {
                    let hits: Vec<u32> = json
                        .transitions
                        .iter()
                        .filter(|t| t.from == from && guard_holds(&parse(&t.guard).unwrap(), &json.atoms, *letter))
                        .map(|t| t.to)
                        .collect();
                    let index = dfa.letter_index(*letter).unwrap();
                    assert_eq!(hits, vec![dfa.step(from, index)], "{formula}: state {from}, letter {letter:?}");
                }
            }
        }
    }

    #[test]
    fn dot_marks_sinks_and_accepting_states() {
        let dot = Dfa::from_formula(&parse("F a & G !b").unwrap()).unwrap().to_dot().unwrap();
        assert!(dot.contains("rejecting sink"), "{dot}");
        assert!(dot.contains("doublecircle"), "{dot}");
        assert!(dot.starts_with("digraph dfa {"));
    }
}
