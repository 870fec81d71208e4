//! The paper's own example of a world the robot was not trained in: a case with more
//! decorations, placed at random (`learner decorate CASE --extra K`).
//!
//! "Make the learned policies generalize to environments other than the ones they were
//! trained in, e.g., if the office world has additional decorations when the robot is
//! deployed" (Sec. 6). A decoration is a cell showing one of the case's legend symbols
//! (`d` in the office world, which the task forbids); the extra ones go on free cells with
//! no symbol, drawn uniformly, each only where it keeps the cells that show neither a wall
//! nor that symbol as connected as they were. So a target reachable without touching a
//! decoration stays reachable, and what changes is the risk on the way. The case's text is
//! kept (comments and all) but for its name and its map, and the new text is validated as
//! any case file is.

use super::{GenerateError, Generated};
use crate::world::Case;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::fmt::Write;
use toml::Spanned;

/// What to decorate: `extra` more cells of `symbol`, drawn from `seed`.
#[derive(Clone, Debug, PartialEq)]
pub struct DecorateSpec {
    pub extra: usize,
    pub symbol: String,
    pub seed: u64,
}

/// The parts of a case file this rewrites (the rest is kept as written).
#[derive(Deserialize)]
struct Editable {
    name: Option<Spanned<String>>,
    map: Spanned<String>,
    #[serde(default)]
    legend: BTreeMap<String, toml::Value>,
}

/// The case in `text` (read from `path`, named `case` once parsed) with `spec.extra` more
/// cells showing `spec.symbol`.
pub fn decorate(text: &str, path: &str, case: &Case, spec: &DecorateSpec) -> Result<Generated, GenerateError> {
    let editable: Editable = toml::from_str(text).map_err(|e| GenerateError::Decorate(format!("{path}: {e}")))?;
    if !editable.legend.contains_key(&spec.symbol) {
        let known: Vec<&str> = editable.legend.keys().map(String::as_str).collect();
        return Err(GenerateError::Symbol { symbol: spec.symbol.clone(), known: known.join(", ") });
    }
    let mut grid: Vec<Vec<String>> = editable
        .map
        .get_ref()
        .lines()
        .map(|line| line.split_whitespace().map(str::to_string).collect::<Vec<_>>())
        .filter(|row| !row.is_empty())
        .collect();
    let cells: Vec<(usize, usize)> =
        grid.iter().enumerate().flat_map(|(r, row)| (0..row.len()).map(move |c| (r, c))).collect();
    let mut free: Vec<(usize, usize)> = cells.iter().copied().filter(|&(r, c)| grid[r][c] == ".").collect();
    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
    free.shuffle(&mut rng);
    let components = |grid: &[Vec<String>]| open_components(grid, &spec.symbol);
    let before = components(&grid);
    let mut placed = 0;
    for (r, c) in free {
        if placed == spec.extra {
            break;
        }
        grid[r][c] = spec.symbol.clone();
        if components(&grid) > before {
            grid[r][c] = ".".to_string();
        } else {
            placed += 1;
        }
    }
    if placed < spec.extra {
        return Err(GenerateError::Decorations { asked: spec.extra, room: placed });
    }
    let name = format!("{}_decorated_{}_s{}", case.name, spec.extra, spec.seed);
    let map: String = grid.iter().map(|row| row.join(" ") + "\n").collect();
    let mut edits = vec![(editable.map.span(), format!("\"\"\"\n{map}\"\"\""))];
    if let Some(old) = &editable.name {
        edits.push((old.span(), format!("\"{name}\"")));
    }
    edits.sort_by_key(|(span, _)| std::cmp::Reverse(span.start));
    let mut body = text.to_string();
    for (span, replacement) in edits {
        body.replace_range(span, &replacement);
    }
    let mut out = String::new();
    let _ = writeln!(
        out,
        "# Decorated: learner decorate {path} --extra {} --symbol {} --seed {}",
        spec.extra, spec.symbol, spec.seed
    );
    let _ = writeln!(
        out,
        "# {} more `{}` cells on free cells, none cutting off a cell that was reachable without one.",
        spec.extra, spec.symbol
    );
    if editable.name.is_none() {
        let _ = writeln!(out, "name = \"{name}\"");
    }
    out.push_str(&body);
    let case = Case::parse(&out, &format!("{name}.toml"), &name)?;
    Ok(Generated { name, text: out, case })
}

/// Connected regions of the cells that are neither walls nor `symbol` (4-neighbourhood).
fn open_components(grid: &[Vec<String>], symbol: &str) -> usize {
    let open = |r: usize, c: usize| grid[r].get(c).is_some_and(|s| s != "#" && s != symbol);
    let mut seen: Vec<Vec<bool>> = grid.iter().map(|row| vec![false; row.len()]).collect();
    let mut count = 0;
    for r in 0..grid.len() {
        for c in 0..grid[r].len() {
            if !open(r, c) || seen[r][c] {
                continue;
            }
            count += 1;
            seen[r][c] = true;
            let mut stack = vec![(r, c)];
            while let Some((y, x)) = stack.pop() {
                let neighbours = [(y.wrapping_sub(1), x), (y + 1, x), (y, x.wrapping_sub(1)), (y, x + 1)];
                for (ny, nx) in neighbours {
                    if ny < grid.len() && open(ny, nx) && !seen[ny][nx] {
                        seen[ny][nx] = true;
                        stack.push((ny, nx));
                    }
                }
            }
        }
    }
    count
}

#[cfg(test)]
mod tests {
    use super::*;

    const OFFICE: &str = include_str!("../../../cases/office_world.toml");

    fn office() -> Case {
        Case::parse(OFFICE, "office_world.toml", "office_world").unwrap()
    }

    fn spec(extra: usize, seed: u64) -> DecorateSpec {
        DecorateSpec { extra, symbol: "d".into(), seed }
    }

    fn decorations(case: &Case) -> usize {
        let world = &case.world;
        let d = world.labels().iter().position(|l| l == "d").unwrap();
        (0..world.cells()).filter(|&cell| world.base_labels(cell as _) & (1 << d) != 0).count()
    }

    #[test]
    fn a_decorated_office_has_the_extra_decorations_and_the_same_walls_and_task() {
        let base = office();
        for extra in 1..=6 {
            let decorated = decorate(OFFICE, "cases/office_world.toml", &base, &spec(extra, 7)).unwrap();
            assert_eq!(decorations(&decorated.case), decorations(&base) + extra);
            assert_eq!(decorated.case.world.cells(), base.world.cells());
            assert_eq!(decorated.case.formula.to_string(), base.formula.to_string());
            assert_eq!(decorated.case.name, format!("office_world_decorated_{extra}_s7"));
            assert!(decorated.text.starts_with("# Decorated: learner decorate"));
        }
    }

    #[test]
    fn decorating_is_deterministic_for_a_seed_and_differs_across_seeds() {
        let base = office();
        let a = decorate(OFFICE, "o.toml", &base, &spec(3, 1)).unwrap();
        let b = decorate(OFFICE, "o.toml", &base, &spec(3, 1)).unwrap();
        let c = decorate(OFFICE, "o.toml", &base, &spec(3, 2)).unwrap();
        assert_eq!(a.text, b.text);
        assert_ne!(a.text.replace("s1", ""), c.text.replace("s2", ""));
    }

    #[test]
    fn decorations_never_cut_off_a_room() {
        // The office's doors are single cells: a decoration there would seal a room.
        let base = office();
        for seed in 0..20 {
            let decorated = decorate(OFFICE, "o.toml", &base, &spec(6, seed)).unwrap();
            let grid: Vec<Vec<String>> = decorated
                .text
                .split("\"\"\"")
                .nth(1)
                .unwrap()
                .lines()
                .map(|l| l.split_whitespace().map(str::to_string).collect::<Vec<_>>())
                .filter(|r| !r.is_empty())
                .collect();
            assert_eq!(open_components(&grid, "d"), 1, "seed {seed}");
        }
    }

    #[test]
    fn a_symbol_not_in_the_legend_and_too_many_decorations_are_refused_by_name() {
        let base = office();
        let unknown = DecorateSpec { symbol: "z".into(), ..spec(1, 0) };
        let err = decorate(OFFICE, "o.toml", &base, &unknown).unwrap_err().to_string();
        assert!(err.contains("symbol `z`") && err.contains("legend"), "{err}");
        let err = decorate(OFFICE, "o.toml", &base, &spec(10_000, 0)).unwrap_err().to_string();
        assert!(err.contains("extra 10000") && err.contains("only 52 more"), "{err}");
    }
}
