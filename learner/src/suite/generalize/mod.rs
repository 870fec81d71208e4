//! `learner experiment generalize`: networks on worlds and tasks they never saw, each
//! scored exactly by the referee beside the optimum.
//!
//! Five parts:
//! - **The decorated office**, the paper's own example (Sec. 6): the office world trained
//!   on (`--preset map`), then played with 1–6 extra decorations at fresh random places
//!   (`learner decorate`) by the saved office policy (its table, the baseline it is), by the
//!   office run's network alone and online, and by the largest pool's network.
//! - **Held-out generated worlds**: networks pretrained on pools of 1, 3, 9 (and 27)
//!   generated 12×12 worlds of every family, and the prior (one episode on one world: the
//!   plan the network starts as), each scored zero-shot (greedy, exactly) on
//!   held-out warehouse, rooms and maze worlds of 12×12 and 25×25 (seeds never trained on);
//!   the largest pool's network online too (sampled, with a 95% Wilson interval).
//! - **Fine-tuning**: on held-out 12×12 worlds, `learner train --init` from the largest
//!   pool's network against training from scratch: seconds to 98% of the optimum.
//! - **The paper's cases from one network** pretrained on them all, each fine-tuned from
//!   it at p = 0.8 and p = 1 against training from scratch: the final figures and the total
//!   time to the target.
//! - **Unseen tasks**: the craft world's ten tasks, each left out of pretraining on the
//!   other nine in turn, zero-shot on it at p = 0.8 and p = 1, beside the prior (one
//!   episode on one other task).
//!
//! Every pretrained network, run and score is a file under OUT (runs/, cells/, cases/),
//! so that a rerun skips what is done; [`report`] writes REPORT.md, results.csv and plots.

mod report;

use super::{read_cell, write_atomically};
use crate::cli::{GeneralizeArgs, GeneratedWorlds, PresetArg, PretrainArgs, TaskArgs, TrainArgs};
use crate::jobs::train::{TrainRequest, train_and_save};
use anyhow::Context;
use ltlzero::generate::{DecorateSpec, Family, GenerateSpec, decorate, generate};
use ltlzero::transfer::{TransferredNetwork, ZeroShot};
use ltlzero::world::Case;
use serde::{Deserialize, Serialize, de::DeserializeOwned};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// How much of each part a run does: `--quick` or the full suite.
struct Scope {
    /// Generated 12×12 worlds per pretraining pool; 0 is the prior, one episode on one world
    /// (what the network knows before it learns: the plan it starts as).
    pools: &'static [usize],
    /// Episodes per world while pretraining.
    episodes: usize,
    /// Held-out seeds per family and side.
    held_out_seeds: u64,
    sides: &'static [usize],
    /// Held-out 12×12 worlds fine-tuned, and each attempt's budget.
    fine_tune_worlds: usize,
    fine_tune_seconds: f64,
    /// The office run's budget, the decorations and the placements of each.
    office_seconds: f64,
    extras: &'static [usize],
    placements: u64,
    /// Craft tasks left out in turn (1-based), and episodes per task while pretraining.
    craft_left_out: &'static [usize],
    craft_episodes: usize,
    online_runs: usize,
    /// The paper's cases trained from one network pretrained on them, by file stem (`None`:
    /// every case file in `--cases`), the episodes of each in pretraining and the budget
    /// of each training.
    paper_cases: Option<&'static [&'static str]>,
    paper_episodes: usize,
    paper_seconds: f64,
}

const QUICK: Scope = Scope {
    pools: &[0, 1, 3, 9],
    episodes: 50,
    held_out_seeds: 1,
    sides: &[12, 25],
    fine_tune_worlds: 3,
    fine_tune_seconds: 30.0,
    office_seconds: 45.0,
    extras: &[1, 3, 6],
    placements: 1,
    craft_left_out: &[1, 5, 9],
    craft_episodes: 30,
    online_runs: 100,
    paper_cases: Some(&["sequential_delivery_1", "sequential_delivery_5", "craft_world_2"]),
    paper_episodes: 30,
    paper_seconds: 30.0,
};

const FULL: Scope = Scope {
    pools: &[0, 1, 3, 9, 27],
    episodes: 100,
    held_out_seeds: 2,
    sides: &[12, 25],
    fine_tune_worlds: 6,
    fine_tune_seconds: 60.0,
    office_seconds: 90.0,
    extras: &[1, 2, 3, 4, 5, 6],
    placements: 3,
    craft_left_out: &[1, 2, 3, 4, 5, 6, 7, 8, 9, 10],
    craft_episodes: 100,
    online_runs: 300,
    paper_cases: None,
    paper_episodes: 100,
    paper_seconds: 60.0,
};

/// Generated pools draw seeds from 0; held-out worlds from here, so none is trained on.
const HELD_OUT_SEED: u64 = 1000;
/// Decorations are placed from seeds from here.
const PLACEMENT_SEED: u64 = 100;
const FAMILIES: [Family; 3] = [Family::Warehouse, Family::Rooms, Family::Maze];

/// Which part of the suite a score belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Part {
    Office,
    HeldOut,
    Craft,
}

/// One network on one case it never trained on.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Scored {
    pub part: Part,
    /// Which network: `pool-9`, `office`, `craft-without-3`.
    pub network: String,
    /// How many worlds it was trained on.
    pub training_worlds: usize,
    /// The decorated office's extra decorations.
    pub extra: Option<usize>,
    /// A generated world's family and side.
    pub family: Option<String>,
    pub size: Option<usize>,
    pub score: ZeroShot,
}

/// One way of reaching the target on a held-out world.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Attempt {
    pub seconds_to_target: Option<f64>,
    pub train_seconds: f64,
    pub episodes: usize,
    /// The extracted policy's exact success over the optimum at the end.
    pub ratio: f64,
}

/// Training from scratch beside fine-tuning the pretrained network, on one world.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct FineTune {
    pub case: String,
    /// The p trained at, where not the case's own.
    #[serde(default)]
    pub slip: Option<f64>,
    pub product_states: usize,
    pub network: String,
    pub scratch: Attempt,
    pub pretrained: Attempt,
}

/// What the report reads.
pub struct Results {
    pub scores: Vec<Scored>,
    pub fine_tunes: Vec<FineTune>,
    /// The paper's cases, each from scratch and from one network pretrained on them all.
    pub paper: Vec<FineTune>,
    /// Seconds of that pretraining.
    pub paper_pretraining_seconds: Option<f64>,
    pub pools: Vec<usize>,
    pub online_runs: usize,
    /// The online mode's simulations a step, where not each run's own.
    pub online_simulations: Option<usize>,
}

impl Results {
    /// The most worlds a pool was pretrained on: the pool that is scored online and
    /// fine-tuned from.
    pub fn largest_pool(&self) -> usize {
        self.pools.last().copied().unwrap_or(0)
    }
}

pub fn run(args: &GeneralizeArgs) -> anyhow::Result<()> {
    let scope = if args.quick { &QUICK } else { &FULL };
    args.online_simulations.map(crate::cli::online_simulations_flag).transpose()?;
    let actors = crate::cli::local_actors_flag(args.actors)?;
    for dir in ["cases", "cells", "runs"] {
        let path = args.out.join(dir);
        std::fs::create_dir_all(&path).with_context(|| format!("{}: cannot create", path.display()))?;
    }
    let suite = Suite { args, scope, actors, started: Instant::now() };
    let mut scores = Vec::new();

    let pools = scope.pools.iter().map(|&n| Ok((n, suite.pretrain_pool(n)?))).collect::<anyhow::Result<Vec<_>>>()?;
    let (largest, pool_dir) = pools.last().cloned().context("a scope has at least one pool")?;
    let held_out = suite.held_out_worlds()?;
    for (n, dir) in &pools {
        for world in &held_out {
            let online = if *n == largest { scope.online_runs } else { 0 };
            let generated = Some((world.family, world.size));
            let tags =
                Tags { part: Part::HeldOut, network: pool_name(*n), training_worlds: *n, extra: None, generated };
            scores.push(suite.score(dir, &world.path, &world.case, None, online, tags)?);
        }
    }
    let mut fine_tunes = Vec::new();
    for world in held_out.iter().filter(|w| w.size == 12).take(scope.fine_tune_worlds) {
        let start = (pool_dir.as_path(), pool_name(largest));
        fine_tunes.push(suite.fine_tune(&world.path, &world.case, None, start, scope.fine_tune_seconds)?);
    }

    let paper_paths: Vec<std::path::PathBuf> = match scope.paper_cases {
        Some(names) => names.iter().map(|n| args.cases.join(format!("{n}.toml"))).collect(),
        None => crate::jobs::cases::paper_cases(&args.cases)?.into_iter().map(|(path, _)| path).collect(),
    };
    let paper_dir = suite.pretrain_paper(&paper_paths)?;
    let record: crate::jobs::pretrain::Pretraining = crate::run_dir::read_json(&paper_dir, "pretrained.json")?;
    let mut paper = Vec::new();
    for path in &paper_paths {
        let case = crate::jobs::cases::load_case(path)?;
        for slip in [case.world.slip(), 1.0] {
            let start = (paper_dir.as_path(), "paper-pretrained".to_string());
            paper.push(suite.fine_tune(path, &case, Some(slip), start, scope.paper_seconds)?);
        }
    }

    let office_path = args.cases.join("office_world.toml");
    let office = crate::jobs::cases::load_case(&office_path)?;
    let office_dir = suite.office_run(&office_path)?;
    let office_text =
        std::fs::read_to_string(&office_path).with_context(|| format!("{}: cannot read", office_path.display()))?;
    for &extra in scope.extras {
        for placement in 0..scope.placements {
            let spec = DecorateSpec { extra, symbol: "d".into(), seed: PLACEMENT_SEED + placement };
            let decorated = decorate(&office_text, &office_path.display().to_string(), &office, &spec)
                .map_err(|e| anyhow::anyhow!("decorating {}: {e}", office_path.display()))?;
            let path = suite.write_case(&decorated.name, &decorated.text)?;
            for (network, dir, worlds) in
                [("office".to_string(), &office_dir, 1), (pool_name(largest), &pool_dir, largest)]
            {
                let tags =
                    Tags { part: Part::Office, network, training_worlds: worlds, extra: Some(extra), generated: None };
                scores.push(suite.score(dir, &path, &decorated.case, None, scope.online_runs, tags)?);
            }
        }
    }

    let craft: Vec<PathBuf> = (1..=10).map(|i| args.cases.join(format!("craft_world_{i}.toml"))).collect();
    for &left_out in scope.craft_left_out {
        let dir = suite.pretrain_craft(&craft, left_out, false)?;
        let prior = suite.pretrain_craft(&craft, left_out, true)?;
        let path = &craft[left_out - 1];
        let case = crate::jobs::cases::load_case(path)?;
        for slip in [case.world.slip(), 1.0] {
            // Beside it, what the network knew before it learned anything (the prior).
            for (network, dir, worlds) in [(format!("craft-without-{left_out}"), &dir, 9), (pool_name(0), &prior, 0)] {
                let tags = Tags { part: Part::Craft, network, training_worlds: worlds, extra: None, generated: None };
                scores.push(suite.score(dir, path, &case, Some(slip), 0, tags)?);
            }
        }
    }

    let results = Results {
        scores,
        fine_tunes,
        paper,
        paper_pretraining_seconds: Some(record.seconds),
        pools: scope.pools.to_vec(),
        online_runs: scope.online_runs,
        online_simulations: args.online_simulations,
    };
    report::write(&args.out, &results, &command_line(args))?;
    println!(
        "{} scores and {} fine-tunings in {:.0} s; report in {}",
        results.scores.len(),
        results.fine_tunes.len() + results.paper.len(),
        suite.started.elapsed().as_secs_f64(),
        args.out.join("REPORT.md").display()
    );
    Ok(())
}

/// A held-out generated world, written under OUT/cases.
struct World {
    family: &'static str,
    size: usize,
    path: PathBuf,
    case: Case,
}

/// What a score is filed under.
struct Tags {
    part: Part,
    network: String,
    training_worlds: usize,
    extra: Option<usize>,
    /// A generated world's family and side.
    generated: Option<(&'static str, usize)>,
}

struct Suite<'a> {
    args: &'a GeneralizeArgs,
    scope: &'static Scope,
    actors: usize,
    started: Instant,
}

impl Suite<'_> {
    fn say(&self, what: &str) {
        eprintln!("[{:>5.0} s] {what}", self.started.elapsed().as_secs_f64());
    }

    /// `value` from its file under OUT/cells, or made by `make` and filed there.
    fn cached<T: Serialize + DeserializeOwned>(
        &self,
        name: &str,
        make: impl FnOnce() -> anyhow::Result<T>,
    ) -> anyhow::Result<T> {
        let path = self.args.out.join("cells").join(format!("{name}.json"));
        if !self.args.fresh
            && let Some(done) = read_cell(&path)
        {
            return Ok(done);
        }
        let value = make()?;
        write_atomically(&path, &value)?;
        Ok(value)
    }

    fn write_case(&self, name: &str, text: &str) -> anyhow::Result<PathBuf> {
        let path = self.args.out.join("cases").join(format!("{name}.toml"));
        std::fs::write(&path, text).with_context(|| format!("{}: cannot write", path.display()))?;
        Ok(path)
    }

    /// A run directory under OUT/runs, and whether it is already there (with `marker`).
    fn run_dir(&self, name: &str, marker: &str) -> (PathBuf, bool) {
        let dir = self.args.out.join("runs").join(name);
        let done = !self.args.fresh && dir.join(marker).exists();
        (dir, done)
    }

    /// One network pretrained on `n` generated 12×12 worlds, the families in turn.
    fn pretrain_pool(&self, n: usize) -> anyhow::Result<PathBuf> {
        let (dir, done) = self.run_dir(&pool_name(n), "pretrained.json");
        if !done && n == 0 {
            self.say("the prior: one episode on one generated 12×12 world");
            let first = GeneratedWorlds { family: FAMILIES[0], size: 12, seeds: vec![0] };
            self.pretrain(Vec::new(), vec![first], 1, &dir)?;
        } else if !done {
            self.say(&format!("pretraining on {n} generated 12×12 worlds, {} episodes each", self.scope.episodes));
            let generate = FAMILIES
                .iter()
                .enumerate()
                .filter_map(|(f, &family)| {
                    let seeds: Vec<u64> = (0..n).filter(|i| i % FAMILIES.len() == f).map(|i| i as u64).collect();
                    (!seeds.is_empty()).then_some(GeneratedWorlds { family, size: 12, seeds })
                })
                .collect();
            self.pretrain(Vec::new(), generate, self.scope.episodes, &dir)?;
        }
        Ok(dir)
    }

    /// One network pretrained on every craft task but `left_out` (1-based).
    /// With `prior`, one episode on the first of them instead: the craft map's bridge adds
    /// input channels, so the generated worlds' prior cannot read it.
    fn pretrain_craft(&self, craft: &[PathBuf], left_out: usize, prior: bool) -> anyhow::Result<PathBuf> {
        let name = if prior { "craft-prior-without" } else { "craft-without" };
        let (dir, done) = self.run_dir(&format!("{name}-{left_out}"), "pretrained.json");
        if !done {
            self.say(&format!("{name} {left_out}"));
            let mut others: Vec<PathBuf> =
                craft.iter().enumerate().filter(|(i, _)| i + 1 != left_out).map(|(_, p)| p.clone()).collect();
            if prior {
                others.truncate(1);
            }
            let episodes = if prior { 1 } else { self.scope.craft_episodes };
            self.pretrain(others, Vec::new(), episodes, &dir)?;
        }
        Ok(dir)
    }

    fn pretrain(
        &self,
        cases: Vec<PathBuf>,
        generate: Vec<GeneratedWorlds>,
        episodes: usize,
        dir: &Path,
    ) -> anyhow::Result<()> {
        let args = PretrainArgs {
            cases,
            generate,
            episodes,
            rounds: 1,
            preset: PresetArg::Map,
            settings: Vec::new(),
            seed: self.args.seed,
            out: Some(dir.to_path_buf()),
        };
        crate::jobs::pretrain::pretrain(&args).map(|_| ())
    }

    /// The held-out generated worlds, written under OUT/cases.
    fn held_out_worlds(&self) -> anyhow::Result<Vec<World>> {
        let mut worlds = Vec::new();
        for &size in self.scope.sides {
            for s in 0..self.scope.held_out_seeds {
                for family in FAMILIES {
                    let generated = generate(&GenerateSpec::new(family, size, HELD_OUT_SEED + s))
                        .map_err(|e| anyhow::anyhow!("generating a held-out world: {e}"))?;
                    let path = self.write_case(&generated.name, &generated.text)?;
                    worlds.push(World { family: family.name(), size, path, case: generated.case });
                }
            }
        }
        Ok(worlds)
    }

    /// Ours (`--preset map`) on `case_path` for at most `seconds`, to 98% of the optimum,
    /// from `init`'s network if given.
    fn train(
        &self,
        case_path: &Path,
        slip: Option<f64>,
        dir: &Path,
        seconds: f64,
        init: Option<&Path>,
    ) -> anyhow::Result<Attempt> {
        let request = TrainRequest::new(&TrainArgs {
            task: TaskArgs { case: case_path.to_path_buf(), slip, horizon: None },
            seed: self.args.seed,
            preset: PresetArg::Map,
            max_episodes: None,
            max_seconds: Some(seconds),
            target: None,
            out: Some(dir.to_path_buf()),
            online_runs: 0,
            settings: Vec::new(),
            json: false,
            actors: Some(self.actors),
            init: init.map(Path::to_path_buf),
        })?
        .quiet();
        let summary = train_and_save(&request)?;
        Ok(Attempt {
            seconds_to_target: summary.stop_reason.met().then_some(summary.train_seconds),
            train_seconds: summary.train_seconds,
            episodes: summary.episodes,
            ratio: summary.ratio,
        })
    }

    /// The office world trained on, whose table and network then play the decorated ones.
    fn office_run(&self, path: &Path) -> anyhow::Result<PathBuf> {
        let (dir, done) = self.run_dir("office", "summary.json");
        if !done {
            self.say("training on the office world");
            self.train(path, None, &dir, self.scope.office_seconds, None)?;
        }
        Ok(dir)
    }

    /// One network pretrained on every paper case (at its own p), for fine-tuning each.
    fn pretrain_paper(&self, cases: &[PathBuf]) -> anyhow::Result<PathBuf> {
        let (dir, done) = self.run_dir("paper-pretrained", "pretrained.json");
        if !done {
            self.say(&format!("pretraining on {} paper cases", cases.len()));
            self.pretrain(cases.to_vec(), Vec::new(), self.scope.paper_episodes, &dir)?;
        }
        Ok(dir)
    }

    /// `case` (at `slip`, if given) trained for at most `seconds` from scratch, then from
    /// the network `start` names.
    fn fine_tune(
        &self,
        path: &Path,
        case: &Case,
        slip: Option<f64>,
        (network, network_name): (&Path, String),
        seconds: f64,
    ) -> anyhow::Result<FineTune> {
        let name = &case.name;
        let at = slip.map_or(String::new(), |p| format!("-p{p}"));
        self.cached(&format!("fine-tune-{name}{at}"), || {
            self.say(&format!("{name}{at}: from scratch, then from {network_name}'s network"));
            let runs = self.args.out.join("runs");
            let scratch = self.train(path, slip, &runs.join(format!("{name}{at}-scratch")), seconds, None)?;
            let from = runs.join(format!("{name}{at}-from-{network_name}"));
            let pretrained = self.train(path, slip, &from, seconds, Some(network))?;
            let product = ltlzero::product::Product::of_case(case)?;
            Ok(FineTune {
                case: name.clone(),
                slip,
                product_states: product.states(),
                network: network_name,
                scratch,
                pretrained,
            })
        })
    }

    /// The network of `dir` on `case` (at `slip`, if given): greedy exactly, the saved
    /// policy where its table fits, online over `online` runs.
    fn score(
        &self,
        dir: &Path,
        path: &Path,
        case: &Case,
        slip: Option<f64>,
        online: usize,
        tags: Tags,
    ) -> anyhow::Result<Scored> {
        let p = slip.unwrap_or(case.world.slip());
        let simulations = match self.args.online_simulations {
            Some(n) if online > 0 => format!("-sims{n}"),
            _ => String::new(),
        };
        self.cached(&format!("{}-on-{}-p{p}{simulations}", tags.network, case.name), || {
            self.say(&format!("{} on {} (p = {p})", tags.network, case.name));
            let mut network = TransferredNetwork::load(dir, case, slip, None)
                .with_context(|| format!("{} on {}", dir.display(), path.display()))?;
            if let Some(n) = self.args.online_simulations {
                network.training.search.simulations = n;
            }
            let score = network.score(&case.name, online, self.args.seed ^ 0x5e70)?;
            Ok(Scored {
                part: tags.part,
                network: tags.network,
                training_worlds: tags.training_worlds,
                extra: tags.extra,
                family: tags.generated.map(|(f, _)| f.to_string()),
                size: tags.generated.map(|(_, s)| s),
                score,
            })
        })
    }
}

/// A pool's network by the number of worlds it was pretrained on (0: the prior).
pub fn pool_name(n: usize) -> String {
    if n == 0 { "prior".to_string() } else { format!("pool-{n}") }
}

/// The command that reproduces this suite, for the report.
fn command_line(args: &GeneralizeArgs) -> String {
    let mut command = "learner experiment generalize".to_string();
    if args.quick {
        command.push_str(" --quick");
    }
    if args.seed != 0 {
        command.push_str(&format!(" --seed {}", args.seed));
    }
    if let Some(n) = args.online_simulations {
        command.push_str(&format!(" --online-simulations {n}"));
    }
    command
}
