//! `learner generate`: a generated world and task, as a case file.

use crate::cli::{GenerateArgs, OrderArg};
use anyhow::Context;
use ltlzero::generate::{GenerateSpec, Generated, Order, generate};
use std::io::Write;

pub fn run(args: &GenerateArgs) -> anyhow::Result<()> {
    let order = args.order.map(|o| match o {
        OrderArg::Ordered => Order::Ordered,
        OrderArg::Unordered => Order::Unordered,
    });
    let spec = GenerateSpec {
        family: args.family.family(),
        size: args.size,
        seed: args.seed,
        targets: args.targets,
        order,
        hazards: args.hazards,
        slip: args.slip,
        movers: args.movers,
    };
    // The library names fields; here they are flags.
    let generated = generate(&spec).map_err(|e| anyhow::anyhow!("--{e}"))?;
    write_case(&generated, args.out.as_deref())
}

/// Writes a generated case to `out` (with a summary on stderr), or to stdout.
pub fn write_case(generated: &Generated, out: Option<&std::path::Path>) -> anyhow::Result<()> {
    match out {
        Some(path) => {
            std::fs::write(path, &generated.text).with_context(|| format!("{}: cannot write", path.display()))?;
            let case = &generated.case;
            eprintln!(
                "wrote {}: {}, T = {}, {} candidate starts",
                path.display(),
                case.description.trim_end_matches('.'),
                case.horizon,
                case.world.starts().len()
            );
        }
        None => match std::io::stdout().lock().write_all(generated.text.as_bytes()) {
            // A reader that has seen enough (`| head`) is not an error.
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => {}
            other => other.context("cannot write to stdout")?,
        },
    }
    Ok(())
}
