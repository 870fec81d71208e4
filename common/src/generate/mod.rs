//! Generated worlds of any size: warehouses, office-like rooms and mazes, with hazards and
//! 2–4 targets to visit in order or in any order, written as case files (docs/formats.md)
//! so that every tool reads them like the paper's cases.
//!
//! Deterministic for a seed, and valid by construction: the free cells that are not
//! hazards form one connected region holding every start and target (hazards are placed
//! only where they keep it so), and the horizon is the longest tour from any start plus
//! half again, so every candidate start can succeed — surely at p = 1, with positive
//! probability below. The generated text names the command that reproduces it with every
//! choice spelled out.

mod decorate;
mod layout;

pub use decorate::{DecorateSpec, decorate};

use crate::world::{Case, CaseError, MAX_WORLD_STATES};
use layout::Walls;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::VecDeque;
use std::fmt::Write;

/// The smallest and largest sides of a generated map.
pub const MIN_SIZE: usize = 8;
pub const MAX_SIZE: usize = 128;

/// The kinds of map the generator draws.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Family {
    /// Shelves in columns with aisles and cross-aisles.
    Warehouse,
    /// Rooms with doors, like the office world.
    Rooms,
    /// A braided maze.
    Maze,
}

impl Family {
    pub fn name(self) -> &'static str {
        match self {
            Family::Warehouse => "warehouse",
            Family::Rooms => "rooms",
            Family::Maze => "maze",
        }
    }
}

/// Whether the targets must be visited in their order (t1, then t2, …) or in any order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Order {
    Ordered,
    Unordered,
}

impl Order {
    pub fn name(self) -> &'static str {
        match self {
            Order::Ordered => "ordered",
            Order::Unordered => "unordered",
        }
    }
}

/// What to generate; `None` leaves a choice to the seed.
#[derive(Clone, Debug, PartialEq)]
pub struct GenerateSpec {
    pub family: Family,
    /// The map is size × size cells.
    pub size: usize,
    pub seed: u64,
    /// 2 to 4 (drawn by default).
    pub targets: Option<usize>,
    pub order: Option<Order>,
    /// Hazard cells (default: one free cell in 20, as many as keep the map connected).
    pub hazards: Option<usize>,
    /// The probability that the intended move happens.
    pub slip: f64,
    /// People walking at random (`G ! person` joins the task), each from one of a few
    /// free cells drawn uniformly.
    pub movers: usize,
}

impl GenerateSpec {
    pub fn new(family: Family, size: usize, seed: u64) -> GenerateSpec {
        GenerateSpec { family, size, seed, targets: None, order: None, hazards: None, slip: 0.8, movers: 0 }
    }
}

/// A request the generator cannot honour, named by its field.
#[derive(Debug, thiserror::Error)]
pub enum GenerateError {
    #[error("size {0}: generated maps are {MIN_SIZE} to {MAX_SIZE} cells a side")]
    Size(usize),
    #[error("targets {0}: a generated task has 2 to 4 targets")]
    Targets(usize),
    #[error("slip {0}: the probability that the intended move happens, in (0, 1]")]
    Slip(f64),
    #[error("hazards {asked}: this map has room for only {room} hazards that keep every free cell reachable")]
    Hazards { asked: usize, room: usize },
    #[error(
        "movers {movers}: with them a {size}×{size} map has about {states} world states, more than the {MAX_WORLD_STATES} a world may have"
    )]
    Movers { movers: usize, size: usize, states: u64 },
    #[error("extra {asked}: only {room} more decorations fit without cutting off a cell reachable before")]
    Decorations { asked: usize, room: usize },
    #[error("symbol `{symbol}`: not in the case's legend (it has {known})")]
    Symbol { symbol: String, known: String },
    /// A case file that does not read as TOML (its path leads the message).
    #[error("{0}")]
    Decorate(String),
    /// The generated text failed its own validation: a bug here, reported, not a panic.
    #[error("the generated case does not parse (a bug in the generator): {0}")]
    Invalid(#[from] CaseError),
}

/// A generated case: its text (a case file) and the case it parses to.
#[derive(Clone, Debug)]
pub struct Generated {
    pub name: String,
    pub text: String,
    pub case: Case,
}

/// How many cells each generated person's start is drawn from.
const MOVER_STARTS: usize = 3;

/// The most targets, and their map symbols.
const TARGET_SYMBOLS: [&str; 4] = ["1", "2", "3", "4"];

/// Generates the case `spec` describes.
pub fn generate(spec: &GenerateSpec) -> Result<Generated, GenerateError> {
    if !(MIN_SIZE..=MAX_SIZE).contains(&spec.size) {
        return Err(GenerateError::Size(spec.size));
    }
    if let Some(k) = spec.targets.filter(|k| !(2..=4).contains(k)) {
        return Err(GenerateError::Targets(k));
    }
    if !(spec.slip > 0.0 && spec.slip <= 1.0) {
        return Err(GenerateError::Slip(spec.slip));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
    rng.set_stream(spec.family as u64);
    let walls = match spec.family {
        Family::Warehouse => layout::warehouse(spec.size, &mut rng),
        Family::Rooms => layout::rooms(spec.size, &mut rng),
        Family::Maze => layout::maze(spec.size, &mut rng),
    };
    // Drawn whether or not the spec fixes them, so that fixing one keeps the rest.
    let drawn_targets = rng.random_range(2..=4);
    let drawn_order = if rng.random_bool(0.5) { Order::Ordered } else { Order::Unordered };
    let k = spec.targets.unwrap_or(drawn_targets);
    let order = spec.order.unwrap_or(drawn_order);

    let free: Vec<usize> = (0..walls.wall.len()).filter(|&c| !walls.wall[c]).collect();
    let targets = place_targets(&walls, &free, k, &mut rng);
    let hazards = place_hazards(&walls, &free, &targets, spec.hazards, &mut rng)?;
    let mut blocked = walls.wall.clone();
    for &h in &hazards {
        blocked[h] = true;
    }
    let moves = longest_tour(&walls, &blocked, &targets, order);
    let horizon = moves + moves.div_ceil(2) + 1;
    let states = (0..spec.movers).fold((spec.size * spec.size) as u64, |n, _| n.saturating_mul(free.len() as u64));
    if states > MAX_WORLD_STATES {
        return Err(GenerateError::Movers { movers: spec.movers, size: spec.size, states });
    }
    // Drawn last, so that a world with people is the same world without them.
    let open: Vec<usize> = free.iter().copied().filter(|c| !targets.contains(c) && !hazards.contains(c)).collect();
    let movers: Vec<Vec<usize>> =
        (0..spec.movers).map(|_| (0..MOVER_STARTS).map(|_| open[rng.random_range(0..open.len())]).collect()).collect();

    // People in the name too: the same map with and without them are two worlds.
    let people = if spec.movers > 0 { format!("-m{}", spec.movers) } else { String::new() };
    let name = format!("{}-{}-s{}{people}", spec.family.name(), spec.size, spec.seed);
    let placed = Placed { walls: &walls, targets: &targets, hazards: &hazards, movers: &movers };
    let text = write_case(spec, &placed, order, horizon, &name);
    let case = Case::parse(&text, &format!("<generated {name}>"), &name)?;
    Ok(Generated { name, text, case })
}

/// `k` distinct free cells, spread out: each at least a quarter of the side from the
/// others (Manhattan) when the seed allows, closer after many tries.
fn place_targets(walls: &Walls, free: &[usize], k: usize, rng: &mut ChaCha8Rng) -> Vec<usize> {
    let size = walls.size;
    let far = |a: usize, b: usize| (a / size).abs_diff(b / size) + (a % size).abs_diff(b % size);
    let mut spread = size / 4;
    let mut targets: Vec<usize> = Vec::with_capacity(k);
    let mut tries = 0;
    while targets.len() < k {
        let cell = free[rng.random_range(0..free.len())];
        tries += 1;
        if tries % 200 == 0 {
            spread /= 2;
        }
        if !targets.contains(&cell) && targets.iter().all(|&t| far(t, cell) >= spread) {
            targets.push(cell);
        }
    }
    targets
}

/// Hazards on free cells other than targets, each only where the free cells that are not
/// hazards stay one connected region. The default count takes what fits; an asked-for one
/// that does not fit is refused.
fn place_hazards(
    walls: &Walls,
    free: &[usize],
    targets: &[usize],
    asked: Option<usize>,
    rng: &mut ChaCha8Rng,
) -> Result<Vec<usize>, GenerateError> {
    let want = asked.unwrap_or(free.len() / 20);
    let mut candidates: Vec<usize> = free.iter().copied().filter(|c| !targets.contains(c)).collect();
    // A Fisher–Yates order, drawn in full so the draw does not depend on `want`.
    for i in (1..candidates.len()).rev() {
        candidates.swap(i, rng.random_range(0..=i));
    }
    let mut blocked = walls.wall.clone();
    let open = free.len();
    let mut hazards = Vec::new();
    for cell in candidates {
        if hazards.len() == want {
            break;
        }
        blocked[cell] = true;
        if reachable(walls, &blocked, targets[0]) == open - hazards.len() - 1 {
            hazards.push(cell);
        } else {
            blocked[cell] = false;
        }
    }
    match asked {
        Some(asked) if hazards.len() < asked => Err(GenerateError::Hazards { asked, room: hazards.len() }),
        _ => Ok(hazards),
    }
}

/// The number of open cells reachable from `from`.
fn reachable(walls: &Walls, blocked: &[bool], from: usize) -> usize {
    distances(walls, blocked, from).iter().filter(|d| d.is_some()).count()
}

/// Moves from `from` to every cell, avoiding blocked ones (breadth-first).
fn distances(walls: &Walls, blocked: &[bool], from: usize) -> Vec<Option<usize>> {
    let mut dist = vec![None; blocked.len()];
    dist[from] = Some(0);
    let mut queue = VecDeque::from([from]);
    while let Some(cell) = queue.pop_front() {
        let d = dist[cell].expect("queued cells have a distance");
        for next in walls.neighbours(cell) {
            if !blocked[next] && dist[next].is_none() {
                dist[next] = Some(d + 1);
                queue.push_back(next);
            }
        }
    }
    dist
}

/// The most moves the shortest successful tour takes from any start (an open cell that is
/// not a target): to every target in order, or in the best order.
fn longest_tour(walls: &Walls, blocked: &[bool], targets: &[usize], order: Order) -> usize {
    let from: Vec<Vec<Option<usize>>> = targets.iter().map(|&t| distances(walls, blocked, t)).collect();
    let mut orders: Vec<Vec<usize>> = vec![(0..targets.len()).collect()];
    if order == Order::Unordered {
        orders = permutations(targets.len());
    }
    let between = |a: usize, b: usize| from[a][targets[b]].expect("targets share one connected region");
    (0..blocked.len())
        .filter(|&c| !blocked[c] && !targets.contains(&c))
        .map(|start| {
            orders
                .iter()
                .map(|o| {
                    let first = from[o[0]][start].expect("starts share the targets' region");
                    first + o.windows(2).map(|w| between(w[0], w[1])).sum::<usize>()
                })
                .min()
                .expect("at least one order")
        })
        .max()
        .unwrap_or(0)
}

/// Every order of `0..k` (k ≤ 4).
fn permutations(k: usize) -> Vec<Vec<usize>> {
    let mut all: Vec<Vec<usize>> = vec![Vec::new()];
    for _ in 0..k {
        let mut longer = Vec::new();
        for p in &all {
            for i in (0..k).filter(|i| !p.contains(i)) {
                longer.push([p.as_slice(), &[i]].concat());
            }
        }
        all = longer;
    }
    all
}

/// The task: never a hazard, and the targets in order (`F (t1 & F (t2 & …))`) or each
/// eventually.
fn formula(k: usize, order: Order) -> String {
    let atoms: Vec<String> = (1..=k).map(|i| format!("t{i}")).collect();
    let visits = match order {
        Order::Ordered => {
            let nested = atoms.iter().rev().fold(String::new(), |inner, a| {
                if inner.is_empty() { a.clone() } else { format!("{a} & F ({inner})") }
            });
            format!("F ({nested})")
        }
        Order::Unordered => atoms.iter().map(|a| format!("F {a}")).collect::<Vec<_>>().join(" & "),
    };
    format!("G ! hazard & {visits}")
}

/// The task with people about: never share their cell.
fn formula_with_people(k: usize, order: Order, movers: usize) -> String {
    let task = formula(k, order);
    if movers == 0 { task } else { format!("G ! person & {task}") }
}

/// What the generator placed on the map: targets, hazards, and each person's start cells.
struct Placed<'a> {
    walls: &'a Walls,
    targets: &'a [usize],
    hazards: &'a [usize],
    movers: &'a [Vec<usize>],
}

fn write_case(spec: &GenerateSpec, placed: &Placed, order: Order, horizon: usize, name: &str) -> String {
    let Placed { walls, targets, hazards, movers } = *placed;
    let (family, size, k) = (spec.family.name(), spec.size, targets.len());
    let mut text = String::new();
    let _ = writeln!(
        text,
        "# Generated: learner generate {family} --size {size} --seed {} --targets {k} --order {} --hazards {} --slip {} --movers {}",
        spec.seed,
        order.name(),
        hazards.len(),
        spec.slip,
        movers.len()
    );
    let _ = writeln!(text, "# Every free cell that is not a hazard is reachable; T is the longest tour from any start");
    let _ = writeln!(text, "# plus half again (docs/formats.md, generated worlds).");
    let _ = writeln!(text, "name = \"{name}\"");
    let how = if order == Order::Ordered { "in order" } else { "in any order" };
    let people = match movers.len() {
        0 => String::new(),
        1 => " or the person walking at random".into(),
        m => format!(" or any of the {m} people walking at random"),
    };
    let _ = writeln!(
        text,
        "description = \"A generated {family} map, {size}×{size}: visit {k} targets {how}, never touching a hazard{people}.\""
    );
    let _ = writeln!(text, "formula = \"{}\"", formula_with_people(k, order, movers.len()));
    let _ = writeln!(text, "horizon = {horizon}");
    let _ = writeln!(text, "slip = {}", spec.slip);
    let _ = writeln!(text, "semantics = \"first-acceptance\"");
    let _ = writeln!(text, "map = \"\"\"");
    for row in 0..size {
        let symbols: Vec<&str> = (0..size)
            .map(|col| {
                let cell = walls.at(row, col);
                if walls.wall[cell] {
                    "#"
                } else if let Some(i) = targets.iter().position(|&t| t == cell) {
                    TARGET_SYMBOLS[i]
                } else if hazards.contains(&cell) {
                    "h"
                } else {
                    "."
                }
            })
            .collect();
        let _ = writeln!(text, "{}", symbols.join(" "));
    }
    let _ = writeln!(text, "\"\"\"\n\n[legend]");
    for (i, symbol) in TARGET_SYMBOLS.iter().enumerate().take(k) {
        let _ = writeln!(text, "{symbol} = \"t{}\"", i + 1);
    }
    let _ = writeln!(text, "h = \"hazard\"");
    for starts in movers {
        let cells: Vec<String> = starts.iter().map(|&c| format!("[{}, {}]", c / size, c % size)).collect();
        let _ = writeln!(text, "\n[[mover]]\nlabel = \"person\"\nstart = [{}]", cells.join(", "));
        let _ = writeln!(text, "motion = \"random-walk\"\nstay = {}", crate::world::DEFAULT_STAY);
    }
    text
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ltlf::parse;
    use crate::product::{Product, Semantics};
    use crate::referee::judge;
    use crate::solver;

    #[test]
    fn every_candidate_start_of_a_generated_world_can_succeed() {
        for family in [Family::Warehouse, Family::Rooms, Family::Maze] {
            for (size, seed) in [(8, 0), (11, 1), (14, 2), (20, 3)] {
                let generated = generate(&GenerateSpec::new(family, size, seed)).unwrap();
                let case = &generated.case;
                let world = case.world.clone().with_slip(1.0);
                let product = Product::new(world, &parse(&case.formula_text).unwrap()).unwrap();
                let values =
                    judge(|| solver::solve(&product, case.horizon, Semantics::FirstAcceptance).start_values(&product));
                assert_eq!(values.valid().len(), product.world().starts().len(), "{}", generated.text);
                assert_eq!(values.mean_over_valid(), 1.0, "{}", generated.text);
            }
        }
    }

    #[test]
    fn the_same_spec_gives_the_same_world_and_fixing_a_choice_keeps_the_rest() {
        let spec = GenerateSpec::new(Family::Rooms, 16, 7);
        let (a, b) = (generate(&spec).unwrap(), generate(&spec).unwrap());
        assert_eq!(a.text, b.text);
        // The text's first line is the command with every choice spelled out: it reproduces it.
        let first = a.text.lines().next().unwrap();
        let k: usize = first.split("--targets ").nth(1).unwrap().split(' ').next().unwrap().parse().unwrap();
        let hazards: usize = first.split("--hazards ").nth(1).unwrap().split(' ').next().unwrap().parse().unwrap();
        let order = if first.contains("--order ordered") { Order::Ordered } else { Order::Unordered };
        let fixed = GenerateSpec { targets: Some(k), order: Some(order), hazards: Some(hazards), ..spec.clone() };
        assert_eq!(generate(&fixed).unwrap().text, a.text);
        let other = generate(&GenerateSpec { seed: 8, ..spec }).unwrap();
        assert_ne!(other.text, a.text);
    }

    #[test]
    fn requests_it_cannot_honour_are_refused_by_name() {
        let spec = GenerateSpec::new(Family::Maze, 12, 0);
        let refused = |spec: GenerateSpec| generate(&spec).unwrap_err().to_string();
        assert!(refused(GenerateSpec { size: 7, ..spec.clone() }).starts_with("size 7"));
        assert!(refused(GenerateSpec { size: 100_000, ..spec.clone() }).starts_with("size 100000"));
        assert!(refused(GenerateSpec { targets: Some(5), ..spec.clone() }).starts_with("targets 5"));
        assert!(refused(GenerateSpec { slip: 0.0, ..spec.clone() }).starts_with("slip 0"));
        assert!(refused(GenerateSpec { slip: f64::NAN, ..spec.clone() }).starts_with("slip NaN"));
        let e = refused(GenerateSpec { size: 50, movers: 2, ..spec.clone() });
        assert!(e.starts_with("movers 2: with them a 50×50 map has about"), "{e}");
        // A maze's corridors are mostly cut cells: far fewer hazards fit than cells.
        assert!(
            refused(GenerateSpec { hazards: Some(100), ..spec }).starts_with("hazards 100: this map has room for only")
        );
    }

    #[test]
    fn people_join_the_same_world_and_its_task() {
        let spec = GenerateSpec::new(Family::Rooms, 10, 4);
        let (alone, with) = (generate(&spec).unwrap(), generate(&GenerateSpec { movers: 2, ..spec }).unwrap());
        let map = |g: &Generated| g.text.split("map = ").nth(1).unwrap().split("[legend]").next().unwrap().to_string();
        assert_eq!(map(&alone), map(&with), "the people are drawn after the map");
        assert_eq!(with.case.formula_text, format!("G ! person & {}", alone.case.formula_text));
        let movers = with.case.world.movers();
        assert_eq!(movers.len(), 2);
        for mover in movers {
            assert_eq!(mover.motion, crate::world::Motion::RandomWalk { stay: crate::world::DEFAULT_STAY });
            assert!(mover.starts.iter().all(|&c| with.case.world.base_labels(c) == 0 && !with.case.world.is_wall(c)));
        }
        // Still a world where success is possible from some start, with the people about.
        let product = Product::of_case(&with.case).unwrap();
        let values =
            judge(|| solver::optimum(&product, with.case.horizon, Semantics::FirstAcceptance, &mut |_| {}).unwrap());
        let optimum = values.mean_over_valid();
        assert!(optimum > 0.0 && optimum < 1.0, "{optimum}");
    }

    #[test]
    fn formulas_name_the_targets_in_order_or_each_eventually() {
        assert_eq!(formula(3, Order::Ordered), "G ! hazard & F (t1 & F (t2 & F (t3)))");
        assert_eq!(formula(2, Order::Unordered), "G ! hazard & F t1 & F t2");
    }
}
