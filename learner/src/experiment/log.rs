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
//!
//! Compaction keeps the log small: once a checkpoint holds the merged search statistics of
//! its first records, those records are rewritten without their statistics (the bulk of a
//! record: 96 KB–2.7 MB an episode, against a few KB for the trajectory), flagged as
//! compacted, into a new file that is synced and renamed over the log. Every acknowledged
//! episode stays in the log, in order, with its origin and trajectory; a checkpoint counts
//! records, not bytes, so it stays valid whichever of the two files a crash leaves.

use anyhow::Context;
use ltlzero::transport::protocol::EpisodeReport;
use ltlzero::transport::wire;
use std::fs::{File, OpenOptions};
use std::io::{BufReader, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

pub struct EpisodeLog {
    path: PathBuf,
    file: File,
    /// Bytes of whole records.
    len: u64,
    records: u64,
    /// The leading records already compacted: a compaction with no more to do is skipped
    /// rather than rewriting the log (an idle experiment checkpoints every 30 s).
    compacted: u64,
    /// A failed append may have left part of its batch (never acknowledged) after the
    /// whole records; it is cut off before the next append, so that no whole record ever
    /// follows a broken one (which a reopen would refuse as damage).
    torn: bool,
}

fn checksum(bytes: &[u8]) -> [u8; 4] {
    crc32fast::hash(bytes).to_le_bytes()
}

/// The length word's flag for an episode not trained on.
const NOT_TRAINED_ON: u32 = 1 << 31;

/// The length word's flag for a compacted record: its statistics are in a checkpoint.
const COMPACTED: u32 = 1 << 30;

/// Records stay below 2^30 bytes, under the flags.
const MAX_RECORD_BYTES: usize = (1 << 30) - 1;

/// What lies at a position of the log.
enum Record {
    /// A whole record whose checksum holds.
    Whole { bytes: Vec<u8>, word: u32 },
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
    let len = u64::from(word & MAX_RECORD_BYTES as u32);
    if at + 8 + len > size {
        return Ok(Record::Broken { len: Some(len) });
    }
    let mut bytes = vec![0u8; len as usize];
    reader.read_exact(&mut bytes)?;
    Ok(if checksum(&bytes) == header[4..8] { Record::Whole { bytes, word } } else { Record::Broken { len: Some(len) } })
}

/// Where the whole records of a log end (a torn tail may follow), and how many of them
/// are compacted (they lead: compaction only ever rewrites a prefix).
struct WholeRecords {
    bytes: u64,
    count: u64,
    compacted: u64,
}

/// The bytes of one record: its length word (with `flags`), checksum and content.
fn frame(bytes: &[u8], flags: u32, into: &mut Vec<u8>) {
    into.extend_from_slice(&(bytes.len() as u32 | flags).to_le_bytes());
    into.extend_from_slice(&checksum(bytes));
    into.extend_from_slice(bytes);
}

/// Reads every whole record of `file`, handing each to `visit` with its index, flags and
/// bytes, and returns where the whole records end.
fn scan(
    path: &Path,
    file: &File,
    mut visit: impl FnMut(u64, u32, Vec<u8>) -> anyhow::Result<()>,
) -> anyhow::Result<WholeRecords> {
    let size = file.metadata()?.len();
    let mut reader = BufReader::new(file);
    reader.seek(SeekFrom::Start(0))?;
    let mut offset = 0u64;
    let mut count = 0u64;
    let mut compacted = 0u64;
    let damaged = loop {
        match read_record(&mut reader, offset, size)? {
            Record::Whole { bytes, word } => {
                let next = offset + 8 + bytes.len() as u64;
                let flags = word & !(MAX_RECORD_BYTES as u32);
                compacted += u64::from(flags & COMPACTED != 0);
                visit(count, flags, bytes).with_context(|| format!("{}: record at byte {offset}", path.display()))?;
                offset = next;
                count += 1;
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
    Ok(WholeRecords { bytes: offset, count, compacted })
}

/// Reads the records of `file` from index `from` on, each with whether it was trained on.
fn replay(path: &Path, file: &File, from: u64) -> anyhow::Result<(WholeRecords, Vec<(EpisodeReport, bool)>)> {
    let mut replay = Vec::new();
    let whole = scan(path, file, |index, flags, bytes| {
        if index >= from {
            replay.push((wire::decode_episode(&bytes)?, flags & NOT_TRAINED_ON == 0));
        }
        Ok(())
    })?;
    Ok((whole, replay))
}

/// Where a compaction writes the new log before it is renamed over the old one.
fn compaction_path(path: &Path) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(".compacting");
    path.with_file_name(name)
}

impl EpisodeLog {
    /// Opens (or creates) the log, reads every whole record from index `from` on, and cuts
    /// off a torn tail. Returns the log and the records from `from` on, each with whether
    /// it was trained on.
    pub fn open(path: &Path, from: u64) -> anyhow::Result<(EpisodeLog, Vec<(EpisodeReport, bool)>)> {
        // What a compaction cut short left: the log itself is whole without it.
        let _ = std::fs::remove_file(compaction_path(path));
        let mut file = OpenOptions::new()
            .read(true)
            .append(true)
            .create(true)
            .open(path)
            .with_context(|| format!("{}: cannot open the episode log", path.display()))?;
        let (whole, replay) = replay(path, &file, from)?;
        if whole.bytes < file.metadata()?.len() {
            tracing::warn!(log = %path.display(), "cut off a torn record at the end of the log");
            file.set_len(whole.bytes)?;
        }
        file.seek(SeekFrom::End(0))?;
        let log = EpisodeLog {
            path: path.to_path_buf(),
            file,
            len: whole.bytes,
            records: whole.count,
            compacted: whole.compacted,
            torn: false,
        };
        Ok((log, replay))
    }

    /// The whole records of a log, read without changing it (for audits); compacted ones
    /// come without their statistics.
    pub fn read(path: &Path) -> anyhow::Result<Vec<(EpisodeReport, bool)>> {
        let file = File::open(path).with_context(|| format!("{}: cannot open the episode log", path.display()))?;
        Ok(replay(path, &file, 0)?.1)
    }

    /// Rewrites the first `records` records without their statistics (a checkpoint holds
    /// them merged), leaving the rest as they are. On failure the log is as it was.
    pub fn compact(&mut self, records: u64) -> anyhow::Result<()> {
        let records = records.min(self.records);
        if records <= self.compacted {
            return Ok(());
        }
        self.cut_torn()?;
        let fresh = compaction_path(&self.path);
        let compacted = self.write_compacted(records, &fresh);
        let compacted = compacted.and_then(|file| {
            std::fs::rename(&fresh, &self.path).with_context(|| format!("{}: cannot rename", fresh.display()))?;
            Ok(file)
        });
        (self.file, self.len) = match compacted {
            Ok(compacted) => compacted,
            Err(e) => {
                let _ = std::fs::remove_file(&fresh);
                return Err(e);
            }
        };
        self.compacted = records;
        // The rename must be durable before anything is appended to the new file.
        if let Some(dir) = self.path.parent().filter(|d| !d.as_os_str().is_empty()) {
            File::open(dir)
                .and_then(|d| d.sync_all())
                .with_context(|| format!("{}: cannot sync the directory", dir.display()))?;
        }
        Ok(())
    }

    /// Writes the compacted log to `fresh`, synced, and returns it open for appending, with
    /// its length.
    fn write_compacted(&self, records: u64, fresh: &Path) -> anyhow::Result<(File, u64)> {
        let mut out = OpenOptions::new()
            .read(true)
            .append(true)
            .create(true)
            .truncate(false)
            .open(fresh)
            .with_context(|| format!("{}: cannot create", fresh.display()))?;
        out.set_len(0)?;
        let source = File::open(&self.path).with_context(|| format!("{}: cannot open", self.path.display()))?;
        let mut buffer = Vec::new();
        let mut written = 0u64;
        let whole = scan(&self.path, &source, |index, flags, bytes| {
            if index < records && flags & COMPACTED == 0 {
                let mut report = wire::decode_episode(&bytes)?;
                report.statistics = Vec::new();
                frame(&wire::encode_episode(&report), flags | COMPACTED, &mut buffer);
            } else {
                frame(&bytes, flags, &mut buffer);
            }
            if buffer.len() >= 1 << 20 {
                out.write_all(&buffer)?;
                written += buffer.len() as u64;
                buffer.clear();
            }
            Ok(())
        })?;
        anyhow::ensure!(
            whole.bytes == self.len && whole.count == self.records,
            "{}: {} whole records in {} bytes where {} in {} were written",
            self.path.display(),
            whole.count,
            whole.bytes,
            self.records,
            self.len
        );
        out.write_all(&buffer)?;
        written += buffer.len() as u64;
        out.sync_all().with_context(|| format!("{}: cannot sync", fresh.display()))?;
        Ok((out, written))
    }

    /// Cuts what a failed append may have left after the whole records.
    fn cut_torn(&mut self) -> anyhow::Result<()> {
        if self.torn {
            self.file
                .set_len(self.len)
                .with_context(|| format!("{}: cannot cut a failed append", self.path.display()))?;
            self.torn = false;
        }
        Ok(())
    }

    /// Appends a batch (each report with whether it is trained on) and syncs it to disk.
    /// On failure (a full disk, say) the batch is not in the log: it may be appended again.
    pub fn append(&mut self, reports: &[(&EpisodeReport, bool)]) -> anyhow::Result<()> {
        self.cut_torn()?;
        let mut buffer = Vec::new();
        for &(report, trained_on) in reports {
            let bytes = wire::encode_episode(report);
            anyhow::ensure!(
                bytes.len() <= MAX_RECORD_BYTES,
                "{}: an episode of {} bytes is past the log's record limit",
                self.path.display(),
                bytes.len()
            );
            frame(&bytes, if trained_on { 0 } else { NOT_TRAINED_ON }, &mut buffer);
        }
        // A failed sync is treated as a failed write: what the page cache held may be lost.
        let started = Instant::now();
        let written = self
            .file
            .write_all(&buffer)
            .with_context(|| format!("{}: cannot append", self.path.display()))
            .and_then(|()| self.file.sync_data().with_context(|| format!("{}: cannot sync", self.path.display())));
        crate::telemetry::INSTRUMENTS.log_sync_seconds.observe(started.elapsed().as_secs_f64());
        if written.is_err() {
            // Cutting frees space, so it usually works at once on a full disk.
            self.torn = self.file.set_len(self.len).is_err();
        } else {
            self.len += buffer.len() as u64;
            self.records += reports.len() as u64;
        }
        written
    }

    /// Whole records: where a checkpoint taken now says replay starts.
    pub fn records(&self) -> u64 {
        self.records
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ltlzero::method::episode::{Episode, EpisodeStep};
    use ltlzero::method::search::{Expansion, NodeDelta};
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
                simulator_calls: 3,
                expansions: 2,
            },
            statistics: vec![],
        }
    }

    /// A report with search statistics, as actors send them.
    fn searched(sequence: u64) -> EpisodeReport {
        let delta = |key| NodeDelta {
            key,
            expansion: Some(Expansion { prior: [0.25; 4], leaf_value: 0.5 }),
            visits: [3, 1, 0, 2],
            value_sum: [1.5, 0.25, 0.0, 1.0],
            successors: Vec::new(),
        };
        EpisodeReport { statistics: (0..200).map(delta).collect(), ..report(sequence) }
    }

    fn size(path: &Path) -> u64 {
        std::fs::metadata(path).unwrap().len()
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
        log.append(&[(&report(2), true)]).unwrap();
        let whole = size(&path);
        drop(log);
        // A torn record: a header promising more bytes than follow.
        let mut file = OpenOptions::new().append(true).open(&path).unwrap();
        file.write_all(&[200, 0, 0, 0, 1, 2, 3, 4, 9, 9]).unwrap();
        drop(file);
        let (log, replay) = EpisodeLog::open(&path, 0).unwrap();
        assert_eq!(replay, vec![(report(0), true), (report(1), false), (report(2), true)], "with what was trained on");
        assert_eq!(log.records(), 3);
        assert_eq!(size(&path), whole, "the torn tail is gone");
        drop(log);
        let (_, tail) = EpisodeLog::open(&path, 2).unwrap();
        assert_eq!(tail, vec![(report(2), true)], "replay starts at the checkpoint's record");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A damaged record with whole records after it is not a torn tail: the log is refused,
    /// not cut, so no acknowledged episode after it is lost.
    #[test]
    fn a_damaged_record_before_whole_ones_is_refused_not_cut() {
        let (dir, path) = fresh("damaged");
        let (mut log, _) = EpisodeLog::open(&path, 0).unwrap();
        log.append(&[(&report(0), true), (&report(1), true), (&report(2), true)]).unwrap();
        let whole = size(&path);
        drop(log);
        let mut data = std::fs::read(&path).unwrap();
        let second = 8 + u32::from_le_bytes(data[..4].try_into().unwrap()) as usize;
        data[second + 12] ^= 0xff; // inside the second record's bytes
        std::fs::write(&path, &data).unwrap();
        let error = EpisodeLog::open(&path, 0).err().expect("a damaged middle is refused").to_string();
        assert!(error.contains(&format!("record at byte {second} is damaged")), "{error}");
        assert_eq!(size(&path), whole, "nothing was cut");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// Compaction drops the statistics a checkpoint holds and nothing else: every episode
    /// stays, in order, with its flag; the records after the checkpoint replay whole, and
    /// appends after a compaction land in the log that a reopen reads.
    #[test]
    fn compaction_drops_checkpointed_statistics_and_keeps_every_episode() {
        let (dir, path) = fresh("compact");
        let (mut log, _) = EpisodeLog::open(&path, 0).unwrap();
        log.append(&[(&searched(0), true), (&searched(1), false), (&searched(2), true)]).unwrap();
        let before = size(&path);
        log.compact(2).unwrap();
        let after = size(&path);
        assert!(after * 2 < before, "two of three records lost their statistics: {before} → {after} bytes");
        let inode = || std::os::unix::fs::MetadataExt::ino(&std::fs::metadata(&path).unwrap());
        let compacted = inode();
        log.compact(2).unwrap();
        assert_eq!((size(&path), inode()), (after, compacted), "compacting again rewrites nothing");
        log.append(&[(&searched(3), true)]).unwrap();
        drop(log);
        let bare = |s| EpisodeReport { statistics: vec![], ..searched(s) };
        let every = EpisodeLog::read(&path).unwrap();
        assert_eq!(every, vec![(bare(0), true), (bare(1), false), (searched(2), true), (searched(3), true)]);
        let (mut log, tail) = EpisodeLog::open(&path, 2).unwrap();
        assert_eq!(tail, vec![(searched(2), true), (searched(3), true)], "after the checkpoint: whole");
        assert_eq!(log.records(), 4);
        log.compact(2).unwrap();
        assert_eq!(inode(), compacted, "a reopened log knows what is compacted already");
        assert!(!compaction_path(&path).exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A compaction cut short by a kill leaves its new file beside an intact log: a reopen
    /// removes it and reads the log as it was.
    #[test]
    fn a_compaction_cut_short_leaves_the_log_whole() {
        let (dir, path) = fresh("compact-killed");
        let (mut log, _) = EpisodeLog::open(&path, 0).unwrap();
        log.append(&[(&searched(0), true), (&searched(1), true)]).unwrap();
        drop(log);
        std::fs::write(compaction_path(&path), b"half a compacted log").unwrap();
        let (log, replay) = EpisodeLog::open(&path, 0).unwrap();
        assert_eq!(replay, vec![(searched(0), true), (searched(1), true)]);
        assert_eq!(log.records(), 2);
        assert!(!compaction_path(&path).exists(), "the leftover is removed");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
