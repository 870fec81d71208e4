//! What the soak checks at its end, read from what the processes left: the actors'
//! `--acknowledged` files against the experiments' logs, the shared-memory files, the
//! processes' logs, and their memory while they ran.

use std::collections::{BTreeSet, HashSet};
use std::path::{Path, PathBuf};

/// An episode's identity: experiment, actor run, sequence.
pub type EpisodeId = (String, String, u64);

/// Every episode the actors' files say was acknowledged, and how many lines were not
/// whole (an actor killed in the middle of a line).
pub fn acknowledged(files: &[PathBuf]) -> (Vec<EpisodeId>, usize) {
    let (mut ids, mut broken) = (Vec::new(), 0);
    for file in files {
        let text = std::fs::read_to_string(file).unwrap_or_default();
        for line in text.lines() {
            let mut parts = line.split(' ');
            match (parts.next(), parts.next(), parts.next().and_then(|s| s.parse().ok()), parts.next()) {
                (Some(e), Some(r), Some(s), None) => ids.push((e.to_string(), r.to_string(), s)),
                _ => broken += 1,
            }
        }
    }
    (ids, broken)
}

/// Adds every episode in the log of experiment directory `dir` to `into`; an error if the
/// log cannot be read whole (a torn tail, never acknowledged, is not an error).
pub fn logged(dir: &Path, into: &mut HashSet<EpisodeId>) -> anyhow::Result<()> {
    let origins = crate::experiment::logged_episodes(dir)?;
    into.extend(origins.into_iter().map(|o| (o.experiment_id, o.actor_run_id, o.sequence)));
    Ok(())
}

/// The files under iceoryx2's root for this workspace's nodes and services.
pub fn shared_memory_files() -> BTreeSet<PathBuf> {
    fn walk(dir: &Path, into: &mut BTreeSet<PathBuf>) {
        let Ok(entries) = std::fs::read_dir(dir) else { return };
        for entry in entries.flatten() {
            let path = entry.path();
            if path.is_dir() {
                walk(&path, into);
            } else {
                into.insert(path);
            }
        }
    }
    let mut files = BTreeSet::new();
    walk(&ltlzero::transport::shm::root(), &mut files);
    files
}

/// The lines of `logs` that report a panic, with their file.
pub fn panics(logs: &[PathBuf]) -> Vec<String> {
    let mut found = Vec::new();
    for log in logs {
        let text = std::fs::read_to_string(log).unwrap_or_default();
        for line in text.lines().filter(|l| l.contains("panicked at") || l.contains("stack overflow")) {
            found.push(format!("{}: {line}", log.display()));
        }
    }
    found
}

/// A process's resident memory, in MiB.
pub fn resident_mib(pid: u32) -> Option<f64> {
    Some(crate::memory::resident_bytes(pid)? as f64 / (1 << 20) as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A line cut short by a kill is counted as broken, not read as an identity.
    #[test]
    fn acknowledged_lines_cut_short_are_counted_not_read() {
        let path = std::env::temp_dir().join(format!("ltlzero-acks-{}", std::process::id()));
        std::fs::write(&path, "e1 a1 0\ne1 a1 1\ne1 a1\n").unwrap();
        let (ids, broken) = acknowledged(std::slice::from_ref(&path));
        assert_eq!(ids, vec![("e1".into(), "a1".into(), 0), ("e1".into(), "a1".into(), 1)]);
        assert_eq!(broken, 1);
        std::fs::remove_file(&path).unwrap();
    }

    #[test]
    fn this_process_has_resident_memory() {
        assert!(resident_mib(std::process::id()).is_some_and(|m| m > 0.0));
    }
}
