//! The append-only episode log: every episode the learner acknowledges is here first.
//!
//! A record is a little-endian u32 length, the little-endian CRC-32 of the bytes (enough to
//! tell a torn or garbled record; a cryptographic hash cost a third of the log's time),
//! and the protobuf bytes of the episode report. A batch is written and synced before any
//! of its acknowledgements goes out, so that a learner killed at any moment (SIGKILL
//! included) loses no acknowledged episode. A torn record at the end (the batch being
//! written when the process died, never acknowledged) is cut off when the log is reopened.

use anyhow::Context;
use ltlzero::transport::protocol::EpisodeReport;
use ltlzero::transport::wire;
use std::fs::{File, OpenOptions};
use std::io::{BufReader, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

pub struct EpisodeLog {
    path: PathBuf,
    file: File,
    /// Bytes of whole records.
    len: u64,
}

fn checksum(bytes: &[u8]) -> [u8; 4] {
    crc32fast::hash(bytes).to_le_bytes()
}

impl EpisodeLog {
    /// Opens (or creates) the log, reads every whole record from `from` on, and cuts off
    /// a torn tail. Returns the log and the records after `from`.
    pub fn open(path: &Path, from: u64) -> anyhow::Result<(EpisodeLog, Vec<EpisodeReport>)> {
        let mut file = OpenOptions::new()
            .read(true)
            .append(true)
            .create(true)
            .open(path)
            .with_context(|| format!("{}: cannot open the episode log", path.display()))?;
        let size = file.metadata()?.len();
        let mut reader = BufReader::new(&file);
        let mut offset = 0u64;
        let mut replay = Vec::new();
        let mut header = [0u8; 8];
        loop {
            if reader.read_exact(&mut header).is_err() {
                break;
            }
            let len = u32::from_le_bytes(header[..4].try_into().expect("4 bytes")) as u64;
            if offset + 8 + len > size {
                break;
            }
            let mut bytes = vec![0u8; len as usize];
            reader.read_exact(&mut bytes)?;
            if checksum(&bytes) != header[4..8] {
                break;
            }
            if offset >= from {
                let report = wire::decode_episode(&bytes)
                    .with_context(|| format!("{}: record at byte {offset}", path.display()))?;
                replay.push(report);
            }
            offset += 8 + len;
        }
        drop(reader);
        if offset < size {
            tracing::warn!(log = %path.display(), bytes = size - offset, "cut off a torn record at the end of the log");
            file.set_len(offset)?;
        }
        file.seek(SeekFrom::End(0))?;
        Ok((EpisodeLog { path: path.to_path_buf(), file, len: offset }, replay))
    }

    /// Appends a batch and syncs it to disk.
    pub fn append(&mut self, reports: &[&EpisodeReport]) -> anyhow::Result<()> {
        let mut buffer = Vec::new();
        for report in reports {
            let bytes = wire::encode_episode(report);
            buffer.extend_from_slice(&(bytes.len() as u32).to_le_bytes());
            buffer.extend_from_slice(&checksum(&bytes));
            buffer.extend_from_slice(&bytes);
        }
        self.file.write_all(&buffer).with_context(|| format!("{}: cannot append", self.path.display()))?;
        self.file.sync_data().with_context(|| format!("{}: cannot sync", self.path.display()))?;
        self.len += buffer.len() as u64;
        Ok(())
    }

    /// Bytes of whole records: where a checkpoint taken now says replay starts.
    pub fn len(&self) -> u64 {
        self.len
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ltlzero::method::episode::{Episode, EpisodeStep};
    use ltlzero::product::ProductState;
    use ltlzero::transport::protocol::EpisodeOrigin;

    fn report(sequence: u64) -> EpisodeReport {
        let step = EpisodeStep { state: ProductState { world: 2, dfa: 1 }, remaining: 3, policy: [0.25; 4] };
        EpisodeReport {
            origin: EpisodeOrigin { experiment_id: "e".into(), actor_run_id: "a".into(), sequence, weights_version: 1 },
            episode: Episode {
                start: 4,
                steps: vec![step; 3],
                success: sequence % 2 == 0,
                search_steps: 9,
                expansions: 2,
            },
            statistics: vec![],
        }
    }

    /// What a learner killed in the middle of a write leaves: whole records are kept,
    /// the torn one is cut off, and replay starts where a checkpoint says.
    #[test]
    fn a_torn_tail_is_cut_and_whole_records_replay() {
        let dir = std::env::temp_dir().join(format!("ltlzero-log-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("episodes.log");
        let (mut log, replay) = EpisodeLog::open(&path, 0).unwrap();
        assert!(replay.is_empty());
        log.append(&[&report(0), &report(1)]).unwrap();
        let after_two = log.len();
        log.append(&[&report(2)]).unwrap();
        let whole = log.len();
        drop(log);
        // A torn record: a header promising more bytes than follow.
        let mut file = OpenOptions::new().append(true).open(&path).unwrap();
        file.write_all(&[200, 0, 0, 0, 1, 2, 3, 4, 9, 9]).unwrap();
        drop(file);
        let (log, replay) = EpisodeLog::open(&path, 0).unwrap();
        assert_eq!(replay, vec![report(0), report(1), report(2)]);
        assert_eq!(log.len(), whole);
        assert_eq!(std::fs::metadata(&path).unwrap().len(), whole, "the torn tail is gone");
        drop(log);
        let (_, tail) = EpisodeLog::open(&path, after_two).unwrap();
        assert_eq!(tail, vec![report(2)], "replay starts at the checkpoint's offset");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
