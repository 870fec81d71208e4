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
//!
//! A legal formula can still need exponentially many states or terms, so a translation
//! is bounded: at most [`MAX_EXPLORED_STATES`] states before minimisation, at most
//! [`MAX_DFA_TRANSITIONS`] transitions, and at most [`MAX_TRANSLATION_WORK`] term pairs
//! combined; past a bound it is refused by name rather than left to run out of time or
//! memory.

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

/// The most automaton states a translation explores before minimising.
pub const MAX_EXPLORED_STATES: usize = 1 << 16;

/// The most transitions (states × letters) a translation tabulates before minimising.
pub const MAX_DFA_TRANSITIONS: usize = 1 << 24;

/// The most steps of its inner loops (terms combined, cubes compared, transitions
/// refined) a translation may take: about half a second here (9 ns a step). The paper's
/// formulas need at most about 50,000 (`learner bench translate`: under 0.5 ms).
pub const MAX_TRANSLATION_WORK: u64 = 1 << 26;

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
    unfolded: HashMap<NodeId, Symbolic>,
    /// The NNF of each subformula already translated, by address and polarity: `<->`
    /// translates both polarities of its operands, which would otherwise take time
    /// exponential in its nesting.
    normalised: HashMap<(*const Formula, bool), NodeId>,
    work: Work,
}

/// Builds the minimal DFA of `formula` over `letters`, each a bitmask over `atoms`
/// (which must contain every atom of the formula).
pub fn translate(formula: &Formula, atoms: Vec<String>, letters: Vec<Letter>) -> Result<Dfa, TranslateError> {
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
        normalised: HashMap::new(),
        work: Work::default(),
    };
    t.intern(Nnf::True);
    t.intern(Nnf::False);
    let root = t.nnf(formula, true)?;

    let mut states: Vec<Dnf> = vec![vec![t.obligation(root, true)?]];
    let mut index: HashMap<Dnf, u32> = HashMap::from([(states[0].clone(), 0)]);
    let mut delta: Vec<u32> = Vec::new();
    let mut next = 0;
    while next < states.len() {
        if states.len() > MAX_EXPLORED_STATES || states.len() * letters.len() > MAX_DFA_TRANSITIONS {
            return Err(TranslateError::TooManyStates { states: states.len(), letters: letters.len() });
        }
        let successors = t.successors(&states[next].clone())?;
        for &letter in &letters {
            let successor = on_letter(&successors, letter, &mut t.work)?;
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
    let accepting: Vec<bool> = states.iter().map(|s| s.iter().any(|&cube| cube & t.strong == 0)).collect();
    let mut work = std::mem::take(&mut t.work);
    minimize::minimize(atoms, letters, 0, accepting, delta, &mut work)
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
        let key = (formula as *const Formula, positive);
        if let Some(&id) = self.normalised.get(&key) {
            return Ok(id);
        }
        let id = self.normalise(formula, positive)?;
        self.normalised.insert(key, id);
        Ok(id)
    }

    fn normalise(&mut self, formula: &Formula, positive: bool) -> Result<NodeId, TranslateError> {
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
                if matches!(formula, F::And(..)) == p { self.and(a, b) } else { self.or(a, b) }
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
                if matches!(formula, F::Eventually(_)) == p { self.until(TRUE, a) } else { self.release(FALSE, a) }
            }
            F::Until(a, b) | F::Release(a, b) => {
                let (a, b) = (self.nnf(a, p)?, self.nnf(b, p)?);
                if matches!(formula, F::Until(..)) == p { self.until(a, b) } else { self.release(a, b) }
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

    /// What `node` owes, for every letter at once: terms pair letter literals with the
    /// obligations that remain when the current letter satisfies them.
    fn unfold(&mut self, node: NodeId) -> Result<Symbolic, TranslateError> {
        if let Some(terms) = self.unfolded.get(&node) {
            return Ok(terms.clone());
        }
        let only = |obligations: Cube| vec![Term { obligations, ..Term::TRUE }];
        let terms = match self.nodes[node as usize] {
            Nnf::True => vec![Term::TRUE],
            Nnf::False => vec![],
            Nnf::Literal { atom, positive: true } => vec![Term { positive: 1 << atom, ..Term::TRUE }],
            Nnf::Literal { atom, positive: false } => vec![Term { negative: 1 << atom, ..Term::TRUE }],
            Nnf::And(a, b) => {
                let (a, b) = (self.unfold(a)?, self.unfold(b)?);
                and(&a, &b, &mut self.work)?
            }
            Nnf::Or(a, b) => {
                let (a, b) = (self.unfold(a)?, self.unfold(b)?);
                or(&a, &b, &mut self.work)?
            }
            Nnf::Next(a) => only(self.obligation(a, true)?),
            Nnf::WeakNext(a) => only(self.obligation(a, false)?),
            Nnf::Until(a, b) => {
                let (a, b, next) = (self.unfold(a)?, self.unfold(b)?, only(self.obligation(node, true)?));
                let hold = and(&a, &next, &mut self.work)?;
                or(&b, &hold, &mut self.work)?
            }
            Nnf::Release(a, b) => {
                let (a, b, next) = (self.unfold(a)?, self.unfold(b)?, only(self.obligation(node, false)?));
                let released = or(&a, &next, &mut self.work)?;
                and(&b, &released, &mut self.work)?
            }
        };
        self.unfolded.insert(node, terms.clone());
        Ok(terms)
    }

    /// What `state` owes after the current letter, for every letter at once.
    fn successors(&mut self, state: &Dnf) -> Result<Symbolic, TranslateError> {
        let mut result: Symbolic = vec![];
        for &cube in state {
            let mut conjunction: Symbolic = vec![Term::TRUE];
            let mut bits = cube;
            while bits != 0 && !conjunction.is_empty() {
                let i = bits.trailing_zeros() as usize;
                bits &= bits - 1;
                let (node, _) = self.obligations[i];
                let unfolded = self.unfold(node)?;
                conjunction = and(&conjunction, &unfolded, &mut self.work)?;
            }
            result = or(&result, &conjunction, &mut self.work)?;
        }
        Ok(result)
    }
}

/// Work done so far, in steps of the translation's and minimisation's inner loops, against
/// [`MAX_TRANSLATION_WORK`].
#[derive(Default)]
pub(super) struct Work(u64);

impl Work {
    pub(super) fn charge(&mut self, steps: usize) -> Result<(), TranslateError> {
        self.0 = self.0.saturating_add(steps as u64);
        if self.0 > MAX_TRANSLATION_WORK {
            return Err(TranslateError::TooMuchWork);
        }
        Ok(())
    }
}

/// A conjunction of literals on the current letter and obligations on the next position.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
struct Term {
    obligations: Cube,
    positive: u64,
    negative: u64,
}

/// A DNF of terms; absorbed like [`Dnf`], but not canonical (literals interact).
type Symbolic = Vec<Term>;

impl Term {
    const TRUE: Term = Term { obligations: 0, positive: 0, negative: 0 };

    fn size(&self) -> u32 {
        self.obligations.count_ones() + self.positive.count_ones() + self.negative.count_ones()
    }

    /// Whether every conjunct of `self` is also in `other` (so `self` absorbs `other`).
    fn within(&self, other: &Term) -> bool {
        self.obligations & other.obligations == self.obligations
            && self.positive & other.positive == self.positive
            && self.negative & other.negative == self.negative
    }

    /// The conjunction, or `None` if it needs an atom both true and false.
    fn conjoin(self, other: Term) -> Option<Term> {
        let positive = self.positive | other.positive;
        let negative = self.negative | other.negative;
        (positive & negative == 0).then_some(Term {
            obligations: self.obligations | other.obligations,
            positive,
            negative,
        })
    }

    fn holds_on(&self, letter: Letter) -> bool {
        self.positive & !letter.0 == 0 && self.negative & letter.0 == 0
    }
}

/// The state reached on `letter`: the obligations of the terms that letter satisfies.
fn on_letter(successors: &Symbolic, letter: Letter, work: &mut Work) -> Result<Dnf, TranslateError> {
    work.charge(successors.len())?;
    absorb(
        successors.iter().filter(|t| t.holds_on(letter)).map(|t| t.obligations).collect(),
        |c| c.count_ones(),
        |a, b| a & b == *a,
        work,
    )
}

/// Sorts, deduplicates and drops every item that contains another (absorption).
fn absorb<T: Copy + Ord>(
    mut items: Vec<T>,
    size: impl Fn(&T) -> u32,
    within: impl Fn(&T, &T) -> bool,
    work: &mut Work,
) -> Result<Vec<T>, TranslateError> {
    work.charge(items.len())?;
    items.sort_by_key(|x| (size(x), *x));
    items.dedup();
    let mut kept: Vec<T> = Vec::with_capacity(items.len());
    for item in items {
        work.charge(kept.len())?;
        if !kept.iter().any(|k| within(k, &item)) {
            kept.push(item);
        }
    }
    kept.sort_unstable();
    Ok(kept)
}

fn or(a: &Symbolic, b: &Symbolic, work: &mut Work) -> Result<Symbolic, TranslateError> {
    absorb(a.iter().chain(b).copied().collect(), Term::size, Term::within, work)
}

fn and(a: &Symbolic, b: &Symbolic, work: &mut Work) -> Result<Symbolic, TranslateError> {
    work.charge(a.len().saturating_mul(b.len()))?;
    let pairs = a.iter().flat_map(|&x| b.iter().filter_map(move |&y| x.conjoin(y))).collect();
    absorb(pairs, Term::size, Term::within, work)
}
