//! `learner decorate`: a case with more decorations, placed at random.

use super::generate::write_case;
use crate::cli::DecorateArgs;
use anyhow::Context;
use ltlzero::generate::{DecorateSpec, GenerateError, decorate};

pub fn run(args: &DecorateArgs) -> anyhow::Result<()> {
    let case = crate::jobs::cases::load_case(&args.case)?;
    let text = std::fs::read_to_string(&args.case).with_context(|| format!("{}: cannot read", args.case.display()))?;
    let spec = DecorateSpec { extra: args.extra, symbol: args.symbol.clone(), seed: args.seed };
    // The library names fields; here they are flags (a file's own errors name the file).
    let decorated = decorate(&text, &args.case.display().to_string(), &case, &spec).map_err(|e| match e {
        GenerateError::Decorate(_) | GenerateError::Invalid(_) => anyhow::anyhow!("{e}"),
        other => anyhow::anyhow!("--{other}"),
    })?;
    write_case(&decorated, args.out.as_deref())
}
