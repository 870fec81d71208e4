//! Grid worlds: cells, walls, traps, labels, slippery moves, and label unlocks.
//!
//! The robot moves up, right, down or left. The intended move happens with probability
//! `slip` (the paper's p); otherwise it goes to one of the two perpendicular directions,
//! `(1 − slip)/2` each, never backwards. A move into the border or a wall leaves the robot
//! where it is; a trap keeps it forever.
//!
//! A world state is a cell plus the progress of every [`Unlock`] rule, such as the craft
//! world's bridge: water counts as bridge once wood and iron have been visited, in either
//! order, followed by the factory — from that moment on, never retroactively — plus the
//! state of every [`Mover`] (a person walking at random, a guard on patrol), whose label
//! holds wherever it stands.
//!
//! [`World::transition`] is the ground-truth model and is for the exact solver and
//! evaluation only; learning code sees the world through [`World::sample`].

mod file;
mod mover;
mod sampled;
mod sight;

pub use file::{
    Case, CaseError, DEFAULT_STAY, DEFAULT_STEP, MAX_CASE_BYTES, MAX_HORIZON, MAX_MAP_CELLS, MAX_PROGRESS_STATES,
    MAX_WORLD_STATES, PaperReference, horizon_in_range,
};
pub use mover::{Motion, Mover, MoverError};
pub(crate) use sampled::SampledModel;
pub use sight::MoverSight;

use rand::Rng;
use std::fmt;

/// Index of a cell, row-major.
pub type CellIndex = usize;
/// Dense index of a world state: `movers * cells * progress_states + cell * progress_states +
/// progress`, where `movers` packs every mover's state (see [`World::mover_states`]).
pub type WorldState = u32;

/// A grid position, row 0 at the top.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Position {
    pub row: usize,
    pub col: usize,
}

impl fmt::Display for Position {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{},{}", self.row, self.col)
    }
}

/// The robot's four moves, in the order the network's policy head uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Action {
    Up = 0,
    Right = 1,
    Down = 2,
    Left = 3,
}

impl Action {
    pub const ALL: [Action; 4] = [Action::Up, Action::Right, Action::Down, Action::Left];

    /// The move of highest value among `values` (by [`Action::ALL`]'s order), the first of
    /// equals: the one greedy choice that tables, Q networks and policy heads all make.
    pub fn first_best<T: PartialOrd>(values: &[T]) -> Action {
        assert_eq!(values.len(), 4, "a value per move");
        Action::ALL[(1..4).fold(0, |best, a| if values[a] > values[best] { a } else { best })]
    }

    /// The action with this index in [`Action::ALL`].
    pub fn from_index(index: usize) -> Option<Action> {
        Action::ALL.get(index).copied()
    }

    /// The two perpendicular directions a slip can take.
    pub fn perpendicular(self) -> [Action; 2] {
        match self {
            Action::Up | Action::Down => [Action::Left, Action::Right],
            Action::Left | Action::Right => [Action::Up, Action::Down],
        }
    }

    /// (rows, columns) the move goes by.
    pub(crate) fn offset(self) -> (isize, isize) {
        match self {
            Action::Up => (-1, 0),
            Action::Right => (0, 1),
            Action::Down => (1, 0),
            Action::Left => (0, -1),
        }
    }
}

/// A rule that adds `label` to every cell carrying `on`, once all of `after` have been
/// visited (in any order) and then `then` has been visited.
#[derive(Clone, Debug, PartialEq)]
pub struct Unlock {
    /// Label ids into [`World::labels`].
    pub label: usize,
    pub on: usize,
    pub after: Vec<usize>,
    pub then: usize,
}

impl Unlock {
    /// Progress values run 0..=built: a bit per `after` label seen, then `built`.
    fn built(&self) -> u32 {
        1 << self.after.len()
    }

    fn advance(&self, value: u32, labels: u64) -> u32 {
        let all_seen = self.built() - 1;
        if value == self.built() || (value == all_seen && labels >> self.then & 1 == 1) {
            return self.built();
        }
        self.after.iter().enumerate().fold(
            value,
            |v, (bit, &label)| {
                if labels >> label & 1 == 1 { v | 1 << bit } else { v }
            },
        )
    }
}

#[derive(Clone, Debug, PartialEq)]
struct Cell {
    wall: bool,
    trap: bool,
    /// Bitmask over [`World::labels`].
    labels: u64,
}

/// A labeled grid MDP. Built from a case file ([`Case`]) or [`World::new`].
#[derive(Clone, Debug, PartialEq)]
pub struct World {
    rows: usize,
    cols: usize,
    cells: Vec<Cell>,
    labels: Vec<String>,
    unlocks: Vec<Unlock>,
    slip: f64,
    starts: Vec<CellIndex>,
    progress_states: u32,
    movers: Vec<Mover>,
    /// Per mover, a patrol's steps to each waypoint from every cell (empty for a random walk).
    mover_distances: Vec<Vec<Vec<u32>>>,
    /// The cells a mover may stand on (not walls), and each cell's index among them.
    free: Vec<CellIndex>,
    free_index: Vec<u32>,
}

/// One cell's description for [`World::new`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CellSpec {
    pub wall: bool,
    pub trap: bool,
    pub labels: Vec<usize>,
}

impl World {
    /// A world from its parts; `cells` is row-major, labels are ids into `labels`.
    /// `starts` are the candidate start cells. Callers validate (see [`Case`]).
    pub fn new(
        rows: usize,
        cols: usize,
        cells: Vec<CellSpec>,
        labels: Vec<String>,
        unlocks: Vec<Unlock>,
        slip: f64,
        starts: Vec<CellIndex>,
    ) -> World {
        assert_eq!(cells.len(), rows * cols, "one CellSpec per cell");
        let cells: Vec<Cell> = cells
            .into_iter()
            .map(|c| Cell { wall: c.wall, trap: c.trap, labels: c.labels.iter().fold(0, |m, &l| m | 1 << l) })
            .collect();
        let progress_states = unlocks.iter().map(|u| u.built() + 1).product();
        let free: Vec<CellIndex> = (0..cells.len()).filter(|&c| !cells[c].wall).collect();
        let mut free_index = vec![u32::MAX; cells.len()];
        for (i, &c) in free.iter().enumerate() {
            free_index[c] = i as u32;
        }
        World {
            rows,
            cols,
            cells,
            labels,
            unlocks,
            slip,
            starts,
            progress_states,
            movers: Vec::new(),
            mover_distances: Vec::new(),
            free,
            free_index,
        }
    }

    /// The same world with `movers` walking it (their labels are ids into [`World::labels`]),
    /// or the first mover (by index) that cannot, and why. Refuses a world whose states
    /// would number more than [`MAX_WORLD_STATES`].
    pub fn with_movers(mut self, movers: Vec<Mover>) -> Result<World, (usize, MoverError)> {
        let mut states = self.base_states() as u64;
        for (i, mover) in movers.iter().enumerate() {
            let distances = mover::check(&self, mover).map_err(|e| (i, e))?;
            self.mover_distances.push(distances);
            states = states.saturating_mul((self.free.len() * mover.targets()) as u64);
            if states > MAX_WORLD_STATES {
                return Err((i, MoverError::TooManyStates { states, max: MAX_WORLD_STATES }));
            }
        }
        self.movers = movers;
        Ok(self)
    }

    pub fn movers(&self) -> &[Mover] {
        &self.movers
    }

    /// States of the robot alone: cells × unlock progress values, the low part of a world state.
    pub(crate) fn base_states(&self) -> u32 {
        self.cells.len() as u32 * self.progress_states
    }

    /// Number of states mover `i` can be in (its cell among the free cells, its waypoint).
    pub(crate) fn mover_radix(&self, i: usize) -> u32 {
        (self.free.len() * self.movers[i].targets()) as u32
    }

    /// Each mover's (cell, waypoint index) in a state.
    pub fn mover_states(&self, state: WorldState) -> impl Iterator<Item = (CellIndex, usize)> + '_ {
        let mut rest = state / self.base_states();
        self.movers.iter().enumerate().map(move |(i, m)| {
            let radix = self.mover_radix(i);
            let local = rest % radix;
            rest /= radix;
            let targets = m.targets() as u32;
            (self.free[(local / targets) as usize], (local % targets) as usize)
        })
    }

    /// The packed movers' part of a world state from each mover's (cell, waypoint index).
    fn pack_movers(&self, movers: impl Iterator<Item = (CellIndex, usize)>) -> u32 {
        let (mut code, mut scale) = (0, 1);
        for (i, (cell, target)) in movers.enumerate() {
            code += (self.free_index[cell] * self.movers[i].targets() as u32 + target as u32) * scale;
            scale *= self.mover_radix(i);
        }
        code * self.base_states()
    }

    /// The world state of the robot on `cell` with unlock progress `progress` and each
    /// mover at its (cell, waypoint index), or why there is none.
    pub fn compose(&self, cell: CellIndex, progress: u32, movers: &[(CellIndex, usize)]) -> Result<WorldState, String> {
        if progress >= self.progress_states {
            return Err(format!("progress {progress}: this world has {}", self.progress_states));
        }
        if movers.len() != self.movers.len() {
            return Err(format!("{} movers given; this world has {}", movers.len(), self.movers.len()));
        }
        for (i, &(at, target)) in movers.iter().enumerate() {
            if at >= self.cells.len() {
                return Err(format!("mover {i}: not a cell of this map"));
            }
            if self.cells[at].wall {
                return Err(format!("mover {i}: {} is a wall", self.position(at)));
            }
            if target >= self.movers[i].targets() {
                return Err(format!("mover {i}: waypoint {target} (it has {})", self.movers[i].targets()));
            }
        }
        Ok(self.pack_movers(movers.iter().copied()) + self.state(cell, progress))
    }

    /// Moves between two cells with no wall in the way (Manhattan distance).
    pub fn moves_apart(&self, a: CellIndex, b: CellIndex) -> usize {
        let (a, b) = (self.position(a), self.position(b));
        a.row.abs_diff(b.row) + a.col.abs_diff(b.col)
    }

    /// `state` with the robot on `cell` instead, progress and movers kept: what the robot
    /// would read there now.
    pub fn with_robot_on(&self, state: WorldState, cell: CellIndex) -> WorldState {
        state - state % self.base_states() + self.state(cell, self.progress_of(state))
    }

    pub fn rows(&self) -> usize {
        self.rows
    }

    pub fn cols(&self) -> usize {
        self.cols
    }

    pub fn cells(&self) -> usize {
        self.cells.len()
    }

    /// Every label a cell can carry, including unlocked ones; label ids index this list.
    pub fn labels(&self) -> &[String] {
        &self.labels
    }

    pub fn unlocks(&self) -> &[Unlock] {
        &self.unlocks
    }

    /// The probability that the intended move happens.
    pub fn slip(&self) -> f64 {
        self.slip
    }

    /// The same world with another probability of the intended move.
    pub fn with_slip(mut self, slip: f64) -> World {
        self.slip = slip;
        self
    }

    /// Candidate start cells (the paper's: free, not traps, unlabeled, unless the file lists them).
    pub fn starts(&self) -> &[CellIndex] {
        &self.starts
    }

    pub fn position(&self, cell: CellIndex) -> Position {
        Position { row: cell / self.cols, col: cell % self.cols }
    }

    pub fn cell_at(&self, position: Position) -> Option<CellIndex> {
        (position.row < self.rows && position.col < self.cols).then(|| position.row * self.cols + position.col)
    }

    pub fn is_wall(&self, cell: CellIndex) -> bool {
        self.cells[cell].wall
    }

    pub fn is_trap(&self, cell: CellIndex) -> bool {
        self.cells[cell].trap
    }

    /// The labels a cell carries by itself (without unlocks), as a bitmask over [`World::labels`].
    pub fn base_labels(&self, cell: CellIndex) -> u64 {
        self.cells[cell].labels
    }

    /// Number of world states: cells × unlock progress values × every mover's states.
    pub fn states(&self) -> usize {
        (0..self.movers.len()).fold(self.base_states() as usize, |n, i| n * self.mover_radix(i) as usize)
    }

    pub fn progress_states(&self) -> u32 {
        self.progress_states
    }

    pub fn cell_of(&self, state: WorldState) -> CellIndex {
        (state % self.base_states() / self.progress_states) as CellIndex
    }

    pub fn progress_of(&self, state: WorldState) -> u32 {
        state % self.progress_states
    }

    /// The progress value of each unlock rule, decoded from a state's progress.
    pub fn unlock_values(&self, progress: u32) -> impl Iterator<Item = u32> + '_ {
        let mut rest = progress;
        self.unlocks.iter().map(move |u| {
            let radix = u.built() + 1;
            let value = rest % radix;
            rest /= radix;
            value
        })
    }

    /// Whether unlock rule `rule` has fired in this progress value.
    pub fn unlocked(&self, progress: u32, rule: usize) -> bool {
        self.unlock_values(progress).nth(rule) == Some(self.unlocks[rule].built())
    }

    fn state(&self, cell: CellIndex, progress: u32) -> WorldState {
        cell as WorldState * self.progress_states + progress
    }

    /// The robot's part of the state after entering `cell` with progress `progress` from before.
    fn enter(&self, cell: CellIndex, progress: u32) -> WorldState {
        let labels = self.cells[cell].labels;
        let mut encoded = 0;
        let mut scale = 1;
        for (rule, value) in self.unlocks.iter().zip(self.unlock_values(progress).collect::<Vec<_>>()) {
            encoded += rule.advance(value, labels) * scale;
            scale *= rule.built() + 1;
        }
        self.state(cell, encoded)
    }

    /// The state of a run that starts in `cell` (its labels already count as visited),
    /// every mover on its first listed start: the only start where there are no movers or
    /// each has one start; [`World::initial_states`] gives them all.
    pub fn initial_state(&self, cell: CellIndex) -> WorldState {
        let movers = self.movers.iter().map(|m| (m.starts[0], m.first_target(m.starts[0])));
        self.pack_movers(movers) + self.enter(cell, 0)
    }

    /// The distribution of a run's first state when the robot starts in `cell`: every
    /// combination of the movers' starts, equally likely.
    pub fn initial_states(&self, cell: CellIndex) -> Vec<(WorldState, f64)> {
        let robot = self.enter(cell, 0);
        let mut states = vec![(Vec::new(), 1.0)];
        for mover in &self.movers {
            let p = 1.0 / mover.starts.len() as f64;
            states = states
                .into_iter()
                .flat_map(|(cells, q): (Vec<(CellIndex, usize)>, f64)| {
                    mover.starts.iter().map(move |&s| {
                        let mut cells = cells.clone();
                        cells.push((s, mover.first_target(s)));
                        (cells, q * p)
                    })
                })
                .collect();
        }
        states.into_iter().map(|(movers, p)| (self.pack_movers(movers.into_iter()) + robot, p)).collect()
    }

    /// Draws a run's first state when the robot starts in `cell` (movers on random starts).
    pub fn sample_initial_state(&self, cell: CellIndex, rng: &mut impl Rng) -> WorldState {
        let movers = self.movers.iter().map(|m| {
            let start = m.starts[rng.random_range(0..m.starts.len())];
            (start, m.first_target(start))
        });
        self.pack_movers(movers) + self.enter(cell, 0)
    }

    /// The labels that hold in a state: the cell's own, those its unlocks added, and the
    /// labels of the movers on it.
    pub fn state_labels(&self, state: WorldState) -> u64 {
        let cell = self.cell_of(state);
        let progress = self.progress_of(state);
        let base = self.cells[cell].labels;
        let unlocked = self.unlocks.iter().enumerate().fold(base, |labels, (i, u)| {
            if base >> u.on & 1 == 1 && self.unlocked(progress, i) { labels | 1 << u.label } else { labels }
        });
        (self.mover_states(state).zip(&self.movers))
            .fold(unlocked, |labels, ((at, _), m)| if at == cell { labels | 1 << m.label } else { labels })
    }

    /// Where a move in `direction` from `cell` ends, ignoring slips: blocked moves stay.
    pub fn target(&self, cell: CellIndex, direction: Action) -> CellIndex {
        let (dr, dc) = direction.offset();
        let row = (cell / self.cols) as isize + dr;
        let col = (cell % self.cols) as isize + dc;
        if row < 0 || col < 0 || row >= self.rows as isize || col >= self.cols as isize {
            return cell;
        }
        let next = row as usize * self.cols + col as usize;
        if self.cells[next].wall { cell } else { next }
    }

    /// The exact distribution of the next state: for the solver and evaluation only.
    /// The robot's at most three outcomes (merged where two directions end in the same
    /// cell), times every mover's.
    pub fn transition(&self, state: WorldState, action: Action) -> Vec<(WorldState, f64)> {
        crate::referee::note_true_model_read();
        let robot = self.robot_transition(state % self.base_states(), action);
        if self.movers.is_empty() {
            return robot;
        }
        let movers = self.mover_transition(state);
        robot.iter().flat_map(|&(r, p)| movers.iter().map(move |&(m, q)| (m + r, p * q))).collect()
    }

    /// The distribution of the movers' part of the next state (see [`World::pack_movers`]).
    pub fn mover_transition(&self, state: WorldState) -> Vec<(WorldState, f64)> {
        let mut joint = vec![(0u32, 1.0)];
        let (mut scale, mut step) = (self.base_states(), Vec::new());
        for (i, (cell, target)) in self.mover_states(state).enumerate() {
            let mover = &self.movers[i];
            mover::outcomes(self, mover, &self.mover_distances[i], cell, target, &mut step);
            let targets = mover.targets() as u32;
            joint = joint
                .iter()
                .flat_map(|&(code, p)| {
                    step.iter()
                        .map(move |&((c, t), q)| (code + (self.free_index[c] * targets + t as u32) * scale, p * q))
                })
                .collect();
            scale *= self.mover_radix(i);
        }
        joint
    }

    /// The distribution of mover `i`'s next state from `local` (its part of a world state,
    /// in `0..mover_radix(i)`), for the solver's one-mover-at-a-time sums.
    pub(crate) fn mover_step(&self, i: usize, local: u32) -> Vec<(u32, f64)> {
        let (mover, targets) = (&self.movers[i], self.movers[i].targets() as u32);
        let (cell, target) = (self.free[(local / targets) as usize], (local % targets) as usize);
        let mut step = Vec::new();
        mover::outcomes(self, mover, &self.mover_distances[i], cell, target, &mut step);
        step.iter().map(|&((c, t), p)| (self.free_index[c] * targets + t as u32, p)).collect()
    }

    /// The robot's part of the next state's distribution, from the robot's part of a state.
    pub(crate) fn robot_transition(&self, state: WorldState, action: Action) -> Vec<(WorldState, f64)> {
        let cell = self.cell_of(state);
        if self.cells[cell].trap {
            return vec![(state, 1.0)];
        }
        let progress = self.progress_of(state);
        let slip = (1.0 - self.slip) / 2.0;
        let [left, right] = action.perpendicular();
        let mut outcomes: Vec<(WorldState, f64)> = Vec::with_capacity(3);
        for (direction, p) in [(action, self.slip), (left, slip), (right, slip)] {
            if p == 0.0 {
                continue;
            }
            let next = self.enter(self.target(cell, direction), progress);
            match outcomes.iter_mut().find(|(s, _)| *s == next) {
                Some((_, q)) => *q += p,
                None => outcomes.push((next, p)),
            }
        }
        outcomes
    }

    /// Samples the next state: the simulator learning code uses.
    pub fn sample(&self, state: WorldState, action: Action, rng: &mut impl Rng) -> WorldState {
        let cell = self.cell_of(state);
        let movers = if self.movers.is_empty() { 0 } else { self.sample_movers(state, rng) };
        if self.cells[cell].trap {
            return movers + state % self.base_states();
        }
        let u: f64 = rng.random();
        let direction = if u < self.slip {
            action
        } else {
            let [left, right] = action.perpendicular();
            if u < self.slip + (1.0 - self.slip) / 2.0 { left } else { right }
        };
        movers + self.enter(self.target(cell, direction), self.progress_of(state))
    }

    /// Draws the movers' part of the next state.
    fn sample_movers(&self, state: WorldState, rng: &mut impl Rng) -> WorldState {
        let mut step = Vec::new();
        let next: Vec<(CellIndex, usize)> = self
            .mover_states(state)
            .enumerate()
            .map(|(i, (cell, target))| {
                mover::outcomes(self, &self.movers[i], &self.mover_distances[i], cell, target, &mut step);
                let mut u: f64 = rng.random();
                for &(next, p) in &step {
                    if u < p {
                        return next;
                    }
                    u -= p;
                }
                step.last().expect("a mover always has an outcome").0
            })
            .collect();
        self.pack_movers(next.into_iter())
    }
}

impl mover::Grid for World {
    fn cells(&self) -> usize {
        self.cells.len()
    }

    fn is_wall(&self, cell: CellIndex) -> bool {
        self.cells[cell].wall
    }

    fn target(&self, cell: CellIndex, direction: Action) -> CellIndex {
        World::target(self, cell, direction)
    }

    fn position_text(&self, cell: CellIndex) -> String {
        let p = self.position(cell);
        format!("[{}, {}]", p.row, p.col)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// A 1×4 corridor: `tr ir fa wt`, with the bridge rule.
    fn corridor() -> World {
        let labels: Vec<String> = ["tr", "ir", "fa", "wt", "br"].map(String::from).to_vec();
        let cells = (0..4).map(|i| CellSpec { labels: vec![i], ..CellSpec::default() }).collect();
        let unlock = Unlock { label: 4, on: 3, after: vec![0, 1], then: 2 };
        World::new(1, 4, cells, labels, vec![unlock], 0.8, vec![])
    }

    #[test]
    fn blocked_moves_stay_and_slips_are_perpendicular() {
        let cells = vec![
            CellSpec::default(),
            CellSpec { wall: true, ..CellSpec::default() },
            CellSpec::default(),
            CellSpec::default(),
        ];
        let w = World::new(2, 2, cells, vec![], vec![], 0.8, vec![0]);
        // From (0,0) going right hits the wall; slips go up (border) or down.
        let mut t = w.transition(w.initial_state(0), Action::Right);
        t.sort_by_key(|a| a.0);
        assert_eq!(t.len(), 2);
        assert_eq!(t[0].0, 0);
        assert!((t[0].1 - 0.9).abs() < 1e-12);
        assert_eq!(t[1].0, 2);
        assert!((t[1].1 - 0.1).abs() < 1e-12);
    }

    #[test]
    fn traps_absorb() {
        let cells = vec![CellSpec { trap: true, ..CellSpec::default() }, CellSpec::default()];
        let w = World::new(1, 2, cells, vec![], vec![], 0.8, vec![1]);
        assert_eq!(w.transition(0, Action::Right), vec![(0, 1.0)]);
        let mut rng = rand::rngs::StdRng::seed_from_u64(1);
        assert_eq!(w.sample(0, Action::Right, &mut rng), 0);
    }

    #[test]
    fn bridge_needs_both_materials_then_the_factory() {
        let w = corridor();
        let walk = |cells: &[usize]| {
            let mut s = w.initial_state(cells[0]);
            for &c in &cells[1..] {
                s = w.enter(c, w.progress_of(s));
            }
            s
        };
        let bridge = |s: WorldState| w.state_labels(s) >> 4 & 1 == 1;
        assert!(bridge(walk(&[0, 1, 2, 3])), "tr, ir, fa, then water is a bridge");
        assert!(bridge(walk(&[1, 0, 2, 3])), "either order of materials");
        assert!(!bridge(walk(&[0, 2, 1, 3])), "fa before ir does not build");
        assert!(bridge(walk(&[0, 2, 1, 2, 3])), "fa again after both builds");
        // Not retroactive: water visited before the bridge stayed plain water.
        let before = walk(&[0, 1, 3]);
        assert!(!bridge(before));
    }

    /// A 2×3 room, a walker starting on (0, 2) or (1, 2), and a guard patrolling the
    /// left column from (0, 0).
    fn room_with_people() -> World {
        let cells = vec![CellSpec::default(); 6];
        let world = World::new(2, 3, cells, vec!["person".into(), "guard".into()], vec![], 0.8, vec![0, 1]);
        let walker = Mover { label: 0, starts: vec![2, 5], motion: Motion::RandomWalk { stay: 0.2 } };
        let guard = Mover { label: 1, starts: vec![0], motion: Motion::Patrol { waypoints: vec![3, 0], step: 1.0 } };
        world.with_movers(vec![walker, guard]).unwrap()
    }

    #[test]
    fn movers_move_on_their_own_and_label_the_robots_cell() {
        let w = room_with_people();
        assert_eq!(w.states(), 6 * 6 * (6 * 2));
        let starts = w.initial_states(1);
        assert_eq!(starts.len(), 2, "the walker's two starts, equally likely");
        assert!(starts.iter().all(|&(_, p)| p == 0.5));
        let s = starts[0].0;
        assert_eq!(w.cell_of(s), 1);
        assert_eq!(w.mover_states(s).collect::<Vec<_>>(), vec![(2, 0), (0, 0)], "the guard walks to (1, 0) first");
        assert_eq!(w.state_labels(s), 0, "nobody on the robot's cell");
        assert_eq!(w.state_labels(w.with_robot_on(s, 2)), 1, "the walker's label on its cell");
        assert_eq!(w.state_labels(w.with_robot_on(s, 0)), 2, "the guard's");
        let next = w.transition(s, Action::Down);
        assert!((next.iter().map(|x| x.1).sum::<f64>() - 1.0).abs() < 1e-12);
        // The guard (step 1) goes down to its waypoint and turns back; the walker has
        // three outcomes from a corner: stay (0.2 + two blocked moves 0.4), left, down.
        for &(n, _) in &next {
            assert_eq!(w.mover_states(n).nth(1), Some((3, 1)), "reached (1, 0): now walks to (0, 0)");
        }
        let walker: std::collections::BTreeMap<CellIndex, f64> =
            next.iter().fold(Default::default(), |mut m, &(n, p)| {
                *m.entry(w.mover_states(n).next().unwrap().0).or_default() += p;
                m
            });
        assert_eq!(walker.len(), 3);
        assert!(
            (walker[&2] - 0.6).abs() < 1e-12 && (walker[&1] - 0.2).abs() < 1e-12 && (walker[&5] - 0.2).abs() < 1e-12
        );
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let n = 40_000;
        let mut counts = std::collections::HashMap::new();
        for _ in 0..n {
            *counts.entry(w.sample(s, Action::Down, &mut rng)).or_insert(0usize) += 1;
        }
        for &(state, p) in &next {
            let seen = counts.get(&state).copied().unwrap_or(0) as f64 / n as f64;
            assert!((seen - p).abs() < 0.01, "state {state}: sampled {seen}, exact {p}");
        }
    }

    #[test]
    fn a_swap_of_places_is_not_a_meeting() {
        // Robot on (0, 1) moving left for sure; a walker on (0, 0) that always moves right
        // would be a swap. Only where each ends counts: the letter after is the robot's cell's.
        let cells = vec![CellSpec::default(); 2];
        let world = World::new(1, 2, cells, vec!["person".into()], vec![], 1.0, vec![1]);
        let walker = Mover { label: 0, starts: vec![0], motion: Motion::Patrol { waypoints: vec![1, 0], step: 1.0 } };
        let w = world.with_movers(vec![walker]).unwrap();
        let s = w.initial_state(1);
        let next = w.transition(s, Action::Left);
        assert_eq!(next.len(), 1);
        let (n, _) = next[0];
        assert_eq!((w.cell_of(n), w.mover_states(n).next().unwrap().0), (0, 1), "they swapped");
        assert_eq!(w.state_labels(n), 0, "and never shared a cell");
    }

    #[test]
    fn sampling_matches_the_distribution() {
        let w = corridor();
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let s = w.initial_state(1);
        let n = 20_000;
        let stayed = (0..n).filter(|_| w.sample(s, Action::Up, &mut rng) == s).count();
        // Up hits the border (0.8); the slips go left or right.
        assert!((stayed as f64 / n as f64 - 0.8).abs() < 0.02);
    }
}
