//! A short `learner bench chaos`: one minute of faults against `learner serve` (actor kills,
//! a learner kill, and where this runs as root a cut link and a full disk), after which every
//! acknowledged episode must be in its log and every other invariant the soak checks must
//! hold. The long soak is the same command with `--minutes 20` (README).

use ltlzero_tests::{binary, scratch_dir};

/// The count in the soak's table row for `fault`.
fn count(report: &str, fault: &str) -> usize {
    report
        .lines()
        .find(|l| l.starts_with(fault))
        .and_then(|l| l[fault.len()..].split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no `{fault}` row in:\n{report}"))
}

#[test]
fn a_minute_of_chaos_loses_no_acknowledged_episode() {
    let dir = scratch_dir("chaos");
    let out = std::process::Command::new(binary("learner"))
        .args(["bench", "chaos", "--minutes", "1", "--seed", "3", "--settle-seconds", "240", "--work-dir"])
        .arg(&dir)
        .current_dir(ltlzero_tests::workspace())
        .output()
        .unwrap();
    let report = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{report}\n{}", String::from_utf8_lossy(&out.stderr));
    assert!(report.contains("every invariant held"), "{report}");
    assert!(count(&report, "actor kills") >= 1, "{report}");
    assert_eq!(count(&report, "learner kills"), 1, "{report}");
    // Where namespaces and a tmpfs can be made, the link and disk faults happened too.
    let isolated = !report.contains("link cuts skipped");
    if isolated {
        assert_eq!(count(&report, "link cuts"), 1, "{report}");
    } else {
        eprintln!("link cuts skipped here: {}", report.lines().next().unwrap_or_default());
    }
    if !report.contains("full disk skipped") {
        assert_eq!(count(&report, "full disks"), 1, "{report}");
    }
    let acknowledged = report.lines().find(|l| l.starts_with("acknowledged episodes in their logs")).unwrap();
    assert!(!acknowledged.contains(": 0 of 0"), "{report}");
    std::fs::remove_dir_all(&dir).unwrap();
}
