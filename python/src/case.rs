//! Case files for Python: read from a path, given as text, shipped with the package, or
//! generated; and a formula's minimal DFA.

use crate::error;
use ltlzero::generate::{Family, GenerateSpec, Order};
use pyo3::prelude::*;

mod shipped {
    include!(concat!(env!("OUT_DIR"), "/cases.rs"));
}

/// A validated case study: a world, a formula, a horizon and how success is judged.
#[pyclass(module = "ltlzero._native", frozen)]
pub struct Case {
    pub(crate) case: ltlzero::world::Case,
}

#[pymethods]
impl Case {
    #[getter]
    fn name(&self) -> &str {
        &self.case.name
    }
    #[getter]
    fn description(&self) -> &str {
        &self.case.description
    }
    /// The formula as written in the case file.
    #[getter]
    fn formula(&self) -> &str {
        &self.case.formula_text
    }
    /// T: a trajectory has T states, so at most T − 1 moves.
    #[getter]
    fn horizon(&self) -> usize {
        self.case.horizon
    }
    #[getter]
    fn semantics(&self) -> &'static str {
        self.case.semantics.name()
    }
    /// The probability that the intended move happens.
    #[getter]
    fn slip(&self) -> f64 {
        self.case.world.slip()
    }
    #[getter]
    fn rows(&self) -> usize {
        self.case.world.rows()
    }
    #[getter]
    fn cols(&self) -> usize {
        self.case.world.cols()
    }
    /// The candidate starts, as (row, column).
    #[getter]
    fn starts(&self) -> Vec<(usize, usize)> {
        let world = &self.case.world;
        world.starts().iter().map(|&c| (world.position(c).row, world.position(c).col)).collect()
    }
    /// The case file's text.
    #[getter]
    fn text(&self) -> &str {
        &self.case.source
    }
    fn __repr__(&self) -> String {
        let c = &self.case;
        format!(
            "Case({:?}: {}×{}, T = {}, p = {}, {:?})",
            c.name,
            c.world.rows(),
            c.world.cols(),
            c.horizon,
            c.world.slip(),
            c.formula_text
        )
    }
}

/// Reads a case: a path to a case file (an existing file, or any name ending in `.toml`),
/// the name of a shipped case (`office_world`), or the text of a case file.
#[pyfunction]
pub fn load_case(source: &str) -> PyResult<Case> {
    let path = std::path::Path::new(source);
    let looks_like_a_path = !source.contains('\n') && (path.is_file() || source.ends_with(".toml"));
    let case = if looks_like_a_path {
        ltlzero::world::Case::load(path).map_err(error)?
    } else if let Some((name, text)) = shipped::SHIPPED.iter().find(|(name, _)| *name == source) {
        ltlzero::world::Case::parse(text, &format!("cases/{name}.toml"), name).map_err(error)?
    } else if source.contains('\n') || source.contains('=') {
        ltlzero::world::Case::parse(source, "<text>", "case").map_err(error)?
    } else {
        let names: Vec<&str> = shipped::SHIPPED.iter().map(|(name, _)| *name).collect();
        return Err(error(format!("{source}: neither a case file nor a shipped case (shipped: {})", names.join(", "))));
    };
    Ok(Case { case })
}

/// The names of the case files shipped with the package (the paper's case studies).
#[pyfunction]
pub fn shipped_cases() -> Vec<&'static str> {
    shipped::SHIPPED.iter().map(|(name, _)| *name).collect()
}

/// A generated world and task (`learner generate`): `family` is warehouse, rooms or maze.
#[pyfunction]
#[pyo3(signature = (family, size, seed=0, targets=None, order=None, hazards=None, slip=0.8))]
pub fn generate(
    family: &str,
    size: usize,
    seed: u64,
    targets: Option<usize>,
    order: Option<&str>,
    hazards: Option<usize>,
    slip: f64,
) -> PyResult<Case> {
    let family = match family {
        "warehouse" => Family::Warehouse,
        "rooms" => Family::Rooms,
        "maze" => Family::Maze,
        other => return Err(error(format!("family {other:?}: expected warehouse, rooms or maze"))),
    };
    let order = match order {
        None => None,
        Some("ordered") => Some(Order::Ordered),
        Some("unordered") => Some(Order::Unordered),
        Some(other) => return Err(error(format!("order {other:?}: expected ordered or unordered"))),
    };
    let spec = GenerateSpec { targets, order, hazards, slip, ..GenerateSpec::new(family, size, seed) };
    let generated = ltlzero::generate::generate(&spec).map_err(error)?;
    Ok(Case { case: generated.case })
}

/// The minimal DFA of `formula` as the JSON text `learner dfa` prints.
#[pyfunction]
pub fn dfa_json(formula: &str) -> PyResult<String> {
    let parsed = ltlzero::ltlf::parse(formula).map_err(|e| error(format!("invalid formula: {}", e.render(formula))))?;
    let dfa = ltlzero::dfa::Dfa::from_formula(&parsed).map_err(error)?;
    serde_json::to_string(&dfa.to_json().map_err(error)?).map_err(error)
}
