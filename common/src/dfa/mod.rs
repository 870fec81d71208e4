//! Minimal deterministic finite automata of LTLf formulas.
//!
//! [`Dfa::from_formula`] builds the automaton over every letter of the formula's atoms;
//! [`Dfa::for_letters`] only over the letters a world can emit, which keeps large atom sets
//! cheap. Atoms are always ordered by name ([`atom_order`]). The automaton reads one letter
//! per trace position, starting before the first: it accepts exactly the non-empty traces
//! that satisfy the formula, so the initial state never accepts.

mod export;
mod minimize;
mod translate;

pub use export::{DfaJson, TransitionJson, guard_cover};
pub use translate::{MAX_DFA_TRANSITIONS, MAX_EXPLORED_STATES, MAX_OBLIGATIONS, MAX_TRANSLATION_WORK};

use crate::letter::{Letter, MAX_ATOMS};
use crate::ltlf::Formula;

/// Index of a DFA state.
pub type DfaState = u32;

/// The most atoms for which [`Dfa::from_formula`] enumerates every letter.
pub const MAX_FULL_ALPHABET_ATOMS: usize = 16;

/// Why a formula could not be translated.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TranslateError {
    #[error("the formula has {count} atoms; at most {MAX_ATOMS} are supported")]
    TooManyAtoms { count: usize },
    #[error(
        "the formula has {count} atoms, too many to enumerate all 2^{count} letters \
         (at most {MAX_FULL_ALPHABET_ATOMS}); build the automaton over the letters a world emits instead"
    )]
    AlphabetTooLarge { count: usize },
    #[error("atom `{atom}` is not in the automaton's atom list")]
    UnknownAtom { atom: String },
    #[error("the formula needs more than {MAX_OBLIGATIONS} distinct temporal obligations")]
    TooManyObligations,
    #[error(
        "the automaton grew past {states} states over {letters} letters before minimisation \
         (at most {MAX_EXPLORED_STATES} states and {MAX_DFA_TRANSITIONS} transitions are explored)"
    )]
    TooManyStates { states: usize, letters: usize },
    #[error("the translation took more than {MAX_TRANSLATION_WORK} steps; the formula is too large to translate")]
    TooMuchWork,
    #[error("the alphabet is empty")]
    EmptyAlphabet,
    #[error("not a complete DFA table: {reason}")]
    InvalidTable { reason: String },
}

/// A complete minimal DFA over a listed alphabet, states numbered breadth-first from the
/// initial state 0.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Dfa {
    atoms: Vec<String>,
    /// The alphabet, sorted; letter indices below refer to this list.
    letters: Vec<Letter>,
    initial: DfaState,
    accepting: Vec<bool>,
    /// Row-major `states × letters`.
    delta: Vec<DfaState>,
    accepting_sink: Option<DfaState>,
    rejecting_sink: Option<DfaState>,
}

/// The atom order every automaton of `formula` uses: its atoms sorted by name.
pub fn atom_order(formula: &Formula) -> Vec<String> {
    formula.atoms().into_iter().collect()
}

impl Dfa {
    /// The minimal DFA of `formula` over all `2^|atoms|` letters.
    pub fn from_formula(formula: &Formula) -> Result<Dfa, TranslateError> {
        let atoms = atom_order(formula);
        if atoms.len() > MAX_FULL_ALPHABET_ATOMS {
            return Err(TranslateError::AlphabetTooLarge { count: atoms.len() });
        }
        let letters = (0..1u64 << atoms.len()).map(Letter).collect();
        translate::translate(formula, atoms, letters)
    }

    /// The minimal DFA of `formula` over the given letters only (bitmasks over
    /// [`atom_order`]`(formula)`; duplicates are ignored).
    pub fn for_letters(formula: &Formula, letters: impl IntoIterator<Item = Letter>) -> Result<Dfa, TranslateError> {
        let atoms = atom_order(formula);
        let mut letters: Vec<Letter> = letters.into_iter().collect();
        letters.sort_unstable();
        letters.dedup();
        if letters.is_empty() {
            return Err(TranslateError::EmptyAlphabet);
        }
        translate::translate(formula, atoms, letters)
    }

    /// The minimal DFA equivalent to a complete one given as a table: `delta` is row-major
    /// `accepting.len() × letters.len()`, `letters` sorted bitmasks over `atoms`. For
    /// automata that come from elsewhere (another tool, a file).
    pub fn from_table(
        atoms: Vec<String>,
        letters: Vec<Letter>,
        initial: DfaState,
        accepting: Vec<bool>,
        delta: Vec<DfaState>,
    ) -> Result<Dfa, TranslateError> {
        let invalid = |reason: String| Err(TranslateError::InvalidTable { reason });
        if atoms.len() > MAX_ATOMS {
            return Err(TranslateError::TooManyAtoms { count: atoms.len() });
        }
        if letters.is_empty() {
            return Err(TranslateError::EmptyAlphabet);
        }
        if letters.windows(2).any(|w| w[0] >= w[1]) {
            return invalid("letters must be sorted and distinct".into());
        }
        if let Some(l) = letters.iter().find(|l| atoms.len() < 64 && l.0 >> atoms.len() != 0) {
            return invalid(format!("letter {:#b} uses bits beyond the {} atoms", l.0, atoms.len()));
        }
        let states = accepting.len();
        if delta.len() != states * letters.len() {
            return invalid(format!("{} transitions for {states} states × {} letters", delta.len(), letters.len()));
        }
        if initial as usize >= states || delta.iter().any(|&t| t as usize >= states) {
            return invalid("a state index is out of range".into());
        }
        minimize::minimize(atoms, letters, initial, accepting, delta, &mut translate::Work::default())
    }

    fn from_parts(
        atoms: Vec<String>,
        letters: Vec<Letter>,
        initial: DfaState,
        accepting: Vec<bool>,
        delta: Vec<DfaState>,
    ) -> Dfa {
        let width = letters.len();
        let sink = |want: bool| {
            (0..accepting.len())
                .find(|&q| accepting[q] == want && delta[q * width..(q + 1) * width].iter().all(|&t| t as usize == q))
        };
        let accepting_sink = sink(true).map(|q| q as DfaState);
        let rejecting_sink = sink(false).map(|q| q as DfaState);
        Dfa { atoms, letters, initial, accepting, delta, accepting_sink, rejecting_sink }
    }

    pub fn atoms(&self) -> &[String] {
        &self.atoms
    }

    /// The alphabet, sorted.
    pub fn letters(&self) -> &[Letter] {
        &self.letters
    }

    pub fn states(&self) -> usize {
        self.accepting.len()
    }

    pub fn initial(&self) -> DfaState {
        self.initial
    }

    pub fn is_accepting(&self, state: DfaState) -> bool {
        self.accepting[state as usize]
    }

    /// The accepting state no letter leaves, if any: once there, the task is done for good.
    pub fn accepting_sink(&self) -> Option<DfaState> {
        self.accepting_sink
    }

    /// The rejecting state no letter leaves, if any: once there, the task has failed for good.
    pub fn rejecting_sink(&self) -> Option<DfaState> {
        self.rejecting_sink
    }

    /// The index of `letter` in the alphabet, if it is in it.
    pub fn letter_index(&self, letter: Letter) -> Option<usize> {
        self.letters.binary_search(&letter).ok()
    }

    /// The successor of `state` on the letter with index `letter_index`.
    #[inline]
    pub fn step(&self, state: DfaState, letter_index: usize) -> DfaState {
        self.delta[state as usize * self.letters.len() + letter_index]
    }

    /// For every state, the fewest letters of the alphabet (a product's: those its world
    /// emits) that lead from it to an accepting state (0 for the accepting ones), or `None`
    /// where no word accepts.
    pub fn steps_to_acceptance(&self) -> Vec<Option<u32>> {
        let mut steps: Vec<Option<u32>> = self.accepting.iter().map(|&a| a.then_some(0)).collect();
        // Relaxed until nothing changes: at most one round per state.
        for _ in 0..self.states() {
            let mut changed = false;
            for q in 0..self.states() {
                let best = (0..self.letters.len()).filter_map(|l| steps[self.step(q as DfaState, l) as usize]).min();
                if let Some(next) = best.map(|b| b + 1)
                    && steps[q].is_none_or(|s| next < s)
                {
                    steps[q] = Some(next);
                    changed = true;
                }
            }
            if !changed {
                break;
            }
        }
        steps
    }

    /// The state after reading `trace` from the initial state, or `None` if some letter is
    /// outside the alphabet.
    pub fn run(&self, trace: &[Letter]) -> Option<DfaState> {
        trace.iter().try_fold(self.initial, |q, &letter| Some(self.step(q, self.letter_index(letter)?)))
    }

    /// Whether the automaton accepts `trace` (false for letters outside the alphabet).
    pub fn accepts(&self, trace: &[Letter]) -> bool {
        self.run(trace).is_some_and(|q| self.is_accepting(q))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ltlf::parse;

    fn dfa(s: &str) -> Dfa {
        Dfa::from_formula(&parse(s).unwrap()).unwrap()
    }

    #[test]
    fn eventually_has_two_states_and_an_accepting_sink() {
        let d = dfa("F a");
        assert_eq!(d.states(), 2);
        assert!(!d.is_accepting(d.initial()));
        assert_eq!(d.accepting_sink(), Some(1));
        assert_eq!(d.rejecting_sink(), None);
    }

    #[test]
    fn always_has_a_rejecting_sink() {
        let d = dfa("G a");
        // initial (rejects the empty trace), all-a so far (accepts), violated (sink).
        assert_eq!(d.states(), 3);
        let sink = d.rejecting_sink().expect("G a can be violated for good");
        assert_ne!(sink, d.initial());
        assert_eq!(d.run(&[Letter(0)]), Some(sink));
        assert!(d.accepts(&[Letter(1), Letter(1)]));
        assert!(!d.accepts(&[Letter(1), Letter(0), Letter(1)]));
    }

    #[test]
    fn steps_to_acceptance_count_the_targets_left() {
        // One atom at a time, as on a map where no cell holds two (with {a, b} one letter would do).
        let letters = [Letter(0), Letter(1), Letter(2), Letter(4)];
        let d = Dfa::for_letters(&parse("F (a & F b) & G !c").unwrap(), letters).unwrap();
        let steps = d.steps_to_acceptance();
        assert_eq!(steps[d.initial() as usize], Some(2), "a, then b");
        let after_a = d.run(&[Letter(1)]).unwrap();
        assert_eq!(steps[after_a as usize], Some(1));
        assert_eq!(steps[d.rejecting_sink().unwrap() as usize], None, "c was seen: nothing accepts");
    }

    #[test]
    fn true_accepts_every_non_empty_trace() {
        let d = dfa("true");
        assert_eq!(d.states(), 2);
        assert!(!d.accepts(&[]));
        assert!(d.accepts(&[Letter(0)]));
    }

    #[test]
    fn strong_next_needs_a_second_position() {
        let d = dfa("X true");
        assert!(!d.accepts(&[Letter(0)]));
        assert!(d.accepts(&[Letter(0), Letter(0)]));
        let d = dfa("WX false");
        assert!(d.accepts(&[Letter(0)]));
        assert!(!d.accepts(&[Letter(0), Letter(0)]));
        assert_eq!(dfa("last").states(), d.states());
    }

    #[test]
    fn sequential_delivery_automaton() {
        let d = dfa("(G !d) & ((!c) U b) & ((!b) U a) & (F G c)");
        assert_eq!(d.atoms(), ["a", "b", "c", "d"]);
        assert!(d.rejecting_sink().is_some());
        // a, then b, then c (bits: a=1, b=2, c=4, d=8).
        assert!(d.accepts(&[Letter(0), Letter(1), Letter(2), Letter(4)]));
        assert!(!d.accepts(&[Letter(1), Letter(2), Letter(4), Letter(0)]));
        assert!(!d.accepts(&[Letter(1), Letter(8), Letter(2), Letter(4)]));
    }

    #[test]
    fn from_table_minimizes_and_validates() {
        // Two equivalent accepting states for "F a" collapse into one.
        let atoms = vec!["a".to_string()];
        let letters = vec![Letter(0), Letter(1)];
        let d = Dfa::from_table(atoms.clone(), letters.clone(), 0, vec![false, true, true], vec![0, 1, 2, 2, 1, 1])
            .unwrap();
        assert_eq!(d, dfa("F a"));
        let e = Dfa::from_table(atoms, letters, 0, vec![false], vec![0, 5]).unwrap_err();
        assert!(matches!(e, TranslateError::InvalidTable { .. }));
    }

    #[test]
    fn restricted_alphabet_is_minimal_over_those_letters() {
        let f = parse("F (a & b)").unwrap();
        // A world that never shows a and b together: the task is impossible.
        let d = Dfa::for_letters(&f, [Letter(0), Letter(1), Letter(2)]).unwrap();
        assert_eq!(d.states(), 1);
        assert_eq!(d.rejecting_sink(), Some(0));
        assert_eq!(d.letter_index(Letter(3)), None);
        assert!(!d.accepts(&[Letter(3)]));
    }
}
