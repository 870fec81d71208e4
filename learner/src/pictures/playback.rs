//! Playbacks: one rollout drawn frame by frame — the grid with walls, traps and coloured
//! labels, the path so far, the robot, the automaton state and the step count — as an
//! animated GIF and as a PNG strip of (up to 24) frames.

use super::{FONT, PALETTE, register_font};
use anyhow::anyhow;
use ltlzero::method::policy::Rollout;
use ltlzero::product::Product;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// Pixels per grid cell, on maps small enough for it.
const CELL: i32 = 36;
/// Bigger maps get smaller cells, so that the grid fits this many pixels a side (a strip
/// of 24 frames then stays near 100 MB of pixels)...
const MAX_GRID_PX: i32 = 1200;
/// ...down to this; a map that needs smaller cells is refused by name.
const MIN_CELL: i32 = 4;
/// Labels are written into cells at least this wide.
const MIN_LABELLED_CELL: i32 = 24;
/// Pixels above the grid, for two lines of text.
const HEADER: i32 = 46;
const MARGIN: i32 = 8;
/// Frames of the PNG strip at most, and per row.
const STRIP_FRAMES: usize = 24;
const STRIP_COLUMNS: usize = 6;

/// What a playback shows.
pub struct Scene<'a> {
    pub product: &'a Product,
    pub rollout: &'a Rollout,
    /// The first line of every frame: case, method, p, T, start, seed.
    pub title: String,
    pub horizon: usize,
}

impl Scene<'_> {
    /// Pixels per cell: [`CELL`], or less on a big map; an error past [`MIN_CELL`].
    fn cell(&self) -> anyhow::Result<i32> {
        let world = self.product.world();
        let side = world.rows().max(world.cols()).max(1);
        let cell = (MAX_GRID_PX as usize / side).min(CELL as usize) as i32;
        anyhow::ensure!(
            cell >= MIN_CELL,
            "a {}×{} map is too large to draw: playbacks draw maps of at most {} cells a side",
            world.rows(),
            world.cols(),
            MAX_GRID_PX / MIN_CELL
        );
        Ok(cell)
    }

    /// One frame's size in pixels, with `cell` pixels per cell.
    fn frame_size(&self, cell: i32) -> (u32, u32) {
        let world = self.product.world();
        ((world.cols() as i32 * cell + 2 * MARGIN) as u32, (world.rows() as i32 * cell + HEADER + MARGIN) as u32)
    }

    /// The frames of the strip: all, or evenly spaced ones with the first and the last.
    fn strip_frames(&self) -> Vec<usize> {
        let n = self.rollout.states.len();
        if n <= STRIP_FRAMES {
            return (0..n).collect();
        }
        (0..STRIP_FRAMES).map(|i| i * (n - 1) / (STRIP_FRAMES - 1)).collect()
    }
}

/// Writes `path` (an animated GIF, `frame_ms` per frame, the last one held for a second).
pub fn write_gif(scene: &Scene, path: &Path, frame_ms: u32) -> anyhow::Result<()> {
    register_font();
    let fail = |e: &dyn std::fmt::Display| anyhow!("{}: cannot draw the playback: {e}", path.display());
    let cell = scene.cell()?;
    let root =
        BitMapBackend::gif(path, scene.frame_size(cell), frame_ms.max(10)).map_err(|e| fail(&e))?.into_drawing_area();
    let last = scene.rollout.states.len() - 1;
    let hold = (1000 / frame_ms.max(10)).max(1) as usize;
    for step in (0..=last).chain(std::iter::repeat_n(last, hold)) {
        draw_frame(&root, scene, step, cell).map_err(|e| fail(&e))?;
        root.present().map_err(|e| fail(&e))?;
    }
    Ok(())
}

/// Writes `path` (a PNG strip of frames, left to right and top to bottom).
pub fn write_strip(scene: &Scene, path: &Path) -> anyhow::Result<()> {
    register_font();
    let fail = |e: &dyn std::fmt::Display| anyhow!("{}: cannot draw the strip: {e}", path.display());
    let frames = scene.strip_frames();
    let columns = frames.len().min(STRIP_COLUMNS);
    let rows = frames.len().div_ceil(columns);
    let cell = scene.cell()?;
    let (w, h) = scene.frame_size(cell);
    let root = BitMapBackend::new(path, (w * columns as u32, h * rows as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| fail(&e))?;
    for (area, &step) in root.split_evenly((rows, columns)).iter().zip(&frames) {
        draw_frame(area, scene, step, cell).map_err(|e| fail(&e))?;
    }
    root.present().map_err(|e| fail(&e))?;
    Ok(())
}

/// The pixel box of `cell`, drawn `px` pixels wide.
fn cell_box(world: &ltlzero::world::World, cell: usize, px: i32) -> ((i32, i32), (i32, i32)) {
    let p = world.position(cell);
    let (x, y) = (MARGIN + p.col as i32 * px, HEADER + p.row as i32 * px);
    ((x, y), (x + px, y + px))
}

fn centre(world: &ltlzero::world::World, cell: usize, px: i32) -> (i32, i32) {
    let ((x0, y0), (x1, y1)) = cell_box(world, cell, px);
    ((x0 + x1) / 2, (y0 + y1) / 2)
}

/// The names of the labels in a bit set over the world's labels.
fn label_names(world: &ltlzero::world::World, bits: u64) -> Vec<&str> {
    world.labels().iter().enumerate().filter(|&(i, _)| bits >> i & 1 == 1).map(|(_, l)| l.as_str()).collect()
}

/// Draws the state after `step` moves into `area`, `px` pixels per cell.
fn draw_frame<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    scene: &Scene,
    step: usize,
    px: i32,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let world = scene.product.world();
    let rollout = scene.rollout;
    let state = rollout.states[step];
    area.fill(&WHITE)?;
    area.draw(&Text::new(scene.title.clone(), (MARGIN, 4), (FONT, 13).into_font()))?;
    let here = label_names(world, world.state_labels(state.world));
    let here = if here.is_empty() { String::new() } else { format!(" · on {}", here.join(" ")) };
    let status = format!("step {step}/{} · automaton state {}{here}", scene.horizon - 1, state.dfa);
    area.draw(&Text::new(status.clone(), (MARGIN, 22), (FONT, 13).into_font()))?;
    if step + 1 == rollout.states.len() {
        let (word, colour) = if rollout.success { ("success", RGBColor(0, 140, 0)) } else { ("failure", RED) };
        let x = MARGIN + 8 * status.chars().count() as i32 + 12;
        area.draw(&Text::new(word, (x, 22), (FONT, 14).into_font().color(&colour)))?;
    }
    for cell in 0..world.cells() {
        let (from, to) = cell_box(world, cell, px);
        let labels = world.base_labels(cell);
        let fill = if world.is_wall(cell) {
            RGBColor(64, 64, 64).to_rgba()
        } else if labels != 0 {
            PALETTE[labels.trailing_zeros() as usize % PALETTE.len()].mix(0.35)
        } else {
            WHITE.to_rgba()
        };
        area.draw(&Rectangle::new([from, to], fill.filled()))?;
        area.draw(&Rectangle::new([from, to], RGBColor(200, 200, 200).stroke_width(1)))?;
        if world.is_trap(cell) && px >= 8 {
            area.draw(&Rectangle::new([(from.0 + 2, from.1 + 2), (to.0 - 2, to.1 - 2)], RED.stroke_width(2)))?;
        }
        if labels != 0 && px >= MIN_LABELLED_CELL {
            let text = label_names(world, labels).join(" ");
            area.draw(&Text::new(text, (from.0 + 3, from.1 + 3), (FONT, 12).into_font()))?;
        }
    }
    let path: Vec<(i32, i32)> =
        rollout.states[..=step].iter().map(|s| centre(world, world.cell_of(s.world), px)).collect();
    area.draw(&PathElement::new(path, RGBColor(31, 119, 180).mix(0.8).stroke_width(3)))?;
    let radius = (px / 4).max(2);
    // Movers: a purple diamond each, with its label on cells big enough.
    for ((cell, _), mover) in world.mover_states(state.world).zip(world.movers()) {
        let (x, y) = centre(world, cell, px);
        let r = radius + 1;
        let diamond = vec![(x, y - r), (x + r, y), (x, y + r), (x - r, y)];
        area.draw(&Polygon::new(diamond, RGBColor(148, 103, 189).filled()))?;
        if px >= MIN_LABELLED_CELL {
            let name = &world.labels()[mover.label];
            area.draw(&Text::new(name.clone(), (x - px / 2 + 3, y + r), (FONT, 11).into_font()))?;
        }
    }
    let (x, y) = centre(world, world.cell_of(state.world), px);
    area.draw(&Circle::new((x, y), radius, RGBColor(255, 127, 14).filled()))?;
    area.draw(&Circle::new((x, y), radius, BLACK.stroke_width(1)))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use ltlzero::ltlf::parse;
    use ltlzero::world::{CellSpec, World};

    #[test]
    fn strips_keep_the_first_and_the_last_frame() {
        let mut cells = vec![CellSpec::default(); 2];
        cells[1].labels = vec![0];
        let world = World::new(1, 2, cells, vec!["g".into()], vec![], 1.0, vec![0]);
        let product = Product::new(world, &parse("F g").unwrap()).unwrap();
        let start = product.start(0);
        let rollout = Rollout { states: vec![start; 100], actions: vec![], success: false };
        let scene = Scene { product: &product, rollout: &rollout, title: String::new(), horizon: 100 };
        let frames = scene.strip_frames();
        assert_eq!(frames.len(), STRIP_FRAMES);
        assert_eq!((frames[0], frames[STRIP_FRAMES - 1]), (0, 99));
        assert!(frames.windows(2).all(|w| w[0] < w[1]));
    }

    /// A map of a million cells used to ask for a frame of 36 million pixels a side; big
    /// maps get smaller cells, and one too big for 4-pixel cells is refused by name.
    #[test]
    fn big_maps_are_drawn_smaller_and_huge_ones_refused() {
        let scene_of = |rows: usize, cols: usize, run: &dyn Fn(&Scene)| {
            let mut cells = vec![CellSpec::default(); rows * cols];
            cells[1].labels = vec![0];
            let world = World::new(rows, cols, cells, vec!["g".into()], vec![], 1.0, vec![0]);
            let product = Product::new(world, &parse("F g").unwrap()).unwrap();
            let rollout = Rollout { states: vec![product.start(0)], actions: vec![], success: false };
            run(&Scene { product: &product, rollout: &rollout, title: String::new(), horizon: 2 });
        };
        scene_of(12, 12, &|s| assert_eq!(s.cell().unwrap(), CELL));
        scene_of(100, 50, &|s| assert_eq!(s.cell().unwrap(), 12));
        scene_of(1, 1000, &|s| {
            let error = s.cell().unwrap_err().to_string();
            assert!(error.contains("a 1×1000 map is too large to draw"), "{error}");
        });
    }
}
