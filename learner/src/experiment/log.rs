//! The append-only episode log: every episode the learner acknowledges is here first.
//!
//! A record is a little-endian u32 length, the little-endian CRC-32 of the bytes (enough to
//! tell a torn or garbled record; a cryptographic hash cost a third of the log's time),
//! and the protobuf bytes of the episode report. The length's top bit marks an episode the
//! learner did not train on (its policy lag was too large), so that a resume counts it as
//! the loop did. A batch is written and synced before any of its acknowledgements goes
//! out, so that a learner killed at any moment (SIGKILL included) loses no acknowledged
//! episode. A torn record at the end (the batch being written when the process died, never
//! acknowledged) is cut off when the log is reopened; a garbled record with whole records
//! after it is not a torn tail, and the log is refused rather than cut there.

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
    /// A failed append may have left part of its batch (never acknowledged) after the
    /// whole records; it is cut off before the next append, so that no whole record ever
    /// follows a broken one (which a reopen would refuse as damage).
    torn: bool,
}

fn checksum(bytes: &[u8]) -> [u8; 4] {
    crc32fast::hash(bytes).to_le_bytes()
}

/// The length word's flag for an episode not trained on; records stay below 2^31 bytes.
const NOT_TRAINED_ON: u32 = 1 << 31;

/// What lies at a position of the log.
enum Record {
    /// A whole record whose checksum holds.
    Whole { bytes: Vec<u8>, trained_on: bool },
    /// Not a whole record: the length its header gives, if the header is there.
    Broken { len: Option<u64> },
}

/// Reads the record at the reader's position `at` of a log of `size` bytes.
fn read_record(reader: &mut impl Read, at: u64, size: u64) -> std::io::Result<Record> {
    let mut header = [0u8; 8];
    if at + 8 > size {
        return Ok(Record::Broken { len: None });
    }
    reader.read_exact(&mut header)?;
    let word = u32::from_le_bytes(header[..4].try_into().expect("4 bytes"));
    let len = u64::from(word & !NOT_TRAINED_ON);
    if at + 8 + len > size {
        return Ok(Record::Broken { len: Some(len) });
    }
    let mut bytes = vec![0u8; len as usize];
    reader.read_exact(&mut bytes)?;
    Ok(if checksum(&bytes) == header[4..8] {
        Record::Whole { bytes, trained_on: word & NOT_TRAINED_ON == 0 }
    } else {
        Record::Broken { len: Some(len) }
    })
}

/// Reads every whole record of `file` from byte `from` on. Returns where the whole records
/// end (a torn tail may follow) and the records, each with whether it was trained on.
fn scan(path: &Path, file: &File, from: u64) -> anyhow::Result<(u64, Vec<(EpisodeReport, bool)>)> {
    let size = file.metadata()?.len();
    let mut reader = BufReader::new(file);
    let mut offset = 0u64;
    let mut replay = Vec::new();
    let damaged = loop {
        match read_record(&mut reader, offset, size)? {
            Record::Whole { bytes, trained_on } => {
                if offset >= from {
                    let report = wire::decode_episode(&bytes)
                        .with_context(|| format!("{}: record at byte {offset}", path.display()))?;
                    replay.push((report, trained_on));
                }
                offset += 8 + bytes.len() as u64;
            }
            Record::Broken { len } => break len,
        }
    };
    if offset < size {
        // A torn write leaves the end of the last batch. A record whose bytes are all
        // there, with a whole record after it, was damaged where acknowledged episodes lie.
        if let Some(next) = damaged.map(|len| offset + 8 + len).filter(|&next| next < size) {
            reader.seek(SeekFrom::Start(next))?;
            if matches!(read_record(&mut reader, next, size)?, Record::Whole { .. }) {
                anyhow::bail!(
                    "{}: the record at byte {offset} is damaged and a whole record follows it at byte {next}: \
                         not a torn tail, so the log is left as it is (cutting it would lose acknowledged episodes)",
                    path.display()
                );
            }
        }
    }
    Ok((offset, replay))
}

impl EpisodeLog {
    /// Opens (or creates) the log, reads every whole record from byte `from` on, and cuts
    /// off a torn tail. Returns the log and the records after `from`, each with whether it
    /// was trained on.
    pub fn open(path: &Path, from: u64) -> anyhow::Result<(EpisodeLog, Vec<(EpisodeReport, bool)>)> {
        let mut file = OpenOptions::new()
            .read(true)
            .append(true)
            .create(true)
            .open(path)
            .with_context(|| format!("{}: cannot open the episode log", path.display()))?;
        let (offset, replay) = scan(path, &file, from)?;
        if offset < file.metadata()?.len() {
            tracing::warn!(log = %path.display(), "cut off a torn record at the end of the log");
            file.set_len(offset)?;
        }
        file.seek(SeekFrom::End(0))?;
        Ok((EpisodeLog { path: path.to_path_buf(), file, len: offset, torn: false }, replay))
    }

    /// The whole records of a log, read without changing it (for audits).
    pub fn read(path: &Path) -> anyhow::Result<Vec<(EpisodeReport, bool)>> {
        let file = File::open(path).with_context(|| format!("{}: cannot open the episode log", path.display()))?;
        Ok(scan(path, &file, 0)?.1)
    }

    /// Appends a batch (each report with whether it is trained on) and syncs it to disk.
    /// On failure (a full disk, say) the batch is not in the log: it may be appended again.
    pub fn append(&mut self, reports: &[(&EpisodeReport, bool)]) -> anyhow::Result<()> {
        if self.torn {
            self.file
                .set_len(self.len)
                .with_context(|| format!("{}: cannot cut a failed append", self.path.display()))?;
            self.torn = false;
        }
        let mut buffer = Vec::new();
        for &(report, trained_on) in reports {
            let bytes = wire::encode_episode(report);
            let flag = if trained_on { 0 } else { NOT_TRAINED_ON };
            buffer.extend_from_slice(&(bytes.len() as u32 | flag).to_le_bytes());
            buffer.extend_from_slice(&checksum(&bytes));
            buffer.extend_from_slice(&bytes);
        }
        // A failed sync is treated as a failed write: what the page cache held may be lost.
        let written = self
            .file
            .write_all(&buffer)
            .with_context(|| format!("{}: cannot append", self.path.display()))
            .and_then(|()| self.file.sync_data().with_context(|| format!("{}: cannot sync", self.path.display())));
        if written.is_err() {
            // Cutting frees space, so it usually works at once on a full disk.
            self.torn = self.file.set_len(self.len).is_err();
        } else {
            self.len += buffer.len() as u64;
        }
        written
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

    /// An empty directory for a test's log, and the log's path in it.
    fn fresh(name: &str) -> (PathBuf, PathBuf) {
        let dir = std::env::temp_dir().join(format!("ltlzero-log-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("episodes.log");
        (dir, path)
    }

    /// What a learner killed in the middle of a write leaves: whole records are kept,
    /// the torn one is cut off, and replay starts where a checkpoint says.
    #[test]
    fn a_torn_tail_is_cut_and_whole_records_replay() {
        let (dir, path) = fresh("torn");
        let (mut log, replay) = EpisodeLog::open(&path, 0).unwrap();
        assert!(replay.is_empty());
        log.append(&[(&report(0), true), (&report(1), false)]).unwrap();
        let after_two = log.len();
        log.append(&[(&report(2), true)]).unwrap();
        let whole = log.len();
        drop(log);
        // A torn record: a header promising more bytes than follow.
        let mut file = OpenOptions::new().append(true).open(&path).unwrap();
        file.write_all(&[200, 0, 0, 0, 1, 2, 3, 4, 9, 9]).unwrap();
        drop(file);
        let (log, replay) = EpisodeLog::open(&path, 0).unwrap();
        assert_eq!(replay, vec![(report(0), true), (report(1), false), (report(2), true)], "with what was trained on");
        assert_eq!(log.len(), whole);
        assert_eq!(std::fs::metadata(&path).unwrap().len(), whole, "the torn tail is gone");
        drop(log);
        let (_, tail) = EpisodeLog::open(&path, after_two).unwrap();
        assert_eq!(tail, vec![(report(2), true)], "replay starts at the checkpoint's offset");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A damaged record with whole records after it is not a torn tail: the log is refused,
    /// not cut, so no acknowledged episode after it is lost.
    #[test]
    fn a_damaged_record_before_whole_ones_is_refused_not_cut() {
        let (dir, path) = fresh("damaged");
        let (mut log, _) = EpisodeLog::open(&path, 0).unwrap();
        log.append(&[(&report(0), true), (&report(1), true), (&report(2), true)]).unwrap();
        let size = log.len();
        drop(log);
        let mut data = std::fs::read(&path).unwrap();
        let second = 8 + u32::from_le_bytes(data[..4].try_into().unwrap()) as usize;
        data[second + 12] ^= 0xff; // inside the second record's bytes
        std::fs::write(&path, &data).unwrap();
        let error = EpisodeLog::open(&path, 0).err().expect("a damaged middle is refused").to_string();
        assert!(error.contains(&format!("record at byte {second} is damaged")), "{error}");
        assert_eq!(std::fs::metadata(&path).unwrap().len(), size, "nothing was cut");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
