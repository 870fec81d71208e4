//! A fuzz harness on stable Rust for every decoder of untrusted input ([`targets`]):
//! structured generators and byte mutations of a corpus of valid inputs ([`mutate`]),
//! run for a number of inputs or seconds. A panic is caught and reported with its input;
//! an abort (a stack overflow, an allocation that fails) cannot be caught, so the input
//! being tried is written to the crash directory from the SIGABRT handler first.
//!
//! `cargo run --release -p ltlzero-tests --bin fuzz -- --help` runs it for as long as one
//! likes; `tests/fuzz_targets.rs` runs every target briefly in the test suite.

pub mod mutate;
pub mod targets;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::ffi::CString;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicPtr, AtomicUsize, Ordering};
use std::time::{Duration, Instant};
pub use targets::{Fixture, TARGETS, Target};

/// How long a target runs: whichever ends first.
#[derive(Clone, Copy, Debug)]
pub struct Budget {
    pub inputs: u64,
    pub time: Duration,
    /// An input that takes longer than this is reported as slow: work on untrusted input
    /// must be bounded in time too.
    pub slow: Duration,
}

/// An input that made a target panic.
#[derive(Debug)]
pub struct Crash {
    pub message: String,
    pub input: Vec<u8>,
    /// Where the input was saved, if a crash directory was given.
    pub saved: Option<PathBuf>,
}

/// What one target's run did.
#[derive(Debug)]
pub struct Report {
    pub target: &'static str,
    pub inputs: u64,
    /// Inputs the target accepted (parsed, decoded, loaded): the rest were refused.
    pub accepted: u64,
    pub seconds: f64,
    pub crashes: Vec<Crash>,
    /// Inputs that took longer than [`Budget::slow`], with their seconds (the slowest 8).
    pub slow: Vec<(f64, Vec<u8>)>,
}

/// The input being tried, for the SIGABRT handler.
static CURRENT: AtomicPtr<u8> = AtomicPtr::new(std::ptr::null_mut());
static CURRENT_LEN: AtomicUsize = AtomicUsize::new(0);
/// Where the handler writes it (a C string, leaked: the handler may run at any time).
static ABORT_PATH: AtomicPtr<libc::c_char> = AtomicPtr::new(std::ptr::null_mut());

extern "C" fn on_abort(_: libc::c_int) {
    // Only async-signal-safe calls: open, write, close.
    let path = ABORT_PATH.load(Ordering::SeqCst);
    let (data, len) = (CURRENT.load(Ordering::SeqCst), CURRENT_LEN.load(Ordering::SeqCst));
    if !path.is_null() && !data.is_null() {
        // SAFETY: `path` is a leaked NUL-terminated string; `data` points at `len` bytes
        // that live while the target runs on them.
        unsafe {
            let fd = libc::open(path, libc::O_WRONLY | libc::O_CREAT | libc::O_TRUNC, 0o644);
            if fd >= 0 {
                libc::write(fd, data.cast(), len);
                libc::close(fd);
            }
            let note = b"fuzz: the process aborted; the input it was trying is in the crash directory\n";
            libc::write(2, note.as_ptr().cast(), note.len());
        }
    }
    // End as an abort does, also when the signal came from outside (`timeout -s ABRT`).
    // SAFETY: both calls are async-signal-safe.
    unsafe {
        libc::signal(libc::SIGABRT, libc::SIG_DFL);
        libc::raise(libc::SIGABRT);
    }
}

fn watch_aborts(crash_dir: &Path, target: &str) {
    let path = crash_dir.join(format!("{target}-abort.bin"));
    let path = CString::new(path.to_string_lossy().into_owned()).expect("a path without NUL");
    let old = ABORT_PATH.swap(path.into_raw(), Ordering::SeqCst);
    if !old.is_null() {
        // SAFETY: it came from `CString::into_raw` above, and the handler no longer sees it.
        drop(unsafe { CString::from_raw(old) });
    }
    // SAFETY: installing a handler that only makes async-signal-safe calls.
    unsafe { libc::signal(libc::SIGABRT, on_abort as extern "C" fn(libc::c_int) as libc::sighandler_t) };
}

/// Runs `target` from `seed` within `budget`. Crashing inputs are saved to `crash_dir`
/// (if given) as `<target>-<n>.bin`; an abort's as `<target>-abort.bin`.
pub fn run(target: &Target, fixture: &Fixture, seed: u64, budget: Budget, crash_dir: Option<&Path>) -> Report {
    if let Some(dir) = crash_dir {
        std::fs::create_dir_all(dir).expect("the crash directory");
        watch_aborts(dir, target.name);
    }
    // Panics are expected and reported here, not printed by the default hook.
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut corpus = target.corpus(fixture);
    let (started, mut inputs, mut accepted, mut crashes, mut slow) =
        (Instant::now(), 0u64, 0u64, Vec::new(), Vec::new());
    while inputs < budget.inputs && started.elapsed() < budget.time {
        let input = target.input(&corpus, &mut rng);
        CURRENT_LEN.store(input.len(), Ordering::SeqCst);
        CURRENT.store(input.as_ptr().cast_mut(), Ordering::SeqCst);
        let clock = Instant::now();
        let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| target.run(fixture, &input)));
        CURRENT.store(std::ptr::null_mut(), Ordering::SeqCst);
        if clock.elapsed() > budget.slow {
            slow.push((clock.elapsed().as_secs_f64(), input.clone()));
            slow.sort_by(|a: &(f64, Vec<u8>), b| b.0.total_cmp(&a.0));
            slow.truncate(8);
        }
        inputs += 1;
        match outcome {
            Ok(true) => {
                accepted += 1;
                // Accepted inputs join the corpus now and then: mutations reach further
                // from there than from the seeds alone.
                if corpus.len() < 4096 && input.len() < 1 << 16 && rng.random_bool(0.02) {
                    corpus.push(input);
                }
            }
            Ok(false) => {}
            Err(payload) => {
                let message = payload
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| payload.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_else(|| "a panic without a message".into());
                let saved = crash_dir.map(|dir| {
                    let path = dir.join(format!("{}-{}.bin", target.name, crashes.len()));
                    std::fs::write(&path, &input).expect("a crash file");
                    path
                });
                crashes.push(Crash { message, input, saved });
            }
        }
    }
    std::panic::set_hook(hook);
    Report { target: target.name, inputs, accepted, seconds: started.elapsed().as_secs_f64(), crashes, slow }
}

/// The target called `name`.
pub fn target(name: &str) -> Option<&'static Target> {
    TARGETS.iter().find(|t| t.name == name)
}
