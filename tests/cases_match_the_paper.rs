//! The shipped case files describe exactly the paper's 18 case studies, as
//! ../shared/paper/cases.json records them from the paper's published code.

use ltlzero::world::Case;
use ltlzero_tests::{case_path, required_input, workspace};
use serde_json::Value;
use std::collections::BTreeSet;

fn cell(s: &str) -> (usize, usize) {
    let (r, c) = s.split_once(',').expect("'row,col'");
    (r.parse().unwrap(), c.parse().unwrap())
}

#[test]
fn every_case_file_matches_cases_json() {
    let Some(path) = required_input(workspace().join("../shared/paper/cases.json"), "the paper's cases.json") else {
        return;
    };
    let paper: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let names: Vec<&String> = paper.as_object().unwrap().keys().filter(|k| *k != "_about").collect();
    assert_eq!(names.len(), 18);
    for name in names {
        let expected = &paper[name];
        let case = Case::load(case_path(name)).unwrap_or_else(|e| panic!("{e}"));
        let world = &case.world;
        assert_eq!(case.name, *name);
        assert_eq!(world.rows() as u64, expected["rows"].as_u64().unwrap(), "{name}: rows");
        assert_eq!(world.cols() as u64, expected["cols"].as_u64().unwrap(), "{name}: cols");
        assert_eq!(case.formula_text, expected["formula"].as_str().unwrap(), "{name}: formula");
        assert_eq!(case.horizon as u64, expected["horizon_train"].as_u64().unwrap(), "{name}: horizon");
        assert_eq!(world.slip(), 0.8, "{name}: the paper's stochastic p");
        let eval: Vec<usize> =
            expected["horizons_eval"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap() as usize).collect();
        assert_eq!(case.paper.horizons, eval, "{name}: paper horizons");
        assert_eq!(
            case.paper.deterministic_horizon,
            expected["deterministic_claim_T"].as_u64().map(|t| t as usize),
            "{name}: deterministic horizon"
        );

        let at = |s: &str| {
            let (r, c) = cell(s);
            r * world.cols() + c
        };
        let listed = |key: &str| -> BTreeSet<usize> {
            expected[key].as_array().unwrap().iter().map(|v| at(v.as_str().unwrap())).collect()
        };
        let walls: BTreeSet<usize> = (0..world.cells()).filter(|&c| world.is_wall(c)).collect();
        let traps: BTreeSet<usize> = (0..world.cells()).filter(|&c| world.is_trap(c)).collect();
        let starts: BTreeSet<usize> = world.starts().iter().copied().collect();
        assert_eq!(walls, listed("walls"), "{name}: walls");
        assert_eq!(traps, listed("traps"), "{name}: traps");
        assert_eq!(starts, listed("valid_start_cells"), "{name}: starts");

        let labels = expected["labels"].as_object().unwrap();
        for c in 0..world.cells() {
            let position = world.position(c);
            let key = format!("{},{}", position.row, position.col);
            let mut want: Vec<String> = labels
                .get(&key)
                .map(|v| v.as_array().unwrap().iter().map(|l| l.as_str().unwrap().to_string()).collect())
                .unwrap_or_default();
            want.sort();
            let have = world.base_labels(c);
            let mut got: Vec<String> =
                (0..world.labels().len()).filter(|&l| have >> l & 1 == 1).map(|l| world.labels()[l].clone()).collect();
            got.sort();
            assert_eq!(got, want, "{name}: labels of {key}");
        }

        let bridge = world.unlocks().iter().any(|u| {
            let l = |id: usize| world.labels()[id].as_str();
            let mut after: Vec<&str> = u.after.iter().map(|&a| l(a)).collect();
            after.sort();
            l(u.label) == "br" && l(u.on) == "wt" && after == ["ir", "tr"] && l(u.then) == "fa"
        });
        assert_eq!(bridge, name.starts_with("craft_world"), "{name}: the craft world's bridge rule");
    }
}
