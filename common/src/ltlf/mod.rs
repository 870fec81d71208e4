//! LTLf: linear temporal logic over non-empty finite traces (De Giacomo & Vardi, 2013).
//!
//! - [`syntax`]: the formula tree and its printer.
//! - [`parser`]: the Spot / LTLf2DFA surface syntax, with errors that point at the text.
//! - [`semantics`]: a direct evaluator of the semantics on a trace, the reference that
//!   the automaton translation is tested against.

pub mod parser;
pub mod semantics;
pub mod syntax;

pub use parser::{ParseError, parse};
pub use syntax::Formula;
