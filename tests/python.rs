//! The Python package end to end: maturin builds the wheel, a virtual environment installs
//! it beside Gymnasium and pytest (which .ci/run installs from PyPI), and python/tests runs
//! against it with the workspace's `learner` for the comparisons with `learner eval`,
//! `learner solve`, `learner dfa` and `learner serve`.

use ltlzero_tests::{binary, in_ci, workspace};
use std::path::Path;
use std::process::Command;

/// Whether `python3 -c CODE` succeeds.
fn python_has(code: &str) -> bool {
    Command::new("python3").args(["-c", code]).output().is_ok_and(|o| o.status.success())
}

#[test]
fn the_python_package_builds_installs_and_passes_its_tests() {
    let needed = "import maturin, gymnasium, pytest, numpy";
    if !python_has(needed) {
        assert!(!in_ci(), "python3 lacks maturin, gymnasium, pytest or numpy: .ci/run installs them with pip");
        eprintln!("skipped: pip install maturin gymnasium pytest numpy");
        return;
    }
    let root = workspace();
    let target = root.join("target");
    let wheels = target.join("python-wheels");
    let _ = std::fs::remove_dir_all(&wheels);
    let learner = binary("learner");
    let mut maturin = Command::new("python3");
    // What cargo sets for this test process (CARGO_MANIFEST_DIR, CARGO_PKG_*, ...) is not the
    // build's environment: ring's build script reruns when CARGO_MANIFEST_DIR changes, and
    // with it everything above ring would be rebuilt here, and again by the next cargo build.
    for (key, _) in std::env::vars_os() {
        let key = key.to_string_lossy();
        let set_by_cargo_test = ["CARGO_MANIFEST_", "CARGO_PKG_", "CARGO_CRATE_", "CARGO_BIN_", "CARGO_TARGET_TMPDIR"]
            .iter()
            .any(|prefix| key.starts_with(prefix))
            || key == "CARGO_PRIMARY_PACKAGE";
        if set_by_cargo_test {
            maturin.env_remove(&*key);
        }
    }
    let built = maturin
        .args(["-m", "maturin", "build", "--release", "--quiet", "--manifest-path"])
        .arg(root.join("python/Cargo.toml"))
        .arg("--out")
        .arg(&wheels)
        .args(["--interpreter", "python3"])
        .output()
        .unwrap();
    assert!(built.status.success(), "maturin build failed:\n{}", String::from_utf8_lossy(&built.stderr));
    let wheel = std::fs::read_dir(&wheels)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|e| e == "whl"))
        .expect("maturin wrote a wheel");
    let name = wheel.file_name().unwrap().to_string_lossy().to_string();
    assert!(name.contains("abi3"), "one wheel for every CPython from 3.9: {name}");

    // A fresh environment with the system's packages (Gymnasium, pytest, NumPy) and the wheel.
    let venv = target.join("python-venv");
    let _ = std::fs::remove_dir_all(&venv);
    let made = Command::new("python3").args(["-m", "venv", "--system-site-packages"]).arg(&venv).status().unwrap();
    assert!(made.success(), "python3 -m venv failed");
    let python = venv.join("bin/python");
    let installed = Command::new(&python)
        .args(["-m", "pip", "install", "--quiet", "--no-deps", "--no-index", "--disable-pip-version-check"])
        .arg(&wheel)
        .output()
        .unwrap();
    assert!(installed.status.success(), "pip install failed:\n{}", String::from_utf8_lossy(&installed.stderr));

    // Run from outside the source tree, so that `import ltlzero` is the installed wheel.
    let tests = root.join("python/tests");
    let out = Command::new(&python)
        .args(["-m", "pytest", "-q", "-p", "no:cacheprovider", "-rs"])
        .arg(&tests)
        .current_dir(std::env::temp_dir())
        .env("LTLZERO_LEARNER", &learner)
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .output()
        .unwrap();
    let report = String::from_utf8_lossy(&out.stdout);
    println!("{report}");
    assert!(out.status.success(), "python/tests failed:\n{report}\n{}", String::from_utf8_lossy(&out.stderr));
    assert!(!report.contains("skipped"), "no Python test may be skipped here:\n{report}");
    let summary = report.lines().rev().find(|l| l.contains("passed")).expect("pytest's summary line");
    let passed: usize = summary.split_whitespace().find_map(|w| w.parse().ok()).expect("a count of passed tests");
    assert!(passed >= 40, "{summary}");
    assert!(imported_from(&python, &venv), "the tests imported the installed wheel");
}

/// Whether `ltlzero` imports from the virtual environment's site-packages.
fn imported_from(python: &Path, venv: &Path) -> bool {
    let out = Command::new(python)
        .args(["-c", "import ltlzero, sys; print(ltlzero.__file__)"])
        .current_dir(std::env::temp_dir())
        .output()
        .unwrap();
    String::from_utf8_lossy(&out.stdout).trim().starts_with(&venv.display().to_string())
}
