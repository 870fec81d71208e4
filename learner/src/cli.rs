//! Raw command-line flags, as typed. Validation happens in `commands`.

use clap::{Args, Parser, Subcommand, ValueEnum};
use std::path::PathBuf;

/// LTLZero: policies that satisfy an LTLf task within T steps on a grid world.
///
/// A case file (see cases/ and docs/formats.md) holds a map, a formula and a horizon.
/// Start with `learner solve cases/sequential_delivery_0.toml` to see the best success
/// rate any policy can reach, or `learner dfa "F (a & F b)"` to see an automaton.
#[derive(Parser, Debug)]
#[command(name = "learner", version, about, long_about, propagate_version = true)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Translate an LTLf formula into its minimal DFA and print it.
    ///
    /// The JSON form is a stable interface (docs/formats.md): atoms, state count, initial
    /// and accepting states, the accepting and rejecting sinks, and one transition per
    /// (from, to) pair with a guard over the atoms. The guards leaving a state cover every
    /// letter exactly once. Traces are non-empty: the initial state never accepts.
    ///
    /// Example: learner dfa "(G !d) & ((!c) U b) & ((!b) U a) & (F G c)" --format dot | dot -Tpng > dfa.png
    Dfa {
        /// The formula, in Spot/LTLf2DFA syntax: atoms [a-z_][a-z0-9_]*, ! & | -> <->,
        /// X (strong next), WX/N (weak next), F, G, U, R, W, M, last, true, false.
        formula: String,
        /// Output format.
        #[arg(long, value_enum, default_value_t = DfaFormat::Json)]
        format: DfaFormat,
    },
    /// Compute the exact optimal success probability of a case within T states.
    ///
    /// Backward induction over the product of the world and the formula's DFA, with the
    /// world's true probabilities. Prints, per horizon, the optimum averaged over the valid
    /// starts (those from which success is possible) — the ceiling for every learner.
    /// Where a value per (state, time) would not fit (worlds with movers: the office with two
    /// people has 2.3 million world states) it keeps two time layers instead, exact still,
    /// over both cores, with a progress bar.
    ///
    /// Example: learner solve cases/office_world.toml --slip 0.8 --horizon 60,100,200
    Solve {
        /// Case files; several print one table (or one JSON object per line).
        #[arg(required = true)]
        cases: Vec<PathBuf>,
        /// Probability that the intended move happens (the paper's p), overriding the file.
        #[arg(long)]
        slip: Option<f64>,
        /// Horizons T (states per trajectory), comma-separated; default: the file's horizon.
        #[arg(long, value_delimiter = ',', conflicts_with = "paper_horizons")]
        horizon: Vec<i64>,
        /// Use the horizons the paper's figures sweep for this case ([paper] horizons).
        #[arg(long)]
        paper_horizons: bool,
        /// How success is judged, overriding the file.
        #[arg(long, value_enum)]
        semantics: Option<SemanticsArg>,
        /// Print JSON on stdout instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Train a policy for a case with MCTS and the network, evaluate it and save the run.
    ///
    /// Episodes start from valid starts not yet solved; the network trains on the search's
    /// policies and the episodes' rewards (after every episode with --preset paper, every
    /// 32nd with best). Training stops when the policy
    /// read off the search statistics succeeds from every valid start (deterministic
    /// worlds) or reaches --target of the exact optimum, or when a budget runs out. The
    /// policy is then scored exactly and by 1000 sampled runs, beside the optimum. Where the
    /// exact evaluation's table does not fit (worlds with movers), the search keeps its
    /// statistics in a hash map and the policy is scored by 2000 sampled runs with a 95%
    /// interval, beside the exact optimum.
    ///
    /// The run directory holds config.json, case.toml, network.safetensors, policy.json,
    /// metrics.jsonl (one line per episode) and summary.json.
    ///
    /// Example: learner train cases/sequential_delivery_0.toml --slip 1 --horizon 30
    Train(TrainArgs),
    /// Train a peer on a case — CSRL-style or CRM Q-learning, certainty-equivalence
    /// planning, or deep Q-learning — evaluate it and save the run.
    ///
    /// The peers learn on the same product MDP, simulator, candidate starts and horizon as
    /// ours, only through the simulator (every call counted), and stop at the same target
    /// (every valid start solved; in stochastic worlds --target of the optimum;
    /// --whole-budget runs on) or when the budget runs out. The budget defaults to the
    /// published one: CSRL 3 million episodes, CRM 100,000 steps.
    ///
    /// `model` samples every (world state, action) it meets 16 times, plans exactly on the
    /// estimate (time-indexed), then doubles the samples of the moves that can change its
    /// plan, round after round, until its plan's value on the estimate and on the round's
    /// fresh samples agree, and has stopped moving, within 0.005 each (its own stopping
    /// rule, half its tolerance of 0.01) or --samples / --seconds run out (default 10
    /// million calls).
    /// It refuses, by name, worlds whose time-indexed tables do not fit (movers make them
    /// large quickly).
    ///
    /// `dqn` is double DQN on our encoding with our network's convolutions, dense layers of
    /// 128 and 64 (the paper's 32 and 16 could not hold the office world) and a Q head, blind to
    /// the time left and discounting by 0.9 a move (`--set dqn.time_aware=true --set
    /// dqn.discount=1` for ours' view of time, which never learned the office world at
    /// p = 1), a run cut by the horizon bootstrapped, not failed, and every value starting
    /// from a prior of 0.4^d for an automaton d letters from acceptance (potential-based
    /// shaping; `--set dqn.progress_prior=0` for none): a replay buffer of 50,000 five-step
    /// transitions plus CRM's counterfactual experiences, ε from 1 to 0.05 over a tenth of
    /// the budget, one Adam step (batch 32, the learning rate falling linearly from 3·10⁻³
    /// to a tenth of it over the budget) every 4 steps, the target network refreshed
    /// every 250 (default budget 200,000 steps). Its network is saved beside the policy
    /// (network.safetensors). Expect a few hundred (the office world) to a few thousand
    /// steps a second on one core: the network, not the simulator, sets its pace.
    ///
    /// The policy is checked exactly by the referee at growing intervals (or after each
    /// round; not counted as learning time). On worlds with people past the whole table the
    /// optimum and CSRL's and CRM's tables are still scored exactly (two time layers), DQN's
    /// network by 2000 sampled runs with their 95% interval; past what the layers hold
    /// every peer refuses by name. The run directory holds baseline.json,
    /// case.toml, policy.json and summary.json, which `learner eval` and `learner playback`
    /// read. Every constant a peer has is in baseline.json, and `--set` changes it by that
    /// name (`dqn.discount`, `crm.exploration`, `model.tolerance`, ...).
    ///
    /// Example: learner baseline csrl cases/sequential_delivery_2.toml --slip 0.8 --seconds 10
    ///
    /// Example: learner baseline model cases/office_world.toml --slip 0.8 --horizon 150
    ///
    /// Example: learner baseline crm cases/office_world_people.toml --seconds 90
    ///
    /// Example: learner baseline dqn cases/craft_world_1.toml --slip 1 --seconds 120
    Baseline(BaselineArgs),
    /// Re-evaluate a saved run (ours or a baseline's), exactly and by sampled runs, at other
    /// horizons; or, with --case, score its network on a world and task it never saw.
    ///
    /// With --case only the network travels (the extracted policy is a table of the run's own
    /// states): its greedy move in every state, scored exactly beside the case's optimum, and
    /// with --online-runs the online mode (a search guided by it at every step), sampled with
    /// a 95% interval. The network must read the case's input: a value-iteration network
    /// (`network.architecture = value-iteration`) fits any map size, the effect planes
    /// (`network.task = effects`) any formula; anything else is refused, saying what differs.
    ///
    /// Example: learner eval runs/office_world-best-p0.8-T100-s0 --horizon 60,100,200
    ///
    /// Example: learner eval runs/warehouse-25-s7-map-p0.8-T82-s0 --case maze-25-s8.toml --online-runs 200
    Eval {
        /// A directory written by `learner train`.
        run: PathBuf,
        /// Horizons T, comma-separated; default: the run's own.
        #[arg(long, value_delimiter = ',')]
        horizon: Vec<i64>,
        /// Sampled runs per horizon.
        #[arg(long, default_value_t = 1000)]
        runs: usize,
        /// Print JSON on stdout.
        #[arg(long)]
        json: bool,
        /// Also score our network alone at the run's horizon (its greedy move in every
        /// state, no search, no table): what it learned on its own. Text output only.
        #[arg(long)]
        network_alone: bool,
        /// Score the run's network on this case file instead (zero-shot), at its slip and
        /// horizon unless --slip or one --horizon is given.
        #[arg(long)]
        case: Option<PathBuf>,
        /// With --case: the probability that the intended move happens, overriding the file.
        #[arg(long, requires = "case")]
        slip: Option<f64>,
        /// With --case: sampled runs of the online mode (search at every step); 0 skips it.
        #[arg(long, requires = "case", default_value_t = 0)]
        online_runs: usize,
        /// With --online-runs: simulations of the online mode's search at every step
        /// [default: the run's own, search.simulations]. More search is slower and closer to
        /// the optimum: on a decorated office, 100 → 400 took the online mode from about
        /// 0.80 to 0.85–0.88 of the optimum.
        #[arg(long, requires = "online_runs")]
        online_simulations: Option<usize>,
    },
    /// Draw one rollout of a saved run's policy: an animated GIF and a PNG strip.
    ///
    /// Each frame shows the grid (walls dark, labelled cells coloured and named), the path
    /// so far, the robot, the automaton state and the step count; the last frame says
    /// whether the run succeeded. The world's own dynamics (the run's p) move the robot.
    /// With --case the run plays a case it never trained on (a decorated office, a
    /// generated world): its network alone, or with --saved its saved policy.
    ///
    /// Example: learner playback runs/office_world-best-p0.8-T150-s0 --start 4,0 --seed 3
    ///
    /// Example: learner playback RUN --case /tmp/office3.toml --saved --start 4,0
    Playback(PlaybackArgs),
    /// Run the paper's experiments: every case, p = 1 and p = 0.8, ours against the baselines.
    ///
    /// `paper` trains ours (the best preset with local actors, the paper preset in one process),
    /// CSRL and CRM under a wall-clock budget equal to ours and under their published
    /// budgets, at the horizons of the paper, and evaluates every policy exactly (and by
    /// 1000 sampled runs) at the horizons its figures sweep, beside the exact optimum.
    /// Finished cells are kept under OUT/cells and skipped by a rerun. Writes OUT/REPORT.md,
    /// OUT/results.csv and the plots (OUT/*.png).
    ///
    /// Example: learner experiment paper --quick --out /tmp/paper-quick
    #[command(subcommand)]
    Experiment(ExperimentCommand),
    /// Generate a world and task as a case file: a warehouse, office-like rooms or a maze.
    ///
    /// The map is N×N with hazards (label `hazard`, never to be touched) and 2–4 targets
    /// (`t1`…`t4`) to visit in order or in any order. Deterministic for a seed, and valid
    /// by construction: every free cell that is not a hazard is reachable, and the horizon
    /// is the longest shortest tour from any start plus half again, so every candidate
    /// start can succeed. Choices left out are drawn from the seed; the file's first line
    /// is the command that reproduces it with every choice spelled out. The output is a
    /// case file like any other: train, solve, check or play it back.
    ///
    /// Example: learner generate warehouse --size 25 --seed 1 --out /tmp/w25.toml
    Generate(GenerateArgs),
    /// Add decorations to a case at random: the paper's example of a world the robot was not
    /// trained in ("the office world has additional decorations when the robot is deployed").
    ///
    /// Each of the K extra cells shows SYMBOL (a key of the case's legend; `d` by default,
    /// the office world's decorations) and goes on a free cell with no symbol, drawn from
    /// the seed, only where it cuts off no cell that was reachable without touching one: a
    /// target stays reachable, what changes is the risk on the way. The case's text is kept
    /// but for its name and map; the first line is the command that reproduces it.
    ///
    /// Example: learner decorate cases/office_world.toml --extra 3 --seed 1 --out /tmp/o3.toml
    Decorate(DecorateArgs),
    /// Pretrain one network over many worlds and tasks, for zero-shot use and fine-tuning.
    ///
    /// The worlds (case files, directories of them, generated families) are trained one
    /// after another, each for --episodes (or until solved or at the 98% target), each
    /// starting from the network the previous one left; --rounds passes over them all. The
    /// preset must give a network that reads every one of them: `map` (the default: a
    /// value-iteration network on the effect planes, which fit any map size and formula).
    /// OUT is a run directory of the last world (`learner eval OUT --case CASE`, `learner
    /// train CASE --init OUT` read it) with pretrained.json, the record of what the
    /// network was trained on.
    ///
    /// Example: learner pretrain --generate warehouse:12:1-4 --generate maze:12:1-4 --out runs/pretrained
    Pretrain(PretrainArgs),
    /// Validate case files and summarise them: map, labels, automaton, starts.
    ///
    /// Example: learner check cases/*.toml
    Check {
        #[arg(required = true)]
        cases: Vec<PathBuf>,
    },
    /// Print speed figures (medians over repeated runs).
    #[command(subcommand)]
    Bench(BenchCommand),
    /// Run a long-lived learner that hosts experiments for actors (gRPC, and shared memory).
    ///
    /// Experiments are started with `learner ctl start`; actors join with
    /// `actor run --learner URL` from any machine, or `actor run --local` (shared memory)
    /// on this one. Everything lives under --data-dir: a restarted learner
    /// resumes its running experiments from their checkpoints and episode logs. Serves
    /// the `ltlzero.v1.Learner` service (proto/ltlzero.proto), gRPC server reflection and
    /// the standard health service.
    ///
    /// Example: LTLZERO_TOKEN=$(cat token) learner serve --listen 0.0.0.0:50051 --data-dir /var/lib/ltlzero
    Serve(ServeArgs),
    /// Run an actor: what `train --actors N` starts, in copies of this executable.
    #[command(hide = true)]
    Actor(actor::RunArgs),
    /// Control a learner over gRPC: start, stop, watch and list experiments.
    ///
    /// Example: learner ctl start cases/office_world.toml --set slip=0.8 --set horizon=100
    Ctl(CtlArgs),
}

/// The task of a training command: a case file, with p and T overridden if asked.
#[derive(Args, Debug, Clone)]
pub struct TaskArgs {
    /// The case file.
    pub case: PathBuf,
    /// Probability that the intended move happens, overriding the file.
    #[arg(long)]
    pub slip: Option<f64>,
    /// Horizon T (states per trajectory), overriding the file.
    #[arg(long)]
    pub horizon: Option<i64>,
}

impl TaskArgs {
    /// Refuses a slip outside [0, 1] and a horizon below 1, naming the flag.
    pub fn check(&self) -> anyhow::Result<()> {
        if let Some(p) = self.slip {
            anyhow::ensure!((0.0..=1.0).contains(&p), "--slip {p}: not a probability in [0, 1]");
        }
        if let Some(t) = self.horizon {
            horizon_flag(t)?;
        }
        Ok(())
    }
}

/// `learner baseline`'s flags, as typed.
#[derive(Args, Debug)]
pub struct BaselineArgs {
    /// Which baseline.
    #[arg(value_enum)]
    pub method: MethodArg,
    #[command(flatten)]
    pub task: TaskArgs,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Budget: this many episodes (the same seed then gives the same run; not for `model`).
    #[arg(long, group = "budget")]
    pub episodes: Option<u64>,
    /// Budget: this many simulated steps, i.e. simulator calls (reproducible too).
    #[arg(long, group = "budget", visible_alias = "samples")]
    pub steps: Option<u64>,
    /// Budget: this many seconds of learning (depends on the machine's speed).
    #[arg(long, group = "budget")]
    pub seconds: Option<f64>,
    /// Stochastic worlds: stop at this fraction of the optimum.
    #[arg(long, default_value_t = 0.98)]
    pub target: f64,
    /// Spend the whole budget, as the published baselines do, instead of stopping at the
    /// target (the first time it was met is still reported).
    #[arg(long)]
    pub whole_budget: bool,
    /// Run directory (default: runs/<case>-<method>-p<slip>-T<horizon>-s<seed>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Override one of the peers' constants, by its name in baseline.json, e.g.
    /// `--set dqn.discount=0.99` or `--set crm.learning_rate=0.1`; repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE", value_parser = setting)]
    pub settings: Vec<(String, String)>,
    /// Print summary.json on stdout instead of a report.
    #[arg(long)]
    pub json: bool,
}

/// `learner generate`'s flags.
#[derive(Args, Debug)]
pub struct GenerateArgs {
    /// The kind of map.
    #[arg(value_enum)]
    pub family: FamilyArg,
    /// The map is N×N cells (8 to 128).
    #[arg(long)]
    pub size: usize,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Targets to visit, 2 to 4 (default: drawn from the seed).
    #[arg(long)]
    pub targets: Option<usize>,
    /// Whether the targets must be visited in order (default: drawn from the seed).
    #[arg(long, value_enum)]
    pub order: Option<OrderArg>,
    /// Hazard cells (default: one free cell in 20, as many as keep every cell reachable).
    #[arg(long)]
    pub hazards: Option<usize>,
    /// Probability that the intended move happens (the paper's p), in (0, 1].
    #[arg(long, default_value_t = 0.8)]
    pub slip: f64,
    /// People walking at random, each from one of 3 free cells drawn by the seed; the task
    /// gains `G ! person`. Refused where the world's states would pass 2^24.
    #[arg(long, default_value_t = 0)]
    pub movers: usize,
    /// Write the case file here (and a summary on stderr) instead of to stdout.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// `learner decorate`'s flags.
#[derive(Args, Debug)]
pub struct DecorateArgs {
    /// The case file to decorate.
    pub case: PathBuf,
    /// Decorations to add.
    #[arg(long)]
    pub extra: usize,
    /// The legend symbol the new cells show.
    #[arg(long, default_value = "d")]
    pub symbol: String,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Write the case file here (and a summary on stderr) instead of to stdout.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// `learner pretrain`'s flags, as typed.
#[derive(Args, Debug)]
pub struct PretrainArgs {
    /// Case files, or directories of them, to train on (repeatable).
    #[arg(long = "case", value_name = "FILE|DIR")]
    pub cases: Vec<PathBuf>,
    /// Generated worlds as FAMILY:SIZE:SEEDS, e.g. `rooms:12:1-8` or `maze:16:3,5`
    /// (repeatable); each is `learner generate FAMILY --size SIZE --seed S` with its defaults.
    #[arg(long = "generate", value_name = "FAMILY:SIZE:SEEDS", value_parser = generated_worlds)]
    pub generate: Vec<GeneratedWorlds>,
    /// Episodes per world and round (fewer where the world is solved or at the target first).
    #[arg(long, default_value_t = 200)]
    pub episodes: usize,
    /// Passes over the worlds.
    #[arg(long, default_value_t = 1)]
    pub rounds: usize,
    #[arg(long, value_enum, default_value_t = PresetArg::Map)]
    pub preset: PresetArg,
    /// Override one setting of the preset, by its name in config.json; repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE", value_parser = setting)]
    pub settings: Vec<(String, String)>,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// The run directory to write (default: runs/pretrained-<preset>-s<seed>).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// `--generate FAMILY:SIZE:SEEDS`.
#[derive(Clone, Debug)]
pub struct GeneratedWorlds {
    pub family: ltlzero::generate::Family,
    pub size: usize,
    pub seeds: Vec<u64>,
}

/// The most generated worlds one `--generate` names.
const MAX_GENERATED_SEEDS: u64 = 4096;

fn generated_worlds(flag: &str) -> Result<GeneratedWorlds, String> {
    let parts: Vec<&str> = flag.split(':').collect();
    let [family, size, seeds] = parts[..] else {
        return Err("expected FAMILY:SIZE:SEEDS, e.g. warehouse:12:1-8".into());
    };
    let family = FamilyArg::from_str(family, true)
        .map_err(|_| format!("`{family}`: a family is warehouse, rooms or maze"))?
        .family();
    let size = size.parse().map_err(|_| format!("`{size}`: a size is a whole number of cells a side"))?;
    let mut list = Vec::new();
    for item in seeds.split(',') {
        let number = |s: &str| s.trim().parse::<u64>().map_err(|_| format!("`{s}`: a seed is a whole number"));
        let (low, high) = match item.split_once('-') {
            Some((low, high)) => (number(low)?, number(high)?),
            None => (number(item)?, number(item)?),
        };
        if low > high || high - low >= MAX_GENERATED_SEEDS || list.len() as u64 + high - low >= MAX_GENERATED_SEEDS {
            return Err(format!("`{item}`: seeds run low-high, at most {MAX_GENERATED_SEEDS} in all"));
        }
        list.extend(low..=high);
    }
    Ok(GeneratedWorlds { family, size, seeds: list })
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum FamilyArg {
    /// Shelves in columns, aisles between them and cross-aisles.
    Warehouse,
    /// Rooms of 3–5 cells a side with doors, like the office world.
    Rooms,
    /// A maze with loops.
    Maze,
}

impl FamilyArg {
    pub fn family(self) -> ltlzero::generate::Family {
        use ltlzero::generate::Family;
        match self {
            FamilyArg::Warehouse => Family::Warehouse,
            FamilyArg::Rooms => Family::Rooms,
            FamilyArg::Maze => Family::Maze,
        }
    }
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum OrderArg {
    /// t1, then t2, then …
    Ordered,
    /// Every target, in any order.
    Unordered,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum MethodArg {
    /// CSRL-style Q-learning on the product (Bozkurt et al.).
    Csrl,
    /// Q-learning with counterfactual experiences (Toro Icarte et al.).
    Crm,
    /// Certainty-equivalence planning on a model estimated from simulator calls.
    Model,
    /// Deep Q-learning (double DQN) with our encoding and network trunk.
    Dqn,
}

/// `learner playback`'s flags.
#[derive(Args, Debug)]
pub struct PlaybackArgs {
    /// A directory written by `learner train` or `learner baseline`.
    pub run: PathBuf,
    /// The start cell, as ROW,COL (0-indexed, row 0 at the top).
    #[arg(long, value_name = "ROW,COL")]
    pub start: String,
    /// Seed of the world's random moves.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Horizon T; default: the run's own.
    #[arg(long)]
    pub horizon: Option<i64>,
    /// Output path without extension (default: RUN/playback-ROW-COL-sSEED); writes .gif and .png.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Milliseconds per frame of the GIF.
    #[arg(long, default_value_t = 250)]
    pub frame_ms: u32,
    /// Play on this case instead, one the run never trained on: the run's network alone
    /// (its greedy move in every state), as `learner eval RUN --case` scores it.
    #[arg(long, value_name = "CASE")]
    pub case: Option<PathBuf>,
    /// With --case: the run's saved policy instead (its table where its rows name the
    /// case's states — the same formula and map size, as a decorated office — else the
    /// network).
    #[arg(long, requires = "case")]
    pub saved: bool,
}

#[derive(Subcommand, Debug)]
pub enum ExperimentCommand {
    /// The paper's case studies, ours against CSRL, CRM, the model-based planner and DQN, with
    /// the optimum as ceiling.
    ///
    /// Example: learner experiment paper --out results/paper
    Paper(PaperArgs),
    /// Generated worlds of growing size (warehouse, rooms, maze; 10 to 100 cells a side),
    /// ours against CSRL, CRM, the model-based planner and DQN under equal wall-clock
    /// budgets, every policy scored exactly beside the optimum.
    ///
    /// Example: learner experiment scale --quick
    Scale(ScaleArgs),
    /// Networks on worlds and tasks they never saw: the office world with extra decorations
    /// (the paper's own example), held-out generated worlds zero-shot against the number of
    /// worlds pretrained on, fine-tuning against training from scratch, each craft task left
    /// out of pretraining in turn, and the paper's cases fine-tuned from one network
    /// pretrained on them; every figure beside the world's exact optimum.
    ///
    /// Example: learner experiment generalize --quick
    Generalize(GeneralizeArgs),
}

/// `learner experiment generalize`'s flags.
#[derive(Args, Debug)]
pub struct GeneralizeArgs {
    /// Where the cases, cells, runs, REPORT.md, results.csv and the plots go.
    #[arg(long, default_value = "results/generalize")]
    pub out: PathBuf,
    /// Smaller pools (1, 3, 9 worlds), 6 held-out worlds, 3 decorated offices, 3 craft tasks
    /// left out, 3 paper cases: about three minutes on two cores (the full suite: about 17).
    #[arg(long)]
    pub quick: bool,
    /// The directory holding office_world.toml and craft_world_1..10.toml.
    #[arg(long, default_value = "cases")]
    pub cases: PathBuf,
    /// Seed of every run (the worlds' seeds are the suite's own).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Local actor processes for training runs [default: one per core; 0: one process].
    #[arg(long)]
    pub actors: Option<usize>,
    /// Simulations a step of the online mode's search [default: each run's own, 100].
    /// Scores are filed by it, so a rerun with another figure plays the online mode again.
    #[arg(long)]
    pub online_simulations: Option<usize>,
    /// Forget finished pieces and run everything again.
    #[arg(long)]
    pub fresh: bool,
}

/// `learner experiment scale`'s flags.
#[derive(Args, Debug)]
pub struct ScaleArgs {
    /// Where the generated cases, cells, runs, REPORT.md, results.csv and the plots go.
    #[arg(long, default_value = "results/scale")]
    pub out: PathBuf,
    /// Sides 10 and 25 only: at most about ten minutes.
    #[arg(long)]
    pub quick: bool,
    /// Map sides to generate, 8 to 128 [default: 10,25,50,100; with --quick 10,25].
    #[arg(long, value_delimiter = ',')]
    pub sizes: Vec<usize>,
    /// Families of world [default: all three].
    #[arg(long, value_delimiter = ',')]
    pub families: Vec<FamilyArg>,
    /// People walking at random on each map (`learner generate --movers`), e.g. `0,1,2`:
    /// every size is generated with each count; maps whose world states so many people
    /// would take past the limit are listed as not generated. With people, the tabular
    /// peers' every check is an exact sweep over all the world states (a minute each on
    /// 50×50 with one person), so keep them to the smaller sides.
    #[arg(long, value_delimiter = ',', default_value = "0")]
    pub movers: Vec<usize>,
    /// Seed of the generated worlds and of every run.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Every contender's budget on every world, in seconds [default: by side: 10 s up to 10
    /// cells, 40 s up to 25, 120 s up to 50, 900 s beyond]. Each stops sooner at the target.
    #[arg(long)]
    pub seconds: Option<f64>,
    /// Local actor processes for ours [default: one per core; 0: the single-process trainer].
    #[arg(long)]
    pub actors: Option<usize>,
    /// Forget finished cells and run everything again.
    #[arg(long)]
    pub fresh: bool,
}

/// `learner experiment paper`'s flags.
#[derive(Args, Debug)]
pub struct PaperArgs {
    /// Where cells, runs, REPORT.md, results.csv and the plots go.
    #[arg(long, default_value = "results/paper")]
    pub out: PathBuf,
    /// Directory of the case files (the paper's: those with a [paper] section).
    #[arg(long, default_value = "cases")]
    pub cases: PathBuf,
    /// A few cases only (sequential delivery 0 and 4, craft task 3; p = 1 and 0.8), no
    /// published budgets: about ten minutes. Checks what must hold and fails otherwise.
    #[arg(long)]
    pub quick: bool,
    /// Seed of every run.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Local actor processes for our best preset (0: the single-process trainer, which
    /// repeats from its seed); the paper preset always trains in one process.
    #[arg(long)]
    pub actors: Option<usize>,
    /// Budget of each of our runs, in seconds.
    #[arg(long, default_value_t = 60.0)]
    pub max_seconds: f64,
    /// Budget of each DQN run, in seconds of learning (it stops sooner at the target).
    #[arg(long, default_value_t = 30.0)]
    pub dqn_seconds: f64,
    /// Forget finished cells and run everything again.
    #[arg(long)]
    pub fresh: bool,
}

/// `learner serve`'s flags.
#[derive(Args, Debug)]
pub struct ServeArgs {
    /// Address to listen on; loopback by default, 0.0.0.0:50051 to accept other machines.
    #[arg(long, default_value = "127.0.0.1:50051")]
    pub listen: String,
    /// Where experiments, episode logs and checkpoints live.
    #[arg(long, default_value = "learner-data")]
    pub data_dir: PathBuf,
    /// Require `authorization: Bearer <token>` on every call (also from LTLZERO_TOKEN).
    #[arg(long, env = "LTLZERO_TOKEN", hide_env_values = true)]
    pub token: Option<String>,
    /// Serve TLS with this certificate (PEM); needs --tls-key.
    #[arg(long, requires = "tls_key")]
    pub tls_cert: Option<PathBuf>,
    /// The certificate's private key (PEM).
    #[arg(long, requires = "tls_cert")]
    pub tls_key: Option<PathBuf>,
    /// Also serve the gRPC health service alone, in plain text, here (for probes that
    /// speak no TLS, such as kubelet's), e.g. 0.0.0.0:8081.
    #[arg(long)]
    pub health_listen: Option<String>,
    /// Serve Prometheus metrics at /metrics and the live dashboard at / here, e.g.
    /// 127.0.0.1:9464 (off by default; 0.0.0.0:9464 to accept other machines). With
    /// --token, the dashboard's API needs it (the page, which holds no data, asks for it once);
    /// with --tls-cert and --tls-key, it serves HTTPS only, with the same certificate.
    #[arg(long)]
    pub http_listen: Option<String>,
    /// Seconds between checkpoints of each running experiment.
    #[arg(long, default_value_t = 30.0)]
    pub checkpoint_seconds: f64,
    /// The largest gRPC message, in MiB, either way: an actor's episode above it is
    /// refused (OUT_OF_RANGE), and a welcome or weights update above it cannot be sent.
    /// Our reports are a few 100 KB and the paper's networks' weights well under 1 MiB,
    /// but a welcome carries the merged search tree (up to 2^18 nodes, several MiB).
    #[arg(long, default_value_t = 256, value_parser = clap::value_parser!(u32).range(1..=4095))]
    pub max_message_mib: u32,
    /// MiB of received episodes (decoded) that may wait for each experiment's loop;
    /// actors beyond it wait for their acknowledgements. With the 1024-message inbound
    /// queue this bounds the learner's memory for episodes.
    #[arg(long, default_value_t = 256, value_parser = clap::value_parser!(u32).range(1..=4095))]
    pub inbound_mib: u32,
    /// Episode streams (one per gRPC actor) open at once; an actor beyond them is refused
    /// (RESOURCE_EXHAUSTED) and retries after its backoff.
    #[arg(long, default_value_t = 4096, value_parser = clap::value_parser!(u32).range(1..))]
    pub max_streams: u32,
    /// Experiments this learner holds, in any state (an ended one is held until the
    /// learner restarts); a Start beyond them is refused (RESOURCE_EXHAUSTED).
    #[arg(long, default_value_t = 64, value_parser = clap::value_parser!(u32).range(1..=4096))]
    pub max_experiments: u32,
    /// Start requests prepared at once (each parses its case and translates its formula on
    /// a thread of its own); one more is refused (RESOURCE_EXHAUSTED) and may be retried.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..=64))]
    pub max_concurrent_starts: u32,
    /// (product state, time) entries all experiments' tables may hold together, at about
    /// 13 bytes each (the default, 2^28, is about 3.5 GB); a Start whose tables would pass
    /// it is refused (RESOURCE_EXHAUSTED).
    #[arg(long, default_value_t = 1 << 28, value_parser = clap::value_parser!(u64).range(1..))]
    pub max_table_entries: u64,
}

/// How `learner ctl` reaches the learner.
#[derive(Args, Debug)]
pub struct CtlArgs {
    /// The learner's URL (https:// with TLS).
    #[arg(long, global = true, default_value = "http://127.0.0.1:50051")]
    pub learner: String,
    /// Bearer token (also from LTLZERO_TOKEN).
    #[arg(long, global = true, env = "LTLZERO_TOKEN", hide_env_values = true)]
    pub token: Option<String>,
    /// CA certificate (PEM) that signed the learner's certificate.
    #[arg(long, global = true)]
    pub tls_ca: Option<PathBuf>,
    /// The name the learner's certificate is for, if not the URL's host.
    #[arg(long, global = true)]
    pub tls_domain: Option<String>,
    #[command(subcommand)]
    pub command: CtlCommand,
}

#[derive(Subcommand, Debug)]
pub enum CtlCommand {
    /// Start an experiment from a case file (its text is sent: the learner needs no access
    /// to your files). Prints the new experiment's id as the last line.
    ///
    /// Example: learner ctl start cases/sequential_delivery_0.toml --set slip=1 --set horizon=30
    Start {
        case: PathBuf,
        /// Override a setting: slip, horizon, semantics, preset, seed, or any name under
        /// `training` in a run's config.json (e.g. search.simulations=400); repeatable.
        #[arg(long = "set", value_name = "KEY=VALUE", value_parser = setting)]
        settings: Vec<(String, String)>,
    },
    /// Stop an experiment (it checkpoints and writes its run files).
    Stop { id: String },
    /// Show one experiment, or all: state, episodes, success, weights version, actors, lag.
    Status {
        id: Option<String>,
        /// Refresh every second until the experiment ends (or Ctrl-C).
        #[arg(long)]
        watch: bool,
        /// Print JSON (one object per experiment, one per line).
        #[arg(long)]
        json: bool,
    },
    /// List the learner's experiments.
    List {
        #[arg(long)]
        json: bool,
    },
}

/// `learner train`'s flags, as typed; `commands::train` validates them.
#[derive(Args, Debug)]
pub struct TrainArgs {
    #[command(flatten)]
    pub task: TaskArgs,
    /// Seed: the same seed and configuration give the same run.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// `paper`: the published method; `best`: ours (time-aware search); `map`: best with a
    /// value-iteration network, for big maps.
    #[arg(long, value_enum, default_value_t = PresetArg::Best)]
    pub preset: PresetArg,
    /// Stop after this many episodes.
    #[arg(long)]
    pub max_episodes: Option<usize>,
    /// Stop after this many seconds.
    #[arg(long)]
    pub max_seconds: Option<f64>,
    /// Stochastic worlds: stop at this fraction of the optimum.
    #[arg(long)]
    pub target: Option<f64>,
    /// Run directory (default: runs/<case>-<preset>-p<slip>-T<horizon>-s<seed>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Also score the online mode of Alg. 1 (search at every step, c = 0.1, τ = 0.05) over
    /// this many sampled runs; slow on long horizons.
    #[arg(long, default_value_t = 0)]
    pub online_runs: usize,
    /// Override one setting of the preset, by its name in config.json, e.g.
    /// `--set search.simulations=400`; repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE", value_parser = setting)]
    pub settings: Vec<(String, String)>,
    /// Print summary.json on stdout instead of a report.
    #[arg(long)]
    pub json: bool,
    /// Actor processes playing episodes over shared memory, with the learner loop in this
    /// process; 0 trains in this process alone (the same seed then gives the same run).
    /// Default: the number of cores. On Ctrl-C or SIGTERM the run stops, writes its files
    /// and ends its actors.
    #[arg(long)]
    pub actors: Option<usize>,
    /// Start from the network of this run directory (fine-tuning) rather than a fresh
    /// one: its network settings (architecture, task encoding, widths) replace the
    /// preset's, but for the learning rate and l2. It must read this case's input (see
    /// `learner eval --case`); config.json and summary.json record it as started_from.
    #[arg(long, value_name = "RUN")]
    pub init: Option<PathBuf>,
}

impl Command {
    /// Whether the command runs a learner loop in this process beside local actor
    /// processes (one per core by default).
    pub fn runs_beside_local_actors(&self) -> bool {
        match self {
            Command::Train(args) => args.actors != Some(0),
            Command::Experiment(ExperimentCommand::Paper(args)) => args.actors != Some(0),
            Command::Bench(BenchCommand::Scaling { .. }) => true,
            _ => false,
        }
    }
}

#[derive(Subcommand, Debug)]
pub enum BenchCommand {
    /// Search steps per second on one core: select, simulate one move, step the
    /// automaton, and the backup's share, with uniform priors (no network); asking the
    /// simulator every simulated move (the paper preset) beside reusing its answers (the
    /// best preset's search.answers_per_move).
    ///
    /// Example: learner bench search --cases cases
    Search {
        /// Directory of case files (the paper's: those with a [paper] section).
        #[arg(long, default_value = "cases")]
        cases: PathBuf,
        /// Simulations per timed repetition.
        #[arg(long, default_value_t = 20_000)]
        simulations: usize,
        /// Timed repetitions per case.
        #[arg(long, default_value_t = 7)]
        repeat: usize,
    },
    /// Train every case from scratch and report success and time to solve.
    ///
    /// Deterministic worlds (--slip 1) train at the horizon the paper claims solves them
    /// ([paper] deterministic_horizon); others at the file's horizon unless --horizon is given.
    /// Set RAYON_NUM_THREADS=1 for one core.
    ///
    /// Example: RAYON_NUM_THREADS=1 learner bench train --slip 1 --preset best --seeds 3
    ///
    /// One process against two actors, run by run: learner bench train --seeds 3 --actors 0,2 --fresh
    Train {
        /// Directory of case files (the paper's: those with a [paper] section).
        #[arg(long, default_value = "cases")]
        cases: PathBuf,
        #[arg(long, default_value_t = 1.0)]
        slip: f64,
        /// Horizon for every case (default: as described above).
        #[arg(long)]
        horizon: Option<usize>,
        #[arg(long, value_enum, default_value_t = PresetArg::Best)]
        preset: PresetArg,
        /// Seeds 0..N per case.
        #[arg(long, default_value_t = 1)]
        seeds: u64,
        /// Budget per run.
        #[arg(long, default_value_t = 60.0)]
        max_seconds: f64,
        /// Local actor processes per run (0: the single-process trainer, in this process).
        /// A list (--actors 0,2) trains with each in turn at every seed and compares them.
        #[arg(long, value_delimiter = ',', default_value = "0")]
        actors: Vec<usize>,
        /// Run each training as its own `learner train` process, as a person runs it, also
        /// with --actors 0: a fresh process each time, not this one warmed by the runs
        /// before. (Runs with actors always are.) For comparing --actors 0 with others.
        #[arg(long)]
        fresh: bool,
    },
    /// Network forward latency at batch 1 and 64, and one training step at batch 32.
    ///
    /// Example: learner bench network --case cases/office_world.toml
    Network {
        /// The case whose encoding shape to use.
        #[arg(long, default_value = "cases/office_world.toml")]
        case: PathBuf,
        /// Timed repetitions.
        #[arg(long, default_value_t = 200)]
        repeat: usize,
    },
    /// The deep Q-learning peer's training loop: simulator steps and training (Adam) steps
    /// per second of learning, medians over seeds, at the case's slip and horizon.
    ///
    /// Example: RAYON_NUM_THREADS=1 learner bench dqn --case cases/sequential_delivery_4.toml
    Dqn {
        #[arg(long, default_value = "cases/sequential_delivery_4.toml")]
        case: PathBuf,
        /// Simulator steps of each run (the first 1000 fill the replay buffer untrained).
        #[arg(long, default_value_t = 5000)]
        steps: u64,
        /// Runs, with seeds 0, 1, ...
        #[arg(long, default_value_t = 3)]
        seeds: u64,
    },
    /// Transport throughput and one-way latency: iceoryx2 against the gRPC data plane on
    /// loopback, 10 KB and 1 MB messages, medians over repeated runs.
    ///
    /// Example: learner bench transport --repeat 5
    Transport {
        /// Repetitions of each measurement.
        #[arg(long, default_value_t = 5)]
        repeat: usize,
        /// Print one JSON object per measurement instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// How fast the learner loop takes small episodes (log write and sync, merge,
    /// acknowledgement), fed in-process by simulated actors.
    ///
    /// Example: learner bench ingest --episodes 50000
    Ingest {
        /// Episodes per repetition.
        #[arg(long, default_value_t = 50_000)]
        episodes: usize,
        /// Simulated actors sending at once.
        #[arg(long, default_value_t = 64)]
        actors: usize,
        #[arg(long, default_value_t = 3)]
        repeat: usize,
        /// Also run every round with `/metrics` fetched over HTTP this many times a second
        /// (Prometheus scrapes every 15 s by default), and print the ratio of the rates.
        #[arg(long, default_value_t = 0.0)]
        scrape_hz: f64,
    },
    /// Episodes/s with 1 and 2 local actors over shared memory (and the ratio), on a case
    /// that keeps training for the whole measurement.
    ///
    /// Each round runs one actor, then two, each for --seconds, and skips the first
    /// --warm-up seconds of each: process start-up, and the first episodes, in which two
    /// actors whose reports have not crossed yet expand the same nodes. The two-actor run
    /// is measured over the same episodes as the one-actor window (the same work: actors
    /// share their statistics, so at a given second two actors' tree holds twice the
    /// episodes, and an episode on a fuller tree costs more search steps) and over the
    /// same seconds; both ratios are printed, with search steps per episode (the work an
    /// episode cost) and the learner's CPU time per episode.
    ///
    /// Example: learner bench scaling --case cases/office_world.toml --repeat 5
    Scaling {
        #[arg(long, default_value = "cases/office_world.toml")]
        case: PathBuf,
        /// Seconds at the start of each run that are not counted.
        #[arg(long, default_value_t = 10.0)]
        warm_up: f64,
        /// Seconds of training per run, the warm-up included.
        #[arg(long, default_value_t = 30.0)]
        seconds: f64,
        /// Measurements per actor count (alternating 1 and 2).
        #[arg(long, default_value_t = 3)]
        repeat: usize,
        /// Override a setting, as in `train` (e.g. statistics_every=1); repeatable.
        #[arg(long = "set", value_name = "KEY=VALUE", value_parser = setting)]
        settings: Vec<(String, String)>,
    },
    /// An actor's episodes per second on fixed work, alone and several at once: the search
    /// as `actor run` plays it (the run's settings, a fixed network, its statistics taken
    /// as reports), one generator, then --parallel generators on their own threads. The
    /// same seeds give the same episodes, so builds compare on identical work; the ratio
    /// is what the cores lose to each other, with no learner.
    ///
    /// Example: RAYON_NUM_THREADS=1 learner bench episodes --episodes 100 --parallel 2
    Episodes {
        #[arg(long, default_value = "cases/office_world.toml")]
        case: PathBuf,
        /// Episodes per generator and run.
        #[arg(long, default_value_t = 100)]
        episodes: usize,
        /// Generators at once in the second half of a run.
        #[arg(long, default_value_t = 2)]
        parallel: usize,
        /// Timed runs.
        #[arg(long, default_value_t = 3)]
        repeat: usize,
        /// Override a setting, as in `train` (default slip=0.8); repeatable.
        #[arg(long = "set", value_name = "KEY=VALUE", value_parser = setting)]
        settings: Vec<(String, String)>,
    },
    /// A soak of faults against `learner serve`, checked at the end: actors over gRPC (each
    /// in a network namespace of its own) and over shared memory train one experiment after
    /// another while a seeded schedule SIGKILLs actors (every 10–30 s), SIGKILLs and restarts
    /// the learner and cuts an actor's link for 10–25 s (one of each per 4 minutes), and fills
    /// the learner's disk, a small tmpfs, for 20 s (one per 20 minutes). At the end it stops
    /// everything by SIGTERM and checks that every episode an actor saw acknowledged is in its
    /// experiment's log, no log is damaged, the last experiment reached its target, no process
    /// or shared-memory file is left, the learner's memory stayed bounded, and no log shows a
    /// panic; it prints each fault, the recovery times, and exits 1 if anything failed.
    ///
    /// Namespaces and the tmpfs need root and iproute2; without them the soak runs on loopback
    /// and the ordinary disk and says which faults it skipped.
    ///
    /// Example: sudo learner bench chaos --minutes 20
    Chaos {
        /// Length of the fault schedule; the soak then waits for the running experiment to
        /// reach its target.
        #[arg(long, default_value_t = 20.0, value_parser = positive_minutes)]
        minutes: f64,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        #[arg(long, default_value = "cases/office_world.toml")]
        case: PathBuf,
        /// Actors over gRPC, each in a network namespace of its own.
        #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(0..=8))]
        remote_actors: u32,
        /// Actors over shared memory, beside the learner.
        #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(0..=8))]
        local_actors: u32,
        /// A setting of every experiment, as `ctl start --set` takes it, over the soak's own
        /// (slip=0.8, horizon=100, target_fraction=0.95, max_seconds=3600); repeatable.
        #[arg(long = "set", value_name = "KEY=VALUE", value_parser = setting)]
        settings: Vec<(String, String)>,
        /// Size of the learner's disk (a tmpfs), in MiB.
        #[arg(long, default_value_t = 256, value_parser = clap::value_parser!(u64).range(16..=65536))]
        disk_mib: u64,
        /// Seconds the last experiment may take to reach its target after the schedule.
        #[arg(long, default_value_t = 600.0)]
        settle_seconds: f64,
        /// The learner's resident memory must stay under this (MiB).
        #[arg(long, default_value_t = 2048.0)]
        max_resident_mib: f64,
        /// Where the logs, the acknowledgement files and the disk go (emptied first).
        #[arg(long, default_value = "chaos-soak")]
        work_dir: PathBuf,
    },
    /// Time LTLf → minimal DFA translation for every case file's formula.
    ///
    /// Example: learner bench translate --cases cases --repeat 200
    Translate {
        /// Directory of case files (the paper's: those with a [paper] section).
        #[arg(long, default_value = "cases")]
        cases: PathBuf,
        /// Timed repetitions per formula.
        #[arg(long, default_value_t = 200)]
        repeat: usize,
    },
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum PresetArg {
    Paper,
    Best,
    Map,
}

/// `--minutes`: a positive, finite number.
fn positive_minutes(flag: &str) -> Result<f64, String> {
    match flag.parse::<f64>() {
        Ok(m) if m.is_finite() && m > 0.0 => Ok(m),
        _ => Err("expected a positive number of minutes, e.g. 20 or 0.5".into()),
    }
}

/// A `--set KEY=VALUE` flag, trimmed.
fn setting(flag: &str) -> Result<(String, String), String> {
    let (key, value) = flag.split_once('=').ok_or("expected KEY=VALUE, a name and its value joined by =")?;
    Ok((key.trim().to_string(), value.trim().to_string()))
}

/// The preset's name as settings spell it.
pub fn preset_name(preset: PresetArg) -> &'static str {
    ltlzero::method::config::Preset::from(preset).name()
}

impl From<PresetArg> for ltlzero::method::config::Preset {
    fn from(arg: PresetArg) -> Self {
        match arg {
            PresetArg::Paper => Self::Paper,
            PresetArg::Best => Self::Best,
            PresetArg::Map => Self::Map,
        }
    }
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum DfaFormat {
    Json,
    Dot,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum SemanticsArg {
    /// Success as soon as the trace so far satisfies the formula (the paper's).
    FirstAcceptance,
    /// The whole trace of T states must satisfy the formula.
    EndOfHorizon,
}

/// A `--horizon` value, if it is one (see [`horizon_in_range`]).
pub(crate) fn horizon_flag(horizon: i64) -> anyhow::Result<usize> {
    ltlzero::world::horizon_in_range(horizon).map_err(|e| anyhow::anyhow!("--horizon {e}"))
}

/// The local actor processes an `--actors` flag asks for: one per core by default, at most
/// [`MAX_LOCAL_ACTORS`](ltlzero::transport::shm::MAX_LOCAL_ACTORS).
pub(crate) fn local_actors_flag(actors: Option<usize>) -> anyhow::Result<usize> {
    let max = ltlzero::transport::shm::MAX_LOCAL_ACTORS;
    let actors = actors.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()).min(max));
    anyhow::ensure!(actors <= max, "--actors {actors}: at most {max} local actors");
    Ok(actors)
}

/// An `--online-simulations` value, if it is one: the search's own bound.
pub(crate) fn online_simulations_flag(simulations: usize) -> anyhow::Result<usize> {
    let max = ltlzero::method::config::MAX_SIMULATIONS;
    anyhow::ensure!(
        (1..=max).contains(&simulations),
        "--online-simulations {simulations}: from 1 to {max} a step (the search's own bound)"
    );
    Ok(simulations)
}
