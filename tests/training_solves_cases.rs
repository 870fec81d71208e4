//! The method end to end: training solves deterministic cases, the same seed gives the same
//! run, the extracted policy's exact and sampled scores agree, and `learner train` writes a
//! run directory that `learner eval` reads back.

use ltlzero::method::config::Preset;
use ltlzero::method::policy::{evaluate_online, evaluate_sampled};
use ltlzero::method::training::{StopReason, train};
use ltlzero::product::Product;
use ltlzero::world::Case;
use ltlzero_tests::{Spawned, case_path, command, logged_reports, wait_until};
use rand::SeedableRng;
use serde_json::Value;
use std::process::Stdio;

fn product(name: &str, slip: f64) -> (Case, Product) {
    let case = Case::load(case_path(name)).unwrap();
    let product = Product::new(case.world.clone().with_slip(slip), &case.formula).unwrap();
    (case, product)
}

#[test]
fn both_presets_solve_deterministic_sequential_delivery_with_six_unsafe_zones() {
    let (case, product) = product("sequential_delivery_6", 1.0);
    for preset in [Preset::Paper, Preset::Best] {
        let config = preset.config(1.0);
        let (model, outcome) = train(&product, 30, case.semantics, &config, &mut |_| {}).unwrap();
        assert_eq!(outcome.stop_reason, StopReason::Solved, "{preset:?}");
        assert_eq!(outcome.success_exact, 1.0);
        assert_eq!(outcome.valid_starts.len(), 14);
        // The extracted policy alone (no search) solves every start.
        let mut policy = model.policy(&product);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let sampled = evaluate_sampled(&mut policy, 30, case.semantics, &outcome.valid_starts, 200, &mut rng).unwrap();
        assert_eq!(sampled, 1.0);
        // The online mode of Alg. 1 (search at every step) solves them too.
        let online = evaluate_online(
            &product,
            30,
            case.semantics,
            &config,
            &model.tree,
            &model.net,
            &outcome.valid_starts,
            20,
            5,
        )
        .unwrap();
        assert_eq!(online, 1.0, "{preset:?}");
    }
}

#[test]
fn the_same_seed_gives_the_same_run() {
    let (case, product) = product("craft_world_1", 1.0);
    let config = Preset::Best.config(1.0);
    let run = || {
        let mut log = Vec::new();
        let (model, outcome) =
            train(&product, 40, case.semantics, &config, &mut |r| log.push((r.start, r.success, r.search_steps)))
                .unwrap();
        (log, outcome.episodes, model.table.rows(&product), model.net.to_bytes().unwrap())
    };
    let first = run();
    assert!(first.0.len() > 1);
    assert_eq!(first, run());
    let mut other = config.clone();
    other.seed = 1;
    let (_, outcome) = train(&product, 40, case.semantics, &other, &mut |_| {}).unwrap();
    assert_eq!(outcome.success_exact, 1.0, "another seed solves it too");
}

#[test]
fn exact_and_sampled_success_agree_within_sampling_error_when_stochastic() {
    let (case, product) = product("sequential_delivery_0", 0.8);
    let mut config = Preset::Paper.config(0.8);
    config.max_episodes = 30;
    let (model, outcome) = train(&product, 50, case.semantics, &config, &mut |_| {}).unwrap();
    let mut policy = model.policy(&product);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    let runs = 4000;
    let sampled = evaluate_sampled(&mut policy, 50, case.semantics, &outcome.valid_starts, runs, &mut rng).unwrap();
    let p = outcome.success_exact;
    let sigma = (p * (1.0 - p) / runs as f64).sqrt().max(1e-3);
    assert!((sampled - p).abs() < 4.0 * sigma, "exact {p}, sampled {sampled}");
    assert!(p <= outcome.optimum + 1e-9, "no policy beats the optimum");
}

/// Single-process and with two local actors over shared memory: the same run files.
#[test]
fn learner_train_writes_a_run_that_eval_reads() {
    for actors in ["0", "2"] {
        train_and_eval(actors);
    }
}

fn train_and_eval(actors: &str) {
    let out = std::env::temp_dir().join(format!("ltlzero-train-{}-{actors}", std::process::id()));
    let status = command("learner")
        .args(["train", "cases/craft_world_1.toml", "--slip", "1", "--horizon", "40", "--json", "--out"])
        .arg(&out)
        .args(["--actors", actors])
        .output()
        .unwrap();
    assert!(status.status.success(), "{}", String::from_utf8_lossy(&status.stderr));
    let summary: Value = serde_json::from_slice(&status.stdout).unwrap();
    for key in ["success_exact", "success_sampled", "optimum", "ratio", "episodes", "train_seconds"] {
        assert!(summary[key].is_number(), "summary.json lacks {key}: {summary}");
    }
    assert_eq!(summary["success_exact"], 1.0);
    // Actor processes that joined: both (this case takes 70-80 episodes, a few tenths of a
    // second, where an actor is ready 10-20 ms after it is spawned).
    let joined = summary["actors"].as_u64().unwrap();
    assert_eq!(joined, if actors == "0" { 0 } else { 2 }, "{summary}");
    for file in ["config.json", "case.toml", "network.safetensors", "policy.json", "metrics.jsonl", "summary.json"] {
        assert!(out.join(file).is_file(), "{file} missing");
    }
    let lines = std::fs::read_to_string(out.join("metrics.jsonl")).unwrap();
    assert_eq!(lines.lines().count() as u64, summary["episodes"].as_u64().unwrap());
    if joined > 0 {
        // What only a resume needs is gone, and the log keeps every episode, compacted.
        assert!(!out.join("checkpoint").exists(), "a train run never resumes: no checkpoint");
        let logged = logged_reports(&out.join("episodes.log"));
        assert_eq!(logged.len() as u64, summary["episodes"].as_u64().unwrap());
        assert!(logged.iter().all(|r| r.statistics.is_empty() && !r.episode.steps.is_empty()));
    }

    let eval = command("learner").arg("eval").arg(&out).args(["--horizon", "40,50", "--json"]).output().unwrap();
    assert!(eval.status.success(), "{}", String::from_utf8_lossy(&eval.stderr));
    let results: Value = serde_json::from_slice(&eval.stdout).unwrap();
    assert_eq!(results[0]["horizon"], 40);
    assert_eq!(results[0]["success_exact"], 1.0, "the saved policy reproduces the run's score");
    assert_eq!(results[1]["horizon"], 50);
    std::fs::remove_dir_all(&out).unwrap();
}

/// The processes whose parent is `parent` (from /proc: field 4 of each stat file).
fn children_of(parent: u32) -> Vec<u32> {
    let Ok(entries) = std::fs::read_dir("/proc") else { return Vec::new() };
    entries
        .filter_map(|e| e.ok()?.file_name().to_str()?.parse::<u32>().ok())
        .filter(|pid| {
            let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
            // The command sits in parentheses and may hold spaces: count fields after it.
            let after = stat.rsplit_once(')').map_or("", |(_, rest)| rest);
            after.split_whitespace().nth(1).and_then(|p| p.parse::<u32>().ok()) == Some(parent)
        })
        .collect()
}

/// `learner train --actors 2` on a case that runs for a while, once both actors have sent
/// episodes: the run and its actors' ids. The actors die with the learner (parent-death
/// signal), so the guard's kill ends them too when a test fails.
fn local_run_with_two_actors(out: &std::path::Path, stderr: Stdio) -> (Spawned, Vec<u32>) {
    let _ = std::fs::remove_dir_all(out);
    let train = Spawned::spawn(
        command("learner")
            .args(["train", "cases/office_world.toml", "--slip", "0.8", "--target", "1", "--max-seconds", "120"])
            .args(["--actors", "2", "--json", "--out"])
            .arg(out)
            .stdout(Stdio::piped())
            .stderr(stderr),
    );
    let pid = train.0.id();
    let metrics = out.join("metrics.jsonl");
    wait_until(60.0, "episodes from two actors", || {
        children_of(pid).len() == 2 && std::fs::read_to_string(&metrics).is_ok_and(|m| m.lines().count() >= 2)
    });
    let actors = children_of(pid);
    (train, actors)
}

/// Whether `pid` is alive: it exists and is not a zombie (an orphan waits for whichever
/// process adopts it to reap it, which in a container may be never).
fn is_running(pid: u32) -> bool {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    let state = stat.rsplit_once(')').and_then(|(_, rest)| rest.split_whitespace().next());
    state.is_some_and(|s| s != "Z" && s != "X")
}

/// SIGTERM (what a service manager or Kubernetes sends) stops `learner train --actors 2`
/// as Ctrl-C does: the run's files are written and no actor outlives it. The stop is said
/// once: the loop that watches the run used to say it at every poll (every 20 ms) until
/// the experiment ended, 4978 lines in 101 s while a 100×100 world's evaluation ran.
#[test]
fn sigterm_stops_a_local_run_and_its_actors() {
    let out = std::env::temp_dir().join(format!("ltlzero-sigterm-{}", std::process::id()));
    let log = out.with_extension("stderr");
    let (mut train, actors) = local_run_with_two_actors(&out, std::fs::File::create(&log).unwrap().into());
    // Two seconds more of training, so that the stop meets a loop with work under way, as
    // a user's does.
    std::thread::sleep(std::time::Duration::from_secs(2));
    // SAFETY: a plain signal to a child this test started and still holds.
    assert_eq!(unsafe { libc::kill(train.0.id() as i32, libc::SIGTERM) }, 0);
    wait_until(30.0, "learner train to exit", || train.0.try_wait().unwrap().is_some());
    let said = std::fs::read_to_string(&log).unwrap().matches("interrupted: stopping the experiment").count();
    assert_eq!(said, 1, "the stop said {said} times");
    std::fs::remove_file(&log).unwrap();
    assert!(train.0.wait().unwrap().success());
    let mut stdout = String::new();
    std::io::Read::read_to_string(train.0.stdout.as_mut().unwrap(), &mut stdout).unwrap();
    let summary: Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(summary["stop_reason"], "stopped", "{summary}");
    for actor in actors {
        assert!(!is_running(actor), "actor {actor} outlived the run");
    }
    std::fs::remove_dir_all(&out).unwrap();
}

/// A SIGKILLed `learner train` cannot stop its actors itself: they die with it, rather than
/// retrying a link to a learner that is gone.
#[test]
fn a_killed_local_run_takes_its_actors_with_it() {
    let out = std::env::temp_dir().join(format!("ltlzero-sigkill-{}", std::process::id()));
    let (mut train, actors) = local_run_with_two_actors(&out, Stdio::null());
    train.kill();
    wait_until(10.0, "the actors to die with the learner", || !actors.iter().any(|&a| is_running(a)));
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn bad_settings_are_refused_with_their_name() {
    let out = command("learner")
        .args(["train", "cases/sequential_delivery_1.toml", "--set", "search.simulatons=5"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("search.simulatons"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// `bench train --actors 0,2 --fresh` trains the same case both ways, each run a fresh
/// `learner train` process, and compares them: a row per actor count and their ratio.
#[test]
fn bench_train_compares_actor_counts_seed_by_seed() {
    let dir = std::env::temp_dir().join(format!("ltlzero-bench-train-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy(case_path("sequential_delivery_1"), dir.join("sequential_delivery_1.toml")).unwrap();
    let out = command("learner")
        .args(["bench", "train", "--seeds", "2", "--actors", "0,2", "--fresh", "--cases"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    let rows: Vec<Vec<&str>> = text
        .lines()
        .filter(|l| l.starts_with("sequential_delivery_1"))
        .map(|l| l.split_whitespace().collect())
        .collect();
    assert_eq!(rows.len(), 2, "{text}");
    for (row, actors) in rows.iter().zip(["0", "2"]) {
        assert_eq!((row[2], row[4]), (actors, "100.00%"), "every run solves it: {text}");
        assert!(row[7].parse::<f64>().unwrap() > 0.0, "{text}");
    }
    assert!(text.contains("median s with 2 actors / with 0:"), "{text}");
    assert_eq!(text.lines().filter(|l| l.starts_with("all cases, actors")).count(), 2, "{text}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Guards `search.mover_sight`: among people the best preset's keys forget the far ones,
/// so what it learns serves again. On a generated 10×10 rooms world with one person (made
/// here, never tuned for), 300 single-process episodes reach 0.85 of the optimum; with
/// every mover told apart the same run reached 0.56 (and took 44 s, against 5 s).
#[test]
fn the_best_preset_learns_among_people_once_far_movers_are_one() {
    use ltlzero::generate::{Family, GenerateSpec, generate};
    use ltlzero::method::config::RunConfig;
    let generated = generate(&GenerateSpec { movers: 1, ..GenerateSpec::new(Family::Rooms, 10, 0) }).unwrap();
    let settings = [("max_episodes".to_string(), "300".to_string()), ("evaluate_every".to_string(), "0".to_string())];
    let run = RunConfig::build(&generated.case, &settings).unwrap();
    assert_eq!(run.training.search.mover_sight, Some(2));
    let product = run.product(&generated.case).unwrap();
    let (_, outcome) = train(&product, run.horizon, run.semantics, &run.training, &mut |_| {}).unwrap();
    assert_eq!(outcome.episodes, 300);
    assert!(outcome.success_exact >= 0.85 * outcome.optimum, "{} of {}", outcome.success_exact, outcome.optimum);
}

/// The value-iteration network (`--preset map`) learns to play on its own: on a generated
/// warehouse (made here, never tuned for), a deterministic single-process run of 400
/// episodes leaves a network whose greedy move alone, with no search and no table, scores
/// at least 80% of the optimum, and the run reads back like any other.
#[test]
fn the_value_iteration_network_alone_plays_a_generated_warehouse() {
    let dir = std::env::temp_dir().join(format!("ltlzero-vi-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let world = dir.join("warehouse.toml");
    let generated = command("learner")
        .args(["generate", "warehouse", "--size", "12", "--seed", "3", "--out"])
        .arg(&world)
        .output()
        .unwrap();
    assert!(generated.status.success(), "{}", String::from_utf8_lossy(&generated.stderr));
    let out = dir.join("run");
    let trained = command("learner")
        .arg("train")
        .arg(&world)
        .args(["--preset", "map", "--actors", "0", "--max-episodes", "400", "--target", "1", "--json", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(trained.status.success(), "{}", String::from_utf8_lossy(&trained.stderr));
    let summary: Value = serde_json::from_slice(&trained.stdout).unwrap();
    let optimum = summary["optimum"].as_f64().unwrap();
    assert!(summary["ratio"].as_f64().unwrap() >= 0.98, "{summary}");
    let config: Value = serde_json::from_str(&std::fs::read_to_string(out.join("config.json")).unwrap()).unwrap();
    assert_eq!(config["training"]["network"]["architecture"], "value-iteration");
    let eval = command("learner").arg("eval").arg(&out).arg("--network-alone").output().unwrap();
    assert!(eval.status.success(), "{}", String::from_utf8_lossy(&eval.stderr));
    let text = String::from_utf8_lossy(&eval.stdout);
    let alone: f64 = text
        .lines()
        .find_map(|line| line.strip_prefix("the network alone at T = ").and_then(|rest| rest.split(": ").nth(1)))
        .and_then(|figure| figure.split('%').next())
        .and_then(|figure| figure.parse().ok())
        .unwrap_or_else(|| panic!("no figure for the network alone in:\n{text}"));
    assert!(alone / 100.0 >= 0.8 * optimum, "the network alone {alone}% against the optimum {optimum}");

    // Zero-shot: the same network on a maze it never saw, greedy and online.
    let maze = dir.join("maze.toml");
    let generated =
        command("learner").args(["generate", "maze", "--size", "12", "--seed", "4", "--out"]).arg(&maze).output();
    assert!(generated.unwrap().status.success());
    let eval = command("learner")
        .arg("eval")
        .arg(&out)
        .arg("--case")
        .arg(&maze)
        .args(["--online-runs", "100", "--json"])
        .output()
        .unwrap();
    assert!(eval.status.success(), "{}", String::from_utf8_lossy(&eval.stderr));
    let zero_shot: Value = serde_json::from_slice(&eval.stdout).unwrap();
    let optimum = zero_shot["optimum"].as_f64().unwrap();
    assert!(zero_shot["greedy_ratio"].as_f64().unwrap() >= 0.75, "{zero_shot}");
    assert!(zero_shot["online"].as_f64().unwrap() >= 0.8 * optimum, "{zero_shot}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Guards the refusal of a network that cannot read another case: the paper's preset
/// reads one plane per atom of its own formula.
#[test]
fn a_network_on_atom_planes_is_refused_on_another_task_by_name() {
    let dir = std::env::temp_dir().join(format!("ltlzero-refuse-{}", std::process::id()));
    let trained = command("learner")
        .args(["train", "cases/sequential_delivery_0.toml", "--slip", "1", "--actors", "0", "--max-episodes", "5"])
        .arg("--out")
        .arg(dir.join("run"))
        .output()
        .unwrap();
    assert!(trained.status.success(), "{}", String::from_utf8_lossy(&trained.stderr));
    let eval =
        command("learner").arg("eval").arg(dir.join("run")).args(["--case", "cases/craft_world_1.toml"]).output();
    let eval = eval.unwrap();
    assert!(!eval.status.success());
    let message = String::from_utf8_lossy(&eval.stderr);
    assert!(message.contains("network.safetensors") && message.contains("network.task = effects"), "{message}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Guards pretraining's record and fine-tuning's: one network over two generated worlds,
/// then a third world's run started from it says so in its summary and config.
#[test]
fn a_pretrained_network_records_its_worlds_and_a_run_started_from_it_says_so() {
    let dir = std::env::temp_dir().join(format!("ltlzero-pretrain-{}", std::process::id()));
    let pretrained = dir.join("pretrained");
    let output = command("learner")
        .args(["pretrain", "--generate", "warehouse:8:1-2", "--episodes", "20", "--out"])
        .arg(&pretrained)
        .output()
        .unwrap();
    assert!(output.status.success(), "{}", String::from_utf8_lossy(&output.stderr));
    let record: Value =
        serde_json::from_str(&std::fs::read_to_string(pretrained.join("pretrained.json")).unwrap()).unwrap();
    assert_eq!(record["worlds"], serde_json::json!(["warehouse-8-s1", "warehouse-8-s2"]), "{record}");
    assert_eq!(record["turns"].as_array().unwrap().len(), 2);

    let maze = dir.join("maze.toml");
    let generated =
        command("learner").args(["generate", "maze", "--size", "8", "--seed", "3", "--out"]).arg(&maze).output();
    assert!(generated.unwrap().status.success());
    let tuned = command("learner")
        .arg("train")
        .arg(&maze)
        .args(["--preset", "map", "--actors", "0", "--max-episodes", "10", "--json", "--init"])
        .arg(&pretrained)
        .arg("--out")
        .arg(dir.join("tuned"))
        .output()
        .unwrap();
    assert!(tuned.status.success(), "{}", String::from_utf8_lossy(&tuned.stderr));
    let summary: Value = serde_json::from_slice(&tuned.stdout).unwrap();
    assert_eq!(summary["started_from"].as_str(), Some(pretrained.to_str().unwrap()), "{summary}");
    let config: Value = serde_json::from_str(&std::fs::read_to_string(dir.join("tuned/config.json")).unwrap()).unwrap();
    assert_eq!(config["started_from"], summary["started_from"]);

    // A network that reads the time left cannot start a run whose network would not.
    let refused = command("learner")
        .arg("train")
        .arg(&maze)
        .args(["--preset", "map", "--actors", "0", "--set", "search.time_aware=false", "--init"])
        .arg(&pretrained)
        .output()
        .unwrap();
    assert!(!refused.status.success());
    assert!(String::from_utf8_lossy(&refused.stderr).contains("search.time_aware"), "{refused:?}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Guards the saved policy's transfer to a decorated world (`learner decorate`, `learner
/// eval RUN --case`): the run's table rebuilt on an identical case scores exactly what the
/// run itself does, on a decorated one it is scored and never above that world's optimum,
/// and on another task and map it is not scored at all; `learner playback --case --saved`
/// plays it there and refuses where it does not fit.
#[test]
fn a_saved_policy_replays_on_its_own_world_and_is_scored_on_a_decorated_one() {
    let dir = ltlzero_tests::scratch_dir("saved-policy-decorated");
    let out = dir.join("run");
    let trained = command("learner")
        .arg("train")
        .arg(case_path("sequential_delivery_1"))
        .args(["--preset", "map", "--actors", "0", "--max-episodes", "60", "--json", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(trained.status.success(), "{}", String::from_utf8_lossy(&trained.stderr));
    let summary: Value = serde_json::from_slice(&trained.stdout).unwrap();
    let zero_shot = |case: &std::path::Path| -> Value {
        let eval = command("learner").arg("eval").arg(&out).arg("--case").arg(case).arg("--json").output().unwrap();
        assert!(eval.status.success(), "{}", String::from_utf8_lossy(&eval.stderr));
        serde_json::from_slice(&eval.stdout).unwrap()
    };
    let same = zero_shot(&case_path("sequential_delivery_1"));
    let replayed = same["saved_policy_exact"].as_f64().expect("the table fits its own world");
    assert!((replayed - summary["success_exact"].as_f64().unwrap()).abs() < 1e-9, "{same} against {summary}");

    let decorated = dir.join("decorated.toml");
    let wrote = command("learner")
        .arg("decorate")
        .arg(case_path("sequential_delivery_1"))
        .args(["--extra", "2", "--seed", "3", "--out"])
        .arg(&decorated)
        .output()
        .unwrap();
    assert!(wrote.status.success(), "{}", String::from_utf8_lossy(&wrote.stderr));
    let scored = zero_shot(&decorated);
    assert_eq!(scored["case"], "sequential_delivery_1_decorated_2_s3");
    let saved = scored["saved_policy_exact"].as_f64().expect("the table fits a decorated copy of its world");
    assert!(saved <= scored["optimum"].as_f64().unwrap() + 1e-9, "{scored}");

    let played = command("learner")
        .arg("playback")
        .arg(&out)
        .arg("--case")
        .arg(&decorated)
        .args(["--saved", "--start", "2,2", "--out"])
        .arg(dir.join("played"))
        .output()
        .unwrap();
    assert!(played.status.success(), "{}", String::from_utf8_lossy(&played.stderr));
    assert!(String::from_utf8_lossy(&played.stdout).contains("moves, "));
    assert!(dir.join("played.gif").exists() && dir.join("played.png").exists());

    let other = zero_shot(&case_path("office_world"));
    assert!(other["saved_policy_exact"].is_null(), "a table of another task is not scored: {other}");
    let refused = command("learner")
        .arg("playback")
        .arg(&out)
        .arg("--case")
        .arg(case_path("office_world"))
        .args(["--saved", "--start", "4,0"])
        .output()
        .unwrap();
    assert!(!refused.status.success());
    assert!(String::from_utf8_lossy(&refused.stderr).contains("another map or task"));
    std::fs::remove_dir_all(&dir).unwrap();
}
