//! deploy/ against the workspace: the Dockerfile copies binaries and folders that exist,
//! the manifests pass flags the binaries take, and every manifest validates against the
//! Kubernetes schemas (`kubernetes-validate`, which .ci/run installs).

use ltlzero_tests::{command, in_ci, workspace};
use std::path::PathBuf;

fn deploy(path: &str) -> String {
    std::fs::read_to_string(workspace().join("deploy").join(path)).unwrap()
}

#[test]
fn the_dockerfile_copies_what_the_workspace_builds() {
    let dockerfile = deploy("Dockerfile");
    let build = dockerfile.lines().find(|l| l.contains("cargo build")).expect("a cargo build step");
    let packages: Vec<&str> = build.split_whitespace().skip_while(|w| *w != "-p").filter(|w| *w != "-p").collect();
    assert!(!packages.is_empty(), "{build}");
    let mut copied = 0;
    for line in dockerfile.lines().filter(|l| l.starts_with("COPY --from=build")) {
        let source = line.split_whitespace().nth(2).unwrap();
        let inside = source.strip_prefix("/src/").unwrap_or_else(|| panic!("{line}: copies from outside /src"));
        if let Some(binary) = inside.strip_prefix("target/release/") {
            assert!(packages.contains(&binary), "{binary} is copied but `{build}` does not build it");
            let manifest = std::fs::read_to_string(workspace().join(binary).join("Cargo.toml"))
                .unwrap_or_else(|_| panic!("{binary}: no such workspace package"));
            assert!(manifest.contains(&format!("name = \"{binary}\"")), "{binary}: not the package's name");
            assert!(workspace().join(binary).join("src/main.rs").is_file(), "{binary}: no binary target");
        } else {
            assert!(workspace().join(inside).exists(), "{line}: {inside} does not exist");
        }
        copied += 1;
    }
    assert!(copied >= 2, "the image must hold both binaries");
}

/// The `--flag`s a manifest passes to `binary subcommand`.
fn flags(manifest: &str) -> Vec<String> {
    manifest
        .lines()
        .filter_map(|l| l.trim().strip_prefix("- --"))
        .map(|f| f.split('=').next().unwrap().to_string())
        .collect()
}

#[test]
fn the_manifests_pass_flags_the_binaries_take() {
    for (file, binary, subcommand) in
        [("k8s/learner-statefulset.yaml", "learner", "serve"), ("k8s/actor-deployment.yaml", "actor", "run")]
    {
        let manifest = deploy(file);
        assert!(manifest.contains(&format!("- {subcommand}")), "{file}: no `{subcommand}`");
        let help = command(binary).args([subcommand, "--help"]).output().unwrap();
        assert!(help.status.success());
        let help = String::from_utf8(help.stdout).unwrap();
        let passed = flags(&manifest);
        assert!(!passed.is_empty(), "{file}: no flags found");
        for flag in passed {
            assert!(help.contains(&format!("--{flag}")), "{file}: `{binary} {subcommand}` has no --{flag}");
        }
    }
}

#[test]
fn every_manifest_validates_against_the_kubernetes_schemas() {
    let manifests: Vec<PathBuf> = std::fs::read_dir(workspace().join("deploy/k8s"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "yaml") && !p.ends_with("kustomization.yaml"))
        .collect();
    assert!(manifests.len() >= 5, "{manifests:?}");
    let run = std::process::Command::new("kubernetes-validate").arg("--strict").args(&manifests).output();
    let output = match run {
        Ok(output) => output,
        Err(_) => {
            assert!(!in_ci(), "kubernetes-validate is missing (CI must install it: pip install kubernetes-validate)");
            eprintln!("skipped: kubernetes-validate is not installed (pip install kubernetes-validate)");
            return;
        }
    };
    let text = String::from_utf8_lossy(&output.stdout).to_string() + &String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{text}");
    for manifest in &manifests {
        let name = manifest.file_name().unwrap().to_str().unwrap();
        assert!(text.contains(name) && text.contains("INFO"), "{name} not reported valid: {text}");
    }
}
