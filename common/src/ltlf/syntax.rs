//! The LTLf formula tree, as written by the user (no normalisation).

use std::collections::BTreeSet;
use std::fmt;

/// An LTLf formula. Derived operators are kept as written so that errors and printouts
/// speak the user's language; the translation normalises them.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub enum Formula {
    True,
    False,
    Atom(String),
    /// Holds exactly at the last position of the trace.
    Last,
    Not(Box<Formula>),
    And(Box<Formula>, Box<Formula>),
    Or(Box<Formula>, Box<Formula>),
    Implies(Box<Formula>, Box<Formula>),
    Iff(Box<Formula>, Box<Formula>),
    /// Strong next: there is a next position and it satisfies the operand.
    Next(Box<Formula>),
    /// Weak next: there is no next position, or it satisfies the operand.
    WeakNext(Box<Formula>),
    Eventually(Box<Formula>),
    Always(Box<Formula>),
    Until(Box<Formula>, Box<Formula>),
    Release(Box<Formula>, Box<Formula>),
    /// `a W b`: `a U b`, or `a` at every position.
    WeakUntil(Box<Formula>, Box<Formula>),
    /// `a M b`: `b U (a & b)`.
    StrongRelease(Box<Formula>, Box<Formula>),
}

impl Formula {
    /// The atoms the formula mentions, sorted by name.
    pub fn atoms(&self) -> BTreeSet<String> {
        let mut atoms = BTreeSet::new();
        self.visit(&mut |f| {
            if let Formula::Atom(name) = f {
                atoms.insert(name.clone());
            }
        });
        atoms
    }

    /// The operands of this node, left to right.
    pub fn children(&self) -> Vec<&Formula> {
        use Formula::*;
        match self {
            True | False | Atom(_) | Last => vec![],
            Not(a) | Next(a) | WeakNext(a) | Eventually(a) | Always(a) => vec![a],
            And(a, b)
            | Or(a, b)
            | Implies(a, b)
            | Iff(a, b)
            | Until(a, b)
            | Release(a, b)
            | WeakUntil(a, b)
            | StrongRelease(a, b) => vec![a, b],
        }
    }

    /// Calls `f` on every node, children before parents.
    pub fn visit<'a>(&'a self, f: &mut impl FnMut(&'a Formula)) {
        for child in self.children() {
            child.visit(f);
        }
        f(self);
    }

    /// Number of nodes in the tree.
    pub fn size(&self) -> usize {
        1 + self.children().iter().map(|c| c.size()).sum::<usize>()
    }
}

/// Prints the formula in this crate's own syntax, fully parenthesised, so that the
/// printed text parses back to the same tree.
impl fmt::Display for Formula {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use Formula::*;
        let binary = |f: &mut fmt::Formatter<'_>, op: &str, a: &Formula, b: &Formula| write!(f, "({a} {op} {b})");
        match self {
            True => write!(f, "true"),
            False => write!(f, "false"),
            Atom(name) => write!(f, "{name}"),
            Last => write!(f, "last"),
            Not(a) => write!(f, "!{a}"),
            Next(a) => write!(f, "X {a}"),
            WeakNext(a) => write!(f, "WX {a}"),
            Eventually(a) => write!(f, "F {a}"),
            Always(a) => write!(f, "G {a}"),
            And(a, b) => binary(f, "&", a, b),
            Or(a, b) => binary(f, "|", a, b),
            Implies(a, b) => binary(f, "->", a, b),
            Iff(a, b) => binary(f, "<->", a, b),
            Until(a, b) => binary(f, "U", a, b),
            Release(a, b) => binary(f, "R", a, b),
            WeakUntil(a, b) => binary(f, "W", a, b),
            StrongRelease(a, b) => binary(f, "M", a, b),
        }
    }
}
