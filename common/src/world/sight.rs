//! How far the search tells movers apart (`search.mover_sight`).
//!
//! Among people nearly every state the search meets is new: a state holds every mover's
//! cell, so what the search learned with a person across the map never serves again (the
//! office world with two people walking at random: not one success in 637 episodes). What
//! can meet the robot within a move or two is a mover near it. [`MoverSight`] makes every
//! mover farther than its sight (in moves, ignoring walls) from the robot one and the same
//! "far" mover in the search's node keys, so that statistics gathered with people far away
//! are met again. The dynamics, the simulator and the referee keep the whole state; only
//! the keys forget.

use super::{CellIndex, World, WorldState};

/// The movers a node key keeps: those within `sight` moves of the robot, each where it is;
/// every other one stands on the robot cell's far cell, on its first waypoint.
#[derive(Clone, Debug)]
pub struct MoverSight {
    sight: usize,
    /// Per robot cell, the first free cell (in cell order) farther than `sight` from it;
    /// `None` where every free cell is within sight (nothing is forgotten there).
    far: Vec<Option<CellIndex>>,
}

impl MoverSight {
    pub fn new(world: &World, sight: usize) -> MoverSight {
        let far = (0..world.cells.len())
            .map(|robot| world.free.iter().copied().find(|&cell| world.moves_apart(robot, cell) > sight))
            .collect();
        MoverSight { sight, far }
    }

    /// `state` as the search's keys see it. Idempotent: a far mover already stands on a
    /// far cell.
    #[inline]
    pub fn seen(&self, world: &World, state: WorldState) -> WorldState {
        let robot = world.cell_of(state);
        let Some(far) = self.far[robot] else { return state };
        let movers = world.mover_states(state).map(|(cell, waypoint)| {
            if world.moves_apart(robot, cell) > self.sight { (far, 0) } else { (cell, waypoint) }
        });
        world.pack_movers(movers) + state % world.base_states()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::{CellSpec, Motion, Mover};

    /// A 1×9 corridor with two people walking at random.
    fn corridor() -> World {
        let walker = || Mover { label: 0, starts: vec![0], motion: Motion::RandomWalk { stay: 0.5 } };
        World::new(1, 9, vec![CellSpec::default(); 9], vec!["person".into()], vec![], 0.8, vec![0])
            .with_movers(vec![walker(), walker()])
            .unwrap()
    }

    /// Guards what the keys keep: a mover within sight where it is, one beyond it
    /// forgotten, wherever it stands, and the robot and the others untouched.
    #[test]
    fn far_movers_are_one_near_movers_stay_where_they_are() {
        let world = corridor();
        let sight = MoverSight::new(&world, 2);
        let state = |robot, a, b| world.compose(robot, 0, &[(a, 0), (b, 0)]).unwrap();
        let seen = |s| sight.seen(&world, s);
        // Robot on 4: 2..=6 are within sight.
        assert_eq!(seen(state(4, 3, 6)), state(4, 3, 6));
        assert_eq!(seen(state(4, 0, 6)), seen(state(4, 8, 6)), "a far mover is forgotten wherever it is");
        assert_ne!(seen(state(4, 0, 6)), seen(state(4, 0, 5)), "a near mover is kept where it is");
        assert_ne!(seen(state(4, 1, 1)), seen(state(4, 2, 1)), "the edge of sight is within it");
        assert_eq!(world.cell_of(seen(state(4, 0, 8))), 4);
        for robot in 0..9 {
            for a in 0..9 {
                let s = seen(state(robot, a, 4));
                assert_eq!(seen(s), s, "seeing twice is seeing once");
            }
        }
        // Sight past the whole map forgets nothing.
        let wide = MoverSight::new(&world, 8);
        assert_eq!(wide.seen(&world, state(0, 8, 5)), state(0, 8, 5));
    }
}
