//! Checkpoints: everything a learner needs to go on where it was, written at an interval
//! and at stop, replaced atomically (a new directory renamed into place).
//!
//! | file | content |
//! |---|---|
//! | `state.json` | [`CheckpointState`]: counters, generators, weights version, log offset |
//! | `network.safetensors` | the weights |
//! | `optimizer.safetensors` | Adam's moments and step |
//! | `statistics.bin` | the merged search statistics (protobuf `Statistics`) |
//! | `buffer.json` | the replay buffer's samples |
//!
//! Episodes after the checkpoint's first `log_records` records are replayed from the log on
//! resume; the log's records before that are compacted (their statistics dropped) once the
//! checkpoint is in place.

use anyhow::Context;
use ltlzero::method::episode::Sample;
use ltlzero::method::search::NodeDelta;
use ltlzero::method::training::LearningState;
use ltlzero::transport::protocol::ExperimentState;
use ltlzero::transport::wire;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct CheckpointState {
    pub learning: LearningState,
    pub weights_version: u64,
    /// Records of the episode log this checkpoint includes (the log's first records).
    pub log_records: u64,
    /// Training time before this checkpoint (seconds), so that budgets span restarts.
    pub seconds: f64,
    pub dropped_episodes: u64,
    pub state: ExperimentState,
    pub reason: String,
}

pub struct Checkpoint {
    pub state: CheckpointState,
    pub network: Vec<u8>,
    pub optimizer: Vec<u8>,
    pub statistics: Vec<NodeDelta>,
    pub buffer: Vec<Sample>,
}

fn path(dir: &Path, name: &str) -> PathBuf {
    dir.join("checkpoint").join(name)
}

impl Checkpoint {
    /// Writes the checkpoint under `dir/checkpoint`, replacing the previous one atomically.
    /// If it fails (a full disk, say), the previous one is left as it was, and the new one's
    /// files are removed, giving their space back.
    pub fn write(&self, dir: &Path) -> anyhow::Result<()> {
        let fresh = dir.join("checkpoint.new");
        let written = self.write_into(dir, &fresh);
        if written.is_err() {
            let _ = std::fs::remove_dir_all(&fresh);
        }
        written
    }

    fn write_into(&self, dir: &Path, fresh: &Path) -> anyhow::Result<()> {
        let _ = std::fs::remove_dir_all(fresh);
        std::fs::create_dir_all(fresh).with_context(|| format!("{}: cannot create", fresh.display()))?;
        let write = |name: &str, bytes: &[u8]| -> anyhow::Result<()> {
            let p = fresh.join(name);
            std::fs::write(&p, bytes).with_context(|| format!("{}: cannot write", p.display()))?;
            std::fs::File::open(&p)?.sync_all()?;
            Ok(())
        };
        write("network.safetensors", &self.network)?;
        write("optimizer.safetensors", &self.optimizer)?;
        write("statistics.bin", &wire::encode_statistics(&self.statistics))?;
        write("buffer.json", &serde_json::to_vec(&self.buffer)?)?;
        // state.json last: a directory without it is incomplete.
        write("state.json", &serde_json::to_vec_pretty(&self.state)?)?;
        let current = dir.join("checkpoint");
        let old = dir.join("checkpoint.old");
        if !current.exists() && old.exists() {
            // A write that failed between its renames: the old one is the last checkpoint.
            std::fs::rename(&old, &current)?;
        }
        let _ = std::fs::remove_dir_all(&old);
        if current.exists() {
            std::fs::rename(&current, &old)?;
        }
        std::fs::rename(fresh, &current)?;
        // Durable before the log is compacted: the compacted records' statistics are here.
        std::fs::File::open(dir)
            .and_then(|d| d.sync_all())
            .with_context(|| format!("{}: cannot sync the directory", dir.display()))?;
        let _ = std::fs::remove_dir_all(&old);
        Ok(())
    }

    /// The checkpoint under `dir`, if one was written (a crash between the two renames
    /// leaves the previous one as `checkpoint.old`, which is used then).
    pub fn read(dir: &Path) -> anyhow::Result<Option<Checkpoint>> {
        if !path(dir, "state.json").exists() && dir.join("checkpoint.old/state.json").exists() {
            std::fs::rename(dir.join("checkpoint.old"), dir.join("checkpoint"))?;
        }
        let state_path = path(dir, "state.json");
        if !state_path.exists() {
            return Ok(None);
        }
        let read = |name: &str| -> anyhow::Result<Vec<u8>> {
            let p = path(dir, name);
            std::fs::read(&p).with_context(|| format!("{}: cannot read", p.display()))
        };
        let state: CheckpointState = serde_json::from_slice(&read("state.json")?)
            .with_context(|| format!("{}: not a valid checkpoint state", state_path.display()))?;
        let statistics = wire::decode_statistics(&read("statistics.bin")?)
            .with_context(|| format!("{}: invalid", path(dir, "statistics.bin").display()))?;
        let buffer = serde_json::from_slice(&read("buffer.json")?)
            .with_context(|| format!("{}: invalid", path(dir, "buffer.json").display()))?;
        Ok(Some(Checkpoint {
            state,
            network: read("network.safetensors")?,
            optimizer: read("optimizer.safetensors")?,
            statistics,
            buffer,
        }))
    }
}
