//! Finding and loading case files for the commands and the suite; every error names the
//! file (and, for a case, the line and column).

use anyhow::Context;
use ltlzero::world::Case;
use std::path::Path;

/// Loads a case file; its error already names the file, line and column.
pub fn load_case(path: &Path) -> anyhow::Result<Case> {
    Case::load(path).map_err(anyhow::Error::new)
}

/// The `*.toml` files of a directory, sorted by name.
pub fn case_paths(dir: &Path) -> anyhow::Result<Vec<std::path::PathBuf>> {
    let mut paths: Vec<_> = std::fs::read_dir(dir)
        .with_context(|| format!("{}: cannot list case files", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    paths.sort();
    anyhow::ensure!(!paths.is_empty(), "{}: no *.toml case files", dir.display());
    Ok(paths)
}

/// Loads every `*.toml` in a directory, sorted by name.
pub fn load_case_dir(dir: &Path) -> anyhow::Result<Vec<Case>> {
    case_paths(dir)?.iter().map(|p| load_case(p)).collect()
}

/// The paper's cases in a directory, loaded, by name: the files with a `[paper]` section
/// (cases/ also holds worlds of our own, such as the office with people walking about).
pub fn paper_cases(dir: &Path) -> anyhow::Result<Vec<(std::path::PathBuf, Case)>> {
    let mut cases = Vec::new();
    for path in case_paths(dir)? {
        let case = load_case(&path)?;
        if !case.paper.section.is_empty() {
            cases.push((path, case));
        }
    }
    anyhow::ensure!(!cases.is_empty(), "{}: none of the paper's cases (files with a [paper] section)", dir.display());
    Ok(cases)
}
