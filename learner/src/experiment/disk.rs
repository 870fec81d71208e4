//! A full disk is a fault the experiment waits out, not one it dies of.
//!
//! When a write to the experiment's directory fails for want of space (the episode log,
//! metrics.jsonl, a checkpoint, the run files), the loop does not fail: it holds the
//! episodes it could not make durable (unacknowledged, so their actors wait, and within
//! the inbound budget, so memory stays bounded), keeps the last checkpoint as it was, says
//! why in its status, and tries the writes again every [`RETRY_EVERY`] until they pass.
//! Any other write error still fails the experiment.

use std::io::Write;
use std::time::{Duration, Instant};

/// How often a stalled loop tries its writes again.
pub const RETRY_EVERY: Duration = Duration::from_secs(1);

/// Whether `error` (anywhere in its chain) is the file system being out of space or quota.
pub fn out_of_space(error: &anyhow::Error) -> bool {
    error.chain().any(|cause| {
        cause
            .downcast_ref::<std::io::Error>()
            .is_some_and(|e| matches!(e.kind(), std::io::ErrorKind::StorageFull | std::io::ErrorKind::QuotaExceeded))
    })
}

/// The loop is waiting for disk space.
pub struct Stall {
    /// The write that failed last, and why.
    reason: String,
    pub since: Instant,
    last_try: Instant,
    /// Whether a write of the current try failed.
    failed: bool,
}

impl Stall {
    pub fn new(reason: String) -> Stall {
        let now = Instant::now();
        Stall { reason, since: now, last_try: now, failed: true }
    }

    /// Whether it is time to try the writes again; if so, a try begins (and the next is
    /// [`RETRY_EVERY`] away).
    pub fn begin_try(&mut self) -> bool {
        let due = self.last_try.elapsed() >= RETRY_EVERY;
        if due {
            self.last_try = Instant::now();
            self.failed = false;
        }
        due
    }

    /// A write of this try failed.
    pub fn fail(&mut self, reason: String) {
        self.reason = reason;
        self.failed = true;
    }

    /// Whether every write of the last try passed.
    pub fn recovered(&self) -> bool {
        !self.failed
    }

    /// What `ctl status` shows as the reason.
    pub fn describe(&self) -> String {
        format!("paused for {:.0} s, waiting for disk space: {}", self.since.elapsed().as_secs_f64(), self.reason)
    }
}

/// An append-only text file whose lines wait in memory until a write takes them, so that
/// a failed write never leaves half a line that a later one would continue: std's
/// `BufWriter` gives up a line it could only partly buffer.
pub struct PendingLines {
    file: std::fs::File,
    pending: Vec<u8>,
}

impl PendingLines {
    pub fn new(file: std::fs::File) -> PendingLines {
        PendingLines { file, pending: Vec::new() }
    }

    /// Queues `line` (a newline is added) for the next [`flush`](Self::flush). The loop
    /// flushes before it logs a batch, so at most a batch's lines wait.
    pub fn push(&mut self, line: &[u8]) {
        self.pending.extend_from_slice(line);
        self.pending.push(b'\n');
    }

    /// Writes what is pending; on an error the unwritten rest stays pending.
    pub fn flush(&mut self) -> std::io::Result<()> {
        while !self.pending.is_empty() {
            match self.file.write(&self.pending) {
                Ok(0) => return Err(std::io::ErrorKind::WriteZero.into()),
                Ok(n) => drop(self.pending.drain(..n)),
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `/dev/full` fails every write with ENOSPC: the lines wait, and the error is the
    /// kind a stall is made of.
    #[test]
    fn lines_a_full_disk_refuses_stay_pending_and_count_as_out_of_space() {
        let Ok(full) = std::fs::OpenOptions::new().write(true).open("/dev/full") else {
            eprintln!("skipped: no /dev/full here");
            return;
        };
        let mut lines = PendingLines::new(full);
        for _ in 0..1000 {
            lines.push(b"0123456789");
        }
        let error = lines.flush().unwrap_err();
        assert_eq!(lines.pending.len(), 1000 * 11, "nothing was lost");
        assert!(out_of_space(&anyhow::Error::new(error).context("metrics.jsonl: cannot write")));
        assert!(!out_of_space(&anyhow::anyhow!("some other failure")));
        let permission = std::io::Error::from(std::io::ErrorKind::PermissionDenied);
        assert!(!out_of_space(&anyhow::Error::new(permission)));
    }

    /// Into a real file, pending lines are written whole and in order.
    #[test]
    fn pending_lines_reach_the_file_whole() {
        let path = std::env::temp_dir().join(format!("ltlzero-pending-{}", std::process::id()));
        let file = std::fs::File::create(&path).unwrap();
        let mut lines = PendingLines::new(file);
        for i in 0..2000 {
            lines.push(format!("line {i}").as_bytes());
            if i % 300 == 0 {
                lines.flush().unwrap();
            }
        }
        lines.flush().unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(text.lines().count(), 2000);
        assert!(text.lines().enumerate().all(|(i, l)| l == format!("line {i}")));
        std::fs::remove_file(&path).unwrap();
    }
}
