//! Movers: people, guards, anything that walks the map on its own.
//!
//! A mover carries a label that holds on the cell it occupies, so `G !person` means
//! "never share a cell with one". Movers ignore the robot and each other (no blocking,
//! no reaction): each one's next cell depends on its own state only, which keeps a
//! world's dynamics a product of independent parts that the solver can sum one at a time.
//! Robot and movers move at once, and only where they end up counts: a swap of places is
//! not a meeting.
//!
//! A mover's state is its cell among the map's free (non-wall) cells and, on a patrol, the
//! waypoint it walks to; [`World`](super::World) packs every mover's state into the high
//! part of a world state.

use super::{Action, CellIndex};

/// How a mover picks its next cell.
#[derive(Clone, Debug, PartialEq)]
pub enum Motion {
    /// Stays with probability `stay`; otherwise tries one of the four moves, uniformly
    /// (a move into a wall or the border stays).
    RandomWalk { stay: f64 },
    /// Walks a shortest path to each waypoint in turn, cyclically: with probability
    /// `step` it takes the path's next move, otherwise a uniformly random one.
    Patrol { waypoints: Vec<CellIndex>, step: f64 },
}

/// One mover of a world.
#[derive(Clone, Debug, PartialEq)]
pub struct Mover {
    /// Label id into the world's labels.
    pub label: usize,
    /// Candidate start cells, drawn uniformly and independently of the other movers'.
    pub starts: Vec<CellIndex>,
    pub motion: Motion,
}

/// Why a set of movers cannot walk a map.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum MoverError {
    #[error("starts at {0}, which is a wall")]
    StartOnWall(String),
    #[error("has no start cell")]
    NoStart,
    #[error("waypoint {0} is a wall")]
    WaypointOnWall(String),
    #[error("a patrol needs at least one waypoint")]
    NoWaypoint,
    #[error("cannot reach waypoint {to} from {from}: walls cut it off")]
    Unreachable { from: String, to: String },
    #[error("{name} = {value} is not a probability in [0, 1]")]
    Probability { name: &'static str, value: f64 },
    #[error("with it the world has {states} states, more than the {max} this build can hold")]
    TooManyStates { states: u64, max: u64 },
}

impl Mover {
    /// How many waypoints the state tracks (1 for a random walk).
    pub(super) fn targets(&self) -> usize {
        match &self.motion {
            Motion::RandomWalk { .. } => 1,
            Motion::Patrol { waypoints, .. } => waypoints.len(),
        }
    }

    /// The waypoint a patrol starting on `cell` walks to first.
    pub(super) fn first_target(&self, cell: CellIndex) -> usize {
        match &self.motion {
            Motion::Patrol { waypoints, .. } if waypoints[0] == cell => 1 % waypoints.len(),
            _ => 0,
        }
    }
}

/// The map as movers see it: walls, and a move's target cell.
pub(super) trait Grid {
    fn cells(&self) -> usize;
    fn is_wall(&self, cell: CellIndex) -> bool;
    fn target(&self, cell: CellIndex, direction: Action) -> CellIndex;
    fn position_text(&self, cell: CellIndex) -> String;
}

/// Steps to `to` from every cell (`u32::MAX` where walls cut it off), by breadth-first search.
pub(super) fn distances_to(grid: &impl Grid, to: CellIndex) -> Vec<u32> {
    let mut distance = vec![u32::MAX; grid.cells()];
    distance[to] = 0;
    let mut frontier = std::collections::VecDeque::from([to]);
    while let Some(cell) = frontier.pop_front() {
        // Moves are symmetric on a grid: a neighbour that reaches `cell` in one move is
        // one that `cell` reaches in one move.
        for action in Action::ALL {
            let next = grid.target(cell, action);
            if distance[next] == u32::MAX {
                distance[next] = distance[cell] + 1;
                frontier.push_back(next);
            }
        }
    }
    distance
}

/// Checks a mover against the map; the patrol's distance maps, one per waypoint, if it is one.
pub(super) fn check(grid: &impl Grid, mover: &Mover) -> Result<Vec<Vec<u32>>, MoverError> {
    let probability = |name, value: f64| {
        if (0.0..=1.0).contains(&value) { Ok(()) } else { Err(MoverError::Probability { name, value }) }
    };
    if mover.starts.is_empty() {
        return Err(MoverError::NoStart);
    }
    if let Some(&wall) = mover.starts.iter().find(|&&c| grid.is_wall(c)) {
        return Err(MoverError::StartOnWall(grid.position_text(wall)));
    }
    match &mover.motion {
        Motion::RandomWalk { stay } => probability("stay", *stay).map(|()| Vec::new()),
        Motion::Patrol { waypoints, step } => {
            probability("step", *step)?;
            if waypoints.is_empty() {
                return Err(MoverError::NoWaypoint);
            }
            if let Some(&wall) = waypoints.iter().find(|&&c| grid.is_wall(c)) {
                return Err(MoverError::WaypointOnWall(grid.position_text(wall)));
            }
            let maps: Vec<Vec<u32>> = waypoints.iter().map(|&w| distances_to(grid, w)).collect();
            // Every start reaches the first waypoint, and each waypoint the next.
            let legs = mover.starts.iter().map(|&s| (s, 0)).chain((0..waypoints.len()).map(|i| (waypoints[i], i + 1)));
            for (from, to) in legs {
                let to = to % waypoints.len();
                if maps[to][from] == u32::MAX {
                    return Err(MoverError::Unreachable {
                        from: grid.position_text(from),
                        to: grid.position_text(waypoints[to]),
                    });
                }
            }
            Ok(maps)
        }
    }
}

/// The distribution of a mover's next (cell, target) from (cell, target): at most five
/// cells, merged where two moves end in the same one.
pub(super) fn outcomes(
    grid: &impl Grid,
    mover: &Mover,
    distances: &[Vec<u32>],
    cell: CellIndex,
    target: usize,
    out: &mut Vec<((CellIndex, usize), f64)>,
) {
    out.clear();
    let mut add = |next: CellIndex, p: f64| {
        if p == 0.0 {
            return;
        }
        let target = match &mover.motion {
            Motion::Patrol { waypoints, .. } if waypoints[target] == next => (target + 1) % waypoints.len(),
            _ => target,
        };
        match out.iter_mut().find(|(s, _)| *s == (next, target)) {
            Some((_, q)) => *q += p,
            None => out.push(((next, target), p)),
        }
    };
    let (intended, p_intended, p_random) = match &mover.motion {
        Motion::RandomWalk { stay } => (cell, *stay, 1.0 - stay),
        Motion::Patrol { step, .. } => {
            let distance = &distances[target];
            let next = Action::ALL.iter().map(|&a| grid.target(cell, a)).find(|&n| distance[n] < distance[cell]);
            (next.unwrap_or(cell), *step, 1.0 - step)
        }
    };
    add(intended, p_intended);
    for action in Action::ALL {
        add(grid.target(cell, action), p_random / 4.0);
    }
}
