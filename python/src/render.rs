//! A picture of the map and the robot for `render_mode="rgb_array"`: walls dark, traps
//! red, each of the formula's atoms a colour where it holds (a mover's label where it
//! stands), the robot a dark square.

use crate::task::TaskData;
use ltlzero::product::ProductState;

/// Colours of the formula's atoms, in order (Tableau's, as the learner's plots).
const ATOM_COLOURS: [[u8; 3]; 8] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [188, 189, 34],
    [23, 190, 207],
];
const FLOOR: [u8; 3] = [255, 255, 255];
const WALL: [u8; 3] = [64, 64, 64];
const TRAP: [u8; 3] = [214, 39, 40];
const ROBOT: [u8; 3] = [20, 20, 20];

/// (RGB bytes, height, width) of the map with the robot in `state`.
pub(crate) fn rgb(task: &TaskData, state: ProductState, scale: usize) -> (Vec<u8>, usize, usize) {
    let world = task.product.world();
    let (rows, cols) = (world.rows(), world.cols());
    let (height, width) = (rows * scale, cols * scale);
    let mut pixels = vec![0u8; height * width * 3];
    let robot = world.cell_of(state.world);
    for cell in 0..world.cells() {
        let colour = if world.is_wall(cell) {
            WALL
        } else if world.is_trap(cell) {
            TRAP
        } else {
            let letter = task.product.letter(world.with_robot_on(state.world, cell));
            (0..task.product.dfa().atoms().len())
                .find(|&a| letter.contains(a))
                .map_or(FLOOR, |a| ATOM_COLOURS[a % ATOM_COLOURS.len()])
        };
        let (row, col) = (cell / cols, cell % cols);
        for y in row * scale..(row + 1) * scale {
            for x in col * scale..(col + 1) * scale {
                // The robot: the cell's middle half; a one-pixel grid line at each cell's edge.
                let inner = |v: usize, from: usize| (v - from) >= scale / 4 && (v - from) < scale - scale / 4;
                let edge = scale >= 4 && (y == row * scale || x == col * scale);
                let c = if cell == robot && inner(y, row * scale) && inner(x, col * scale) {
                    ROBOT
                } else if edge {
                    [200, 200, 200]
                } else {
                    colour
                };
                pixels[(y * width + x) * 3..(y * width + x) * 3 + 3].copy_from_slice(&c);
            }
        }
    }
    (pixels, height, width)
}
