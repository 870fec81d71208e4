//! `learner dfa`: a formula's minimal DFA as JSON or Graphviz.

use crate::cli::DfaFormat;
use anyhow::anyhow;
use ltlzero::dfa::Dfa;
use ltlzero::ltlf;

pub fn run(formula: &str, format: DfaFormat) -> anyhow::Result<()> {
    let parsed = ltlf::parse(formula).map_err(|e| anyhow!("invalid formula: {}", e.render(formula)))?;
    let dfa = Dfa::from_formula(&parsed)?;
    match format {
        DfaFormat::Json => println!("{}", serde_json::to_string_pretty(&dfa.to_json()?)?),
        DfaFormat::Dot => print!("{}", dfa.to_dot()?),
    }
    Ok(())
}
