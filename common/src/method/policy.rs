//! Policy extraction (Eq. 4.2) and its evaluation.
//!
//! The extracted policy plays `argmax_a N(s*, a)` (or, configured so, the tried action with
//! the highest Q, or the highest Q among the well visited) where the search has statistics, and the network's most probable move
//! elsewhere. It is scored exactly by the solver's policy
//! evaluation (the number we report) and by sampled runs from uniformly random valid
//! starts (the paper's protocol), which must agree within sampling error.

use super::config::{Extraction, SearchConfig, TrainingConfig};
use super::episode::EpisodeGenerator;
use super::predictor::Predictor;
use super::search::{NodeKey, SearchTree, node_key};
use crate::encoding::Encoder;
use crate::network::{NetworkError, PolicyValueNet};
use crate::product::{Product, ProductState, Semantics, Status};
use crate::solver;
use crate::world::{Action, CellIndex};
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};
// Integer keys: Fx hashing is several times cheaper than SipHash.
use rustc_hash::FxHashMap as HashMap;

/// The chosen action (argmax N, argmax Q, or argmax Q among the well visited) for every node the search visited. In time-aware tables a state
/// seen with another time left answers for the times it was not seen with, nearest first.
#[derive(Clone, Debug)]
pub struct PolicyTable {
    time_slots: usize,
    actions: TableRows,
}

/// Two tables are equal when they hold the same moves, however they keep them.
impl PartialEq for PolicyTable {
    fn eq(&self, other: &PolicyTable) -> bool {
        self.time_slots == other.time_slots && self.filled_rows() == other.filled_rows()
    }
}

/// A table's moves, a row of time slots per product state.
#[derive(Clone, Debug)]
enum TableRows {
    /// By node key (product-state index × time slots + slot), as the search tree's dense
    /// index: the learner evaluates a table at every evaluation, and a dense row per state
    /// is several times cheaper to build and to read than a hash map.
    Dense(Vec<Option<Action>>),
    /// By product-state index, where the key space is past a dense array's (movers).
    Sparse(HashMap<usize, Box<[Option<Action>]>>),
}

/// One product state's row of a saved policy table, readable without the code. A row per
/// state with a letter per time slot, not a row per node: a 50×50 run's table was 52 MB of
/// JSON as one object per node, and is about 1 MB so.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct PolicyRow {
    pub row: usize,
    pub col: usize,
    /// Unlock progress (0 when the world has no unlock rules).
    pub progress: u32,
    pub dfa: u32,
    /// Each mover's `[row, col, waypoint index]` (absent where the world has none).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub movers: Vec<[usize; 3]>,
    /// The move in each time slot, one letter each (`u`, `r`, `d`, `l`; `.` where the
    /// table has none), trailing dots dropped. Slot k is k moves left in time-aware tables,
    /// the last standing for "this many or more"; stationary tables have one slot.
    pub moves: String,
}

/// A move's letter in [`PolicyRow::moves`].
fn move_letter(action: Option<Action>) -> char {
    match action {
        Some(Action::Up) => 'u',
        Some(Action::Right) => 'r',
        Some(Action::Down) => 'd',
        Some(Action::Left) => 'l',
        None => '.',
    }
}

/// What a letter of [`PolicyRow::moves`] says: `Err` for a letter that is none of them.
fn letter_move(letter: char) -> Result<Option<Action>, char> {
    match letter {
        'u' => Ok(Some(Action::Up)),
        'r' => Ok(Some(Action::Right)),
        'd' => Ok(Some(Action::Down)),
        'l' => Ok(Some(Action::Left)),
        '.' => Ok(None),
        other => Err(other),
    }
}

impl PolicyTable {
    pub fn from_tree(tree: &SearchTree, extraction: Extraction) -> PolicyTable {
        let pick = |stats: &super::search::NodeStats| match extraction {
            Extraction::Visits => stats.most_visited(),
            Extraction::Value => stats.best_valued(),
            Extraction::WellVisitedValue => stats.best_well_visited(),
        };
        let actions = tree.nodes().filter_map(|(key, stats)| Some((key, pick(stats)?)));
        PolicyTable::new(tree.key_space(), tree.time_slots(), actions)
    }

    /// A table of `time_slots` per product state from (state, moves left, action) rows
    /// (a planner's time-indexed plan, say).
    pub fn from_actions(
        product: &Product,
        time_slots: usize,
        rows: impl IntoIterator<Item = (ProductState, usize, Action)>,
    ) -> PolicyTable {
        let entries =
            rows.into_iter().map(|(state, remaining, a)| (node_key(product, state, remaining, time_slots), a));
        PolicyTable::new(product.states() * time_slots, time_slots, entries)
    }

    /// A table over `key_space` node keys (product states × time slots): dense where a
    /// search tree's index would be.
    fn new(key_space: usize, time_slots: usize, entries: impl IntoIterator<Item = (NodeKey, Action)>) -> PolicyTable {
        Self::laid_out(key_space, time_slots, entries, key_space > solver::MAX_TABLE_ENTRIES)
    }

    /// The same, kept in a hash map by row if `sparse`, else in a dense array.
    fn laid_out(
        key_space: usize,
        time_slots: usize,
        entries: impl IntoIterator<Item = (NodeKey, Action)>,
        sparse: bool,
    ) -> PolicyTable {
        let actions = if !sparse {
            let mut actions = vec![None; key_space];
            for (key, action) in entries {
                actions[key as usize] = Some(action);
            }
            TableRows::Dense(actions)
        } else {
            let mut rows: HashMap<usize, Box<[Option<Action>]>> = HashMap::default();
            for (key, action) in entries {
                let (index, slot) = (key as usize / time_slots, key as usize % time_slots);
                rows.entry(index).or_insert_with(|| vec![None; time_slots].into_boxed_slice())[slot] = Some(action);
            }
            TableRows::Sparse(rows)
        };
        PolicyTable { time_slots, actions }
    }

    /// The moves of the product state with dense index `index`, a slot each.
    fn row(&self, index: usize) -> Option<&[Option<Action>]> {
        match &self.actions {
            TableRows::Dense(actions) => actions.get(index * self.time_slots..(index + 1) * self.time_slots),
            TableRows::Sparse(rows) => rows.get(&index).map(|r| &r[..]),
        }
    }

    /// Every row with a move, by product-state index, in no particular order.
    fn rows_with_moves(&self) -> Box<dyn Iterator<Item = (usize, &[Option<Action>])> + '_> {
        let rows: Box<dyn Iterator<Item = (usize, &[Option<Action>])>> = match &self.actions {
            TableRows::Dense(actions) => Box::new(actions.chunks(self.time_slots).enumerate()),
            TableRows::Sparse(rows) => Box::new(rows.iter().map(|(&i, r)| (i, &r[..]))),
        };
        Box::new(rows.filter(|(_, slots)| slots.iter().any(Option::is_some)))
    }

    /// The same in index order.
    fn filled_rows(&self) -> Vec<(usize, &[Option<Action>])> {
        let mut rows: Vec<_> = self.rows_with_moves().collect();
        rows.sort_unstable_by_key(|&(i, _)| i);
        rows
    }

    /// The action for `state` with `remaining` moves left: the exact node's, else (time-aware)
    /// the nearest time the state was seen with, preferring more time left on ties.
    pub fn get(&self, product: &Product, state: ProductState, remaining: usize) -> Option<Action> {
        let key = node_key(product, state, remaining, self.time_slots) as usize;
        let slot = key % self.time_slots;
        // None for a state beyond the table (another product's), as for one never seen.
        let row = self.row(key / self.time_slots)?;
        row[slot].or_else(|| {
            (1..self.time_slots)
                .find_map(|d| row.get(slot + d).copied().flatten().or_else(|| row[slot.checked_sub(d)?]))
        })
    }

    /// How many nodes have an action (counted: only saving a run asks).
    pub fn len(&self) -> usize {
        self.rows_with_moves().map(|(_, slots)| slots.iter().flatten().count()).sum()
    }

    pub fn is_empty(&self) -> bool {
        self.rows_with_moves().next().is_none()
    }

    pub fn time_slots(&self) -> usize {
        self.time_slots
    }

    /// The table as readable rows, a row per product state with a move, sorted.
    pub fn rows(&self, product: &Product) -> Vec<PolicyRow> {
        let world = product.world();
        (self.filled_rows().into_iter())
            .map(|(index, slots)| {
                let state = product.state_at(index);
                let position = world.position(world.cell_of(state.world));
                let moves: String = slots.iter().map(|&a| move_letter(a)).collect();
                PolicyRow {
                    row: position.row,
                    col: position.col,
                    progress: world.progress_of(state.world),
                    dfa: state.dfa,
                    movers: (world.mover_states(state.world))
                        .map(|(cell, target)| {
                            let p = world.position(cell);
                            [p.row, p.col, target]
                        })
                        .collect(),
                    moves: moves.trim_end_matches('.').to_string(),
                }
            })
            .collect()
    }

    /// How many product states have a move in some slot.
    pub fn filled(&self) -> usize {
        self.rows_with_moves().count()
    }

    /// The table as one string, a letter per time slot of every product state in dense
    /// index order (`.` where it has no move): what policy.json holds in place of rows
    /// where rows would take more room (the peers' tables on worlds with people).
    pub fn letters(&self, product: &Product) -> String {
        let slots = self.time_slots;
        let mut text = String::with_capacity(product.states() * slots);
        for index in 0..product.states() {
            match self.row(index) {
                Some(row) => text.extend(row.iter().map(|&a| move_letter(a))),
                None => text.extend(std::iter::repeat_n('.', slots)),
            }
        }
        text
    }

    /// Rebuilds a table from [`PolicyTable::letters`], or says why they do not fit `product`.
    pub fn from_letters(product: &Product, time_slots: usize, letters: &str) -> Result<PolicyTable, String> {
        if time_slots == 0 {
            return Err("time_slots: 0, a table needs at least one".to_string());
        }
        let expected = product.states() * time_slots;
        let mut entries = Vec::new();
        let mut count = 0;
        for (key, letter) in letters.chars().enumerate() {
            let action =
                letter_move(letter).map_err(|c| format!("letters: `{c}` at {key}: expected u, r, d, l or ."))?;
            if let Some(action) = action.filter(|_| key < expected) {
                entries.push((key as NodeKey, action));
            }
            count += 1;
        }
        if count != expected {
            return Err(format!(
                "letters: {count}, not one per time slot ({time_slots}) of each of the {} product states",
                product.states()
            ));
        }
        Ok(PolicyTable::new(expected, time_slots, entries))
    }

    /// Rebuilds a table of `time_slots` per state from its rows, or says which row (by
    /// its index) and field do not fit `product`.
    pub fn from_rows(product: &Product, time_slots: usize, rows: &[PolicyRow]) -> Result<PolicyTable, String> {
        if time_slots == 0 {
            return Err("time_slots: 0, a table needs at least one".to_string());
        }
        let world = product.world();
        let mut actions = Vec::new();
        for (i, r) in rows.iter().enumerate() {
            let at = |field: &str, why: String| format!("rows[{i}].{field}: {why}");
            let cell = world
                .cell_at(crate::world::Position { row: r.row, col: r.col })
                .ok_or_else(|| at("row", format!("{},{} is not a cell of this case's map", r.row, r.col)))?;
            if r.dfa as usize >= product.dfa().states() {
                return Err(at("dfa", format!("{} (the automaton has {} states)", r.dfa, product.dfa().states())));
            }
            if r.moves.chars().count() > time_slots {
                return Err(at("moves", format!("more letters than the table's {time_slots} time slots")));
            }
            if r.progress >= world.progress_states() {
                return Err(at("progress", format!("{} (this world has {})", r.progress, world.progress_states())));
            }
            let movers = (r.movers.iter())
                .map(|&[row, col, target]| {
                    let cell = world.cell_at(crate::world::Position { row, col }).unwrap_or(usize::MAX);
                    (cell, target)
                })
                .collect::<Vec<_>>();
            let world_state = world.compose(cell, r.progress, &movers).map_err(|why| at("movers", why))?;
            let state = ProductState { world: world_state, dfa: r.dfa };
            for (slot, letter) in r.moves.chars().enumerate() {
                let action = letter_move(letter)
                    .map_err(|c| at("moves", format!("`{c}` at {slot}: expected u, r, d, l or .")))?;
                if let Some(action) = action {
                    actions.push((node_key(product, state, slot, time_slots), action));
                }
            }
        }
        Ok(PolicyTable::new(product.states() * time_slots, time_slots, actions))
    }
}

/// Anything that picks a move: the extracted policy, a baseline's greedy table. Evaluation,
/// sampling and playback take any of them.
pub trait Policy<'a> {
    /// The product the policy plays on.
    fn product(&self) -> &'a Product;
    /// The move in `state` with `remaining` moves left.
    fn action(&mut self, state: ProductState, remaining: usize) -> Result<Action, NetworkError>;
    /// The moves for many (state, moves left) at once, in order, the same as one
    /// [`Policy::action`] each (the default); a network's policy answers what it has not
    /// answered before in one forward pass.
    fn actions(&mut self, queries: &[(ProductState, usize)]) -> Result<Vec<Action>, NetworkError> {
        queries.iter().map(|&(state, remaining)| self.action(state, remaining)).collect()
    }
}

/// A stationary policy: one move per product state, whatever the time left (what the
/// baselines learn). States it was not given play `Up`, the greedy choice among equal values.
#[derive(Clone, Debug)]
pub struct StationaryPolicy<'a> {
    product: &'a Product,
    /// By product-state index.
    actions: Vec<Action>,
}

impl<'a> StationaryPolicy<'a> {
    /// `actions[index]` is the move in the product state of dense index `index`.
    pub fn new(product: &'a Product, actions: Vec<Action>) -> StationaryPolicy<'a> {
        assert_eq!(actions.len(), product.states(), "one action per product state");
        StationaryPolicy { product, actions }
    }

    /// The policy as a table (time_slots 1), for saving: a row for every state a run can be
    /// in that `keep` picks (the tabular peers keep the states they have values for; the
    /// table plays `Up` elsewhere, as this policy does among equal values).
    pub fn table(&self, semantics: Semantics, keep: impl Fn(usize) -> bool) -> PolicyTable {
        let world = self.product.world();
        let actions = (0..self.product.states())
            .filter(|&i| {
                let state = self.product.state_at(i);
                keep(i)
                    && !world.is_wall(world.cell_of(state.world))
                    && self.product.status(state, semantics) == Status::Running
            })
            .map(|i| (i as NodeKey, self.actions[i]));
        PolicyTable::new(self.product.states(), 1, actions)
    }
}

impl<'a> Policy<'a> for StationaryPolicy<'a> {
    fn product(&self) -> &'a Product {
        self.product
    }

    fn action(&mut self, state: ProductState, _remaining: usize) -> Result<Action, NetworkError> {
        Ok(self.actions[self.product.index(state)])
    }
}

/// A saved table played as it is: a baseline's stationary table or a planner's
/// time-indexed one. States it has no row for play `Up`, as a stationary policy's do.
pub struct TablePolicy<'a> {
    product: &'a Product,
    table: &'a PolicyTable,
}

impl<'a> TablePolicy<'a> {
    pub fn new(product: &'a Product, table: &'a PolicyTable) -> TablePolicy<'a> {
        TablePolicy { product, table }
    }
}

impl<'a> Policy<'a> for TablePolicy<'a> {
    fn product(&self) -> &'a Product {
        self.product
    }

    fn action(&mut self, state: ProductState, remaining: usize) -> Result<Action, NetworkError> {
        Ok(self.table.get(self.product, state, remaining).unwrap_or(Action::Up))
    }
}

/// The policy read off the search statistics, with the network as fallback.
pub struct ExtractedPolicy<'a> {
    table: &'a PolicyTable,
    /// The network, asked on the time scale of the horizon the tree was built for.
    network: Predictor<'a>,
    fallback: HashMap<u64, Action>,
}

impl<'a> ExtractedPolicy<'a> {
    pub fn new(
        table: &'a PolicyTable,
        net: &'a PolicyValueNet,
        encoder: &'a Encoder,
        product: &'a Product,
        train_horizon: usize,
    ) -> Self {
        ExtractedPolicy {
            table,
            network: Predictor::new(net, encoder, product, train_horizon),
            fallback: HashMap::default(),
        }
    }
}

impl ExtractedPolicy<'_> {
    /// The move the table or an earlier answer of the network gives, if any.
    fn known(&self, state: ProductState, remaining: usize) -> Option<Action> {
        let product = self.network.product();
        self.table
            .get(product, state, remaining)
            .or_else(|| self.fallback.get(&(product.index(state) as NodeKey)).copied())
    }
}

impl<'a> Policy<'a> for ExtractedPolicy<'a> {
    fn product(&self) -> &'a Product {
        self.network.product()
    }

    fn action(&mut self, state: ProductState, remaining: usize) -> Result<Action, NetworkError> {
        // The exact evaluation asks one state at a time, mostly known ones.
        match self.known(state, remaining) {
            Some(action) => Ok(action),
            None => Ok(self.actions(&[(state, remaining)])?[0]),
        }
    }

    fn actions(&mut self, queries: &[(ProductState, usize)]) -> Result<Vec<Action>, NetworkError> {
        let product = self.network.product();
        // The network decides once per product state, as if the whole horizon were left, so
        // that the answer does not depend on the order of the questions.
        let full = self.network.horizon().saturating_sub(1);
        let mut seen = rustc_hash::FxHashSet::default();
        let mut asked: Vec<(ProductState, usize)> = Vec::new();
        for &(state, remaining) in queries {
            if self.known(state, remaining).is_none() && seen.insert(product.index(state)) {
                asked.push((state, full));
            }
        }
        if !asked.is_empty() {
            let answers = greedy_moves(&mut self.network, &asked)?;
            for (&(state, _), action) in asked.iter().zip(answers) {
                self.fallback.insert(product.index(state) as NodeKey, action);
            }
        }
        Ok(queries
            .iter()
            .map(|&(state, remaining)| self.known(state, remaining).expect("every state asked is answered above"))
            .collect())
    }
}

/// The network's most probable move in each (state, moves left) of `queries`; ties go to
/// the first action.
fn greedy_moves(network: &mut Predictor, queries: &[(ProductState, usize)]) -> Result<Vec<Action>, NetworkError> {
    Ok(network.predict_all(queries)?.iter().map(|prediction| Action::first_best(&prediction.policy)).collect())
}

/// Queries the network is asked at once by [`network_greedy`].
const GREEDY_BATCH: usize = 256;

/// The multiplications past which [`network_greedy`] declines for the paper's network, asked
/// through its [`RobotSweep`](crate::network::RobotSweep): a full pass per context and time
/// left, a few thousand multiplications per query (about a minute on this machine). A network
/// that answers every cell at once is asked once per context.
pub const NETWORK_GREEDY_MAX_WORK: usize = 1 << 36;

/// The network's own policy, with no search and no table: in every product state, with
/// every number of moves up to `horizon` left (once per state for a network without time),
/// its most probable move. Scored beside the extracted policy, it measures what the network
/// learned on its own. `None` when that takes more than [`NETWORK_GREEDY_MAX_WORK`].
pub fn network_greedy(
    product: &Product,
    net: &PolicyValueNet,
    encoder: &Encoder,
    horizon: usize,
    train_horizon: usize,
) -> Result<Option<PolicyTable>, NetworkError> {
    let world = product.world();
    let times = if net.reads_time() { horizon.max(1) } else { 1 };
    let occupied: Vec<ProductState> =
        (0..product.states()).map(|i| product.state_at(i)).filter(|s| !world.is_wall(world.cell_of(s.world))).collect();
    let mut network = Predictor::new(net, encoder, product, train_horizon);
    if network.batch_work(&occupied, times)?.is_some_and(|work| work > NETWORK_GREEDY_MAX_WORK) {
        return Ok(None);
    }
    // Without time the moves left are not read: ask once, as the fallback does.
    let full = train_horizon.saturating_sub(1);
    // Time by time: the paper's network keeps one robot-free map per context and time left.
    let queries: Vec<(ProductState, usize)> =
        (0..times).flat_map(|r| occupied.iter().map(move |&s| (s, if times > 1 { r } else { full }))).collect();
    let mut rows = Vec::with_capacity(queries.len());
    for batch in queries.chunks(GREEDY_BATCH) {
        let moves = greedy_moves(&mut network, batch)?;
        rows.extend(batch.iter().zip(moves).map(|(&(state, remaining), action)| (state, remaining, action)));
    }
    Ok(Some(PolicyTable::from_actions(product, times, rows)))
}

/// The search constants of the online mode: the paper's code tests with c = 0.1 and τ = 0.05.
pub fn online_config(trained: &SearchConfig) -> SearchConfig {
    SearchConfig { c_puct: 0.1, c_growth: 1.0, temperature: 0.05, ..trained.clone() }
}

/// The online mode of Alg. 1: sampled runs that search at every step (with a copy of the
/// trained statistics, which keep growing over the runs) and play the step's policy.
/// Returns the fraction of `runs` runs, from uniformly random starts among `starts`, that
/// succeed.
#[allow(clippy::too_many_arguments)]
pub fn evaluate_online(
    product: &Product,
    horizon: usize,
    semantics: Semantics,
    config: &TrainingConfig,
    tree: &SearchTree,
    net: &PolicyValueNet,
    starts: &[CellIndex],
    runs: usize,
    seed: u64,
) -> Result<f64, NetworkError> {
    if starts.is_empty() || runs == 0 {
        return Ok(0.0);
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut generator = EpisodeGenerator::resume(
        product,
        horizon,
        semantics,
        online_config(&config.search),
        config.network.task,
        tree.clone(),
        seed,
    );
    let mut successes = 0;
    for _ in 0..runs {
        let start = starts[rng.random_range(0..starts.len())];
        successes += usize::from(generator.run(start, net)?.success);
    }
    Ok(successes as f64 / runs as f64)
}

/// Exact success probability of `policy` at `horizon` from each of `starts`.
pub fn evaluate_exact<'a>(
    policy: &mut (impl Policy<'a> + ?Sized),
    horizon: usize,
    semantics: Semantics,
    starts: &[CellIndex],
) -> Result<solver::StartValues, NetworkError> {
    let product = policy.product();
    let mut error = None;
    let values = solver::evaluate(product, horizon, semantics, starts, &mut |t, state| match policy
        .action(state, horizon - 1 - t)
    {
        Ok(a) => a,
        Err(e) => {
            error.get_or_insert(e);
            Action::Up
        }
    });
    match error {
        Some(e) => Err(e),
        None => Ok(values),
    }
}

/// Sampled runs played side by side by [`evaluate_sampled`]: a network's policy answers
/// each step of all of them in one forward pass instead of one pass per run and step.
const LOCKSTEP_RUNS: usize = 256;

/// The fraction of `runs` sampled runs, from uniformly random starts among `starts`, that
/// succeed. The runs are played [`LOCKSTEP_RUNS`] at a time, a step of each in turn.
pub fn evaluate_sampled<'a>(
    policy: &mut (impl Policy<'a> + ?Sized),
    horizon: usize,
    semantics: Semantics,
    starts: &[CellIndex],
    runs: usize,
    rng: &mut impl Rng,
) -> Result<f64, NetworkError> {
    if starts.is_empty() || runs == 0 {
        return Ok(0.0);
    }
    let product = policy.product();
    let mut successes = 0;
    for first in (0..runs).step_by(LOCKSTEP_RUNS) {
        let mut live: Vec<ProductState> = (first..runs.min(first + LOCKSTEP_RUNS))
            .map(|_| product.sample_start(starts[rng.random_range(0..starts.len())], rng))
            .collect();
        // Every live run has visited `visited` states.
        for visited in 1.. {
            live.retain(|&state| match product.run_outcome(state, semantics, horizon.saturating_sub(visited)) {
                Some(success) => {
                    successes += usize::from(success);
                    false
                }
                None => true,
            });
            if live.is_empty() {
                break;
            }
            let queries: Vec<(ProductState, usize)> = live.iter().map(|&s| (s, horizon - visited)).collect();
            for (state, action) in live.iter_mut().zip(policy.actions(&queries)?) {
                *state = product.advance(*state, product.world().sample(state.world, action, rng));
            }
        }
    }
    Ok(successes as f64 / runs as f64)
}

/// One sampled run of a policy: the product states visited (the start first), the moves
/// made, and whether it succeeded.
#[derive(Clone, Debug, PartialEq)]
pub struct Rollout {
    pub states: Vec<ProductState>,
    pub actions: Vec<Action>,
    pub success: bool,
}

/// Plays `policy` once from `start` for at most `horizon` states, with the world's sampler.
pub fn rollout<'a>(
    policy: &mut (impl Policy<'a> + ?Sized),
    horizon: usize,
    semantics: Semantics,
    start: CellIndex,
    rng: &mut impl Rng,
) -> Result<Rollout, NetworkError> {
    let product = policy.product();
    let mut state = product.sample_start(start, rng);
    let (mut states, mut actions) = (vec![state], Vec::new());
    let success = loop {
        if let Some(success) = product.run_outcome(state, semantics, horizon.saturating_sub(states.len())) {
            break success;
        }
        let action = policy.action(state, horizon - states.len())?;
        state = product.advance(state, product.world().sample(state.world, action, rng));
        actions.push(action);
        states.push(state);
    };
    Ok(Rollout { states, actions, success })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ltlf::parse;
    use crate::transfer::greedy_success;
    use crate::world::{CellSpec, World};

    fn corridor() -> Product {
        let mut cells = vec![CellSpec::default(); 3];
        cells[2].labels = vec![0];
        let world = World::new(1, 3, cells, vec!["g".into()], vec![], 1.0, vec![0]);
        Product::new(world, &parse("F g").unwrap()).unwrap()
    }

    /// policy.json's letters (a move per slot of every state) hold what its rows do.
    #[test]
    fn a_table_round_trips_through_its_letters_and_bad_letters_are_refused() {
        let p = corridor();
        let state = p.start(0);
        let actions = [(node_key(&p, state, 2, 10), Action::Right), (node_key(&p, p.start(1), 7, 10), Action::Left)];
        for sparse in [false, true] {
            let table = PolicyTable::laid_out(p.states() * 10, 10, actions, sparse);
            let letters = table.letters(&p);
            assert_eq!(letters.len(), p.states() * 10);
            assert_eq!(letters.matches(['r', 'l']).count(), 2);
            assert_eq!(PolicyTable::from_letters(&p, 10, &letters), Ok(table));
        }
        let short = PolicyTable::from_letters(&p, 10, "r..").unwrap_err();
        assert!(short.contains("not one per time slot"), "{short}");
        let bad = PolicyTable::from_letters(&p, 1, &"x".repeat(p.states())).unwrap_err();
        assert!(bad.contains("`x` at 0"), "{bad}");
    }

    #[test]
    fn table_round_trips_through_entries_and_answers_for_the_nearest_time() {
        let p = corridor();
        let state = p.start(0);
        let actions = [(node_key(&p, state, 2, 10), Action::Right), (node_key(&p, state, 7, 10), Action::Left)];
        let sparse = PolicyTable::laid_out(p.states() * 10, 10, actions, true);
        assert!(matches!(sparse.actions, TableRows::Sparse(_)));
        for table in [PolicyTable::new(p.states() * 10, 10, actions), sparse] {
            assert_eq!(table.get(&p, state, 2), Some(Action::Right));
            assert_eq!(table.get(&p, state, 4), Some(Action::Right), "2 is nearer than 7");
            assert_eq!(table.get(&p, state, 9), Some(Action::Left));
            assert_eq!(table.get(&p, p.start(1), 2), None, "a state never seen");
            assert_eq!((table.len(), table.rows(&p).len()), (2, 1));
            assert_eq!(PolicyTable::from_rows(&p, 10, &table.rows(&p)), Ok(table), "dense or not, the same moves");
        }
        let table = PolicyTable::new(p.states() * 10, 10, actions);
        assert_eq!(table.get(&p, state, 2), Some(Action::Right));
        assert_eq!(table.get(&p, state, 4), Some(Action::Right), "2 is nearer than 7");
        assert_eq!(table.get(&p, state, 6), Some(Action::Left));
        assert_eq!(table.get(&p, state, 9), Some(Action::Left));
        assert_eq!(table.get(&p, p.start(1), 2), None, "a state never seen");
        let rows = table.rows(&p);
        assert_eq!(rows.len(), 1, "one row per state");
        assert_eq!(rows[0].moves, "..r....l", "slots 2 and 7, trailing dots dropped");
        assert_eq!(PolicyTable::from_rows(&p, 10, &rows), Ok(table));
        let bad = PolicyRow { row: 5, ..rows[0].clone() };
        assert!(PolicyTable::from_rows(&p, 10, &[bad]).unwrap_err().starts_with("rows[0].row: 5,"));
        let bad = PolicyRow { moves: "..x".into(), ..rows[0].clone() };
        assert!(PolicyTable::from_rows(&p, 10, &[bad]).unwrap_err().contains("`x` at 2"));
        assert!(PolicyTable::from_rows(&p, 4, &rows).unwrap_err().starts_with("rows[0].moves: more letters"));
        assert!(PolicyTable::from_rows(&p, 0, &rows).is_err(), "no time slots");
        let tie = [(node_key(&p, state, 2, 10), Action::Right), (node_key(&p, state, 6, 10), Action::Down)];
        let tie = PolicyTable::new(p.states() * 10, 10, tie);
        assert_eq!(tie.get(&p, state, 4), Some(Action::Down), "a tie goes to more time left");
        assert_eq!(tie.get(&p, state, 0), Some(Action::Right));
    }

    /// Guards the work limit of the network alone: weighed as the robot sweep asks (a full
    /// pass per context), the paper network's greedy policy on a generated 25×25 warehouse
    /// at its horizon is within it; counted as a full pass per query, it was over, and the
    /// scale suite printed "—" for every 25×25 world.
    #[test]
    fn the_paper_networks_greedy_policy_is_found_on_a_25_by_25_world() {
        use crate::generate::{Family, GenerateSpec, generate};
        let case = generate(&GenerateSpec::new(Family::Warehouse, 25, 0)).unwrap().case;
        let product = Product::new(case.world.clone(), &case.formula).unwrap();
        let encoder = Encoder::new(&product, true, crate::encoding::TaskEncoding::Atoms);
        let net = PolicyValueNet::new(encoder.shape(), &crate::network::NetworkConfig::default(), 0).unwrap();
        let (world, times) = (product.world(), case.horizon);
        let occupied = (0..product.states()).filter(|&i| !world.is_wall(world.cell_of(product.state_at(i).world)));
        assert!(occupied.count() * times * world.rows() * world.cols() > 1 << 27, "the old limit declined it");
        let table = network_greedy(&product, &net, &encoder, times, times).unwrap().expect("within the limit");
        assert!(table.filled() > 0);
    }

    /// Guards `search.mover_sight` through a saved table: a move learned with a person far
    /// away answers wherever far that person is, one learned with a person beside the robot
    /// only there, and policy.json's rows (which list the far person where the keys put it)
    /// load back to the same table.
    #[test]
    fn a_table_keyed_through_a_mover_sight_answers_wherever_far_movers_are() {
        use crate::world::{Motion, Mover};
        let mut cells = vec![CellSpec::default(); 9];
        cells[8].labels = vec![0];
        let walker = Mover { label: 1, starts: vec![0], motion: Motion::RandomWalk { stay: 0.5 } };
        let world = World::new(1, 9, cells, vec!["g".into(), "person".into()], vec![], 0.8, vec![0])
            .with_movers(vec![walker])
            .unwrap();
        let p = Product::new(world, &parse("F g & G !person").unwrap()).unwrap().with_mover_sight(Some(2));
        let at = |robot: usize, person: usize| {
            let world = p.world().compose(robot, 0, &[(person, 0)]).unwrap();
            ProductState { world, dfa: p.start(robot).dfa }
        };
        let learned = [(node_key(&p, at(4, 0), 3, 10), Action::Right), (node_key(&p, at(4, 5), 3, 10), Action::Left)];
        let table = PolicyTable::new(p.states() * 10, 10, learned);
        for far in [0, 1, 7, 8] {
            assert_eq!(table.get(&p, at(4, far), 3), Some(Action::Right), "the person on {far}: far");
        }
        assert_eq!(table.get(&p, at(4, 5), 3), Some(Action::Left));
        assert_eq!(table.get(&p, at(4, 6), 3), None, "a person near, elsewhere: another state");
        let loaded = PolicyTable::from_rows(&p, 10, &table.rows(&p)).unwrap();
        assert_eq!(loaded, table);
        assert_eq!(loaded.get(&p, at(4, 8), 3), Some(Action::Right));
        let blind = Product::new(p.world().clone(), &parse("F g & G !person").unwrap()).unwrap();
        assert_ne!(node_key(&blind, at(4, 0), 3, 10), node_key(&blind, at(4, 8), 3, 10), "without a sight");
    }

    /// The network's own policy, asked in batches, plays what the extracted policy's
    /// fallback plays one state at a time, which asks with the whole horizon left; a
    /// time-aware network is asked with every number of moves left.
    #[test]
    fn the_network_alone_plays_the_extracted_policys_fallback_at_each_time() {
        let mut cells = vec![CellSpec::default(); 12];
        cells[11].labels = vec![0];
        cells[5].wall = true;
        let world = World::new(3, 4, cells, vec!["g".into()], vec![], 0.8, vec![0, 4]);
        let product = Product::new(world, &parse("F g").unwrap()).unwrap();
        for time_aware in [false, true] {
            let encoder = Encoder::new(&product, time_aware, crate::encoding::TaskEncoding::Atoms);
            let net = PolicyValueNet::new(encoder.shape(), &crate::network::NetworkConfig::default(), 3).unwrap();
            let empty = PolicyTable::new(product.states() * 8, 8, std::iter::empty());
            let mut fallback = ExtractedPolicy::new(&empty, &net, &encoder, &product, 8);
            let alone = network_greedy(&product, &net, &encoder, 8, 8).unwrap().expect("small enough");
            assert_eq!(alone.time_slots(), if time_aware { 8 } else { 1 });
            for i in 0..product.states() {
                let state = product.state_at(i);
                if product.world().is_wall(product.world().cell_of(state.world)) {
                    continue;
                }
                let whole = fallback.action(state, 0).unwrap();
                assert_eq!(alone.get(&product, state, 7), Some(whole), "state {i}, the whole horizon left");
                for remaining in 0..8 {
                    let mut network = Predictor::new(&net, &encoder, &product, 8);
                    let asked = greedy_moves(&mut network, &[(state, remaining)]).unwrap()[0];
                    let expected = if time_aware { asked } else { whole };
                    assert_eq!(alone.get(&product, state, remaining), Some(expected), "state {i}, {remaining} left");
                }
            }
        }
    }

    /// Guards the prior of the effect planes: before any training, a value-iteration
    /// network reading them heads for what the automaton needs and around what it forbids,
    /// on generated worlds of every family (its weights have never seen a map).
    #[test]
    fn an_untrained_value_iteration_network_on_the_effect_planes_plays_unseen_worlds() {
        use crate::encoding::TaskEncoding;
        use crate::generate::{Family, GenerateSpec, generate};
        use crate::network::{Architecture, NetworkConfig};
        let config = NetworkConfig { architecture: Architecture::ValueIteration, ..NetworkConfig::default() };
        for family in [Family::Warehouse, Family::Rooms, Family::Maze] {
            let generated = generate(&GenerateSpec::new(family, 12, 5)).unwrap();
            let case = &generated.case;
            for (slip, at_least) in [(1.0, 1.0), (0.8, 0.75)] {
                let product = Product::new(case.world.clone().with_slip(slip), &case.formula).unwrap();
                let encoder = Encoder::new(&product, false, TaskEncoding::Effects);
                let net = PolicyValueNet::new(encoder.shape(), &config, 0).unwrap();
                let optimum = solver::solve(&product, case.horizon, case.semantics).start_values(&product);
                let network = (&net, &encoder, case.horizon);
                let alone = greedy_success(&product, network, case.horizon, case.semantics, &optimum).unwrap().unwrap();
                let ratio = alone / optimum.mean_over_valid();
                assert!(ratio >= at_least - 1e-9, "{} at p = {slip}: {ratio:.3} of the optimum", generated.name);
            }
        }
    }

    /// The network alone scored by sampling (where the exact evaluation cannot be) agrees
    /// with its exact score: on a generated world with a person walking at random, the
    /// exact figure lies in the sampled one's 95% interval. The untrained plan reads the
    /// person as a rejecting cell where it stands, and does better than nothing there.
    #[test]
    fn the_network_alone_sampled_agrees_with_its_exact_score_among_people() {
        use crate::encoding::TaskEncoding;
        use crate::generate::{Family, GenerateSpec, generate};
        use crate::network::{Architecture, NetworkConfig};
        use crate::transfer::greedy_sampled;
        let generated = generate(&GenerateSpec { movers: 1, ..GenerateSpec::new(Family::Rooms, 8, 2) }).unwrap();
        let case = &generated.case;
        let product = Product::of_case(case).unwrap();
        let encoder = Encoder::new(&product, false, TaskEncoding::Effects);
        let config = NetworkConfig { architecture: Architecture::ValueIteration, ..NetworkConfig::default() };
        let net = PolicyValueNet::new(encoder.shape(), &config, 0).unwrap();
        let optimum = solver::solve(&product, case.horizon, case.semantics).start_values(&product);
        let network = (&net, &encoder, case.horizon);
        let exact = greedy_success(&product, network, case.horizon, case.semantics, &optimum).unwrap().unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let (sampled, scoring) =
            greedy_sampled(&product, network, case.horizon, case.semantics, &optimum.valid(), &mut rng).unwrap();
        let (low, high) = scoring.interval().expect("a sampled score");
        assert!(low <= exact && exact <= high, "exact {exact} in [{low}, {high}] (sampled {sampled})");
        assert!(exact > 0.3 * optimum.mean_over_valid(), "{exact} of {}", optimum.mean_over_valid());
    }

    /// Guards the plan's own policy on the effect planes: trained on the solver's moves
    /// and values, a learned readout (a bias per move, the moves' values mixed) took the
    /// network alone on this maze from 0.85 of the optimum to 0.61 in 800 steps.
    #[test]
    fn training_on_the_solvers_moves_does_not_unlearn_the_plan() {
        use crate::encoding::TaskEncoding;
        use crate::generate::{Family, GenerateSpec, generate};
        use crate::network::{Architecture, Example, NetworkConfig};
        let generated = generate(&GenerateSpec::new(Family::Maze, 12, 3)).unwrap();
        let case = &generated.case;
        let (product, horizon) = (Product::new(case.world.clone(), &case.formula).unwrap(), case.horizon);
        let encoder = Encoder::new(&product, true, TaskEncoding::Effects);
        let config =
            NetworkConfig { architecture: Architecture::ValueIteration, learning_rate: 1e-3, ..Default::default() };
        let mut net = PolicyValueNet::new(encoder.shape(), &config, 0).unwrap();
        let solution = solver::solve(&product, horizon, case.semantics);
        let optimum = solution.start_values(&product);
        let alone = |net: &PolicyValueNet| {
            let success = greedy_success(&product, (net, &encoder, horizon), horizon, case.semantics, &optimum);
            success.unwrap().unwrap() / optimum.mean_over_valid()
        };
        let world = product.world();
        let examples: Vec<Example> = (0..product.states())
            .map(|i| product.state_at(i))
            .filter(|s| !world.is_wall(world.cell_of(s.world)) && product.status(*s, case.semantics) == Status::Running)
            .filter_map(|s| {
                let action = solution.action(&product, 0, s)?;
                let mut input = vec![0.0; encoder.shape().len()];
                encoder.encode(&product, s, (horizon - 1, horizon), &mut input);
                let mut policy = [0.0; 4];
                policy[action as usize] = 1.0;
                Some(Example { input, policy, reward: solution.value(&product, 0, s) as f32 })
            })
            .collect();
        let before = alone(&net);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        for _ in 0..800 {
            let batch: Vec<&Example> = (0..512).map(|_| &examples[rng.random_range(0..examples.len())]).collect();
            net.train_step(&batch).unwrap();
        }
        let after = alone(&net);
        assert!(after >= before - 0.01, "the network alone from {before:.3} to {after:.3} of the optimum");
    }
}
