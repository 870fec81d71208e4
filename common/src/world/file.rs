//! Case files: an ASCII map plus TOML, validated with errors that name the file, line and
//! column. docs/formats.md is the user-facing description; in short:
//!
//! ```toml
//! name = "sequential_delivery_1"
//! formula = "(G !d) & ((!c) U b) & ((!b) U a) & (F G c)"
//! horizon = 50                 # T: trajectories of T states, at most T - 1 moves
//! slip = 0.8                   # probability the intended move happens (the paper's p)
//! semantics = "first-acceptance"
//! map = """
//! . . a . .
//! . # . # .
//! c . . . .
//! d . b . .
//! """
//! [legend]
//! a = "a"
//! b = "b"
//! c = { labels = ["c"], trap = true }
//! d = "d"
//! ```

use super::{CellSpec, Motion, Mover, Unlock, World};
use crate::letter::MAX_ATOMS;
use crate::ltlf::{self, Formula};
use crate::product::Semantics;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::ops::Range;
use std::path::Path;
use toml::Spanned;

/// The most unlock-progress combinations a world may have (each multiplies the world's states).
pub const MAX_PROGRESS_STATES: u64 = 4096;

/// The longest case file read, in bytes (a 1000 × 1000 map is about 2 MB).
pub const MAX_CASE_BYTES: usize = 16 << 20;

/// The most cells a map may have.
pub const MAX_MAP_CELLS: usize = 1 << 20;

/// The longest horizon a case may ask for, in states.
pub const MAX_HORIZON: usize = 1 << 16;

/// The most world states (cells × unlock progress) a world may have.
pub const MAX_WORLD_STATES: u64 = 1 << 24;

/// A horizon as given (a file's value, a flag, a setting), if it is one: at least 1 and at
/// most [`MAX_HORIZON`] states. The error says why not, for the caller to prefix with where.
pub fn horizon_in_range(horizon: i64) -> Result<usize, String> {
    match usize::try_from(horizon) {
        Ok(t) if (1..=MAX_HORIZON).contains(&t) => Ok(t),
        _ if horizon < 1 => Err(format!("{horizon}: a horizon counts the states of a trajectory and is at least 1")),
        _ => Err(format!("{horizon}: a horizon is at most {MAX_HORIZON} states")),
    }
}

/// A validated case study: a world, a formula, a horizon and how success is judged.
#[derive(Clone, Debug)]
pub struct Case {
    pub name: String,
    pub description: String,
    /// The formula as written in the file.
    pub formula_text: String,
    pub formula: Formula,
    pub world: World,
    /// T: a trajectory has T states, so at most T − 1 moves.
    pub horizon: usize,
    pub semantics: Semantics,
    pub paper: PaperReference,
    /// The file's text, so that the case can travel to another process unchanged.
    pub source: String,
}

/// What the paper did with this case, for reports that line up with its figures.
#[derive(Clone, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PaperReference {
    /// The trajectory lengths its figures sweep (stochastic case).
    #[serde(default)]
    pub horizons: Vec<usize>,
    /// The horizon within which it claims the deterministic case is solved.
    pub deterministic_horizon: Option<usize>,
    /// Where in the paper the case comes from.
    #[serde(default)]
    pub section: String,
}

/// A case file that cannot be used, located as precisely as the problem allows.
#[derive(Debug, thiserror::Error)]
pub enum CaseError {
    #[error("{path}: cannot read: {reason}")]
    Read { path: String, reason: std::io::Error },
    /// `path:line:column: message`; line and column are 1-based.
    #[error("{path}:{line}:{column}: {message}")]
    Invalid { path: String, line: usize, column: usize, message: String },
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCase {
    name: Option<String>,
    #[serde(default)]
    description: String,
    formula: Spanned<String>,
    horizon: Spanned<i64>,
    slip: Spanned<f64>,
    #[serde(default)]
    semantics: Semantics,
    map: Spanned<String>,
    #[serde(default)]
    legend: BTreeMap<String, Spanned<toml::Value>>,
    starts: Option<Spanned<toml::Value>>,
    #[serde(default)]
    unlock: Vec<Spanned<RawUnlock>>,
    #[serde(default)]
    mover: Vec<Spanned<RawMover>>,
    #[serde(default)]
    paper: PaperReference,
}

/// A `[[mover]]` entry: see docs/formats.md.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMover {
    label: String,
    /// A map symbol (its cells) or a list of [row, col] pairs.
    start: toml::Value,
    #[serde(default = "random_walk")]
    motion: String,
    stay: Option<f64>,
    waypoints: Option<toml::Value>,
    step: Option<f64>,
}

fn random_walk() -> String {
    "random-walk".into()
}

/// A random walker's probability of standing still, unless the file says.
pub const DEFAULT_STAY: f64 = 0.2;
/// A patrol's probability of taking its path's next move, unless the file says.
pub const DEFAULT_STEP: f64 = 0.9;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawUnlock {
    label: String,
    on: String,
    after: Vec<String>,
    then: String,
}

/// Where the text of a string value starts in the file, when it is written plainly
/// (no escapes), so that positions inside it map to file positions.
fn string_origin(source: &str, span: &Range<usize>, content: &str) -> Option<usize> {
    let raw = source.get(span.clone())?;
    for delimiter in ["\"\"\"", "'''", "\"", "'"] {
        if let Some(inner) = raw.strip_prefix(delimiter).and_then(|r| r.strip_suffix(delimiter)) {
            let skip = if delimiter.len() == 3 {
                if inner.starts_with("\r\n") {
                    2
                } else if inner.starts_with('\n') {
                    1
                } else {
                    0
                }
            } else {
                0
            };
            return (&inner[skip..] == content).then_some(span.start + delimiter.len() + skip);
        }
    }
    None
}

struct Located<'a> {
    path: &'a str,
    source: &'a str,
}

impl Located<'_> {
    fn at(&self, offset: usize, message: impl Into<String>) -> CaseError {
        let before = &self.source[..offset.min(self.source.len())];
        let line = before.matches('\n').count() + 1;
        let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
        CaseError::Invalid { path: self.path.to_string(), line, column, message: message.into() }
    }

    /// An error at byte `offset` inside the string value spanned by `span`, or at the
    /// value itself when the string's text cannot be mapped.
    fn inside(&self, span: &Range<usize>, content: &str, offset: usize, message: impl Into<String>) -> CaseError {
        match string_origin(self.source, span, content) {
            Some(origin) => self.at(origin + offset, message),
            None => self.at(span.start, message),
        }
    }
}

fn is_atom_name(name: &str) -> bool {
    let mut chars = name.chars();
    chars.next().is_some_and(|c| c.is_ascii_lowercase() || c == '_')
        && chars.all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
        && !matches!(name, "true" | "false" | "tt" | "ff" | "last")
}

/// A legend entry: the labels of a map symbol and whether its cells are traps.
struct Symbol {
    labels: Vec<String>,
    trap: bool,
}

fn legend_entry(key: &str, value: &Spanned<toml::Value>, at: &Located) -> Result<Symbol, CaseError> {
    let here = |message: String| at.at(value.span().start, format!("legend.{key}: {message}"));
    let label_list = |v: &toml::Value| -> Result<Vec<String>, CaseError> {
        let names: Vec<String> = match v {
            toml::Value::String(s) => vec![s.clone()],
            toml::Value::Array(items) => items
                .iter()
                .map(|i| i.as_str().map(String::from).ok_or_else(|| here("labels must be strings".into())))
                .collect::<Result<_, _>>()?,
            _ => {
                return Err(here("expected a label, a list of labels, or { labels = [...], trap = true }".into()));
            }
        };
        for name in &names {
            if !is_atom_name(name) {
                return Err(here(format!(
                    "`{name}` cannot be a label: labels are formula atoms, [a-z_][a-z0-9_]* and not a keyword"
                )));
            }
        }
        Ok(names)
    };
    match value.get_ref() {
        toml::Value::Table(table) => {
            if let Some(unknown) = table.keys().find(|k| !matches!(k.as_str(), "labels" | "trap")) {
                return Err(here(format!("unknown key `{unknown}`, expected `labels` or `trap`")));
            }
            let labels = table.get("labels").map(label_list).transpose()?.unwrap_or_default();
            let trap = match table.get("trap") {
                None => false,
                Some(toml::Value::Boolean(b)) => *b,
                Some(_) => return Err(here("`trap` must be true or false".into())),
            };
            Ok(Symbol { labels, trap })
        }
        toml::Value::Array(items) if items.len() > MAX_ATOMS => {
            Err(here(format!("{} labels; a cell has at most {MAX_ATOMS}", items.len())))
        }
        other => Ok(Symbol { labels: label_list(other)?, trap: false }),
    }
}

impl Case {
    /// Reads and validates a case file.
    pub fn load(path: impl AsRef<Path>) -> Result<Case, CaseError> {
        use std::io::Read;
        let path = path.as_ref();
        let unreadable = |reason| CaseError::Read { path: path.display().to_string(), reason };
        let mut text = String::new();
        // One byte past the limit is enough to know the file is too long.
        std::fs::File::open(path)
            .and_then(|file| file.take(MAX_CASE_BYTES as u64 + 1).read_to_string(&mut text))
            .map_err(unreadable)?;
        let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        Case::parse(&text, &path.display().to_string(), &stem)
    }

    /// Validates a case file's text; `path` names it in errors, `default_name` is the
    /// case's name when the file has none.
    pub fn parse(text: &str, path: &str, default_name: &str) -> Result<Case, CaseError> {
        let at = Located { path, source: text };
        if text.len() > MAX_CASE_BYTES {
            return Err(at.at(MAX_CASE_BYTES, format!("the file is longer than {MAX_CASE_BYTES} bytes")));
        }
        let raw: RawCase = toml::from_str(text).map_err(|e| {
            let offset = e.span().map_or(0, |s| s.start);
            at.at(offset, e.message().trim_end().to_string())
        })?;

        // Legend.
        let mut labels: Vec<String> = Vec::new();
        let label_id = |name: &str, labels: &mut Vec<String>| match labels.iter().position(|l| l == name) {
            Some(i) => i,
            None => {
                labels.push(name.to_string());
                labels.len() - 1
            }
        };
        let mut symbols: BTreeMap<&str, (Vec<usize>, bool)> = BTreeMap::new();
        for (key, value) in &raw.legend {
            if key == "#" || key == "." || key.chars().any(char::is_whitespace) || key.is_empty() {
                return Err(at.at(
                    value.span().start,
                    format!("legend: `{key}` cannot be a map symbol (`#` is a wall, `.` free)"),
                ));
            }
            let symbol = legend_entry(key, value, &at)?;
            let ids = symbol.labels.iter().map(|l| label_id(l, &mut labels)).collect();
            if labels.len() > MAX_ATOMS {
                return Err(at.at(value.span().start, format!("legend: more than {MAX_ATOMS} distinct labels")));
            }
            symbols.insert(key.as_str(), (ids, symbol.trap));
        }

        // Unlock rules.
        let mut unlocks = Vec::new();
        for rule in &raw.unlock {
            let r = rule.get_ref();
            let here = |m: String| at.at(rule.span().start, format!("unlock: {m}"));
            for name in std::iter::once(&r.label).chain([&r.on, &r.then]).chain(&r.after) {
                if !is_atom_name(name) {
                    return Err(here(format!("`{name}` is not a label name")));
                }
            }
            let known = |name: &String| labels.contains(name);
            if let Some(missing) = std::iter::once(&r.on).chain(&r.after).chain([&r.then]).find(|n| !known(n)) {
                return Err(here(format!("label `{missing}` is on no legend entry")));
            }
            if r.after.is_empty() || r.after.len() > 8 {
                return Err(here("`after` needs 1 to 8 labels".into()));
            }
            let label = label_id(&r.label, &mut labels);
            let on = label_id(&r.on, &mut labels);
            let then = label_id(&r.then, &mut labels);
            let after = r.after.iter().map(|n| label_id(n, &mut labels)).collect();
            unlocks.push(Unlock { label, on, after, then });
        }
        let progress_states = unlocks.iter().try_fold(1u64, |n, u: &Unlock| n.checked_mul((1u64 << u.after.len()) + 1));
        if progress_states.is_none_or(|n| n > MAX_PROGRESS_STATES) {
            let offset = raw.unlock.first().map_or(0, |r| r.span().start);
            return Err(at.at(
                offset,
                format!("unlock: the rules allow too many progress combinations (at most {MAX_PROGRESS_STATES})"),
            ));
        }
        if labels.len() > MAX_ATOMS {
            return Err(at.at(0, format!("{} labels; at most {MAX_ATOMS} are supported", labels.len())));
        }

        // Movers' labels (placed on the map below).
        let mover_labels: Vec<usize> = raw
            .mover
            .iter()
            .enumerate()
            .map(|(i, m)| {
                let name = &m.get_ref().label;
                if !is_atom_name(name) {
                    return Err(at.at(m.span().start, format!("mover[{i}].label: `{name}` is not a label name")));
                }
                Ok(label_id(name, &mut labels))
            })
            .collect::<Result<_, _>>()?;

        // Map.
        let map = raw.map.get_ref();
        let map_span = raw.map.span();
        let mut rows: Vec<Vec<(usize, &str)>> = Vec::new();
        let (mut line_start, mut tokens_seen) = (0, 0);
        for line in map.split_inclusive('\n') {
            let content = line.trim_end_matches(['\n', '\r']);
            let mut tokens = Vec::new();
            let mut offset = 0;
            for token in content.split(' ') {
                if !token.is_empty() {
                    tokens.push((line_start + offset, token));
                }
                offset += token.len() + 1;
            }
            if content.contains('\t') {
                let tab = line_start + content.find('\t').expect("contains");
                return Err(at.inside(&map_span, map, tab, "map: separate symbols with spaces, not tabs"));
            }
            tokens_seen += tokens.len();
            rows.push(tokens);
            if tokens_seen > MAX_MAP_CELLS {
                return Err(at.inside(&map_span, map, line_start, format!("map: more than {MAX_MAP_CELLS} cells")));
            }
            line_start += line.len();
        }
        while rows.last().is_some_and(Vec::is_empty) {
            rows.pop();
        }
        let first_row = rows.iter().position(|r| !r.is_empty()).unwrap_or(rows.len());
        let rows: Vec<_> = rows.split_off(first_row);
        if rows.is_empty() {
            return Err(at.at(map_span.start, "map: the map is empty"));
        }
        let cols = rows[0].len();
        let mut cells = Vec::with_capacity(rows.len() * cols);
        let tokens: Vec<&str> = rows.iter().flatten().map(|&(_, token)| token).collect();
        for (r, row) in rows.iter().enumerate() {
            if row.len() != cols {
                let offset = row.first().map_or_else(|| line_offset(map, first_row + r), |t| t.0);
                return Err(at.inside(
                    &map_span,
                    map,
                    offset,
                    format!("map: row {r} has {} cells but row 0 has {cols}", row.len()),
                ));
            }
            for &(offset, token) in row {
                let cell = match token {
                    "#" => CellSpec { wall: true, ..CellSpec::default() },
                    "." => CellSpec::default(),
                    symbol => match symbols.get(symbol) {
                        Some((ids, trap)) => CellSpec { wall: false, trap: *trap, labels: ids.clone() },
                        None => {
                            let known: Vec<&str> = symbols.keys().copied().take(20).collect();
                            return Err(at.inside(
                                &map_span,
                                map,
                                offset,
                                format!(
                                    "map: unknown symbol `{symbol}`: not `#`, `.` or a [legend] key ({})",
                                    if known.is_empty() { "the legend is empty".into() } else { known.join(", ") }
                                ),
                            ));
                        }
                    },
                };
                cells.push(cell);
            }
        }
        let rows_count = rows.len();
        let progress_states = progress_states.expect("checked above");
        if cells.len() as u64 * progress_states > MAX_WORLD_STATES {
            return Err(at.at(
                map_span.start,
                format!(
                    "map: {} cells × {progress_states} unlock combinations is more than {MAX_WORLD_STATES} world states",
                    cells.len()
                ),
            ));
        }

        // Dynamics, horizon.
        let slip = *raw.slip.get_ref();
        if !(0.0..=1.0).contains(&slip) {
            return Err(at.at(raw.slip.span().start, format!("slip: {slip} is not a probability in [0, 1]")));
        }
        let horizon = horizon_in_range(*raw.horizon.get_ref())
            .map_err(|e| at.at(raw.horizon.span().start, format!("horizon: {e}")))?;

        // Starts.
        let starts = match &raw.starts {
            None => default_starts(&cells),
            Some(spec) => parse_starts(spec, &cells, rows_count, cols, &at)?,
        };

        // Formula.
        let formula_text = raw.formula.get_ref();
        let formula_span = raw.formula.span();
        let formula = ltlf::parse(formula_text).map_err(|e| {
            at.inside(&formula_span, formula_text, e.span.start, format!("formula: {}", e.render(formula_text)))
        })?;
        for atom in formula.atoms() {
            if !labels.contains(&atom) {
                let offset = find_word(formula_text, &atom).unwrap_or(0);
                return Err(at.inside(
                    &formula_span,
                    formula_text,
                    offset,
                    format!(
                        "formula: atom `{atom}` is no label of this world (labels: {}); \
                         a label that no cell shows can be declared with an unused [legend] entry",
                        labels.join(", ")
                    ),
                ));
            }
        }

        let paper_horizons = raw.paper.horizons.iter().chain(&raw.paper.deterministic_horizon);
        if let Some(bad) = paper_horizons.into_iter().find(|&&t| !(1..=MAX_HORIZON).contains(&t)) {
            let offset = text.find("[paper]").unwrap_or(0);
            return Err(at.at(offset, format!("paper: horizon {bad} must be at least 1 and at most {MAX_HORIZON}")));
        }

        let mut movers = Vec::new();
        for (i, (entry, &label)) in raw.mover.iter().zip(&mover_labels).enumerate() {
            let here = |m: String| at.at(entry.span().start, format!("mover[{i}].{m}"));
            movers.push(parse_mover(entry.get_ref(), label, &tokens, rows_count, cols).map_err(here)?);
        }
        let world = World::new(rows_count, cols, cells, labels, unlocks, slip, starts).with_movers(movers).map_err(
            |(i, e)| {
                at.at(raw.mover[i].span().start, format!("mover[{i}] (label `{}`): {e}", raw.mover[i].get_ref().label))
            },
        )?;
        Ok(Case {
            name: raw.name.unwrap_or_else(|| default_name.to_string()),
            description: raw.description,
            formula_text: formula_text.clone(),
            formula,
            world,
            horizon,
            semantics: raw.semantics,
            paper: raw.paper,
            source: text.to_string(),
        })
    }
}

fn line_offset(text: &str, line: usize) -> usize {
    text.split_inclusive('\n').take(line).map(str::len).sum()
}

/// The byte offset of `word` as a whole atom in `text`.
fn find_word(text: &str, word: &str) -> Option<usize> {
    let is_atom_char = |c: char| c.is_ascii_alphanumeric() || c == '_';
    text.match_indices(word).map(|(i, _)| i).find(|&i| {
        !text[..i].chars().next_back().is_some_and(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
            && !text[i + word.len()..].chars().next().is_some_and(is_atom_char)
    })
}

/// The paper's starts: free cells that are neither traps nor labeled.
fn default_starts(cells: &[CellSpec]) -> Vec<usize> {
    (0..cells.len()).filter(|&i| !cells[i].wall && !cells[i].trap && cells[i].labels.is_empty()).collect()
}

fn parse_starts(
    spec: &Spanned<toml::Value>,
    cells: &[CellSpec],
    rows: usize,
    cols: usize,
    at: &Located,
) -> Result<Vec<usize>, CaseError> {
    let here = |m: String| at.at(spec.span().start, format!("starts: {m}"));
    let shape = "expected \"free-unlabeled\" or a list of [row, col] pairs";
    match spec.get_ref() {
        toml::Value::String(s) if s == "free-unlabeled" => Ok(default_starts(cells)),
        toml::Value::Array(items) => {
            let starts = cell_list(items, rows, cols, false).map_err(|m| here(m.unwrap_or_else(|| shape.into())))?;
            if let Some(&wall) = starts.iter().find(|&&cell| cells[cell].wall) {
                return Err(here(format!("[{}, {}] is a wall", wall / cols, wall % cols)));
            }
            Ok(starts)
        }
        _ => Err(here(shape.into())),
    }
}

/// The cells of a list of [row, col] pairs, each once, in the order given; `keep_repeats`
/// keeps a cell listed twice (a patrol may pass one waypoint twice). The error is `None`
/// where the list is not a list of pairs at all.
fn cell_list(
    items: &[toml::Value],
    rows: usize,
    cols: usize,
    keep_repeats: bool,
) -> Result<Vec<usize>, Option<String>> {
    let (mut listed, mut seen) = (Vec::new(), vec![false; rows * cols]);
    for item in items {
        let pair = item.as_array().filter(|p| p.len() == 2).ok_or(None)?;
        let coordinate = |v: &toml::Value| v.as_integer().filter(|&x| x >= 0).map(|x| x as usize);
        let (Some(r), Some(c)) = (coordinate(&pair[0]), coordinate(&pair[1])) else {
            return Err(None);
        };
        if r >= rows || c >= cols {
            return Err(Some(format!("[{r}, {c}] is outside the {rows}×{cols} map")));
        }
        let cell = r * cols + c;
        if !std::mem::replace(&mut seen[cell], true) || keep_repeats {
            listed.push(cell);
        }
    }
    if listed.is_empty() {
        return Err(Some("the list is empty".into()));
    }
    Ok(listed)
}

/// A `[[mover]]` entry, its cells resolved on the map (`tokens`, row-major); walls and
/// unreachable waypoints are the world's to refuse. The error starts with the field.
fn parse_mover(raw: &RawMover, label: usize, tokens: &[&str], rows: usize, cols: usize) -> Result<Mover, String> {
    let pairs = "a list of [row, col] pairs";
    let starts = match &raw.start {
        toml::Value::String(symbol) if symbol != "#" => {
            let cells: Vec<usize> = (0..tokens.len()).filter(|&c| tokens[c] == symbol).collect();
            if cells.is_empty() {
                return Err(format!("start: no cell of the map shows `{symbol}`"));
            }
            cells
        }
        toml::Value::Array(items) => {
            cell_list(items, rows, cols, false).map_err(|m| format!("start: {}", m.unwrap_or_else(|| pairs.into())))?
        }
        _ => return Err(format!("start: expected a map symbol other than `#`, or {pairs}")),
    };
    let misplaced = |key: &str, motion: &str| Err(format!("{key}: applies to motion = \"{motion}\" only"));
    let motion = match raw.motion.as_str() {
        "random-walk" => {
            if raw.waypoints.is_some() {
                return misplaced("waypoints", "patrol");
            }
            if raw.step.is_some() {
                return misplaced("step", "patrol");
            }
            Motion::RandomWalk { stay: raw.stay.unwrap_or(DEFAULT_STAY) }
        }
        "patrol" => {
            if raw.stay.is_some() {
                return misplaced("stay", "random-walk");
            }
            let waypoints = match &raw.waypoints {
                Some(toml::Value::Array(items)) => cell_list(items, rows, cols, true)
                    .map_err(|m| format!("waypoints: {}", m.unwrap_or_else(|| pairs.into())))?,
                Some(_) => return Err(format!("waypoints: expected {pairs}")),
                None => return Err("waypoints: a patrol needs its waypoints, a list of [row, col] pairs".into()),
            };
            Motion::Patrol { waypoints, step: raw.step.unwrap_or(DEFAULT_STEP) }
        }
        other => return Err(format!("motion: unknown motion `{other}`: expected random-walk or patrol")),
    };
    Ok(Mover { label, starts, motion })
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"formula = "F a & G !d"
horizon = 10
slip = 0.8
map = """
. a .
d # .
"""
[legend]
a = "a"
d = { labels = ["d"], trap = true }
"#;

    fn error(text: &str) -> String {
        Case::parse(text, "w.toml", "w").unwrap_err().to_string()
    }

    /// The reason a file cannot be read is printed once, also in an error chain (`{:#}`).
    #[test]
    fn an_unreadable_file_names_itself_and_the_reason_once() {
        let error = Case::load("no/such/case.toml").unwrap_err();
        // What `anyhow`'s `{:#}` prints, as the binaries do: the message, then its sources.
        let mut message = error.to_string();
        let mut source = std::error::Error::source(&error);
        while let Some(cause) = source {
            message += &format!(": {cause}");
            source = cause.source();
        }
        assert!(message.starts_with("no/such/case.toml: cannot read: "), "{message}");
        assert_eq!(message.matches("os error").count(), 1, "{message}");
    }

    #[test]
    fn a_good_file_parses() {
        let case = Case::parse(GOOD, "w.toml", "w").unwrap();
        assert_eq!(case.name, "w");
        assert_eq!((case.world.rows(), case.world.cols()), (2, 3));
        assert!(case.world.is_wall(4));
        assert!(case.world.is_trap(3));
        assert_eq!(case.world.starts(), &[0, 2, 5]);
        assert_eq!(case.semantics, Semantics::FirstAcceptance);
    }

    #[test]
    fn unknown_map_symbol_is_located() {
        let text = GOOD.replace(". a .", ". a x");
        assert_eq!(error(&text), "w.toml:5:5: map: unknown symbol `x`: not `#`, `.` or a [legend] key (a, d)");
    }

    #[test]
    fn ragged_rows_are_located() {
        let text = GOOD.replace("d # .", "d #");
        assert_eq!(error(&text), "w.toml:6:1: map: row 1 has 2 cells but row 0 has 3");
    }

    #[test]
    fn bad_probability_is_located() {
        let text = GOOD.replace("slip = 0.8", "slip = 1.5");
        assert_eq!(error(&text), "w.toml:3:8: slip: 1.5 is not a probability in [0, 1]");
    }

    #[test]
    fn formula_atom_without_cells_is_located() {
        let text = GOOD.replace("F a & G !d", "F a & G !e");
        let e = error(&text);
        assert!(e.starts_with("w.toml:1:21: formula: atom `e` is no label"), "{e}");
    }

    #[test]
    fn formula_syntax_error_points_at_the_column() {
        let text = GOOD.replace("F a & G !d", "F a & & d");
        let e = error(&text);
        assert!(e.starts_with("w.toml:1:18: formula: expected a formula, found `&`"), "{e}");
        assert!(e.contains("\n  F a & & d\n        ^"), "{e}");
    }

    #[test]
    fn unknown_keys_are_named() {
        let e = error(&format!("colour = 1\n{GOOD}"));
        assert!(e.starts_with("w.toml:1:1: unknown field `colour`"), "{e}");
        let e = error(&GOOD.replace("trap = true", "trap = true, deadly = true"));
        assert!(e.contains("legend.d: unknown key `deadly`"), "{e}");
    }

    #[test]
    fn bad_semantics_and_missing_keys_are_named() {
        let e = error(&format!("semantics = \"sometimes\"\n{GOOD}"));
        assert!(e.starts_with("w.toml:1:13: unknown variant `sometimes`"), "{e}");
        let e = error(&GOOD.replace("horizon = 10\n", ""));
        assert!(e.contains("missing field `horizon`"), "{e}");
    }

    #[test]
    fn paper_horizons_and_unlock_sizes_are_checked() {
        let e = error(&format!("{GOOD}[paper]\nhorizons = [10, 0]\n"));
        assert!(e.contains("paper: horizon 0 must be at least 1"), "{e}");
        let e = error(&format!("{GOOD}[paper]\nhorizons = [10, 70000]\n"));
        assert!(e.contains("paper: horizon 70000 must be at least 1 and at most 65536"), "{e}");
        let rule = "[[unlock]]\nlabel = \"z\"\non = \"a\"\nafter = [\"a\", \"d\", \"a\", \"d\", \"a\", \"d\", \"a\", \"d\"]\nthen = \"d\"\n";
        let e = error(&format!("{GOOD}{rule}{rule}"));
        assert!(e.contains("too many progress combinations"), "{e}");
        assert!(Case::parse(&format!("{GOOD}{rule}"), "w.toml", "w").is_ok(), "one such rule (257 values) is fine");
    }

    #[test]
    fn sizes_past_their_limits_are_refused_by_name_and_place() {
        let e = error(&GOOD.replace("horizon = 10", "horizon = 65537"));
        assert_eq!(e, "w.toml:2:11: horizon: 65537: a horizon is at most 65536 states");
        let wide = format!("{}\n", ". ".repeat(MAX_MAP_CELLS / 2 + 1));
        let e = error(&GOOD.replace(". a .\nd # .\n", &format!("{wide}{wide}")));
        assert_eq!(e, format!("w.toml:6:1: map: more than {MAX_MAP_CELLS} cells"));
        let many: Vec<String> = (0..=MAX_ATOMS).map(|i| format!("\"l{i}\"")).collect();
        let e = error(&format!("{GOOD}z = [{}]\n", many.join(", ")));
        assert!(e.ends_with("legend.z: 65 labels; a cell has at most 64"), "{e}");
        let e =
            error(&format!("{GOOD}{}", (0..40).map(|i| format!("s{i} = [\"x{i}\", \"y{i}\"]\n")).collect::<String>()));
        assert!(e.ends_with("legend: more than 64 distinct labels"), "{e}");
        let e = error(&format!("{GOOD}# {}\n", "x".repeat(MAX_CASE_BYTES)));
        assert!(e.ends_with(&format!("the file is longer than {MAX_CASE_BYTES} bytes")), "{e}");
    }

    /// `GOOD` with a person walking from `P` (the cell right of `a`) under `mover`'s keys.
    fn with_mover(keys: &str) -> String {
        format!(
            "{}\n[[mover]]\nlabel = \"person\"\n{keys}\n",
            GOOD.replace(". a .", ". a P").replace("a = \"a\"", "a = \"a\"\nP = []")
        )
    }

    #[test]
    fn movers_parse_from_a_symbol_or_a_list() {
        let case = Case::parse(&with_mover("start = \"P\""), "w.toml", "w").unwrap();
        let world = &case.world;
        assert_eq!(world.movers().len(), 1);
        assert_eq!(world.movers()[0].starts, vec![2]);
        assert_eq!(world.movers()[0].motion, Motion::RandomWalk { stay: DEFAULT_STAY });
        assert_eq!(world.states(), 6 * 5, "the robot's 6 cells × the walker's 5 free cells");
        let patrol = "start = [[0, 0]]\nmotion = \"patrol\"\nwaypoints = [[1, 2], [0, 0]]";
        let case = Case::parse(&with_mover(patrol), "w.toml", "w").unwrap();
        assert_eq!(case.world.movers()[0].motion, Motion::Patrol { waypoints: vec![5, 0], step: DEFAULT_STEP });
        assert_eq!(case.world.states(), 6 * 5 * 2, "cell and waypoint");
    }

    #[test]
    fn bad_movers_are_refused_by_name_and_place() {
        let refused = |keys: &str| error(&with_mover(keys));
        assert_eq!(
            refused("start = [[1, 1]]"),
            "w.toml:13:1: mover[0] (label `person`): starts at [1, 1], which is a wall"
        );
        assert_eq!(refused("start = \"Q\""), "w.toml:13:1: mover[0].start: no cell of the map shows `Q`");
        assert_eq!(
            refused("start = \"#\""),
            "w.toml:13:1: mover[0].start: expected a map symbol other than `#`, or a list of [row, col] pairs"
        );
        assert_eq!(refused("start = [[5, 0]]"), "w.toml:13:1: mover[0].start: [5, 0] is outside the 2×3 map");
        assert_eq!(
            refused("start = \"P\"\nstay = 1.5"),
            "w.toml:13:1: mover[0] (label `person`): stay = 1.5 is not a probability in [0, 1]"
        );
        assert_eq!(
            refused("start = \"P\"\nmotion = \"patrol\"\nwaypoints = [[0, 0]]\nstep = -0.1"),
            "w.toml:13:1: mover[0] (label `person`): step = -0.1 is not a probability in [0, 1]"
        );
        assert_eq!(
            refused("start = \"P\"\nmotion = \"dance\""),
            "w.toml:13:1: mover[0].motion: unknown motion `dance`: expected random-walk or patrol"
        );
        assert_eq!(
            refused("start = \"P\"\nmotion = \"patrol\""),
            "w.toml:13:1: mover[0].waypoints: a patrol needs its waypoints, a list of [row, col] pairs"
        );
        assert_eq!(
            refused("start = \"P\"\nstep = 0.5"),
            "w.toml:13:1: mover[0].step: applies to motion = \"patrol\" only"
        );
        assert_eq!(
            refused("start = \"P\"\nmotion = \"patrol\"\nwaypoints = [[1, 1]]"),
            "w.toml:13:1: mover[0] (label `person`): waypoint [1, 1] is a wall"
        );
        assert!(refused("start = \"P\"\nspeed = 2").contains("unknown field `speed`"));
        let capital = with_mover("start = \"P\"").replace("label = \"person\"", "label = \"Person\"");
        assert_eq!(error(&capital), "w.toml:13:1: mover[0].label: `Person` is not a label name");
    }

    #[test]
    fn a_patrol_that_cannot_reach_a_waypoint_is_refused() {
        // The right column is cut off by walls.
        let text = "formula = \"F a\"\nhorizon = 5\nslip = 1\nmap = \"\"\"\na # .\n. # .\n\"\"\"\n[legend]\na = \"a\"\n\n\
                    [[mover]]\nlabel = \"guard\"\nstart = [[1, 0]]\nmotion = \"patrol\"\nwaypoints = [[0, 0], [0, 2]]\n";
        assert_eq!(
            error(text),
            "w.toml:11:1: mover[0] (label `guard`): cannot reach waypoint [0, 2] from [0, 0]: walls cut it off"
        );
    }

    #[test]
    fn movers_that_make_too_many_states_are_refused() {
        let row = format!("{}\n", ". ".repeat(200));
        let text = format!(
            "formula = \"F a\"\nhorizon = 5\nslip = 1\nmap = \"\"\"\na {}{}\"\"\"\n[legend]\na = \"a\"\n\n\
             [[mover]]\nlabel = \"p\"\nstart = \".\"\n\n[[mover]]\nlabel = \"q\"\nstart = \".\"\n",
            &row[2..],
            row.repeat(199)
        );
        let e = error(&text);
        assert!(
            e.contains("mover[0] (label `p`): with it the world has 1600000000 states, more than the 16777216"),
            "{e}"
        );
    }

    #[test]
    fn explicit_starts_are_checked() {
        let e = error(&format!("starts = [[1, 1]]\n{GOOD}"));
        assert_eq!(e, "w.toml:1:10: starts: [1, 1] is a wall");
        let case = Case::parse(&format!("starts = [[0, 0], [1, 2]]\n{GOOD}"), "w.toml", "w").unwrap();
        assert_eq!(case.world.starts(), &[0, 5]);
    }
}
