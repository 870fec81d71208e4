//! The learner loop, driven directly: joins, episodes, resumes, the end.

use super::*;
use ltlzero::method::episode::{Episode, EpisodeStep};
use ltlzero::method::search::Expansion;

/// An experiment on sequential delivery 0 in a fresh directory, with statistics
/// sharing on or off: no training steps, no evaluations, so it runs until stopped.
pub(crate) fn experiment(name: &str, share: bool) -> (ExperimentHandle, PathBuf) {
    experiment_with(name, &[("evaluate_every", "0"), ("share_statistics", if share { "true" } else { "false" })])
}

/// The same with `settings` (after no training steps).
fn experiment_with(name: &str, settings: &[(&str, &str)]) -> (ExperimentHandle, PathBuf) {
    let (spec, _) = spec_with(name, settings);
    let dir = scratch(&format!("share-{name}"));
    (launch(&dir, spec, LoopOptions::default()).unwrap(), dir)
}

/// Actor run `run` joins the engine's experiment.
fn join_as(engine: &mut Engine, run: &str) -> Result<Welcome, JoinRefusal> {
    engine.join(&JoinRequest { experiment_id: None, actor_run_id: run.into() })
}

/// An empty scratch directory for one test.
fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("ltlzero-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The spec of such an experiment, and its product.
fn spec_with(name: &str, settings: &[(&str, &str)]) -> (SpecFile, Product) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../cases/sequential_delivery_0.toml");
    let case = Case::load(&path).unwrap();
    let settings = [("train_steps_per_episode", "0")]
        .iter()
        .chain(settings)
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect::<Vec<_>>();
    let config = RunConfig::build(&case, &settings).unwrap();
    let product = config.product(&case).unwrap();
    let spec = SpecFile { experiment_id: name.into(), case_name: case.name.clone(), case_toml: case.source, config };
    (spec, product)
}

/// A run killed between its join and its episode stream sends no `Left`: once silent
/// for [`FORGOTTEN_ACTOR`] it is forgotten, its starts handed out again, its mailbox closed.
#[test]
fn a_silent_actor_is_forgotten_and_its_starts_handed_out_again() {
    let (spec, _) = spec_with("forget", &[]);
    let dir = scratch("forget");
    let mut engine = Engine::open(&dir, spec, LoopOptions::default()).unwrap();
    let join = |engine: &mut Engine, run: &str| join_as(engine, run).unwrap().starts;
    let held = join(&mut engine, "gone");
    assert!(!held.is_empty());
    join(&mut engine, "alive");
    let now = Instant::now();
    engine.forget_silent_actors(now);
    assert_eq!(engine.actors.len(), 2, "both were heard from lately");
    // Later, only "alive" has been heard from since.
    let later = engine.actors["gone"].last_seen + FORGOTTEN_ACTOR;
    engine.actors.get_mut("alive").unwrap().last_seen = later;
    engine.forget_silent_actors(later);
    assert!(!engine.actors.contains_key("gone"), "forgotten");
    assert!(engine.mailboxes.get("gone").is_none(), "its mailbox is closed");
    assert!(engine.actors.contains_key("alive"));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// An episode dropped for its policy lag is counted as dropped and not trained on, live
/// and again when a resume replays it from the log.
#[test]
fn a_dropped_episode_stays_dropped_after_a_resume() {
    let (spec, _) = spec_with("dropped", &[("train_steps_per_episode", "0"), ("max_policy_lag", "2")]);
    let dir = scratch("dropped");
    let mut engine = Engine::open(&dir, spec.clone(), LoopOptions::default()).unwrap();
    engine.weights_version = 5;
    let accepted = deliver(&mut engine, 0, &[0, 4]);
    assert_eq!(accepted, [false, true], "5 versions behind is dropped, 1 behind is not");
    let live = (engine.dropped, engine.learning.state.episodes, engine.learning.trainer.fill().0);
    assert_eq!(live, (1, 2, 2), "both counted, only the accepted one's two samples trained on");
    drop(engine);
    let resumed = Engine::open(&dir, spec, LoopOptions::default()).unwrap();
    let replayed = (resumed.dropped, resumed.learning.state.episodes, resumed.learning.trainer.fill().0);
    assert_eq!(replayed, live, "the log says which episode was dropped");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Joins actor `a` and hands the engine one two-step episode per entry of
/// `weights_versions` (played with that version) in one batch; returns whether each
/// was accepted.
fn deliver(engine: &mut Engine, first: usize, weights_versions: &[u64]) -> Vec<bool> {
    let starts = join_as(engine, "a").unwrap().starts;
    let step =
        EpisodeStep { state: ltlzero::product::ProductState { world: 0, dfa: 0 }, remaining: 3, policy: [0.25; 4] };
    let report = |sequence: usize, weights_version: u64| EpisodeReport {
        origin: EpisodeOrigin {
            experiment_id: engine.id.clone(),
            actor_run_id: "a".into(),
            sequence: sequence as u64,
            weights_version,
        },
        episode: Episode {
            start: starts[sequence],
            steps: vec![step.clone(); 2],
            success: false,
            search_steps: 4,
            simulator_calls: 2,
            expansions: 1,
        },
        statistics: vec![],
    };
    let mut answers = Vec::new();
    let (budget, waiter) =
        (InboundBudget::new(1 << 20), tokio::runtime::Builder::new_current_thread().build().unwrap());
    let batch: Vec<Inbound> = weights_versions
        .iter()
        .enumerate()
        .map(|(sequence, &version)| {
            let r = report(first + sequence, version);
            let (reply, answer) = tokio::sync::oneshot::channel();
            answers.push(answer);
            Inbound::Episode { reserved: waiter.block_on(budget.reserve(&r)), report: Box::new(r), reply }
        })
        .collect();
    engine.handle(batch, true).unwrap();
    answers.into_iter().map(|a| a.blocking_recv().unwrap().unwrap().accepted).collect()
}

/// A checkpoint is read back from disk and checked like anything a peer sends: a
/// buffered sample outside the product, or counters that disagree, make the resume
/// fail with the file named, where they used to index past the encoder's planes at
/// the first training step.
#[test]
fn a_damaged_checkpoint_is_refused_by_name_not_by_a_crash() {
    let (spec, _) = spec_with("damaged", &[]);
    let dir = scratch("damaged");
    let mut engine = Engine::open(&dir, spec.clone(), LoopOptions::default()).unwrap();
    assert_eq!(deliver(&mut engine, 0, &[0]), [true]);
    engine.checkpoint().unwrap();
    drop(engine);
    Engine::open(&dir, spec.clone(), LoopOptions::default()).expect("the checkpoint as written resumes");
    let damage = |file: &str, from: &str, to: &str| {
        let path = dir.join("checkpoint").join(file);
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.contains(from), "{file} holds {from}");
        std::fs::write(&path, text.replacen(from, to, 1)).unwrap();
        let error = Engine::open(&dir, spec.clone(), LoopOptions::default()).err().expect("refused");
        std::fs::write(&path, text).unwrap();
        format!("{error:#}")
    };
    let error = damage("buffer.json", "\"world\":0", "\"world\":4000000");
    assert!(error.contains("buffered sample 0: state") && error.contains(&dir.display().to_string()), "{error}");
    let error = damage("state.json", "\"successful_episodes\": 0", "\"successful_episodes\": 9");
    assert!(error.contains("9 successful of 1 episodes"), "{error}");
    let error = damage("state.json", "\"training_credit\": 0.0", "\"training_credit\": 1e300");
    assert!(error.contains("training steps owed"), "{error}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A flood of joins under fresh run ids stops at [`MAX_ACTORS`], by name; a known run
/// may still join again.
#[test]
fn a_flood_of_joins_is_refused_past_the_actor_limit() {
    let (spec, _) = spec_with("flood", &[]);
    let dir = scratch("flood");
    let mut engine = Engine::open(&dir, spec, LoopOptions::default()).unwrap();
    let join = |engine: &mut Engine, run: &str| join_as(engine, run).map(|_| ());
    for i in 0..MAX_ACTORS {
        join(&mut engine, &format!("run-{i}")).unwrap();
    }
    let error = join(&mut engine, "one-more").unwrap_err();
    assert!(
        matches!(&error, JoinRefusal::Refused(r) if r.contains(&format!("already holds {MAX_ACTORS} actor runs"))),
        "{error}"
    );
    join(&mut engine, "run-7").expect("a known run joins again");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A simulated actor: joins, then plays one-step episodes from its credits.
struct Actor {
    id: String,
    starts: Vec<CellIndex>,
    /// The keys of its welcome's snapshot.
    snapshot: Vec<u64>,
    sequence: u64,
}

impl Actor {
    async fn join(link: &ExperimentLink, id: &str) -> Actor {
        let (reply, answer) = tokio::sync::oneshot::channel();
        let request = JoinRequest { experiment_id: None, actor_run_id: id.into() };
        link.inbound.send(Inbound::Join { request, reply }).await.unwrap();
        let welcome = answer.await.unwrap().unwrap();
        let snapshot = welcome.snapshot.iter().map(|d| d.key).collect();
        Actor { id: id.into(), starts: welcome.starts, snapshot, sequence: 0 }
    }

    /// Sends an episode with `statistics` and returns the acknowledgement.
    async fn play(&mut self, link: &ExperimentLink, statistics: Vec<NodeDelta>) -> Ack {
        let start = self.starts.pop().expect("a credit");
        // The loop checks only that states and times are in range.
        let state = ltlzero::product::ProductState { world: 0, dfa: 0 };
        let step = EpisodeStep { state, remaining: 3, policy: [0.25; 4] };
        let report = EpisodeReport {
            origin: EpisodeOrigin {
                experiment_id: link.experiment_id.clone(),
                actor_run_id: self.id.clone(),
                sequence: self.sequence,
                weights_version: 0,
            },
            episode: Episode {
                start,
                steps: vec![step],
                success: false,
                search_steps: 10,
                simulator_calls: 3,
                expansions: 1,
            },
            statistics,
        };
        self.sequence += 1;
        let answer = link.send_episode(Box::new(report)).await.unwrap();
        let ack = answer.await.unwrap().unwrap();
        self.starts.extend(ack.next_start);
        ack
    }
}

fn delta(key: u64) -> NodeDelta {
    NodeDelta {
        key,
        expansion: Some(Expansion { prior: [0.25; 4], leaf_value: 0.5 }),
        visits: [1, 0, 0, 0],
        value_sum: [0.5, 0.0, 0.0, 0.0],
        successors: Vec::new(),
    }
}

/// `learner train --actors N` and `--actors 0` with one seed start from the same
/// network, and the first actor's first episode from the one process's first start, so
/// that the two compare run by run. (The service drew its seeds in another order, so
/// that every seed compared two different initial networks.)
#[test]
fn a_service_run_starts_from_the_network_and_first_start_of_the_one_process_run() {
    let settings = [("seed", "11"), ("max_episodes", "1")];
    let (spec, product) = spec_with("same-seed", &settings);
    let config = &spec.config;
    let mut first_start = None;
    let (model, _) =
        ltlzero::method::training::train(&product, config.horizon, config.semantics, &config.training, &mut |record| {
            first_start.get_or_insert(record.start);
        })
        .unwrap();
    let (handle, dir) = experiment_with("same-seed", &settings);
    let link = handle.link.clone();
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    let actor = runtime.block_on(Actor::join(&link, "a"));
    let weights = link.weights.borrow().clone();
    assert_eq!(weights.version, 0);
    assert!(*weights.safetensors == model.net.to_bytes().unwrap(), "the initial network differs");
    assert_eq!(actor.starts.first().copied(), first_start);
    handle.shutdown();
    let _ = std::fs::remove_dir_all(dir);
}

/// The shared-memory handshake repeats a join until a welcome arrives, so a repeat
/// must hand out nothing new: the same starts (those the actor now holds), no second
/// actor record.
#[test]
fn a_repeated_join_is_answered_with_the_same_starts() {
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    let (handle, dir) = experiment("rejoin", true);
    let link = handle.link.clone();
    runtime.block_on(async {
        let mut a = Actor::join(&link, "a").await;
        assert_eq!(a.starts.len(), CREDITS);
        assert_eq!(Actor::join(&link, "a").await.starts, a.starts, "a repeat before any episode");
        a.play(&link, Vec::new()).await;
        let mut held = a.starts.clone();
        let mut again = Actor::join(&link, "a").await.starts;
        held.sort_unstable();
        again.sort_unstable();
        assert_eq!(again, held, "a repeat after an episode: the starts the actor holds");
    });
    std::thread::sleep(Duration::from_millis(50));
    let status = handle.status();
    assert_eq!((status.actor_details.len(), status.episodes), (1, 1), "one actor record, one episode");
    handle.shutdown();
    let _ = std::fs::remove_dir_all(dir);
}

/// Training is part of the backpressure: once the loop owes [`MAX_TRAINING_BACKLOG`]
/// steps, it takes no episode until it has run them, so the ratio of training to
/// episodes holds and the actor waits for its acknowledgement.
#[test]
fn the_loop_trains_its_backlog_before_taking_more_episodes() {
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    let settings = [("train_steps_per_episode", "40"), ("batch_size", "1"), ("evaluate_every", "0")];
    let (handle, dir) = experiment_with("backlog", &settings);
    let link = handle.link.clone();
    runtime.block_on(async {
        let mut a = Actor::join(&link, "a").await;
        a.play(&link, Vec::new()).await; // the loop now owes 40 steps
        a.play(&link, Vec::new()).await; // taken only once fewer than 8 are owed
    });
    let steps = handle.status().training_steps;
    assert!(steps >= 40 - MAX_TRAINING_BACKLOG as u64, "{steps} training steps when the second episode was taken");
    assert_eq!(link.budget.available(), InboundBudget::DEFAULT_BYTES, "acknowledged episodes hold no budget");
    handle.shutdown();
    let _ = std::fs::remove_dir_all(dir);
}

/// What one actor reports reaches every other connected actor once, in order — taken
/// from its mailbox by its transport, or with its next acknowledgement — and never the
/// actor that sent it; a departed actor gets nothing. A joining actor — a late one, or one repeating its join — gets everything
/// merged so far as its welcome's snapshot, and then only what is merged after it, so
/// nothing reaches it twice. With `share_statistics` off nobody gets anything.
#[test]
fn statistics_are_forwarded_to_the_other_actors() {
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    let keys = |reports: &[Arc<Vec<NodeDelta>>]| -> Vec<Vec<u64>> {
        reports.iter().map(|r| r.iter().map(|d| d.key).collect()).collect()
    };
    for share in [true, false] {
        let (handle, dir) = experiment(if share { "shared" } else { "alone" }, share);
        let link = handle.link.clone();
        let expect = |keys: Vec<Vec<u64>>| if share { keys } else { Vec::new() };
        runtime.block_on(async {
            let mut a = Actor::join(&link, "a").await;
            let mut b = Actor::join(&link, "b").await;
            let mut c = Actor::join(&link, "c").await;
            assert!(a.snapshot.is_empty(), "nothing merged yet");
            assert!(a.play(&link, vec![delta(1), delta(2)]).await.shared.is_empty(), "nothing echoes back");
            c.play(&link, vec![delta(3)]).await;
            let pushed = link.mailboxes.get("b").unwrap().take();
            assert_eq!(keys(&pushed), expect(vec![vec![1, 2], vec![3]]), "a transport takes them as merged");
            assert!(b.play(&link, Vec::new()).await.shared.is_empty(), "each report once");
            assert_eq!(keys(&a.play(&link, Vec::new()).await.shared), expect(vec![vec![3]]), "a gets c's");
            a.play(&link, vec![delta(7)]).await;
            assert_eq!(keys(&b.play(&link, Vec::new()).await.shared), expect(vec![vec![7]]), "or the ack");
            assert!(link.mailboxes.get("b").unwrap().is_empty(), "and not both");
            c.play(&link, vec![delta(4)]).await;
            // A late joiner, and b repeating its join (the shared-memory handshake).
            let mut d = Actor::join(&link, "d").await;
            b = Actor::join(&link, "b").await;
            for (name, actor) in [("d", &mut d), ("b", &mut b)] {
                assert_eq!(actor.snapshot, expect(vec![vec![1, 2, 3, 7, 4]]).concat(), "{name}'s snapshot");
                let forwarded = actor.play(&link, Vec::new()).await.shared;
                assert!(forwarded.is_empty(), "{name}: what the snapshot holds is not forwarded again");
            }
            a.play(&link, vec![delta(5)]).await;
            assert_eq!(keys(&d.play(&link, Vec::new()).await.shared), expect(vec![vec![5]]), "then what is new");
            link.inbound.send(Inbound::Left { actor_run_id: "b".into() }).await.unwrap();
            c.play(&link, vec![delta(6)]).await;
            assert!(b.play(&link, Vec::new()).await.shared.is_empty(), "nothing queued for a departed actor");
        });
        handle.shutdown();
        let _ = std::fs::remove_dir_all(dir);
    }
}

/// The end is broadcast with the last weights, so that actors hear it at once rather
/// than with the acknowledgement of their next episode; an episode that arrives after
/// it is told to stop and not logged (a resume would count it).
#[test]
fn the_end_travels_with_the_last_weights_and_later_episodes_are_not_logged() {
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    let (handle, dir) = experiment("last-weights", true);
    let link = handle.link.clone();
    let log = || EpisodeLog::read(&dir.join("episodes.log")).unwrap().len();
    let mut a = runtime.block_on(Actor::join(&link, "a"));
    assert!(!runtime.block_on(a.play(&link, Vec::new())).stop);
    assert!(!link.weights.borrow().last, "running: not the last weights");
    let logged = log();
    assert!(logged > 0);
    handle.request_stop();
    assert_eq!(handle.status_within(Duration::from_secs(10)).state, ExperimentState::Stopped);
    assert!(link.weights.borrow().last, "the end is broadcast");
    assert!(runtime.block_on(a.play(&link, Vec::new())).stop);
    assert_eq!(log(), logged, "an episode after the end is not logged");
    assert_eq!(handle.status().episodes, 1);
    handle.shutdown();
    let _ = std::fs::remove_dir_all(dir);
}

/// An ended experiment's seconds are its time to solve, as the single-process
/// trainer's are: they stop at the end, not after the final checkpoint and run files
/// (a few ms, a tenth of a short run), and stay so in status, summary.json and a resume.
#[test]
fn an_ended_experiment_keeps_its_time_to_solve() {
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    let (handle, dir) = experiment("ended-clock", true);
    let link = handle.link.clone();
    let mut a = runtime.block_on(Actor::join(&link, "a"));
    runtime.block_on(a.play(&link, Vec::new()));
    handle.request_stop();
    // The end is posted once the final checkpoint and the run files are written.
    let ended = handle.status_within(Duration::from_secs(10));
    assert_eq!(ended.state, ExperimentState::Stopped);
    std::thread::sleep(Duration::from_millis(50));
    assert_eq!(handle.status().seconds, ended.seconds, "the clock stopped at the end");
    // An actor that comes too late is told the experiment ended, not refused: a local actor
    // of a short `learner train` run then exits quietly.
    let (reply, answer) = tokio::sync::oneshot::channel();
    let request = JoinRequest { experiment_id: None, actor_run_id: "late".into() };
    runtime.block_on(link.inbound.send(Inbound::Join { request, reply })).unwrap();
    let refusal = runtime.block_on(answer).unwrap().unwrap_err();
    assert!(matches!(&refusal, JoinRefusal::Ended(r) if r.contains("has ended")), "{refusal}");
    let summary = std::fs::read_to_string(dir.join("summary.json")).unwrap();
    let written: serde_json::Value = serde_json::from_str(&summary).unwrap();
    assert_eq!(written["train_seconds"].as_f64(), Some(ended.seconds));
    handle.shutdown();
    let settings = [("evaluate_every", "0"), ("share_statistics", "true")];
    let reopened = launch(&dir, spec_with("ended-clock", &settings).0, LoopOptions::default()).unwrap();
    std::thread::sleep(Duration::from_millis(50));
    assert_eq!(reopened.status().seconds, ended.seconds, "a resumed ended experiment keeps its time");
    reopened.shutdown();
    let _ = std::fs::remove_dir_all(dir);
}

/// A loop with nothing waiting evaluates before its schedule (here a thousand episodes
/// apart), so that a solved task is noticed while the actors play on; with
/// `evaluate_every = 0` it never does.
#[test]
fn an_idle_loop_evaluates_before_its_schedule() {
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    for (every, spare) in [("1000", true), ("0", false)] {
        let (handle, dir) = experiment_with(&format!("spare-{every}"), &[("evaluate_every", every)]);
        let link = handle.link.clone();
        runtime.block_on(async {
            let mut actor = Actor::join(&link, "a").await;
            for key in 0..3 {
                actor.play(&link, vec![delta(key)]).await;
                // Far more than twenty times an evaluation here.
                tokio::time::sleep(Duration::from_millis(400)).await;
            }
        });
        handle.shutdown();
        let metrics = std::fs::read_to_string(dir.join("metrics.jsonl")).unwrap();
        let evaluated: Vec<bool> = metrics
            .lines()
            .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap()["success_exact"].is_number())
            .collect();
        assert_eq!(evaluated.len(), 3);
        if spare {
            // The first spare evaluation is unconditional, so the second line (which
            // reports what happened since the first) has it; whether the second one
            // fits in 400 ms depends on how long the first took on a loaded machine.
            assert!(!evaluated[0] && evaluated[1], "after the first episode: {metrics}");
        } else {
            assert!(evaluated.iter().all(|e| !e), "{metrics}");
        }
        let _ = std::fs::remove_dir_all(dir);
    }
}

/// The loop hands an evaluation to the referee's thread and goes on: an episode that comes
/// while the policy is judged is acknowledged at once, and the verdict is taken in at a
/// later step. (Judged in the loop, a 100×100 map's policy held every acknowledgement for
/// about 80 s, and the actors gave up on the learner.)
#[test]
fn episodes_are_acknowledged_while_the_referee_judges() {
    let (spec, _) = spec_with("judging", &[("evaluate_every", "1")]);
    let dir = scratch("judging");
    let mut engine = Engine::open(&dir, spec, LoopOptions::default()).unwrap();
    assert_eq!(deliver(&mut engine, 0, &[0]), [true]);
    engine.step(Vec::new(), false, true, true).unwrap();
    assert!(engine.judging.is_some(), "an evaluation is due, and under way beside the loop");
    assert_eq!(engine.learning.state.last_evaluation, 0, "a checkpoint now still owes the evaluation");
    assert_eq!(deliver(&mut engine, 1, &[0]), [true], "acknowledged while it is judged");
    for _ in 0..1000 {
        if engine.judging.is_none() {
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
        engine.step(Vec::new(), false, false, true).unwrap();
    }
    assert!(engine.judging.is_none() && engine.evaluation_timing.is_some(), "the verdict is in");
    assert_eq!(engine.learning.state.episodes, 2);
    assert_eq!(engine.learning.state.last_evaluation, 1, "the verdict is on the snapshot's episode");
    assert_eq!(engine.last_judged.map(|c| c.episodes), Some(1));
    std::fs::remove_dir_all(&dir).unwrap();
}
