//! Trace letters: the set of atoms true at one position of a trace.
//!
//! Atoms are named by the formula; a [`Letter`] is a bitmask over the positions of an
//! ordered atom list (bit `i` set ⇔ `atoms[i]` holds). Every automaton and world agrees on
//! that order through the [`Dfa`](crate::dfa::Dfa) it was built for.

use std::fmt;

/// The most atoms one formula may use: a letter is a `u64` bitmask.
pub const MAX_ATOMS: usize = 64;

/// A set of atoms, as a bitmask over an ordered atom list.
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Letter(pub u64);

impl Letter {
    /// The letter where no atom holds.
    pub const EMPTY: Letter = Letter(0);

    /// Whether atom number `atom` holds in this letter.
    pub fn contains(self, atom: usize) -> bool {
        self.0 >> atom & 1 == 1
    }

    /// This letter with atom number `atom` added.
    pub fn with(self, atom: usize) -> Letter {
        Letter(self.0 | 1 << atom)
    }

    /// Renders the letter as `{a, b}` using the given atom names.
    pub fn display<'a>(self, atoms: &'a [String]) -> impl fmt::Display + 'a {
        LetterDisplay { letter: self, atoms }
    }
}

struct LetterDisplay<'a> {
    letter: Letter,
    atoms: &'a [String],
}

impl fmt::Display for LetterDisplay<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let names: Vec<&str> =
            (0..self.atoms.len()).filter(|&i| self.letter.contains(i)).map(|i| self.atoms[i].as_str()).collect();
        write!(f, "{{{}}}", names.join(", "))
    }
}
