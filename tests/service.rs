//! The learner service with real processes: `learner serve`, `actor run` and `learner ctl`
//! over gRPC on loopback; actors and learners killed with SIGKILL; bad tokens and
//! malformed episodes. Every spawned process is killed by its id when its guard drops,
//! also when an assertion fails. The tests run one at a time (they share two cores).

use ltlzero::method::episode::{Episode, EpisodeStep};
use ltlzero::method::search::NodeDelta;
use ltlzero::product::ProductState;
use ltlzero::transport::grpc::{ClientOptions, LearnerClient};
use ltlzero::transport::protocol::{EpisodeOrigin, EpisodeReport, JoinRequest, StartRequest, ToActor};
use ltlzero::world::CellIndex;
use ltlzero_tests::{
    Spawned, binary, case_path, command, free_port, logged_reports, scratch_dir, tls_material, wait_until,
};
use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Output, Stdio};
use std::sync::Mutex;

static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

const TOKEN: &str = "test-token";

/// `learner serve` on `port` (0: any) with the token; returns it and its port.
fn serve(data_dir: &Path, port: u16) -> (Spawned, u16) {
    serve_with(data_dir, port, &[])
}

fn serve_with(data_dir: &Path, port: u16, extra: &[&std::ffi::OsStr]) -> (Spawned, u16) {
    let mut learner = Spawned::spawn(
        command("learner")
            .args(["serve", "--listen", &format!("127.0.0.1:{port}"), "--checkpoint-seconds", "1", "--data-dir"])
            .arg(data_dir)
            .args(extra)
            .env("LTLZERO_TOKEN", TOKEN)
            .stdout(Stdio::piped())
            .stderr(Stdio::null()),
    );
    let mut line = String::new();
    BufReader::new(learner.0.stdout.take().unwrap()).read_line(&mut line).unwrap();
    let port = line.trim().rsplit(':').next().and_then(|p| p.parse().ok());
    (learner, port.unwrap_or_else(|| panic!("no port in {line:?}")))
}

fn actor(port: u16) -> Spawned {
    actor_logging(port, Stdio::null())
}

/// An actor whose log (stderr) goes to `log`.
fn actor_logging(port: u16, log: impl Into<Stdio>) -> Spawned {
    Spawned::spawn(
        std::process::Command::new(binary("actor"))
            .args(["run", "--learner", &format!("http://127.0.0.1:{port}")])
            .env("LTLZERO_TOKEN", TOKEN)
            .env("RAYON_NUM_THREADS", "1")
            .stdout(Stdio::null())
            .stderr(log),
    )
}

fn ctl(port: u16, args: &[&str]) -> Output {
    command("learner")
        .args(["ctl", "--learner", &format!("http://127.0.0.1:{port}")])
        .args(args)
        .env("LTLZERO_TOKEN", TOKEN)
        .output()
        .unwrap()
}

fn start(port: u16, case: &str, settings: &[&str]) -> String {
    let mut args = vec!["start".to_string(), case_path(case).display().to_string()];
    for s in settings {
        args.extend(["--set".to_string(), s.to_string()]);
    }
    let out = ctl(port, &args.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).unwrap().lines().last().unwrap().to_string()
}

fn status(port: u16, id: &str) -> Value {
    let out = ctl(port, &["status", id, "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

fn episodes(port: u16, id: &str) -> u64 {
    status(port, id)["episodes"].as_u64().unwrap()
}

/// Waits until experiment `id` is solved, checks that both its actors played, and returns
/// its status.
fn solved_by_two_actors(port: u16, id: &str) -> Value {
    wait_until(90.0, "the experiment to be solved", || status(port, id)["state"] == "solved");
    let s = status(port, id);
    assert_eq!(s["success_exact"], 1.0, "{s}");
    let joined = s["actor_details"].as_array().unwrap();
    assert_eq!(joined.len(), 2, "both actors played: {s}");
    assert!(joined.iter().all(|a| a["episodes"].as_u64().unwrap() > 0), "{s}");
    s
}

/// A stochastic case that keeps training (its target is out of reach) until stopped.
const LONG: &[&str] = &["slip=0.8", "horizon=100", "target_fraction=1", "max_seconds=120"];

#[test]
fn two_grpc_actors_solve_a_deterministic_case_and_ctl_round_trips() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let data = scratch_dir("grpc-solve");
    let (_learner, port) = serve(&data, 0);
    let id = start(port, "craft_world_3", &["slip=1", "horizon=40"]);
    let listed = String::from_utf8(ctl(port, &["list"]).stdout).unwrap();
    assert!(listed.contains(&id) && listed.contains("running"), "{listed}");
    let _actors = [actor(port), actor(port)];
    let s = solved_by_two_actors(port, &id);
    assert_eq!(s["reason"], "solved");
    assert!(s["weights_version"].as_u64().unwrap() >= 1, "{s}");
    let summary: Value =
        serde_json::from_slice(&std::fs::read(data.join("experiments").join(&id).join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["success_exact"], 1.0);
    assert_eq!(summary["stop_reason"], "solved");

    // Stop round trip on a running experiment that no actor plays.
    let other = start(port, "office_world", LONG);
    assert_eq!(status(port, &other)["state"], "running");
    let stopped = ctl(port, &["stop", &other]);
    assert!(stopped.status.success(), "{}", String::from_utf8_lossy(&stopped.stderr));
    assert_eq!(status(port, &other)["state"], "stopped");
    assert_eq!(status(port, &other)["reason"], "stopped");
    let unknown = ctl(port, &["status", "no-such-experiment"]);
    assert!(!unknown.status.success());
    assert!(String::from_utf8_lossy(&unknown.stderr).contains("no experiment `no-such-experiment`"));
    std::fs::remove_dir_all(&data).unwrap();
}

/// `actor run --local` on the learner's machine, with no experiment named: both actors
/// find the running experiment over shared memory and solve it together.
#[test]
fn two_local_actors_find_and_solve_a_served_case_over_shared_memory() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let data = scratch_dir("shm-solve");
    let (_learner, port) = serve(&data, 0);
    let id = start(port, "craft_world_3", &["slip=1", "horizon=40"]);
    let local = || {
        Spawned::spawn(
            std::process::Command::new(binary("actor"))
                .args(["run", "--local", "--exit-when-done"])
                .env("RAYON_NUM_THREADS", "1")
                .stdout(Stdio::null())
                .stderr(Stdio::null()),
        )
    };
    let _actors = [local(), local()];
    solved_by_two_actors(port, &id);
    std::fs::remove_dir_all(&data).unwrap();
}

#[test]
fn a_killed_actor_leaves_training_going_and_a_new_one_rejoins() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let data = scratch_dir("kill-actor");
    let (_learner, port) = serve(&data, 0);
    let id = start(port, "office_world", LONG);
    let mut first = actor(port);
    let _second = actor(port);
    wait_until(60.0, "both actors to play", || {
        let s = status(port, &id);
        s["actor_details"].as_array().unwrap().iter().filter(|a| a["episodes"].as_u64().unwrap() > 0).count() == 2
    });
    first.kill();
    let before = episodes(port, &id);
    wait_until(60.0, "episodes after the kill", || episodes(port, &id) >= before + 10);
    let known: Vec<String> = status(port, &id)["actor_details"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a["actor_run_id"].as_str().unwrap().to_string())
        .collect();
    let log = data.join("third-actor.log");
    let _third = actor_logging(port, std::fs::File::create(&log).unwrap());
    wait_until(60.0, "a restarted actor to rejoin and play", || {
        status(port, &id)["actor_details"].as_array().unwrap().iter().any(|a| {
            !known.contains(&a["actor_run_id"].as_str().unwrap().to_string()) && a["episodes"].as_u64().unwrap() > 0
        })
    });
    // It starts from the merged tree (its welcome's snapshot), not from nothing.
    let text = std::fs::read_to_string(&log).unwrap();
    let joined = text.lines().find(|l| l.contains("joined")).unwrap_or_else(|| panic!("no join in {text}"));
    let nodes: u64 = joined
        .split("snapshot=")
        .nth(1)
        .and_then(|s| s.split_whitespace().next()?.parse().ok())
        .unwrap_or_else(|| panic!("no snapshot count in {joined}"));
    assert!(nodes > 0, "{joined}");
    assert_eq!(status(port, &id)["state"], "running");
    assert!(ctl(port, &["stop", &id]).status.success());
    std::fs::remove_dir_all(&data).unwrap();
}

/// The (actor run, sequence) of every whole record of an episode log.
fn logged_episodes(log: &Path) -> Vec<(String, u64)> {
    logged_reports(log).into_iter().map(|report| (report.origin.actor_run_id, report.origin.sequence)).collect()
}

/// The test's own client of the learner on `port`, joined to experiment `id` as actor run
/// `run`; and the starts of its welcome.
async fn joined_client(port: u16, id: &str, run: &str) -> (LearnerClient, Vec<CellIndex>) {
    let mut options = ClientOptions::new(format!("http://127.0.0.1:{port}"));
    options.token = Some(TOKEN.into());
    let mut client = LearnerClient::connect(&options).await.unwrap();
    let request = JoinRequest { experiment_id: Some(id.into()), actor_run_id: run.into() };
    let starts = client.join(&request).await.unwrap().starts;
    (client, starts)
}

/// A one-step episode of such a client.
fn one_step(
    id: &str,
    run: &str,
    sequence: u64,
    start: CellIndex,
    state: ProductState,
    policy: [f32; 4],
) -> EpisodeReport {
    EpisodeReport {
        origin: EpisodeOrigin { experiment_id: id.into(), actor_run_id: run.into(), sequence, weights_version: 0 },
        episode: Episode {
            start,
            steps: vec![EpisodeStep { state, remaining: 5, policy }],
            success: false,
            search_steps: 1,
            simulator_calls: 1,
            expansions: 1,
        },
        statistics: vec![],
    }
}

/// A client of the test's own that plays `count` one-step episodes in experiment `id` on
/// one stream, each after the previous one's acknowledgement; returns the acknowledged
/// sequence numbers.
fn acknowledged_by_a_probe(port: u16, id: &str, run: &str, count: u64) -> Vec<u64> {
    tokio::runtime::Runtime::new().unwrap().block_on(async {
        let (mut client, mut starts) = joined_client(port, id, run).await;
        let report = |sequence, start| one_step(id, run, sequence, start, ProductState { world: 0, dfa: 0 }, [0.25; 4]);
        let (tx, mut rx) = client.play(report(0, starts.pop().unwrap())).await.unwrap();
        let mut acknowledged = Vec::new();
        while let Some(message) = rx.recv().await {
            let ToActor::Ack(ack) = message.unwrap() else { continue };
            acknowledged.push(ack.sequence);
            starts.extend(ack.next_start);
            if acknowledged.len() as u64 == count {
                break;
            }
            tx.send(report(acknowledged.len() as u64, starts.pop().unwrap())).await.unwrap();
        }
        acknowledged
    })
}

#[test]
fn a_killed_learner_resumes_with_every_acknowledged_episode() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let data = scratch_dir("kill-learner");
    let port = free_port();
    let (mut learner, _) = serve(&data, port);
    let id = start(port, "office_world", LONG);
    let _actors = [actor(port), actor(port)];
    // And one over shared memory, which must notice that its learner died.
    let local_log = data.join("local-actor.log");
    let _local = Spawned::spawn(
        std::process::Command::new(binary("actor"))
            .args(["run", "--local", "--experiment", &id])
            .env("RAYON_NUM_THREADS", "1")
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&local_log).unwrap()),
    );
    let joins = || std::fs::read_to_string(&local_log).unwrap().lines().filter(|l| l.contains(" joined ")).count();
    wait_until(60.0, "episodes and the local actor's join", || episodes(port, &id) >= 30 && joins() == 1);
    // Every episode counted here was acknowledged or about to be: all were logged first.
    let acknowledged = episodes(port, &id);
    // The probe's last acknowledgement arrives just before the kill, while the actors keep
    // the learner busy: each episode is on disk before its acknowledgement leaves.
    let probe = acknowledged_by_a_probe(port, &id, "probe", 20);
    assert_eq!(probe, (0..20).collect::<Vec<_>>());
    learner.kill();
    let (_again, _) = serve(&data, port);
    let resumed = status(port, &id);
    assert_eq!(resumed["state"], "running", "{resumed}");
    assert!(resumed["episodes"].as_u64().unwrap() >= acknowledged + 20, "{resumed} after {acknowledged} + 20");
    let log = logged_episodes(&data.join("experiments").join(&id).join("episodes.log"));
    let logged: Vec<u64> = log.iter().filter(|(run, _)| run == "probe").map(|&(_, sequence)| sequence).collect();
    assert_eq!(logged, probe, "every episode the probe had acknowledged, once each, in order");
    // The actors reconnect by themselves (backoff) and training goes on.
    let after = resumed["episodes"].as_u64().unwrap();
    wait_until(60.0, "the actors to come back", || episodes(port, &id) >= after + 10);
    wait_until(60.0, "the local actor to join the restarted learner", || joins() == 2);
    let text = std::fs::read_to_string(&local_log).unwrap();
    assert!(text.contains("has ended or restarted"), "it noticed the learner's death, not a silence: {text}");
    assert!(ctl(port, &["stop", &id]).status.success());
    std::fs::remove_dir_all(&data).unwrap();
}

#[test]
fn bad_tokens_and_malformed_or_oversized_episodes_are_refused_and_the_learner_keeps_serving() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let data = scratch_dir("refusals");
    let (_learner, port) = serve_with(&data, 0, &["--max-message-mib".as_ref(), "1".as_ref()]);
    let id = start(port, "sequential_delivery_0", &["slip=1", "horizon=30"]);
    let url = format!("http://127.0.0.1:{port}");
    let wrong = command("learner").args(["ctl", "--learner", &url, "--token", "nope", "list"]).output().unwrap();
    assert!(!wrong.status.success());
    assert!(String::from_utf8_lossy(&wrong.stderr).contains("wrong bearer token"), "{wrong:?}");
    let none =
        command("learner").args(["ctl", "--learner", &url, "list"]).env_remove("LTLZERO_TOKEN").output().unwrap();
    assert!(String::from_utf8_lossy(&none.stderr).contains("Bearer"), "{none:?}");
    let runtime = tokio::runtime::Runtime::new().unwrap();
    runtime.block_on(async {
        let (mut client, starts) = joined_client(port, &id, "probe").await;
        let report = |state, policy| one_step(&id, "probe", 0, starts[0], state, policy);
        let outside = ProductState { world: 1 << 30, dfa: 0 };
        let not_a_distribution = ProductState { world: 0, dfa: 0 };
        let with_statistics =
            |delta: NodeDelta| EpisodeReport { statistics: vec![delta], ..report(not_a_distribution, [0.25; 4]) };
        let delta = NodeDelta {
            key: 0,
            expansion: None,
            visits: [1, 0, 0, 0],
            value_sum: [0.5, 0.0, 0.0, 0.0],
            successors: vec![],
        };
        let elsewhere = EpisodeReport {
            origin: EpisodeOrigin { experiment_id: "e-none".into(), ..report(not_a_distribution, [0.25; 4]).origin },
            ..report(not_a_distribution, [0.25; 4])
        };
        for (bad, expected) in [
            (report(outside, [0.25; 4]), "outside the product"),
            (report(not_a_distribution, [f32::NAN, 0.5, 0.25, 0.25]), "not a distribution"),
            // Statistics that would not merge, or would grow a value sum without bound: refused
            // before they are logged, so that a resume can always replay the log.
            (with_statistics(NodeDelta { key: u64::MAX >> 1, ..delta.clone() }), "outside this product"),
            (
                with_statistics(NodeDelta { value_sum: [1e30, 0.0, 0.0, 0.0], ..delta.clone() }),
                "a value sum is outside",
            ),
            (elsewhere, "no experiment `e-none`"),
            // Above --max-message-mib: refused from its length, before it is read.
            (
                EpisodeReport { statistics: vec![delta.clone(); 200_000], ..report(not_a_distribution, [0.25; 4]) },
                "message length too large",
            ),
        ] {
            // Refused either when the stream opens (the first episode is checked there)
            // or on the stream.
            let (_tx, mut rx) = match client.play(bad).await {
                Ok(stream) => stream,
                Err(e) => {
                    assert!(e.to_string().contains(expected), "{e}");
                    continue;
                }
            };
            loop {
                match rx.recv().await {
                    Some(Ok(ToActor::Weights(_))) => continue,
                    Some(Err(e)) => {
                        assert!(e.to_string().contains(expected), "{e}");
                        break;
                    }
                    other => panic!("expected a refusal with `{expected}`, got {other:?}"),
                }
            }
        }
        // A well-formed episode is still acknowledged.
        let good = report(not_a_distribution, [0.25; 4]);
        let (_tx, mut rx) = client.play(good).await.unwrap();
        loop {
            match rx.recv().await {
                Some(Ok(ToActor::Ack(ack))) => {
                    assert!(ack.accepted);
                    break;
                }
                Some(Ok(_)) => continue,
                other => panic!("expected an acknowledgement, got {other:?}"),
            }
        }
    });
    assert_eq!(status(port, &id)["episodes"], 1, "the refused episodes were not counted");
    // A horizon whose tables would not fit in memory is refused by name, not allocated.
    let huge = ctl(port, &["start", case_path("office_world").to_str().unwrap(), "--set", "horizon=100000000"]);
    assert!(!huge.status.success());
    assert!(String::from_utf8_lossy(&huge.stderr).contains("a horizon is at most 65536 states"), "{huge:?}");
    assert_eq!(status(port, &id)["state"], "running", "the learner kept serving");
    std::fs::remove_dir_all(&data).unwrap();
}

#[test]
fn tls_with_a_token_serves_ctl_and_actors_and_refuses_plain_text() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let data = scratch_dir("tls");
    let (ca, cert, key) = tls_material(&data.join("tls"), &["localhost"]);
    let (_learner, port) =
        serve_with(&data, 0, &["--tls-cert".as_ref(), cert.as_os_str(), "--tls-key".as_ref(), key.as_os_str()]);
    let url = format!("https://localhost:{port}");
    let ctl_tls = |args: &[&str]| {
        command("learner")
            .args(["ctl", "--learner", &url, "--tls-ca"])
            .arg(&ca)
            .args(args)
            .env("LTLZERO_TOKEN", TOKEN)
            .output()
            .unwrap()
    };
    let listed = ctl_tls(&["list"]);
    assert!(listed.status.success(), "{}", String::from_utf8_lossy(&listed.stderr));
    let plain = ctl(port, &["list"]);
    assert!(!plain.status.success(), "plain text must not reach a TLS learner");
    let started = ctl_tls(&[
        "start",
        case_path("sequential_delivery_0").to_str().unwrap(),
        "--set",
        "slip=1",
        "--set",
        "horizon=30",
    ]);
    assert!(started.status.success(), "{}", String::from_utf8_lossy(&started.stderr));
    let id = String::from_utf8(started.stdout).unwrap().lines().last().unwrap().to_string();
    let _actor = Spawned::spawn(
        std::process::Command::new(binary("actor"))
            .args(["run", "--learner", &url, "--tls-ca"])
            .arg(&ca)
            .env("LTLZERO_TOKEN", TOKEN)
            .env("RAYON_NUM_THREADS", "1")
            .stdout(Stdio::null())
            .stderr(Stdio::null()),
    );
    wait_until(60.0, "the experiment to be solved over TLS", || {
        let out = ctl_tls(&["status", &id, "--json"]);
        out.status.success() && serde_json::from_slice::<Value>(&out.stdout).unwrap()["state"] == "solved"
    });
    std::fs::remove_dir_all(&data).unwrap();
}

/// A case file for `ctl start`: `case`'s text with its formula replaced.
fn case_with_formula(dir: &Path, case: &str, formula: &str) -> std::path::PathBuf {
    let text = std::fs::read_to_string(case_path(case)).unwrap();
    let replaced: Vec<String> = text
        .lines()
        .map(|l| if l.starts_with("formula =") { format!("formula = \"{formula}\"") } else { l.to_string() })
        .collect();
    let path = dir.join(format!("{case}-replaced.toml"));
    std::fs::write(&path, replaced.join("\n")).unwrap();
    path
}

/// One Start whose formula nested tens of kilobytes deep overflowed the learner's stack and
/// aborted it with every experiment on it. It is refused as an invalid argument, a Start
/// past `--max-experiments` as exhausted, and the experiment already training goes on.
#[test]
fn a_deeply_nested_formula_is_refused_while_another_experiment_keeps_training() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let data = scratch_dir("deep-formula");
    let (learner, port) = serve_with(&data, 0, &["--max-experiments".as_ref(), "2".as_ref()]);
    let id = start(port, "office_world", LONG);
    let playing = actor(port);
    wait_until(60.0, "the first episodes", || episodes(port, &id) > 0);
    let deep = case_with_formula(&data, "office_world", &format!("{}a", "F ".repeat(20_000)));
    // `ctl start` refuses the file itself, located, before it sends anything...
    let local = ctl(port, &["start", deep.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&local.stderr);
    assert_eq!(local.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains(&format!("{}:5:", deep.display())) && stderr.contains("nests more than 100 levels"),
        "{stderr}"
    );
    // ...so the learner is sent the same text by a client of the test's own.
    let request = StartRequest {
        case_toml: std::fs::read_to_string(&deep).unwrap(),
        case_name: "deep".into(),
        settings: Vec::new(),
    };
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    let refused = runtime.block_on(async {
        let mut options = ClientOptions::new(format!("http://127.0.0.1:{port}"));
        options.token = Some(TOKEN.into());
        LearnerClient::connect(&options).await.unwrap().start(&request).await
    });
    let error = refused.expect_err("a deep formula is refused").to_string();
    assert!(error.contains("invalid argument") && error.contains("nests more than 100 levels"), "{error}");
    // A second experiment fits the limit of two; a third does not.
    start(port, "sequential_delivery_0", &["slip=1"]);
    let third = ctl(port, &["start", case_path("sequential_delivery_1").to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&third.stderr);
    assert!(stderr.contains("exhausted") && stderr.contains("--max-experiments 2"), "{stderr}");
    let before = episodes(port, &id);
    wait_until(60.0, "more episodes after the refusals", || episodes(port, &id) > before);
    assert_eq!(status(port, &id)["state"], "running");
    // Stopped first: the learner checkpoints every second into the directory.
    drop((playing, learner));
    std::fs::remove_dir_all(&data).unwrap();
}
