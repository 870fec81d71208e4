//! Grid worlds: cells, walls, traps, labels, slippery moves, and label unlocks.
//!
//! The robot moves up, right, down or left. The intended move happens with probability
//! `slip` (the paper's p); otherwise it goes to one of the two perpendicular directions,
//! `(1 − slip)/2` each, never backwards. A move into the border or a wall leaves the robot
//! where it is; a trap keeps it forever.
//!
//! A world state is a cell plus the progress of every [`Unlock`] rule, such as the craft
//! world's bridge: water counts as bridge once wood and iron have been visited, in either
//! order, followed by the factory — from that moment on, never retroactively.
//!
//! [`World::transition`] is the ground-truth model and is for the exact solver and
//! evaluation only; learning code sees the world through [`World::sample`].

mod file;

pub use file::{
    Case, CaseError, MAX_CASE_BYTES, MAX_HORIZON, MAX_MAP_CELLS, MAX_PROGRESS_STATES, MAX_WORLD_STATES, PaperReference,
    horizon_in_range,
};

use rand::Rng;
use std::fmt;

/// Index of a cell, row-major.
pub type CellIndex = usize;
/// Dense index of a world state: `cell * progress_states + progress`.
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
        let cells = cells
            .into_iter()
            .map(|c| Cell { wall: c.wall, trap: c.trap, labels: c.labels.iter().fold(0, |m, &l| m | 1 << l) })
            .collect();
        let progress_states = unlocks.iter().map(|u| u.built() + 1).product();
        World { rows, cols, cells, labels, unlocks, slip, starts, progress_states }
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

    /// Number of world states: cells × unlock progress values.
    pub fn states(&self) -> usize {
        self.cells.len() * self.progress_states as usize
    }

    pub fn progress_states(&self) -> u32 {
        self.progress_states
    }

    pub fn cell_of(&self, state: WorldState) -> CellIndex {
        (state / self.progress_states) as CellIndex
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

    /// The state after entering `cell` with progress `progress` from before.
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

    /// The state of a run that starts in `cell` (its labels already count as visited).
    pub fn initial_state(&self, cell: CellIndex) -> WorldState {
        self.enter(cell, 0)
    }

    /// The labels that hold in a state: the cell's own plus those its unlocks added.
    pub fn state_labels(&self, state: WorldState) -> u64 {
        let cell = self.cell_of(state);
        let progress = self.progress_of(state);
        let base = self.cells[cell].labels;
        self.unlocks.iter().enumerate().fold(base, |labels, (i, u)| {
            if base >> u.on & 1 == 1 && self.unlocked(progress, i) { labels | 1 << u.label } else { labels }
        })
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
    /// At most three outcomes, merged where two directions end in the same cell.
    pub fn transition(&self, state: WorldState, action: Action) -> Vec<(WorldState, f64)> {
        crate::referee::note_true_model_read();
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
        if self.cells[cell].trap {
            return state;
        }
        let u: f64 = rng.random();
        let direction = if u < self.slip {
            action
        } else {
            let [left, right] = action.perpendicular();
            if u < self.slip + (1.0 - self.slip) / 2.0 { left } else { right }
        };
        self.enter(self.target(cell, direction), self.progress_of(state))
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
