//! LTLf → DFA by formula progression.
//!
//! The formula is put in negation normal form over `U`, `R`, `X`, `WX`, `&`, `|` and
//! literals, hash-consed so that equal subformulas share one id. A DFA state is what the
//! rest of the trace still owes: a positive Boolean combination of *obligations* "the next
//! position exists and satisfies ψ" (strong, from `X`, `U`) or "if there is a next position,
//! it satisfies ψ" (weak, from `WX`, `R`), kept as a minimal DNF, which is canonical for
//! positive formulas. Reading a letter replaces every obligation by the one-step unfolding
//! of its formula (`φ U ψ ≡ ψ | (φ & X(φ U ψ))`, `φ R ψ ≡ ψ & (φ | WX(φ R ψ))`); a state
//! accepts when the trace may end there, i.e. some cube holds only weak obligations. The
//! start state owes one strong obligation on the whole formula, so it rejects: traces are
//! non-empty. The reachable states are then minimised.

use super::{Dfa, TranslateError, minimize};
use crate::letter::{Letter, MAX_ATOMS};
use crate::ltlf::Formula;
use std::collections::HashMap;

/// Index of a hash-consed NNF node.
type NodeId = u32;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
enum Nnf {
    True,
    False,
    Literal { atom: usize, positive: bool },
    And(NodeId, NodeId),
    Or(NodeId, NodeId),
    Next(NodeId),
    WeakNext(NodeId),
    Until(NodeId, NodeId),
    Release(NodeId, NodeId),
}

/// The most distinct obligations a translation may track (a cube is a `u128`).
pub const MAX_OBLIGATIONS: usize = 128;

/// A conjunction of obligations, as a bit set over obligation indices.
type Cube = u128;
/// A minimal DNF over obligations: sorted, and no cube contains another. `[]` is false,
/// `[0]` is true.
type Dnf = Vec<Cube>;

const TRUE: NodeId = 0;
const FALSE: NodeId = 1;

struct Translator<'a> {
    atoms: &'a [String],
    nodes: Vec<Nnf>,
    ids: HashMap<Nnf, NodeId>,
    /// Obligation index → (node, strong).
    obligations: Vec<(NodeId, bool)>,
    obligation_ids: HashMap<(NodeId, bool), usize>,
    /// Bits of the strong obligations.
    strong: Cube,
    unfolded: HashMap<(NodeId, Letter), Dnf>,
}

/// Builds the minimal DFA of `formula` over `letters`, each a bitmask over `atoms`
/// (which must contain every atom of the formula).
pub fn translate(
    formula: &Formula,
    atoms: Vec<String>,
    letters: Vec<Letter>,
) -> Result<Dfa, TranslateError> {
    if atoms.len() > MAX_ATOMS {
        return Err(TranslateError::TooManyAtoms { count: atoms.len() });
    }
    let mut t = Translator {
        atoms: &atoms,
        nodes: Vec::new(),
        ids: HashMap::new(),
        obligations: Vec::new(),
        obligation_ids: HashMap::new(),
        strong: 0,
        unfolded: HashMap::new(),
    };
    t.intern(Nnf::True);
    t.intern(Nnf::False);
    let root = t.nnf(formula, true)?;

    let mut states: Vec<Dnf> = vec![vec![t.obligation(root, true)?]];
    let mut index: HashMap<Dnf, u32> = HashMap::from([(states[0].clone(), 0)]);
    let mut delta: Vec<u32> = Vec::new();
    let mut next = 0;
    while next < states.len() {
        let state = states[next].clone();
        for &letter in &letters {
            let successor = t.step(&state, letter)?;
            let id = match index.get(&successor) {
                Some(&id) => id,
                None => {
                    let id = states.len() as u32;
                    index.insert(successor.clone(), id);
                    states.push(successor);
                    id
                }
            };
            delta.push(id);
        }
        next += 1;
    }
    let accepting: Vec<bool> = states
        .iter()
        .map(|s| s.iter().any(|&cube| cube & t.strong == 0))
        .collect();
    Ok(minimize::minimize(atoms, letters, 0, accepting, delta))
}

impl Translator<'_> {
    fn intern(&mut self, node: Nnf) -> NodeId {
        if let Some(&id) = self.ids.get(&node) {
            return id;
        }
        let id = self.nodes.len() as NodeId;
        self.nodes.push(node);
        self.ids.insert(node, id);
        id
    }

    fn and(&mut self, a: NodeId, b: NodeId) -> NodeId {
        match (a, b) {
            (FALSE, _) | (_, FALSE) => FALSE,
            (TRUE, x) | (x, TRUE) => x,
            (a, b) if a == b => a,
            (a, b) => self.intern(Nnf::And(a.min(b), a.max(b))),
        }
    }

    fn or(&mut self, a: NodeId, b: NodeId) -> NodeId {
        match (a, b) {
            (TRUE, _) | (_, TRUE) => TRUE,
            (FALSE, x) | (x, FALSE) => x,
            (a, b) if a == b => a,
            (a, b) => self.intern(Nnf::Or(a.min(b), a.max(b))),
        }
    }

    fn until(&mut self, a: NodeId, b: NodeId) -> NodeId {
        match b {
            TRUE | FALSE => b,
            _ => self.intern(Nnf::Until(a, b)),
        }
    }

    fn release(&mut self, a: NodeId, b: NodeId) -> NodeId {
        match b {
            TRUE | FALSE => b,
            _ => self.intern(Nnf::Release(a, b)),
        }
    }

    /// The NNF of `formula` (of its negation when `positive` is false).
    fn nnf(&mut self, formula: &Formula, positive: bool) -> Result<NodeId, TranslateError> {
        use Formula as F;
        let p = positive;
        Ok(match formula {
            F::True => {
                if p {
                    TRUE
                } else {
                    FALSE
                }
            }
            F::False => {
                if p {
                    FALSE
                } else {
                    TRUE
                }
            }
            F::Atom(name) => {
                let atom = self
                    .atoms
                    .iter()
                    .position(|a| a == name)
                    .ok_or_else(|| TranslateError::UnknownAtom { atom: name.clone() })?;
                self.intern(Nnf::Literal { atom, positive: p })
            }
            // last ≡ WX false; ¬last ≡ X true.
            F::Last => {
                if p {
                    self.intern(Nnf::WeakNext(FALSE))
                } else {
                    self.intern(Nnf::Next(TRUE))
                }
            }
            F::Not(a) => self.nnf(a, !p)?,
            F::And(a, b) | F::Or(a, b) => {
                let (a, b) = (self.nnf(a, p)?, self.nnf(b, p)?);
                if matches!(formula, F::And(..)) == p {
                    self.and(a, b)
                } else {
                    self.or(a, b)
                }
            }
            F::Implies(a, b) => {
                // a -> b ≡ !a | b; its negation a & !b.
                let (a, b) = (self.nnf(a, !p)?, self.nnf(b, p)?);
                if p { self.or(a, b) } else { self.and(a, b) }
            }
            F::Iff(a, b) => {
                // a <-> b ≡ (a & b) | (!a & !b); its negation (a & !b) | (!a & b).
                let (a1, a0) = (self.nnf(a, true)?, self.nnf(a, false)?);
                let (b1, b0) = (self.nnf(b, p)?, self.nnf(b, !p)?);
                let (x, y) = (self.and(a1, b1), self.and(a0, b0));
                self.or(x, y)
            }
            F::Next(a) | F::WeakNext(a) => {
                let a = self.nnf(a, p)?;
                let strong = matches!(formula, F::Next(_)) == p;
                match (strong, a) {
                    (true, FALSE) => FALSE,
                    (false, TRUE) => TRUE,
                    (true, a) => self.intern(Nnf::Next(a)),
                    (false, a) => self.intern(Nnf::WeakNext(a)),
                }
            }
            // F a ≡ true U a; G a ≡ false R a; negation swaps them.
            F::Eventually(a) | F::Always(a) => {
                let a = self.nnf(a, p)?;
                if matches!(formula, F::Eventually(_)) == p {
                    self.until(TRUE, a)
                } else {
                    self.release(FALSE, a)
                }
            }
            F::Until(a, b) | F::Release(a, b) => {
                let (a, b) = (self.nnf(a, p)?, self.nnf(b, p)?);
                if matches!(formula, F::Until(..)) == p {
                    self.until(a, b)
                } else {
                    self.release(a, b)
                }
            }
            // a W b ≡ b R (b | a);  ¬(a W b) ≡ ¬a M ¬b ≡ ¬b U (¬a & ¬b).
            // a M b ≡ b U (a & b);  ¬(a M b) ≡ ¬a W ¬b ≡ ¬b R (¬b | ¬a).
            F::WeakUntil(a, b) | F::StrongRelease(a, b) => {
                let (a, b) = (self.nnf(a, p)?, self.nnf(b, p)?);
                if matches!(formula, F::WeakUntil(..)) == p {
                    let inner = self.or(b, a);
                    self.release(b, inner)
                } else {
                    let inner = self.and(a, b);
                    self.until(b, inner)
                }
            }
        })
    }

    /// The cube holding the single obligation (node, strong).
    fn obligation(&mut self, node: NodeId, strong: bool) -> Result<Cube, TranslateError> {
        let index = match self.obligation_ids.get(&(node, strong)) {
            Some(&i) => i,
            None => {
                let i = self.obligations.len();
                if i == MAX_OBLIGATIONS {
                    return Err(TranslateError::TooManyObligations);
                }
                self.obligations.push((node, strong));
                self.obligation_ids.insert((node, strong), i);
                if strong {
                    self.strong |= 1 << i;
                }
                i
            }
        };
        Ok(1 << index)
    }

    /// What `node` owes after reading `letter` at the current position.
    fn unfold(&mut self, node: NodeId, letter: Letter) -> Result<Dnf, TranslateError> {
        if let Some(dnf) = self.unfolded.get(&(node, letter)) {
            return Ok(dnf.clone());
        }
        let dnf = match self.nodes[node as usize] {
            Nnf::True => vec![0],
            Nnf::False => vec![],
            Nnf::Literal { atom, positive } => {
                if letter.contains(atom) == positive {
                    vec![0]
                } else {
                    vec![]
                }
            }
            Nnf::And(a, b) => and(&self.unfold(a, letter)?, &self.unfold(b, letter)?),
            Nnf::Or(a, b) => or(&self.unfold(a, letter)?, &self.unfold(b, letter)?),
            Nnf::Next(a) => vec![self.obligation(a, true)?],
            Nnf::WeakNext(a) => vec![self.obligation(a, false)?],
            Nnf::Until(a, b) => {
                let again = vec![self.obligation(node, true)?];
                let hold = and(&self.unfold(a, letter)?, &again);
                or(&self.unfold(b, letter)?, &hold)
            }
            Nnf::Release(a, b) => {
                let again = vec![self.obligation(node, false)?];
                let released = or(&self.unfold(a, letter)?, &again);
                and(&self.unfold(b, letter)?, &released)
            }
        };
        self.unfolded.insert((node, letter), dnf.clone());
        Ok(dnf)
    }

    /// The state after reading `letter`: every obligation of every cube discharged.
    fn step(&mut self, state: &Dnf, letter: Letter) -> Result<Dnf, TranslateError> {
        let mut result: Dnf = vec![];
        for &cube in state {
            let mut conjunction: Dnf = vec![0];
            let mut bits = cube;
            while bits != 0 && !conjunction.is_empty() {
                let i = bits.trailing_zeros() as usize;
                bits &= bits - 1;
                let (node, _) = self.obligations[i];
                conjunction = and(&conjunction, &self.unfold(node, letter)?);
            }
            result = or(&result, &conjunction);
        }
        Ok(result)
    }
}

/// Sorts, deduplicates and drops every cube that contains another (absorption).
fn minimal(mut cubes: Vec<Cube>) -> Dnf {
    cubes.sort_by_key(|c| (c.count_ones(), *c));
    cubes.dedup();
    let mut kept: Vec<Cube> = Vec::with_capacity(cubes.len());
    for cube in cubes {
        if !kept.iter().any(|&k| k & cube == k) {
            kept.push(cube);
        }
    }
    kept.sort_unstable();
    kept
}

fn or(a: &Dnf, b: &Dnf) -> Dnf {
    minimal(a.iter().chain(b).copied().collect())
}

fn and(a: &Dnf, b: &Dnf) -> Dnf {
    minimal(
        a.iter()
            .flat_map(|&x| b.iter().map(move |&y| x | y))
            .collect(),
    )
}
