//! The `learner` binary as a user runs it: exit codes, stdout for data, stderr for errors.

use ltlzero_tests::command;
use serde_json::Value;
use std::process::Output;

fn learner(args: &[&str]) -> Output {
    command("learner").args(args).output().expect("learner runs")
}

fn stdout_json(output: &Output) -> Value {
    assert!(output.status.success(), "stderr: {}", String::from_utf8_lossy(&output.stderr));
    serde_json::from_slice(&output.stdout).expect("stdout is JSON alone")
}

#[test]
fn dfa_prints_the_documented_json() {
    let out = learner(&["dfa", "G !d & F a"]);
    let json = stdout_json(&out);
    assert_eq!(json["atoms"], serde_json::json!(["a", "d"]));
    assert_eq!(json["initial"], 0);
    assert!(json["rejecting_sink"].is_u64());
    assert!(json["accepting_sink"].is_null(), "G !d can still fail after F a holds");
    let states = json["states"].as_u64().unwrap();
    let transitions = json["transitions"].as_array().unwrap();
    assert!(transitions.iter().all(|t| t["from"].as_u64().unwrap() < states && t["guard"].is_string()));
}

#[test]
fn dfa_dot_is_graphviz() {
    let out = learner(&["dfa", "F a", "--format", "dot"]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.starts_with("digraph dfa {") && text.contains("doublecircle"), "{text}");
}

#[test]
fn bad_formula_is_an_error_with_a_caret_not_a_panic() {
    let out = learner(&["dfa", "F (a U"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(out.stdout.is_empty());
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(err.contains("expected a formula after `U`"), "{err}");
    assert!(err.contains("  F (a U\n        ^"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn solve_json_has_the_documented_fields_and_the_reference_value() {
    let out = learner(&["solve", "cases/sequential_delivery_0.toml", "--slip", "0.8", "--horizon", "50", "--json"]);
    let json = stdout_json(&out);
    assert_eq!(json["case"], "sequential_delivery_0");
    assert_eq!(json["slip"], 0.8);
    assert_eq!(json["semantics"], "first-acceptance");
    let result = &json["results"][0];
    assert_eq!(result["horizon"], 50);
    assert_eq!(result["valid_starts"], 20);
    assert_eq!(result["candidate_starts"], 20);
    assert!((result["optimum"].as_f64().unwrap() - 0.9862).abs() < 5e-5);
}

#[test]
fn solve_table_lists_every_requested_horizon() {
    let out = learner(&["solve", "cases/office_world.toml", "--slip", "0.8", "--horizon", "60,100,200"]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    let rows: Vec<&str> = text.lines().filter(|l| l.starts_with("office_world")).collect();
    assert_eq!(rows.len(), 3, "{text}");
    assert!(rows[0].contains(" 60 ") && rows[2].contains(" 200 "), "{text}");
}

#[test]
fn broken_case_file_names_file_line_and_column() {
    let dir = std::env::temp_dir().join(format!("ltlzero-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("broken.toml");
    std::fs::write(
        &path,
        "formula = \"F a\"\nhorizon = 5\nslip = 1\nmap = \"\"\"\n. a\n. q\n\"\"\"\n[legend]\na = \"a\"\n",
    )
    .unwrap();
    let out = learner(&["solve", path.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(err.contains(&format!("{}:6:3: map: unknown symbol `q`", path.display())), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_flags_are_refused_before_any_work() {
    let out = learner(&["solve", "cases/office_world.toml", "--slip", "1.2"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8(out.stderr).unwrap().contains("--slip 1.2: not a probability"));
    let out = learner(&["solve", "cases/office_world.toml", "--horizon", "0"]);
    assert!(String::from_utf8(out.stderr).unwrap().contains("at least 1"));
    // Every `--set` (train, bench scaling, ctl start) is parsed alike.
    for command in
        [&["train", "cases/sequential_delivery_0.toml"][..], &["bench", "scaling"], &["ctl", "start", "x.toml"]]
    {
        let out = learner(&[command, &["--set", "simulations"]].concat());
        assert_eq!(out.status.code(), Some(2), "{command:?}");
        let err = String::from_utf8(out.stderr).unwrap();
        assert!(err.contains("'simulations' for '--set <KEY=VALUE>': expected KEY=VALUE"), "{command:?}: {err}");
    }
    let out = learner(&["bench", "scaling", "--set", "simulations=400"]);
    assert!(String::from_utf8(out.stderr).unwrap().contains("invalid settings: `simulations`: no such setting"));
    // The online mode's search budget, before any run is read.
    let zero = ["eval", "no-such-run", "--case", "cases/office_world.toml", "--online-runs", "5"];
    let out = learner(&[&zero[..], &["--online-simulations", "0"]].concat());
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8(out.stderr).unwrap().contains("--online-simulations 0: from 1 to 100000"));
    let out = learner(&["experiment", "generalize", "--online-simulations", "0", "--out", "/nonexistent/x"]);
    assert!(String::from_utf8(out.stderr).unwrap().contains("--online-simulations 0: from 1 to 100000"));
}

#[test]
fn check_accepts_every_shipped_case() {
    let paths: Vec<String> = std::fs::read_dir(ltlzero_tests::workspace().join("cases"))
        .unwrap()
        .map(|e| e.unwrap().path().display().to_string())
        .collect();
    assert_eq!(paths.len(), 19, "the paper's 18 and the office world with people");
    let mut args = vec!["check"];
    args.extend(paths.iter().map(String::as_str));
    let out = learner(&args);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8(out.stdout).unwrap();
    assert_eq!(stdout.matches(": ok").count(), 19);
    assert_eq!(stdout.matches("  mover      `person` walks at random").count(), 2, "{stdout}");
}

/// A generated world is a case file like any other: the same command prints the same text,
/// `--out` writes it, and the solver finds every candidate start valid at p = 1.
#[test]
fn generated_worlds_are_reproducible_case_files_whose_every_start_can_succeed() {
    let dir = ltlzero_tests::scratch_dir("generate");
    std::fs::create_dir_all(&dir).unwrap();
    for family in ["warehouse", "rooms", "maze"] {
        let args = ["generate", family, "--size", "13", "--seed", "4"];
        let printed = learner(&args);
        assert!(printed.status.success(), "{}", String::from_utf8_lossy(&printed.stderr));
        assert_eq!(printed.stdout, learner(&args).stdout, "{family}: the same seed, the same world");
        let path = dir.join(format!("{family}.toml"));
        let written = learner(&[&args[..], &["--out", path.to_str().unwrap()]].concat());
        assert!(String::from_utf8_lossy(&written.stderr).contains("candidate starts"));
        assert_eq!(std::fs::read(&path).unwrap(), printed.stdout);
        let solved = stdout_json(&learner(&["solve", path.to_str().unwrap(), "--slip", "1", "--json"]));
        let result = &solved["results"][0];
        assert_eq!(result["valid_starts"], result["candidate_starts"], "{family}: {solved}");
        assert_eq!(result["optimum"], 1.0, "{family}: {solved}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn generate_refuses_what_it_cannot_honour_by_flag() {
    for (args, said) in [
        (vec!["generate", "maze", "--size", "3"], "--size 3"),
        (vec!["generate", "rooms", "--size", "20", "--targets", "9"], "--targets 9"),
        (vec!["generate", "rooms", "--size", "20", "--movers", "2"], "--movers 2"),
        (vec!["generate", "maze", "--size", "10", "--hazards", "90"], "--hazards 90"),
    ] {
        let out = learner(&args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {stderr}");
        assert!(stderr.contains(said) && !stderr.contains("panicked"), "{args:?}: {stderr}");
    }
}

#[test]
fn help_teaches_with_examples() {
    for sub in
        ["dfa", "solve", "train", "baseline", "eval", "playback", "experiment", "check", "generate", "serve", "ctl"]
    {
        let out = learner(&[sub, "--help"]);
        let text = String::from_utf8(out.stdout).unwrap();
        let example = text.lines().find(|l| l.trim_start().starts_with("Example:"));
        assert!(example.is_some_and(|e| e.contains(&format!("learner {sub}"))), "{sub}: {text}");
    }
    let out = learner(&["--help"]);
    let text = String::from_utf8(out.stdout).unwrap();
    for sub in ["dfa", "solve", "baseline", "playback", "experiment", "check", "bench", "serve", "ctl"] {
        assert!(text.contains(sub), "{text}");
    }
    assert!(!text.contains("actor "), "the hidden actor subcommand stays hidden: {text}");
}

/// A formula nested past the parser's limit aborted `learner check` and `learner dfa` with a
/// stack overflow; a legal formula whose automaton explodes ran out of time or memory. Both
/// are refused by name, with the place, and exit 1.
#[test]
fn deep_and_explosive_formulas_are_refused_by_name_not_by_a_crash() {
    let dir = ltlzero_tests::scratch_dir("deep-formula-cli");
    std::fs::create_dir_all(&dir).unwrap();
    let deep = format!("{}a", "X ".repeat(20_000));
    let path = dir.join("deep.toml");
    let case = |formula: &str| {
        format!("formula = \"{formula}\"\nhorizon = 10\nslip = 1\nmap = \"\"\"\n. a\n\"\"\"\n[legend]\na = \"a\"\n")
    };
    std::fs::write(&path, case(&deep)).unwrap();
    let out = learner(&["check", path.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(
        err.contains(&format!("{}:1:", path.display()))
            && err.contains("formula: the formula nests more than 100 levels deep"),
        "{err}"
    );
    let out = learner(&["dfa", &deep]);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        String::from_utf8(out.stderr).unwrap().contains("invalid formula: the formula nests more than 100 levels deep")
    );

    let explosive: Vec<String> = (0..14).map(|i| format!("F a{i}")).collect();
    let out = learner(&["dfa", &explosive.join(" & ")]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8(out.stderr).unwrap().contains("steps; the formula is too large to translate"));
    std::fs::remove_dir_all(&dir).unwrap();
}
