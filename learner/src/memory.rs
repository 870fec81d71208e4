//! Process memory as Linux reports it in `/proc/<pid>/status`: what every contender's
//! summary quotes beside its time (`peak_memory_bytes`), what the chaos soak bounds, and
//! what a suite's cell used ([`PeakWatch`]: this process and its actor processes).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

/// A `kB` field of `/proc/<pid>/status` (`VmRSS`, `VmHWM`, ...), in bytes.
fn status_field(pid: &str, field: &str) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = status.lines().find_map(|l| l.strip_prefix(field)?.strip_prefix(':'))?;
    let kib: u64 = line.trim().trim_end_matches("kB").trim().parse().ok()?;
    Some(kib * 1024)
}

/// A process's resident memory now, in bytes.
pub fn resident_bytes(pid: u32) -> Option<u64> {
    status_field(&pid.to_string(), "VmRSS")
}

/// This process's peak resident memory so far, in bytes (0 where `/proc` is missing).
pub fn peak_resident_bytes() -> u64 {
    status_field("self", "VmHWM").unwrap_or(0)
}

/// Restarts this process's peak (`VmHWM`) from what is resident now, where Linux allows it
/// (`/proc/self/clear_refs`); elsewhere the peak stays the process's whole-life one.
fn reset_peak() {
    let _ = std::fs::write("/proc/self/clear_refs", "5");
}

/// The processes whose parent is this one (the local actors), from `/proc/<pid>/stat`.
fn children() -> Vec<u32> {
    let me = std::process::id();
    let Ok(entries) = std::fs::read_dir("/proc") else { return Vec::new() };
    entries
        .filter_map(|e| e.ok()?.file_name().to_str()?.parse::<u32>().ok())
        .filter(|pid| {
            // `pid (name) state ppid ...`: the name may hold spaces, so read after its `)`.
            let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else { return false };
            let after = stat.rsplit_once(')').map_or("", |(_, rest)| rest);
            after.split_whitespace().nth(1).and_then(|p| p.parse::<u32>().ok()) == Some(me)
        })
        .collect()
}

/// The peak memory of a piece of work: this process's exact peak since the watch started,
/// or, where that is less, the largest sum of this process's and its children's resident
/// memory seen by sampling every 100 ms (actor processes start and end with the work).
pub struct PeakWatch {
    stop: Arc<AtomicBool>,
    peak: Arc<AtomicU64>,
    sampler: Option<std::thread::JoinHandle<()>>,
}

impl PeakWatch {
    pub fn start() -> PeakWatch {
        reset_peak();
        let (stop, peak) = (Arc::new(AtomicBool::new(false)), Arc::new(AtomicU64::new(0)));
        let (stop_, peak_) = (stop.clone(), peak.clone());
        let sampler = std::thread::spawn(move || {
            while !stop_.load(Ordering::Relaxed) {
                let me = resident_bytes(std::process::id()).unwrap_or(0);
                let total = me + children().into_iter().filter_map(resident_bytes).sum::<u64>();
                peak_.fetch_max(total, Ordering::Relaxed);
                std::thread::sleep(Duration::from_millis(100));
            }
        });
        PeakWatch { stop, peak, sampler: Some(sampler) }
    }

    /// The peak, in bytes, since [`PeakWatch::start`].
    pub fn finish(mut self) -> u64 {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(sampler) = self.sampler.take() {
            let _ = sampler.join();
        }
        self.peak.load(Ordering::Relaxed).max(peak_resident_bytes())
    }
}

impl Drop for PeakWatch {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn this_process_has_a_peak_at_least_its_current_memory() {
        let held = vec![1u8; 8 << 20];
        let now = resident_bytes(std::process::id()).expect("Linux reports VmRSS");
        assert!(now >= held.len() as u64, "{now} bytes resident while holding 8 MiB");
        assert!(peak_resident_bytes() >= now, "the peak is at least what is resident now");
    }

    #[test]
    fn a_peak_watch_counts_the_memory_of_child_processes() {
        let watch = PeakWatch::start();
        // A child that holds ~40 MiB for a second: the watch adds its memory to ours.
        let mut child = std::process::Command::new("python3")
            .args(["-c", "import time; b = bytearray(40 << 20); time.sleep(1.0)"])
            .spawn()
            .expect("python3 is on every machine this runs on");
        child.wait().expect("the child ends");
        let peak = watch.finish();
        let own = resident_bytes(std::process::id()).expect("Linux reports VmRSS");
        assert!(peak >= own + (30 << 20), "peak {peak} should hold the child's 40 MiB beside our {own}");
    }
}
