//! Embeds the workspace's case files (../cases/*.toml), so that the wheel carries them and
//! `ltlzero.cases()` and `gymnasium.make("ltlzero/<case>-v0")` need no checkout.

use std::io::Write;

fn main() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../cases");
    println!("cargo:rerun-if-changed={}", dir.display());
    let mut cases: Vec<_> = std::fs::read_dir(&dir)
        .expect("the workspace's cases/ directory")
        .map(|entry| entry.expect("a readable entry").path())
        .filter(|path| path.extension().is_some_and(|e| e == "toml"))
        .collect();
    cases.sort();
    let out = std::path::Path::new(&std::env::var("OUT_DIR").expect("cargo sets OUT_DIR")).join("cases.rs");
    let mut file = std::fs::File::create(out).expect("OUT_DIR is writable");
    writeln!(file, "/// (name, text) of every shipped case file.\npub const SHIPPED: &[(&str, &str)] = &[").unwrap();
    for path in cases {
        let name = path.file_stem().unwrap().to_string_lossy().to_string();
        let path = path.canonicalize().unwrap();
        writeln!(file, "    ({name:?}, include_str!({:?})),", path.display().to_string()).unwrap();
    }
    writeln!(file, "];").unwrap();
}
