//! The LTLf semantics evaluated directly on a trace, quantifier by quantifier.
//!
//! This is the reference the automaton translation is checked against, so it shares no
//! code with it: no normal form, no expansion laws, just the definitions over positions
//! `0 ≤ i < n` of a non-empty trace (De Giacomo & Vardi 2013):
//! `φ U ψ` holds at `i` iff some `j ≥ i` satisfies `ψ` and every `k` in `i..j` satisfies `φ`;
//! `X φ` needs a position `i+1` that satisfies `φ`; `WX φ` holds at the last position too.

use super::syntax::Formula;
use crate::letter::Letter;

/// A formula compiled for evaluation on traces over a fixed atom list.
#[derive(Clone, Debug)]
pub struct Evaluator {
    /// Nodes in post-order: every operand comes before the node that uses it.
    nodes: Vec<Node>,
}

#[derive(Clone, Copy, Debug)]
enum Node {
    True,
    False,
    /// An atom by its index in the atom list; `None` for an atom outside it, which no letter holds.
    Atom(Option<usize>),
    Last,
    Not(usize),
    And(usize, usize),
    Or(usize, usize),
    Implies(usize, usize),
    Iff(usize, usize),
    Next(usize),
    WeakNext(usize),
    Eventually(usize),
    Always(usize),
    Until(usize, usize),
    Release(usize, usize),
    WeakUntil(usize, usize),
    StrongRelease(usize, usize),
}

/// Which nodes hold at one position of a trace, indexed like [`Evaluator`]'s nodes.
pub type Satisfaction = Vec<bool>;

impl Evaluator {
    /// Compiles `formula` for letters over `atoms` (bit `i` of a letter is `atoms[i]`).
    pub fn new(formula: &Formula, atoms: &[String]) -> Self {
        let mut nodes = Vec::with_capacity(formula.size());
        compile(formula, atoms, &mut nodes);
        Evaluator { nodes }
    }

    /// Whether the non-empty `trace` satisfies the formula at its first position.
    /// The empty trace satisfies nothing: LTLf traces are non-empty.
    pub fn holds(&self, trace: &[Letter]) -> bool {
        let mut later: Vec<Satisfaction> = Vec::with_capacity(trace.len());
        for &letter in trace.iter().rev() {
            let here = self.position(letter, &later);
            later.push(here);
        }
        later.last().is_some_and(|first| self.root(first))
    }

    /// Whether the formula itself holds in a satisfaction vector.
    pub fn root(&self, satisfaction: &Satisfaction) -> bool {
        satisfaction[self.nodes.len() - 1]
    }

    /// What holds at a position that reads `letter`, given what holds at the positions after
    /// it: `later.last()` is the next position and `later[0]` the last one of the trace.
    /// Calling this while prepending letters evaluates every suffix of a trace in turn.
    pub fn position(&self, letter: Letter, later: &[Satisfaction]) -> Satisfaction {
        let m = later.len();
        let mut here = vec![false; self.nodes.len()];
        for (index, node) in self.nodes.iter().enumerate() {
            // Position j ≥ 0 counted from here; operands of `node` are already in `here`.
            let at = |j: usize, n: usize, here: &[bool]| if j == 0 { here[n] } else { later[m - j][n] };
            let positions = 0..=m;
            let value = match *node {
                Node::True => true,
                Node::False => false,
                Node::Atom(atom) => atom.is_some_and(|a| letter.contains(a)),
                Node::Last => m == 0,
                Node::Not(a) => !here[a],
                Node::And(a, b) => here[a] && here[b],
                Node::Or(a, b) => here[a] || here[b],
                Node::Implies(a, b) => !here[a] || here[b],
                Node::Iff(a, b) => here[a] == here[b],
                Node::Next(a) => m >= 1 && at(1, a, &here),
                Node::WeakNext(a) => m == 0 || at(1, a, &here),
                Node::Eventually(a) => positions.clone().any(|j| at(j, a, &here)),
                Node::Always(a) => positions.clone().all(|j| at(j, a, &here)),
                Node::Until(a, b) => positions.clone().any(|j| at(j, b, &here) && (0..j).all(|k| at(k, a, &here))),
                Node::Release(a, b) => positions.clone().all(|j| at(j, b, &here) || (0..j).any(|k| at(k, a, &here))),
                Node::WeakUntil(a, b) => {
                    positions.clone().any(|j| at(j, b, &here) && (0..j).all(|k| at(k, a, &here)))
                        || positions.clone().all(|j| at(j, a, &here))
                }
                Node::StrongRelease(a, b) => {
                    positions.clone().any(|j| at(j, a, &here) && at(j, b, &here) && (0..j).all(|k| at(k, b, &here)))
                }
            };
            here[index] = value;
        }
        here
    }
}

fn compile(formula: &Formula, atoms: &[String], nodes: &mut Vec<Node>) -> usize {
    let operand = |f: &Formula, nodes: &mut Vec<Node>| compile(f, atoms, nodes);
    let node = match formula {
        Formula::True => Node::True,
        Formula::False => Node::False,
        Formula::Last => Node::Last,
        Formula::Atom(name) => Node::Atom(atoms.iter().position(|a| a == name)),
        Formula::Not(a) => Node::Not(operand(a, nodes)),
        Formula::Next(a) => Node::Next(operand(a, nodes)),
        Formula::WeakNext(a) => Node::WeakNext(operand(a, nodes)),
        Formula::Eventually(a) => Node::Eventually(operand(a, nodes)),
        Formula::Always(a) => Node::Always(operand(a, nodes)),
        Formula::And(a, b)
        | Formula::Or(a, b)
        | Formula::Implies(a, b)
        | Formula::Iff(a, b)
        | Formula::Until(a, b)
        | Formula::Release(a, b)
        | Formula::WeakUntil(a, b)
        | Formula::StrongRelease(a, b) => {
            let (a, b) = (operand(a, nodes), operand(b, nodes));
            match formula {
                Formula::And(..) => Node::And(a, b),
                Formula::Or(..) => Node::Or(a, b),
                Formula::Implies(..) => Node::Implies(a, b),
                Formula::Iff(..) => Node::Iff(a, b),
                Formula::Until(..) => Node::Until(a, b),
                Formula::Release(..) => Node::Release(a, b),
                Formula::WeakUntil(..) => Node::WeakUntil(a, b),
                _ => Node::StrongRelease(a, b),
            }
        }
    };
    nodes.push(node);
    nodes.len() - 1
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ltlf::parse;

    fn holds(formula: &str, trace: &[&[&str]]) -> bool {
        let f = parse(formula).unwrap();
        let atoms: Vec<String> = f.atoms().into_iter().collect();
        let letters: Vec<Letter> = trace
            .iter()
            .map(|set| {
                set.iter().fold(Letter::EMPTY, |l, name| {
                    l.with(atoms.iter().position(|a| a == name).expect("atom of the formula"))
                })
            })
            .collect();
        Evaluator::new(&f, &atoms).holds(&letters)
    }

    #[test]
    fn next_is_strong_and_weak_next_is_weak_at_the_end() {
        assert!(!holds("X a", &[&["a"]]));
        assert!(holds("WX a", &[&["a"]]));
        assert!(holds("X a", &[&[], &["a"]]));
        assert!(!holds("WX a", &[&[], &[]]));
        assert!(holds("last", &[&[]]));
        assert!(!holds("last", &[&[], &[]]));
    }

    #[test]
    fn until_release_and_their_weak_and_strong_forms() {
        assert!(holds("a U b", &[&["a"], &["b"]]));
        assert!(!holds("a U b", &[&["a"], &["a"]]));
        assert!(holds("a W b", &[&["a"], &["a"]]));
        assert!(holds("a R b", &[&["b"], &["b"]]));
        assert!(!holds("a M b", &[&["b"], &["b"]]));
        assert!(holds("a M b", &[&["b"], &["a", "b"]]));
        assert!(holds("G a", &[&["a"]]) && !holds("G a", &[&["a"], &[]]));
        assert!(holds("F G c", &[&[], &["c"]]) && !holds("F G c", &[&["c"], &[]]));
    }

    #[test]
    fn the_empty_trace_satisfies_nothing() {
        let f = parse("true").unwrap();
        assert!(!Evaluator::new(&f, &[]).holds(&[]));
    }

    #[test]
    fn sequential_delivery_needs_a_then_b_then_c() {
        let f = "(G !d) & ((!c) U b) & ((!b) U a) & (F G c)";
        assert!(holds(f, &[&[], &["a"], &[], &["b"], &["c"]]));
        assert!(!holds(f, &[&["b"], &["a"], &["b"], &["c"]]));
        assert!(!holds(f, &[&["a"], &["b"], &["c"], &[]]));
        assert!(!holds(f, &[&["a"], &["b"], &["d"], &["c"]]));
    }
}
