//! The `actor` binary: runs MCTS episodes for a learner. Episode generation arrives with
//! the method (MCTS and the network); this binary only has its command line for now.

use clap::Parser;

/// Runs Monte-Carlo tree search episodes on a case's product MDP and sends them to a
/// learner. Not functional yet: the episode generator is being built.
#[derive(Parser)]
#[command(version, about)]
struct Args {}

fn main() -> anyhow::Result<()> {
    let _ = Args::parse();
    anyhow::bail!("the actor has no episode generator yet; see `learner --help` for what works today")
}
