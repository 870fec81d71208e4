//! Inputs for the fuzz targets: structured generators (formulas and case files that are
//! mostly well formed, so that the work after parsing is reached) and byte mutations of a
//! corpus of valid inputs (so that every decoder also meets the almost-valid).

use rand::Rng;
use rand::seq::IndexedRandom;
use rand_chacha::ChaCha8Rng;

/// Pieces that steer a mutation towards what parsers find hard: nesting, delimiters,
/// numbers at the edges of their types, and the limits' neighbourhoods.
const TOKENS: &[&str] = &[
    "(",
    ")",
    "!",
    "X ",
    "WX ",
    "F ",
    "G ",
    " U ",
    " R ",
    " W ",
    " M ",
    " & ",
    " | ",
    " -> ",
    " <-> ",
    "last",
    "true",
    "[",
    "]",
    "{",
    "}",
    "=",
    "\"",
    "\"\"\"",
    "'",
    "\n",
    "#",
    ".",
    " ",
    ",",
    "[[unlock]]",
    "[legend]",
    "-1",
    "0",
    "65536",
    "65537",
    "4294967296",
    "18446744073709551616",
    "99999999999999999999",
    "1e308",
    "nan",
    "inf",
    "-0.0",
    "\u{0}",
    "é",
    "\u{feff}",
];

/// One random edit of `input`, sometimes several; `others` gives splices.
pub fn mutate(input: &[u8], others: &[Vec<u8>], rng: &mut ChaCha8Rng) -> Vec<u8> {
    let mut out = input.to_vec();
    let edits = if rng.random_bool(0.3) { rng.random_range(2..8) } else { 1 };
    for _ in 0..edits {
        let at = if out.is_empty() { 0 } else { rng.random_range(0..=out.len()) };
        match rng.random_range(0..9) {
            0 if !out.is_empty() => {
                let i = rng.random_range(0..out.len());
                out[i] ^= 1 << rng.random_range(0..8);
            }
            1 if !out.is_empty() => {
                let i = rng.random_range(0..out.len());
                out[i] = rng.random();
            }
            2 => {
                let token = TOKENS.choose(rng).expect("tokens");
                out.splice(at..at, token.bytes());
            }
            3 if !out.is_empty() => {
                let end = (at + rng.random_range(1..16)).min(out.len());
                out.drain(at.min(end)..end);
            }
            4 if !out.is_empty() => {
                // Repeat a slice: how nesting and long lists arise from valid text.
                let start = rng.random_range(0..out.len());
                let end = (start + rng.random_range(1..24)).min(out.len());
                let chunk = out[start..end].to_vec();
                let times = if rng.random_bool(0.1) { rng.random_range(100..5000) } else { rng.random_range(1..8) };
                let repeated: Vec<u8> = chunk.iter().copied().cycle().take(chunk.len() * times).collect();
                out.splice(start..start, repeated);
            }
            5 if !others.is_empty() => {
                let other = others.choose(rng).expect("others");
                if !other.is_empty() {
                    let start = rng.random_range(0..other.len());
                    let end = (start + rng.random_range(1..64)).min(other.len());
                    out.splice(at..at, other[start..end].iter().copied());
                }
            }
            6 if out.len() > 1 => {
                let cut = rng.random_range(0..out.len());
                out.truncate(cut);
            }
            7 if !out.is_empty() => {
                // A number somewhere becomes an edge value (protobuf varints and text alike).
                let i = rng.random_range(0..out.len());
                out[i] = *[0u8, 0x7f, 0x80, 0xff, b'9', b'-'].choose(rng).expect("edges");
            }
            _ => {
                let count = rng.random_range(1..8);
                let bytes: Vec<u8> = (0..count).map(|_| rng.random()).collect();
                out.splice(at..at, bytes);
            }
        }
    }
    out
}

/// Atoms of generated formulas.
pub const ATOMS: &[&str] = &["a", "b", "c", "d", "e", "f", "g", "h", "x_1", "tr"];

/// A random formula in this crate's surface syntax over `atoms`, `depth` levels at most
/// (which may be past the parser's limit) and about 200 operators, with every spelling of
/// every operator.
pub fn formula(rng: &mut ChaCha8Rng, depth: usize, atoms: &[&str]) -> String {
    grow(rng, depth, atoms, &mut 200)
}

fn grow(rng: &mut ChaCha8Rng, depth: usize, atoms: &[&str], operators: &mut usize) -> String {
    if depth <= 1 || *operators == 0 || rng.random_bool(0.2) {
        return match rng.random_range(0..12) {
            0 => "true".into(),
            1 => "ff".into(),
            2 => "last".into(),
            _ => atoms.choose(rng).expect("atoms").to_string(),
        };
    }
    *operators -= 1;
    let mut sub = |rng: &mut ChaCha8Rng| grow(rng, depth - 1, atoms, operators);
    match rng.random_range(0..16) {
        0..=4 => {
            let op = ["!", "~", "X ", "X[!] ", "WX ", "N ", "F ", "G "].choose(rng).expect("ops").to_string();
            format!("{op}{}", sub(rng))
        }
        5 => format!("({})", sub(rng)),
        _ => {
            let ops = [" & ", " && ", " | ", " || ", " -> ", " => ", " <-> ", " <=> ", " U ", " R ", " W ", " M "];
            let op = ops.choose(rng).expect("ops");
            let (a, b) = (sub(rng), sub(rng));
            if rng.random_bool(0.5) { format!("({a}{op}{b})") } else { format!("{a}{op}{b}") }
        }
    }
}

/// A random case file: a small map with walls, labels and traps, a formula over its
/// labels, and values that are sometimes out of range.
pub fn case_file(rng: &mut ChaCha8Rng) -> String {
    let (rows, cols) = (rng.random_range(1..7), rng.random_range(1..7));
    let symbols = ["a", "b", "c", "d"];
    let mut map = String::new();
    for _ in 0..rows {
        let row: Vec<&str> = (0..cols)
            .map(|_| match rng.random_range(0..10) {
                0 | 1 => "#",
                2 => symbols.choose(rng).expect("symbols"),
                _ => ".",
            })
            .collect();
        map += &row.join(" ");
        map.push('\n');
    }
    let horizon: i64 = if rng.random_bool(0.05) { rng.random_range(-3..70000) } else { rng.random_range(1..40) };
    let slip: f64 = if rng.random_bool(0.05) { rng.random_range(-1.0..2.0) } else { rng.random_range(0.5..=1.0) };
    let semantics = ["first-acceptance", "end-of-horizon"].choose(rng).expect("semantics");
    let depth = rng.random_range(1..8);
    let formula = formula(rng, depth, &symbols);
    let mut text = format!(
        "formula = \"{formula}\"\nhorizon = {horizon}\nslip = {slip}\nsemantics = \"{semantics}\"\nmap = \"\"\"\n{map}\"\"\"\n"
    );
    if rng.random_bool(0.3) {
        text += &format!("starts = [[{}, {}]]\n", rng.random_range(0..rows + 1), rng.random_range(0..cols + 1));
    }
    text += "[legend]\na = \"a\"\nb = [\"b\"]\nc = { labels = [\"c\"], trap = true }\nd = \"d\"\n";
    if rng.random_bool(0.2) {
        text += "[[unlock]]\nlabel = \"u\"\non = \"a\"\nafter = [\"b\", \"c\"]\nthen = \"d\"\n";
    }
    text
}
