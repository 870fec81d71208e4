//! `learner check`: validate case files and summarise what they describe.

use crate::jobs::cases::load_case;
use ltlzero::product::Product;
use ltlzero::world::Motion;
use std::path::PathBuf;

pub fn run(paths: &[PathBuf]) -> anyhow::Result<()> {
    for path in paths {
        let case = load_case(path)?;
        let product = Product::of_case(&case).map_err(|e| anyhow::anyhow!("{}: formula: {e}", path.display()))?;
        let world = &case.world;
        let walls = (0..world.cells()).filter(|&c| world.is_wall(c)).count();
        let traps = (0..world.cells()).filter(|&c| world.is_trap(c)).count();
        let dfa = product.dfa();
        println!("{}: ok", path.display());
        println!("  name       {}", case.name);
        println!("  map        {}×{}, {walls} walls, {traps} traps", world.rows(), world.cols());
        println!("  labels     {}", world.labels().join(", "));
        println!("  formula    {}", case.formula_text);
        println!(
            "  automaton  {} states over {} letters; accepting sink: {}, rejecting sink: {}",
            dfa.states(),
            dfa.letters().len(),
            yes_no(dfa.accepting_sink().is_some()),
            yes_no(dfa.rejecting_sink().is_some())
        );
        println!("  dynamics   intended move with p = {}", world.slip());
        for mover in world.movers() {
            let motion = match &mover.motion {
                Motion::RandomWalk { stay } => format!("walks at random (stays with {stay})"),
                Motion::Patrol { waypoints, step } => {
                    format!("patrols {} waypoints (the path's next move with {step})", waypoints.len())
                }
            };
            println!(
                "  mover      `{}` {motion}, from {} start cells",
                world.labels()[mover.label],
                mover.starts.len()
            );
        }
        println!("  states     {} world states, {} product states", world.states(), product.states());
        println!(
            "  horizon    T = {} states ({}), {} candidate starts",
            case.horizon,
            case.semantics.name(),
            world.starts().len()
        );
    }
    Ok(())
}

fn yes_no(b: bool) -> &'static str {
    if b { "yes" } else { "no" }
}
