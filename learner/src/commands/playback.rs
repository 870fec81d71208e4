//! `learner playback`: one rollout of a saved run's policy, as a GIF and a PNG strip; with
//! `--case`, of its network (or its saved policy) on a case it never trained on.

use crate::cli::PlaybackArgs;
use crate::pictures::playback::{Scene, write_gif, write_strip};
use crate::run_dir::LoadedRun;
use anyhow::{Context, bail, ensure};
use ltlzero::method::policy::{ExtractedPolicy, TablePolicy, network_greedy, rollout};
use ltlzero::transfer::TransferredNetwork;
use ltlzero::world::Position;
use rand::SeedableRng;
use std::path::PathBuf;

/// Reads `ROW,COL`.
fn parse_start(text: &str) -> anyhow::Result<Position> {
    let parse = |part: Option<&str>, what: &str| -> anyhow::Result<usize> {
        let part = part.map(str::trim).filter(|p| !p.is_empty());
        let part =
            part.with_context(|| format!("--start {text}: expected ROW,COL, e.g. 4,0 (the {what} is missing)"))?;
        part.parse().with_context(|| format!("--start {text}: the {what} `{part}` is not a number ≥ 0"))
    };
    let mut parts = text.split(',');
    let position = Position { row: parse(parts.next(), "row")?, col: parse(parts.next(), "column")? };
    ensure!(parts.next().is_none(), "--start {text}: expected ROW,COL, two numbers");
    Ok(position)
}

/// What plays: the run's own policy on its own case, or (`--case`) its network on another,
/// each read from the run directory once. (One value a command: its variants' sizes do
/// not matter.)
#[allow(clippy::large_enum_variant)]
enum Player {
    Own(LoadedRun),
    Transferred(TransferredNetwork, ltlzero::world::Case),
}

pub fn run(args: &PlaybackArgs) -> anyhow::Result<()> {
    let start = parse_start(&args.start)?;
    if let Some(t) = args.horizon {
        crate::cli::horizon_flag(t)?;
    }
    let player = match &args.case {
        None => Player::Own(LoadedRun::load(&args.run)?),
        Some(path) => {
            let case = crate::jobs::cases::load_case(path)?;
            let network = TransferredNetwork::load(&args.run, &case, None, args.horizon.map(|t| t as usize))?;
            Player::Transferred(network, case)
        }
    };
    let (product, name) = match &player {
        Player::Own(run) => (&run.product, run.case.name.as_str()),
        Player::Transferred(network, case) => (&network.product, case.name.as_str()),
    };
    let world = product.world();
    let Some(cell) = world.cell_at(start) else {
        bail!("--start {}: outside the {}×{} map of {name}", args.start, world.rows(), world.cols())
    };
    ensure!(!world.is_wall(cell), "--start {}: a wall", args.start);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(args.seed);
    let (played, horizon, who) = match &player {
        Player::Own(run) => {
            let horizon = args.horizon.map_or(run.horizon, |t| t as usize);
            let mut policy = run.policy();
            (rollout(&mut *policy, horizon, run.semantics, cell, &mut rng)?, horizon, run.method_name())
        }
        Player::Transferred(network, case) => {
            let (net, encoder, horizon) = (&network.net, &network.encoder, network.horizon);
            let played = if args.saved {
                let Some(table) = &network.saved_table else {
                    bail!("--saved: the run's table names states of another map or task than {}", case.name)
                };
                let mut policy = ExtractedPolicy::new(table, net, encoder, product, horizon);
                rollout(&mut policy, horizon, case.semantics, cell, &mut rng)?
            } else {
                let table = network_greedy(product, net, encoder, horizon, horizon)?
                    .context("the paper's network on a map this big: asking it every state would take too long")?;
                rollout(&mut TablePolicy::new(product, &table), horizon, case.semantics, cell, &mut rng)?
            };
            // Only a run of ours has a network to transfer.
            let who = if args.saved { "ours (saved policy, zero-shot)" } else { "ours (network alone, zero-shot)" };
            (played, horizon, who.to_string())
        }
    };
    let title = format!(
        "{name} · {who} · p = {} · T = {horizon} · start ({},{}) · seed {}",
        world.slip(),
        start.row,
        start.col,
        args.seed
    );
    let scene = Scene { product, rollout: &played, title, horizon };
    let stem = args.out.clone().unwrap_or_else(|| {
        let on = if matches!(player, Player::Transferred(..)) { format!("{name}-") } else { String::new() };
        args.run.join(format!("playback-{on}{}-{}-s{}", start.row, start.col, args.seed))
    });
    if let Some(parent) = stem.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).with_context(|| format!("{}: cannot create", parent.display()))?;
    }
    let (gif, png) = (with_extension(&stem, "gif"), with_extension(&stem, "png"));
    write_gif(&scene, &gif, args.frame_ms)?;
    write_strip(&scene, &png)?;
    let outcome = if played.success { "succeeded" } else { "failed" };
    println!("{} moves, {outcome}", played.actions.len());
    println!("  {}", gif.display());
    println!("  {}", png.display());
    Ok(())
}

/// `stem` with `.ext` appended (a stem may contain dots, as `p0.8` does).
fn with_extension(stem: &std::path::Path, ext: &str) -> PathBuf {
    let mut name = stem.as_os_str().to_owned();
    name.push(".");
    name.push(ext);
    PathBuf::from(name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn starts_are_read_as_row_and_column_with_clear_errors() {
        assert_eq!(parse_start("4,0").unwrap(), Position { row: 4, col: 0 });
        assert_eq!(parse_start(" 2 , 13 ").unwrap(), Position { row: 2, col: 13 });
        let err = |s: &str| parse_start(s).unwrap_err().to_string();
        assert!(err("4").contains("column is missing"), "{}", err("4"));
        assert!(err("a,1").contains("row `a` is not a number"), "{}", err("a,1"));
        assert!(err("1,2,3").contains("two numbers"), "{}", err("1,2,3"));
        assert!(err("-1,2").contains("not a number"), "{}", err("-1,2"));
    }
}
