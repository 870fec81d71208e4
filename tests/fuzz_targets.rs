//! Every fuzz target, briefly: a few thousand generated and mutated inputs each, with a
//! fixed seed, must neither panic nor abort. The long runs are `--bin fuzz` (tests/fuzz/).

use ltlzero_tests::fuzz::{self, Budget, Fixture, TARGETS};
use std::time::Duration;

#[test]
fn no_fuzz_target_crashes_on_a_short_seeded_run() {
    let fixture = Fixture::new(&ltlzero_tests::workspace().join("cases"));
    let mut failures = Vec::new();
    for (i, target) in TARGETS.iter().enumerate() {
        // A count, not a time, so that every run tries the same inputs; the time cap only
        // keeps a slow machine within CI's limit.
        let budget = Budget { inputs: 3000, time: Duration::from_secs(60), slow: Duration::from_secs(5) };
        let report = fuzz::run(target, &fixture, 0x5eed + i as u64, budget, None);
        assert!(report.inputs >= 100, "{}: only {} inputs tried", target.name, report.inputs);
        assert!(report.accepted > 0, "{}: no input was accepted: the corpus or generator is broken", target.name);
        assert!(report.accepted < report.inputs, "{}: every input was accepted: nothing was refused", target.name);
        for (seconds, input) in report.slow {
            failures.push(format!("{}: {seconds:.1} s on {:?}", target.name, String::from_utf8_lossy(&input)));
        }
        for crash in report.crashes {
            failures.push(format!("{}: {} on {:?}", target.name, crash.message, String::from_utf8_lossy(&crash.input)));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
