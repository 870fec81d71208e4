//! Process memory as Linux reports it in `/proc/<pid>/status`: what every contender's
//! summary quotes beside its time (`peak_memory_bytes`), and what the chaos soak bounds.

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
}
