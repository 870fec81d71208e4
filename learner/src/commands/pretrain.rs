//! `learner pretrain`: one network over many worlds (see [`crate::jobs::pretrain`]), and
//! what each world's turn achieved.

use crate::cli::PretrainArgs;
use crate::jobs::pretrain::pretrain;

pub fn run(args: &PretrainArgs) -> anyhow::Result<()> {
    let (out, _, record) = pretrain(args)?;
    println!(
        "pretrained one network ({} preset) on {} worlds, {} round(s), in {:.1} s",
        record.preset,
        record.worlds.len(),
        record.rounds,
        record.seconds
    );
    for turn in &record.turns {
        println!(
            "  round {} {}: {} episodes in {:.2} s, {}; policy {:.3} of the optimum",
            turn.round + 1,
            turn.case,
            turn.episodes,
            turn.train_seconds,
            turn.stop_reason.describe(),
            turn.ratio
        );
    }
    println!("  saved in {} (pretrained.json lists the worlds)", out.display());
    Ok(())
}
