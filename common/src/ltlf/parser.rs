//! Parser for the LTLf syntax users already write for Spot and LTLf2DFA.
//!
//! Atoms are `[a-z_][a-z0-9_]*`; constants `true`/`false` (`tt`/`ff`) and `last`;
//! operators, from tightest to loosest binding:
//!
//! | level | operators | associativity |
//! |---|---|---|
//! | unary | `!` `~`, `X` `X[!]` (strong next), `WX` `N` (weak next), `F`, `G` | prefix |
//! | temporal binary | `U`, `R`, `W` (weak until), `M` (strong release) | right |
//! | and | `&` `&&` | left |
//! | or | `\|` `\|\|` | left |
//! | implies | `->` `=>` | right |
//! | iff | `<->` `<=>` | left |
//!
//! Operators are upper case and atoms lower case, so `GFa` reads as `G F a` and `aUb` as
//! `a U b`, as in Spot.
//!
//! Formulas come from users and peers, so the parser's work is bounded: a formula is at
//! most [`MAX_FORMULA_BYTES`] long and nests at most [`MAX_FORMULA_DEPTH`] levels deep
//! (operators and parentheses alike). Every later walk of the tree (printing, translation,
//! semantics, dropping it) recurses no deeper than that.

use super::syntax::Formula;
use std::fmt;
use std::ops::Range;

/// How many characters of a long formula [`ParseError::render`] shows either side of the error.
pub const RENDER_CONTEXT: usize = 40;

/// A formula that does not parse, with the byte range of the offending text.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{message}")]
pub struct ParseError {
    pub message: String,
    /// Byte range in the parsed text.
    pub span: Range<usize>,
}

impl ParseError {
    fn new(message: impl Into<String>, span: Range<usize>) -> Self {
        ParseError { message: message.into(), span }
    }

    /// The column (0-based, in characters) where the error starts in `source`.
    pub fn column(&self, source: &str) -> usize {
        source[..self.span.start.min(source.len())].chars().count()
    }

    /// The message with the formula and a caret under the offending text:
    ///
    /// ```text
    /// expected a formula after `&`, found the end of the formula
    ///   F a &
    ///        ^
    /// ```
    ///
    /// A long formula is shown as a window of [`RENDER_CONTEXT`] characters either side of
    /// the error, with `…` where text was left out.
    pub fn render(&self, source: &str) -> String {
        let start = self.column(source);
        let width = source.get(self.span.clone()).map_or(1, |s| s.chars().count().max(1)).min(RENDER_CONTEXT);
        let chars = source.chars().count();
        let from = start.saturating_sub(RENDER_CONTEXT);
        let to = (start + width + RENDER_CONTEXT).min(chars);
        let (before, after) = (if from > 0 { "…" } else { "" }, if to < chars { "…" } else { "" });
        let shown: String = source.chars().skip(from).take(to - from).collect();
        let indent = " ".repeat(start - from + before.chars().count());
        format!("{}\n  {before}{shown}{after}\n  {indent}{}", self.message, "^".repeat(width))
    }
}

/// The longest formula text [`parse`] reads, in bytes.
pub const MAX_FORMULA_BYTES: usize = 64 * 1024;

/// The deepest formula tree [`parse`] accepts (`a` is one level, `a & b & c` three, `X X a`
/// three). Operators and parentheses open at once may be twice as many: the fully
/// parenthesised printout of a tree this deep has that many.
pub const MAX_FORMULA_DEPTH: usize = 100;

/// Parses an LTLf formula.
pub fn parse(source: &str) -> Result<Formula, ParseError> {
    if source.len() > MAX_FORMULA_BYTES {
        return Err(ParseError::new(
            format!("the formula is {} bytes long; at most {MAX_FORMULA_BYTES} are read", source.len()),
            0..0,
        ));
    }
    let tokens = lex(source)?;
    let mut parser = Parser { tokens, position: 0, source_len: source.len(), nesting: 0 };
    let (formula, _) = parser.expression(0)?;
    match parser.peek() {
        None => Ok(formula),
        Some(token) if token.kind == Kind::RightParen => Err(ParseError::new("unmatched `)`", token.span.clone())),
        Some(token) => Err(ParseError::new(
            format!("expected an operator or the end of the formula, found {}", token.kind),
            token.span.clone(),
        )),
    }
}

#[derive(Clone, Debug, PartialEq, Eq)]
enum Kind {
    Atom(String),
    True,
    False,
    Last,
    Not,
    Next,
    WeakNext,
    Eventually,
    Always,
    And,
    Or,
    Implies,
    Iff,
    Until,
    Release,
    WeakUntil,
    StrongRelease,
    LeftParen,
    RightParen,
}

impl fmt::Display for Kind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let text = match self {
            Kind::Atom(name) => return write!(f, "atom `{name}`"),
            Kind::True => "`true`",
            Kind::False => "`false`",
            Kind::Last => "`last`",
            Kind::Not => "`!`",
            Kind::Next => "`X`",
            Kind::WeakNext => "`WX`",
            Kind::Eventually => "`F`",
            Kind::Always => "`G`",
            Kind::And => "`&`",
            Kind::Or => "`|`",
            Kind::Implies => "`->`",
            Kind::Iff => "`<->`",
            Kind::Until => "`U`",
            Kind::Release => "`R`",
            Kind::WeakUntil => "`W`",
            Kind::StrongRelease => "`M`",
            Kind::LeftParen => "`(`",
            Kind::RightParen => "`)`",
        };
        f.write_str(text)
    }
}

#[derive(Clone, Debug)]
struct Token {
    kind: Kind,
    span: Range<usize>,
}

fn lex(source: &str) -> Result<Vec<Token>, ParseError> {
    let bytes = source.as_bytes();
    let mut tokens = Vec::new();
    let mut i = 0;
    while i < bytes.len() {
        let start = i;
        let rest = &source[i..];
        let symbol = [
            ("<->", Kind::Iff),
            ("<=>", Kind::Iff),
            ("->", Kind::Implies),
            ("=>", Kind::Implies),
            ("&&", Kind::And),
            ("||", Kind::Or),
            ("&", Kind::And),
            ("|", Kind::Or),
            ("!", Kind::Not),
            ("~", Kind::Not),
            ("(", Kind::LeftParen),
            (")", Kind::RightParen),
            ("X[!]", Kind::Next),
            ("WX", Kind::WeakNext),
        ]
        .into_iter()
        .find(|(text, _)| rest.starts_with(text));
        let c = rest.chars().next().expect("i < len");
        let kind = if let Some((text, kind)) = symbol {
            i += text.len();
            kind
        } else if c.is_whitespace() {
            i += c.len_utf8();
            continue;
        } else if c.is_ascii_lowercase() || c == '_' {
            while i < bytes.len() && (bytes[i].is_ascii_lowercase() || bytes[i].is_ascii_digit() || bytes[i] == b'_') {
                i += 1;
            }
            match &source[start..i] {
                "true" | "tt" => Kind::True,
                "false" | "ff" => Kind::False,
                "last" => Kind::Last,
                name => Kind::Atom(name.to_string()),
            }
        } else if c.is_ascii_uppercase() {
            i += 1;
            match c {
                'X' => Kind::Next,
                'N' => Kind::WeakNext,
                'F' => Kind::Eventually,
                'G' => Kind::Always,
                'U' => Kind::Until,
                'R' => Kind::Release,
                'W' => Kind::WeakUntil,
                'M' => Kind::StrongRelease,
                _ => {
                    return Err(ParseError::new(
                        format!(
                            "unknown operator `{c}`: operators are X WX N F G U R W M, \
                             atoms are lower case ([a-z_][a-z0-9_]*)"
                        ),
                        start..i,
                    ));
                }
            }
        } else {
            let hint = if c.is_ascii_digit() { ": atoms start with a lower-case letter or `_`" } else { "" };
            return Err(ParseError::new(format!("unexpected character `{c}`{hint}"), start..start + c.len_utf8()));
        };
        tokens.push(Token { kind, span: start..i });
    }
    Ok(tokens)
}

struct Parser {
    tokens: Vec<Token>,
    position: usize,
    source_len: usize,
    /// Operators and parentheses open around the current token.
    nesting: usize,
}

/// A parsed subformula with the depth of its tree (a leaf is 1).
type Parsed = (Formula, usize);

fn too_deep(span: Range<usize>) -> ParseError {
    ParseError::new(format!("the formula nests more than {MAX_FORMULA_DEPTH} levels deep"), span)
}

/// Binding power and right-associativity of a binary operator.
fn binary_power(kind: &Kind) -> Option<(u8, bool)> {
    Some(match kind {
        Kind::Iff => (1, false),
        Kind::Implies => (2, true),
        Kind::Or => (3, false),
        Kind::And => (4, false),
        Kind::Until | Kind::Release | Kind::WeakUntil | Kind::StrongRelease => (5, true),
        _ => return None,
    })
}

impl Parser {
    fn peek(&self) -> Option<&Token> {
        self.tokens.get(self.position)
    }

    fn advance(&mut self) -> Option<Token> {
        let token = self.tokens.get(self.position).cloned();
        self.position += 1;
        token
    }

    fn end_span(&self) -> Range<usize> {
        self.source_len..self.source_len
    }

    /// Parses what the operator or parenthesis at `opener` encloses, one level deeper: past
    /// twice [`MAX_FORMULA_DEPTH`] open levels the text is too deep. A level costs the
    /// parser at most three frames, so its recursion is bounded too.
    fn nested(
        &mut self,
        opener: &Range<usize>,
        parse: impl FnOnce(&mut Parser) -> Result<Parsed, ParseError>,
    ) -> Result<Parsed, ParseError> {
        self.nesting += 1;
        let parsed = if self.nesting > 2 * MAX_FORMULA_DEPTH { Err(too_deep(opener.clone())) } else { parse(self) };
        self.nesting -= 1;
        parsed
    }

    fn expression(&mut self, min_power: u8) -> Result<Parsed, ParseError> {
        let (mut lhs, mut depth) = self.unary()?;
        while let Some(token) = self.peek() {
            let Some((power, right_assoc)) = binary_power(&token.kind) else {
                break;
            };
            if power < min_power {
                break;
            }
            let op = self.advance().expect("peeked");
            let (rhs, rhs_depth) = self.operand_after(&op, if right_assoc { power } else { power + 1 })?;
            // A left-associative chain deepens the tree without deepening the recursion.
            depth = 1 + depth.max(rhs_depth);
            if depth > MAX_FORMULA_DEPTH {
                return Err(too_deep(op.span));
            }
            let (a, b) = (Box::new(lhs), Box::new(rhs));
            lhs = match op.kind {
                Kind::Iff => Formula::Iff(a, b),
                Kind::Implies => Formula::Implies(a, b),
                Kind::Or => Formula::Or(a, b),
                Kind::And => Formula::And(a, b),
                Kind::Until => Formula::Until(a, b),
                Kind::Release => Formula::Release(a, b),
                Kind::WeakUntil => Formula::WeakUntil(a, b),
                Kind::StrongRelease => Formula::StrongRelease(a, b),
                _ => unreachable!("binary_power accepted it"),
            };
        }
        Ok((lhs, depth))
    }

    /// Parses the operand that must follow `op`, naming `op` if it is missing.
    fn operand_after(&mut self, op: &Token, min_power: u8) -> Result<Parsed, ParseError> {
        match self.peek() {
            None => Err(ParseError::new(
                format!("expected a formula after {}, found the end of the formula", op.kind),
                self.end_span(),
            )),
            Some(_) => self.nested(&op.span, |parser| parser.expression(min_power)),
        }
    }

    fn unary(&mut self) -> Result<Parsed, ParseError> {
        let Some(token) = self.advance() else {
            return Err(ParseError::new("expected a formula, found the end of the formula", self.end_span()));
        };
        let wrap = |parser: &mut Parser, make: fn(Box<Formula>) -> Formula| {
            if parser.peek().is_none() {
                return Err(ParseError::new(
                    format!("expected a formula after {}, found the end of the formula", token.kind),
                    parser.end_span(),
                ));
            }
            let (operand, depth) = parser.nested(&token.span, Parser::unary)?;
            if depth + 1 > MAX_FORMULA_DEPTH {
                return Err(too_deep(token.span.clone()));
            }
            Ok((make(Box::new(operand)), depth + 1))
        };
        let leaf = |formula: Formula| Ok((formula, 1));
        match token.kind {
            Kind::Atom(ref name) => leaf(Formula::Atom(name.clone())),
            Kind::True => leaf(Formula::True),
            Kind::False => leaf(Formula::False),
            Kind::Last => leaf(Formula::Last),
            Kind::Not => wrap(self, Formula::Not),
            Kind::Next => wrap(self, Formula::Next),
            Kind::WeakNext => wrap(self, Formula::WeakNext),
            Kind::Eventually => wrap(self, Formula::Eventually),
            Kind::Always => wrap(self, Formula::Always),
            Kind::LeftParen => {
                let inner = self.nested(&token.span, |parser| parser.expression(0))?;
                match self.advance() {
                    Some(Token { kind: Kind::RightParen, .. }) => Ok(inner),
                    Some(other) => {
                        Err(ParseError::new(format!("expected `)` or an operator, found {}", other.kind), other.span))
                    }
                    None => Err(ParseError::new("unclosed `(`", token.span)),
                }
            }
            other => Err(ParseError::new(format!("expected a formula, found {other}"), token.span)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(s: &str) -> String {
        parse(s).unwrap_or_else(|e| panic!("{}", e.render(s))).to_string()
    }

    #[test]
    fn precedence_follows_spot() {
        assert_eq!(p("a | b & c"), "(a | (b & c))");
        assert_eq!(p("a & b U c"), "(a & (b U c))");
        assert_eq!(p("a -> b | c"), "(a -> (b | c))");
        assert_eq!(p("a <-> b -> c"), "(a <-> (b -> c))");
        assert_eq!(p("!a U b"), "(!a U b)");
        assert_eq!(p("F a & b"), "(F a & b)");
    }

    #[test]
    fn associativity() {
        assert_eq!(p("a U b U c"), "(a U (b U c))");
        assert_eq!(p("a -> b -> c"), "(a -> (b -> c))");
        assert_eq!(p("a & b & c"), "((a & b) & c)");
        assert_eq!(p("a <-> b <-> c"), "((a <-> b) <-> c)");
    }

    #[test]
    fn alternative_spellings() {
        assert_eq!(p("~a && b || tt"), "((!a & b) | true)");
        assert_eq!(p("a => b <=> ff"), "((a -> b) <-> false)");
        assert_eq!(p("X[!] a & N b & WX c"), "((X a & WX b) & WX c)");
        assert_eq!(p("GFa"), "G F a");
        assert_eq!(p("aUb"), "(a U b)");
        assert_eq!(p("a W b M c"), "(a W (b M c))");
    }

    #[test]
    fn two_letter_labels_are_atoms() {
        assert_eq!(p("F (tr & F (wt | or)) & G (! wt | br)"), "(F (tr & F (wt | or)) & G (!wt | br))");
        assert_eq!(p("last | x_1"), "(last | x_1)");
    }

    #[test]
    fn printed_formulas_parse_back() {
        for s in ["(G !d) & ((!c) U b) & ((!b) U a) & (F G c)", "a R X WX last", "!(a M b) W c"] {
            let f = parse(s).unwrap();
            assert_eq!(parse(&f.to_string()).unwrap(), f);
        }
    }

    #[test]
    fn errors_point_at_the_problem() {
        let e = parse("F a &").unwrap_err();
        assert_eq!(e.span, 5..5);
        assert!(e.message.contains("after `&`"), "{}", e.message);
        assert_eq!(e.render("F a &"), "expected a formula after `&`, found the end of the formula\n  F a &\n       ^");

        let e = parse("a & Q b").unwrap_err();
        assert_eq!(e.span, 4..5);
        assert!(e.message.contains("unknown operator `Q`"));

        let e = parse("(a U b").unwrap_err();
        assert_eq!((e.span.clone(), e.message.as_str()), (0..1, "unclosed `(`"));

        let e = parse("a b").unwrap_err();
        assert_eq!(e.span, 2..3);

        let e = parse("a )").unwrap_err();
        assert_eq!(e.message, "unmatched `)`");

        let e = parse("1a").unwrap_err();
        assert!(e.message.contains("lower-case"));

        let e = parse("").unwrap_err();
        assert_eq!(e.span, 0..0);

        let e = parse("a & é").unwrap_err();
        assert_eq!(e.column("a & é"), 4);
        assert!(e.render("a & é").ends_with("\n      ^"));
    }

    /// Depth of a parsed tree, by an explicit stack (the tree may be as deep as allowed).
    fn depth(f: &Formula) -> usize {
        let mut deepest = 0;
        let mut stack = vec![(f, 1)];
        while let Some((f, d)) = stack.pop() {
            deepest = deepest.max(d);
            stack.extend(f.children().into_iter().map(|c| (c, d + 1)));
        }
        deepest
    }

    #[test]
    fn nesting_is_refused_past_the_limit_in_every_shape() {
        let at_limit = MAX_FORMULA_DEPTH;
        // A shape's name, and its text nesting n levels deep.
        type Shape = (&'static str, fn(usize) -> String);
        let shapes: [Shape; 5] = [
            ("prefix operators", |n| format!("{}a", "X ".repeat(n - 1))),
            ("parentheses", |n| format!("{}a{}", "(".repeat(n - 1), ")".repeat(n - 1))),
            ("a left-associative chain", |n| vec!["a"; n].join(" & ")),
            ("a right-associative chain", |n| vec!["a"; n].join(" U ")),
            ("negated parentheses", |n| format!("{}a{}", "!(".repeat(n / 2), ")".repeat(n / 2))),
        ];
        for (shape, make) in shapes {
            let fits = make(at_limit);
            let parsed = parse(&fits).unwrap_or_else(|e| panic!("{shape} at the limit: {}", e.message));
            assert!(depth(&parsed) <= MAX_FORMULA_DEPTH, "{shape}");
            for over in [2 * at_limit + 2, 10_000] {
                let e = parse(&make(over)).expect_err(shape);
                assert!(e.message.contains("nests more than 100 levels"), "{shape}: {}", e.message);
            }
        }
    }

    #[test]
    fn a_tree_one_level_past_the_limit_is_refused_and_its_printout_at_the_limit_parses_back() {
        let over = format!("{}a", "X ".repeat(MAX_FORMULA_DEPTH));
        assert!(parse(&over).is_err());
        // Each right operand of a printed binary node opens a parenthesis and an operator.
        let mut deep = "a".to_string();
        for _ in 1..MAX_FORMULA_DEPTH {
            deep = format!("a & ({deep})");
        }
        let parsed = parse(&deep).unwrap();
        assert_eq!(depth(&parsed), MAX_FORMULA_DEPTH);
        assert_eq!(parse(&parsed.to_string()), Ok(parsed));
    }

    #[test]
    fn a_deep_subformula_under_a_prefix_operator_is_refused_at_the_operator() {
        let inner = vec!["a"; MAX_FORMULA_DEPTH].join(" & ");
        let source = format!("G ({inner})");
        let e = parse(&source).unwrap_err();
        assert_eq!(e.span, 0..1, "{}", e.message);
    }

    #[test]
    fn overlong_text_is_refused_before_it_is_read() {
        let source = format!("a{}", " | a".repeat(MAX_FORMULA_BYTES / 4));
        let e = parse(&source).unwrap_err();
        assert!(e.message.contains("at most 65536"), "{}", e.message);
    }

    #[test]
    fn a_long_formula_is_rendered_as_a_window_around_the_error() {
        let source = format!("{}a & Q b{}", "a & ".repeat(200), " & a".repeat(200));
        let e = parse(&source).unwrap_err();
        let rendered = e.render(&source);
        let lines: Vec<&str> = rendered.lines().collect();
        assert!(lines[1].len() < 2 * RENDER_CONTEXT + 12, "{rendered}");
        assert!(lines[1].starts_with("  …") && lines[1].ends_with('…'), "{rendered}");
        let caret = lines[2].find('^').expect("a caret");
        assert_eq!(lines[1].chars().nth(caret), Some('Q'), "{rendered}");
    }
}
