//! Shared helpers for the end-to-end tests: paths, the built binaries, and inputs that
//! only exist beside the repository (../shared) or after .ci/run installed them.

#[path = "fuzz/mod.rs"]
pub mod fuzz;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

/// The workspace root.
pub fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("tests/ sits in the workspace").to_path_buf()
}

/// A shipped case file, by name.
pub fn case_path(name: &str) -> PathBuf {
    workspace().join("cases").join(format!("{name}.toml"))
}

/// Whether this is a CI run, where inputs that local runs may lack are required.
pub fn in_ci() -> bool {
    std::env::var_os("CI").is_some_and(|v| !v.is_empty() && v != "false")
}

/// Returns `Some(path)` if it exists. Otherwise fails under CI, and locally prints why
/// the caller is skipped and returns `None`.
pub fn required_input(path: PathBuf, what: &str) -> Option<PathBuf> {
    if path.exists() {
        return Some(path);
    }
    assert!(!in_ci(), "{what} is missing at {} (CI must provide it)", path.display());
    eprintln!("skipped: {what} is missing at {}", path.display());
    None
}

/// What cargo sets in a test's environment (a name ending in `_` stands for a prefix).
const SET_FOR_A_TEST: &[&str] = &[
    "CARGO_MANIFEST_DIR",
    "CARGO_MANIFEST_PATH",
    "CARGO_MANIFEST_LINKS",
    "CARGO_PKG_",
    "CARGO_CRATE_NAME",
    "CARGO_BIN_NAME",
    "CARGO_BIN_EXE_",
    "CARGO_PRIMARY_PACKAGE",
    "CARGO_TARGET_TMPDIR",
    "CARGO_RUSTC_CURRENT_DIR",
    "OUT_DIR",
];

/// The path of a workspace binary, built (once per test process) with the profile these
/// tests were built with.
///
/// The build selects the whole workspace, as `cargo test --workspace` does, so that features
/// unify the same way and the test run's artifacts are reused (a `--package` build unifies
/// fewer features and recompiles candle). It also leaves out the variables cargo sets for a
/// running test: build scripts that watch them (ring watches `CARGO_MANIFEST_DIR`) would
/// otherwise rerun and rebuild everything above them.
pub fn binary(name: &str) -> PathBuf {
    static BUILT: OnceLock<std::sync::Mutex<Vec<(String, PathBuf)>>> = OnceLock::new();
    let built = BUILT.get_or_init(Default::default);
    let mut built = built.lock().expect("no test panics while holding this lock");
    if let Some((_, path)) = built.iter().find(|(n, _)| n == name) {
        return path.clone();
    }
    let mut build =
        escargot::CargoBuild::new().arg("--workspace").bin(name).manifest_path(workspace().join("Cargo.toml"));
    for (key, _) in std::env::vars_os() {
        let key = key.to_string_lossy();
        if SET_FOR_A_TEST.iter().any(|set| key == *set || (set.ends_with('_') && key.starts_with(set))) {
            build = build.env_remove(&*key);
        }
    }
    if !cfg!(debug_assertions) {
        build = build.release();
    }
    let path = build.run().unwrap_or_else(|e| panic!("building {name}: {e}")).path().to_path_buf();
    built.push((name.to_string(), path.clone()));
    path
}

/// An empty scratch directory for one test of this process (not created).
pub fn scratch_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("ltlzero-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// A command for a workspace binary, run from the workspace root.
pub fn command(name: &str) -> Command {
    let mut command = Command::new(binary(name));
    command.current_dir(workspace());
    command
}

/// A spawned process that is killed (by its id) when dropped, also when a test fails.
pub struct Spawned(pub std::process::Child);

impl Spawned {
    pub fn spawn(command: &mut Command) -> Spawned {
        Spawned(command.spawn().expect("the binary starts"))
    }

    /// SIGKILL, now.
    pub fn kill(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

impl Drop for Spawned {
    fn drop(&mut self) {
        self.kill();
    }
}

/// Polls `condition` every 100 ms for up to `seconds`; panics with `what` on timeout.
pub fn wait_until(seconds: f64, what: &str, mut condition: impl FnMut() -> bool) {
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs_f64(seconds);
    while std::time::Instant::now() < deadline {
        if condition() {
            return;
        }
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    panic!("timed out after {seconds} s waiting for {what}");
}

/// A TCP port on 127.0.0.1 that was free a moment ago.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// A CA and a certificate for `names` signed by it, written as PEM files into `dir`:
/// (ca.pem, cert.pem, key.pem).
pub fn tls_material(dir: &Path, names: &[&str]) -> (PathBuf, PathBuf, PathBuf) {
    use rcgen::{BasicConstraints, CertificateParams, CertifiedIssuer, IsCa, KeyPair};
    std::fs::create_dir_all(dir).unwrap();
    let mut ca_params = CertificateParams::new(Vec::<String>::new()).unwrap();
    ca_params.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    let ca = CertifiedIssuer::self_signed(ca_params, KeyPair::generate().unwrap()).unwrap();
    let key = KeyPair::generate().unwrap();
    let names: Vec<String> = names.iter().map(|n| n.to_string()).collect();
    let cert = CertificateParams::new(names).unwrap().signed_by(&key, &ca).unwrap();
    let paths = (dir.join("ca.pem"), dir.join("cert.pem"), dir.join("key.pem"));
    std::fs::write(&paths.0, ca.pem()).unwrap();
    std::fs::write(&paths.1, cert.pem()).unwrap();
    std::fs::write(&paths.2, key.serialize_pem()).unwrap();
    paths
}

/// The episodes in an experiment's log (docs/formats.md), read by the format rather than by
/// the learner's code: the whole records, a record being written at the end left out.
pub fn logged_reports(log: &Path) -> Vec<ltlzero::transport::protocol::EpisodeReport> {
    let bytes = std::fs::read(log).unwrap();
    let (mut at, mut found) = (0, Vec::new());
    while at + 8 <= bytes.len() {
        // The low 30 bits of the length word: the top two are flags.
        let len = (u32::from_le_bytes(bytes[at..at + 4].try_into().unwrap()) & ((1 << 30) - 1)) as usize;
        let Some(record) = bytes.get(at + 8..at + 8 + len) else { break };
        found.push(ltlzero::transport::wire::decode_episode(record).unwrap());
        at += 8 + len;
    }
    found
}
