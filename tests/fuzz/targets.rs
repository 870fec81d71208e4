//! The fuzz targets: one per decoder of untrusted input, each taking the bytes as far
//! into the system as a valid input would go (a formula to its automaton and exports, a
//! case file to its product and optimum, an episode into the learner's search tree).
//! A target returns whether the input was accepted; a panic or an abort is the failure
//! the harness looks for.

use super::mutate;
use ltlzero::Letter;
use ltlzero::dfa::Dfa;
use ltlzero::ltlf::{self, semantics::Evaluator};
use ltlzero::method::config::RunConfig;
use ltlzero::method::episode::EpisodeGenerator;
use ltlzero::method::search::SearchTree;
use ltlzero::network::PolicyValueNet;
use ltlzero::product::Product;
use ltlzero::solver;
use ltlzero::transport::protocol::{EpisodeOrigin, EpisodeReport, ToActor, ToLearner, WeightsUpdate};
use ltlzero::transport::wire;
use ltlzero::world::Case;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// A named decoder, its seed corpus and its structured generator.
pub struct Target {
    pub name: &'static str,
    /// What it decodes, for `--help` and reports.
    pub what: &'static str,
    corpus: fn(&Fixture) -> Vec<Vec<u8>>,
    /// Generates a structured input (most targets: none, mutations only).
    generate: Option<fn(&mut ChaCha8Rng) -> Vec<u8>>,
    run: fn(&Fixture, &[u8]) -> bool,
}

pub const TARGETS: &[Target] = &[
    Target {
        name: "formula",
        what: "LTLf text: parse, print and re-parse, translate, export (JSON, Graphviz), evaluate on a trace",
        corpus: |f| f.formulas.iter().map(|s| s.clone().into_bytes()).collect(),
        generate: Some(|rng| {
            let depth = rng.random_range(1..130);
            mutate::formula(rng, depth, mutate::ATOMS).into_bytes()
        }),
        run: formula,
    },
    Target {
        name: "case",
        what: "case files: parse, validate, build the product, solve it when it is small",
        corpus: |f| f.cases.iter().map(|s| s.clone().into_bytes()).collect(),
        generate: Some(|rng| mutate::case_file(rng).into_bytes()),
        run: case,
    },
    Target {
        name: "settings",
        what: "`--set key=value` lines (one a line) applied to the office world",
        corpus: |_| SETTINGS.iter().map(|s| s.as_bytes().to_vec()).collect(),
        generate: None,
        run: settings,
    },
    Target {
        name: "to-learner",
        what: "an actor's shared-memory message to the learner (join, episode), then checked and merged as the learner does",
        corpus: |f| f.to_learner.clone(),
        generate: None,
        run: to_learner,
    },
    Target {
        name: "to-actor",
        what: "the learner's shared-memory message to an actor (welcome, acknowledgement, weights, statistics)",
        corpus: |f| f.to_actor.clone(),
        generate: None,
        run: to_actor,
    },
    Target {
        name: "weights",
        what: "a network's safetensors weights and optimizer state, loaded into the network",
        corpus: |f| vec![f.weights.clone(), f.optimizer.clone()],
        generate: None,
        run: weights,
    },
];

/// `--set` lines of every kind, valid, for mutation.
const SETTINGS: &[&str] = &[
    "slip=0.8\nhorizon=30\nsemantics=end-of-horizon",
    "preset=paper\nsearch.simulations=8\nbatch_size=16",
    "network.dense=[32, 16]\nnetwork.conv_filters=[8, 8]\nnetwork.learning_rate=0.001",
    "network.architecture=value-iteration\nnetwork.vi_iterations=6\nnetwork.vi_channels=5",
    "samples_per_insert=2.0\nmax_policy_lag=4\nreplay_capacity=1000",
    "search.c_puct=1.5\nsearch.time_aware=true\nstatistics_every=8\nstatistics_max_seconds=0.5",
    "max_seconds=10\nmax_episodes=100\ntarget_fraction=0.98\ntrain_steps_per_episode=0.25",
];

/// What the targets need built once: a small product, a network, valid encodings.
pub struct Fixture {
    case: Case,
    product: Product,
    config: RunConfig,
    /// Loaded into by the weights target (a failed load may leave it half loaded: fine).
    net: std::sync::Mutex<PolicyValueNet>,
    formulas: Vec<String>,
    cases: Vec<String>,
    to_learner: Vec<Vec<u8>>,
    to_actor: Vec<Vec<u8>>,
    weights: Vec<u8>,
    optimizer: Vec<u8>,
}

impl Fixture {
    /// Reads the shipped case files (the corpus of the text targets) and plays two real
    /// episodes on the first sequential-delivery case (the corpus of the wire targets).
    pub fn new(cases_dir: &std::path::Path) -> Fixture {
        let mut paths: Vec<_> = std::fs::read_dir(cases_dir).expect("cases/").map(|e| e.unwrap().path()).collect();
        paths.sort();
        let cases: Vec<String> = paths.iter().map(|p| std::fs::read_to_string(p).expect("a case file")).collect();
        let mut formulas: Vec<String> =
            paths.iter().map(|p| Case::load(p).expect("a shipped case").formula_text).collect();
        formulas
            .extend(["a R X WX last", "!(a M b) W c", "(a <-> b) <-> (c -> d)", "G (a -> X[!] F b)"].map(String::from));
        let case = Case::load(cases_dir.join("sequential_delivery_0.toml")).expect("sequential_delivery_0");
        let settings = [("horizon".to_string(), "12".to_string()), ("search.simulations".into(), "4".into())];
        let config = RunConfig::build(&case, &settings).expect("a valid config");
        let product = config.product(&case).expect("a small product");
        let search = config.training.search.clone();
        let task = config.training.network.task;
        let mut generator = EpisodeGenerator::new(&product, config.horizon, config.semantics, search, task, 1);
        generator.tree_mut().track_deltas(config.training.search.backup);
        let net = PolicyValueNet::new(generator.encoder().shape(), &config.training.network, 1).expect("a network");
        let mut to_learner = Vec::new();
        let mut reports = Vec::new();
        for (sequence, &start) in product.world().starts().iter().take(2).enumerate() {
            let episode = generator.run(start, &net).expect("an episode");
            let statistics = generator.tree_mut().take_deltas();
            let origin = EpisodeOrigin {
                experiment_id: "e1".into(),
                actor_run_id: "a-1".into(),
                sequence: sequence as u64,
                weights_version: 0,
            };
            let report = EpisodeReport { origin, episode, statistics };
            to_learner.push(wire::encode_to_learner(&ToLearner::Episode(Box::new(report.clone()))));
            reports.push(report);
        }
        let weights = net.to_bytes().expect("weights");
        let optimizer = net.optimizer_bytes().expect("optimizer state");
        let update = WeightsUpdate { version: 3, last: false, safetensors: weights.clone().into() };
        let to_actor = vec![
            wire::encode_to_actor("a-1", &ToActor::Weights(update)),
            wire::encode_to_actor("a-1", &ToActor::Shared(vec![reports[0].statistics.clone().into()])),
            wire::encode_to_actor("a-1", &ToActor::Refused("no".into())),
        ];
        let net = std::sync::Mutex::new(net);
        Fixture { case, product, config, net, formulas, cases, to_learner, to_actor, weights, optimizer }
    }
}

impl Target {
    pub fn corpus(&self, fixture: &Fixture) -> Vec<Vec<u8>> {
        (self.corpus)(fixture)
    }

    /// The next input: generated, or a mutation of the corpus.
    pub fn input(&self, corpus: &[Vec<u8>], rng: &mut ChaCha8Rng) -> Vec<u8> {
        match self.generate {
            Some(generate) if rng.random_bool(0.5) => {
                let generated = generate(rng);
                if rng.random_bool(0.5) { mutate::mutate(&generated, corpus, rng) } else { generated }
            }
            _ => {
                let base = &corpus[rng.random_range(0..corpus.len())];
                mutate::mutate(base, corpus, rng)
            }
        }
    }

    pub fn run(&self, fixture: &Fixture, input: &[u8]) -> bool {
        (self.run)(fixture, input)
    }
}

fn formula(_: &Fixture, input: &[u8]) -> bool {
    let text = String::from_utf8_lossy(input);
    let parsed = match ltlf::parse(&text) {
        Ok(parsed) => parsed,
        Err(e) => {
            let _ = e.render(&text);
            return false;
        }
    };
    let printed = parsed.to_string();
    assert_eq!(ltlf::parse(&printed).as_ref(), Ok(&parsed), "the printout of `{text}` parses back to another formula");
    let Ok(dfa) = Dfa::from_formula(&parsed) else { return false };
    let atoms = dfa.atoms().to_vec();
    // The automaton and the reference semantics agree on a trace drawn from the input.
    let trace: Vec<Letter> = input.iter().take(12).map(|&b| Letter(u64::from(b) & ((1 << atoms.len()) - 1))).collect();
    if !trace.is_empty() {
        let semantics = Evaluator::new(&parsed, &atoms);
        assert_eq!(semantics.holds(&trace), dfa.accepts(&trace), "`{text}` on {trace:?}");
    }
    let _ = dfa.to_json();
    let _ = dfa.to_dot();
    true
}

fn case(_: &Fixture, input: &[u8]) -> bool {
    let Ok(text) = std::str::from_utf8(input) else { return false };
    let Ok(case) = Case::parse(text, "fuzz.toml", "fuzz") else { return false };
    let Ok(config) = RunConfig::build(&case, &[]) else { return false };
    let Ok(product) = config.product(&case) else { return false };
    if product.states() * config.horizon <= 1 << 16 {
        let values = solver::solve(&product, config.horizon, config.semantics).start_values(&product);
        assert!(values.values.iter().all(|(_, v)| (0.0..=1.0 + 1e-9).contains(v)), "{values:?}");
    }
    true
}

fn settings(fixture: &Fixture, input: &[u8]) -> bool {
    let text = String::from_utf8_lossy(input);
    let mut settings = Vec::new();
    for line in text.lines() {
        let Some((key, value)) = line.split_once('=') else { return false };
        settings.push((key.to_string(), value.to_string()));
    }
    let Ok(config) = RunConfig::build(&fixture.case, &settings) else { return false };
    // What a Start does next with a valid configuration: the product and the network.
    if config.product(&fixture.case).is_err() {
        return false;
    }
    let encoder = ltlzero::encoding::Encoder::new(
        &fixture.product,
        config.training.search.time_aware,
        config.training.network.task,
    );
    PolicyValueNet::new(encoder.shape(), &config.training.network, 0).is_ok()
}

fn to_learner(fixture: &Fixture, input: &[u8]) -> bool {
    match wire::decode_to_learner(input) {
        Ok(ToLearner::Episode(report)) => {
            // What the learner does with a report's statistics: check, then merge.
            let mut tree = SearchTree::new(&fixture.product, fixture.config.horizon, true);
            if tree.check(&report.statistics).is_ok() {
                tree.merge(&report.statistics).expect("checked statistics merge");
            }
            true
        }
        Ok(ToLearner::Join(_)) => true,
        Err(_) => false,
    }
}

fn to_actor(_: &Fixture, input: &[u8]) -> bool {
    wire::decode_to_actor(input).is_ok()
}

fn weights(fixture: &Fixture, input: &[u8]) -> bool {
    let mut net = fixture.net.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
    let loaded = net.load_bytes(input).is_ok();
    loaded | net.load_optimizer_bytes(input).is_ok()
}
