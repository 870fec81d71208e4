//! The walls of each family: warehouse aisles, office-like rooms with doors, braided
//! mazes. Every layout leaves its free cells one connected region (the caller's invariant
//! for targets, hazards and the horizon); none uses recursion, so any size is safe.

use rand::Rng;
use rand::seq::{IndexedRandom, SliceRandom};
use rand_chacha::ChaCha8Rng;

/// An n×n map of walls, row-major.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(super) struct Walls {
    pub size: usize,
    pub wall: Vec<bool>,
}

impl Walls {
    fn open(size: usize) -> Walls {
        Walls { size, wall: vec![false; size * size] }
    }

    fn closed(size: usize) -> Walls {
        Walls { size, wall: vec![true; size * size] }
    }

    pub fn at(&self, row: usize, col: usize) -> usize {
        row * self.size + col
    }

    /// The cells a move reaches from `cell` (inside the map; walls included).
    pub fn neighbours(&self, cell: usize) -> impl Iterator<Item = usize> + '_ {
        let (row, col, n) = (cell / self.size, cell % self.size, self.size);
        let up = (row > 0).then(|| cell - n);
        let down = (row + 1 < n).then(|| cell + n);
        let left = (col > 0).then(|| cell - 1);
        let right = (col + 1 < n).then(|| cell + 1);
        [up, down, left, right].into_iter().flatten()
    }
}

/// Shelves in columns, two cells apart (an aisle between each pair), broken into blocks of
/// 3–7 cells by one-cell cross-aisles; a free aisle along every edge.
pub(super) fn warehouse(size: usize, rng: &mut ChaCha8Rng) -> Walls {
    let mut walls = Walls::open(size);
    for col in (2..size.saturating_sub(2)).step_by(3) {
        let mut row = 2;
        while row + 2 < size {
            let block = rng.random_range(3..=7).min(size - 2 - row);
            for r in row..row + block {
                let cell = walls.at(r, col);
                walls.wall[cell] = true;
            }
            row += block + 1;
        }
    }
    walls
}

/// Rooms of 3–5 cells a side (one size per map) separated by one-cell walls; doors on a
/// random spanning tree of the rooms, and on about a third of the other walls between
/// neighbours, so that there is more than one way round.
pub(super) fn rooms(size: usize, rng: &mut ChaCha8Rng) -> Walls {
    let pitch = rng.random_range(4..=6);
    // Wall lines at pitch − 1, 2·pitch − 1, … with at least one row of room after each.
    let lines: Vec<usize> = (1..).map(|k| k * pitch - 1).take_while(|&w| w + 1 < size).collect();
    let mut walls = Walls::open(size);
    for &w in &lines {
        for i in 0..size {
            let (a, b) = (walls.at(w, i), walls.at(i, w));
            walls.wall[a] = true;
            walls.wall[b] = true;
        }
    }
    // Room k along an axis spans the cells between wall line k − 1 and wall line k.
    let spans: Vec<(usize, usize)> = (0..=lines.len())
        .map(|k| {
            let from = if k == 0 { 0 } else { lines[k - 1] + 1 };
            let to = if k == lines.len() { size } else { lines[k] };
            (from, to)
        })
        .collect();
    let per_side = spans.len();
    let room = |r: usize, c: usize| r * per_side + c;
    // Between neighbouring rooms: (room, room, the wall cells a door may take).
    let mut between: Vec<(usize, usize, Vec<usize>)> = Vec::new();
    for r in 0..per_side {
        for c in 0..per_side {
            if r + 1 < per_side {
                let cells = (spans[c].0..spans[c].1).map(|col| walls.at(lines[r], col)).collect();
                between.push((room(r, c), room(r + 1, c), cells));
            }
            if c + 1 < per_side {
                let cells = (spans[r].0..spans[r].1).map(|row| walls.at(row, lines[c])).collect();
                between.push((room(r, c), room(r, c + 1), cells));
            }
        }
    }
    between.shuffle(rng);
    // Kruskal on a shuffled order: a door wherever it joins two parts not yet joined.
    let mut part: Vec<usize> = (0..per_side * per_side).collect();
    let find = |part: &mut Vec<usize>, mut x: usize| {
        while part[x] != x {
            part[x] = part[part[x]];
            x = part[x];
        }
        x
    };
    for (a, b, cells) in &between {
        let (ra, rb) = (find(&mut part, *a), find(&mut part, *b));
        let joins = ra != rb;
        if joins {
            part[ra] = rb;
        }
        if joins || rng.random_bool(1.0 / 3.0) {
            let door = cells[rng.random_range(0..cells.len())];
            walls.wall[door] = false;
        }
    }
    walls
}

/// A maze carved by a randomized depth-first search over the cells at even coordinates
/// (an explicit stack), then braided: a sixth of the remaining walls between two carved
/// cells are knocked out, for loops. On even sizes the last row and column are a corridor.
pub(super) fn maze(size: usize, rng: &mut ChaCha8Rng) -> Walls {
    let mut walls = Walls::closed(size);
    let last = size - 1;
    let carved = |walls: &Walls, cell: usize| !walls.wall[cell];
    let start = walls.at(0, 0);
    walls.wall[start] = false;
    let mut stack = vec![(0usize, 0usize)];
    while let Some(&(row, col)) = stack.last() {
        let mut options: Vec<(usize, usize)> = Vec::with_capacity(4);
        if row >= 2 {
            options.push((row - 2, col));
        }
        if row + 2 <= last {
            options.push((row + 2, col));
        }
        if col >= 2 {
            options.push((row, col - 2));
        }
        if col + 2 <= last {
            options.push((row, col + 2));
        }
        options.retain(|&(r, c)| !carved(&walls, walls.at(r, c)));
        match options.choose(rng) {
            None => {
                stack.pop();
            }
            Some(&(r, c)) => {
                let (between, to) = (walls.at((row + r) / 2, (col + c) / 2), walls.at(r, c));
                walls.wall[between] = false;
                walls.wall[to] = false;
                stack.push((r, c));
            }
        }
    }
    if size % 2 == 0 {
        for i in 0..size {
            let (a, b) = (walls.at(last, i), walls.at(i, last));
            walls.wall[a] = false;
            walls.wall[b] = false;
        }
    }
    // Braid: walls with carved cells on two opposite sides.
    let mut inner: Vec<usize> = (0..size * size)
        .filter(|&cell| {
            let (row, col) = (cell / size, cell % size);
            let open = |r: usize, c: usize| !walls.wall[walls.at(r, c)];
            walls.wall[cell]
                && ((row > 0 && row < last && open(row - 1, col) && open(row + 1, col))
                    || (col > 0 && col < last && open(row, col - 1) && open(row, col + 1)))
        })
        .collect();
    inner.shuffle(rng);
    for &cell in inner.iter().take(inner.len() / 6) {
        walls.wall[cell] = false;
    }
    walls
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// The free cells reachable from the first free one, against all free cells.
    fn connected(walls: &Walls) -> bool {
        let free: Vec<usize> = (0..walls.wall.len()).filter(|&c| !walls.wall[c]).collect();
        let mut seen = vec![false; walls.wall.len()];
        let mut queue = vec![free[0]];
        seen[free[0]] = true;
        let mut count = 0;
        while let Some(cell) = queue.pop() {
            count += 1;
            for next in walls.neighbours(cell) {
                if !walls.wall[next] && !seen[next] {
                    seen[next] = true;
                    queue.push(next);
                }
            }
        }
        count == free.len()
    }

    #[test]
    fn every_layout_leaves_its_free_cells_connected() {
        for size in [8, 9, 12, 17, 30] {
            for seed in 0..8 {
                for layout in [warehouse, rooms, maze] {
                    let walls = layout(size, &mut ChaCha8Rng::seed_from_u64(seed));
                    assert!(connected(&walls), "size {size}, seed {seed}: {walls:?}");
                    let free = walls.wall.iter().filter(|w| !**w).count();
                    assert!(free * 3 >= size * size, "size {size}, seed {seed}: only {free} free cells");
                }
            }
        }
    }
}
