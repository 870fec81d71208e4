//! The numbers the paper and its published code report (stochastic case, p = 0.8; success
//! in percent over 1000 runs from uniformly random valid starts), transcribed from
//! ../shared/paper/results-in-paper.md; a test holds them to that file when it is there.

/// Sequential delivery at T = 50, by number of unsafe zones 0–6.
pub const SEQUENTIAL_OURS: [f64; 7] = [92.0, 98.0, 72.0, 65.0, 43.0, 38.0, 37.0];
/// CSRL after 3 million episodes.
pub const SEQUENTIAL_CSRL: [f64; 7] = [92.0, 97.0, 78.0, 70.0, 0.0, 0.0, 0.0];

/// The office world's trajectory lengths.
pub const OFFICE_HORIZONS: [usize; 9] = [60, 70, 80, 90, 100, 150, 170, 190, 200];
pub const OFFICE_OURS: [f64; 9] = [21.0, 27.0, 31.0, 34.0, 35.0, 44.0, 50.0, 55.0, 57.0];
pub const OFFICE_CSRL: [f64; 9] = [4.0, 9.0, 11.0, 15.0, 20.0, 47.0, 57.0, 67.0, 72.0];

/// The craft world's trajectory lengths.
pub const CRAFT_HORIZONS: [usize; 7] = [10, 20, 30, 40, 50, 60, 70];
/// The method's saved policies re-evaluated, task 1 to 10 (CSRL reaches about 100% by
/// T = 25–40 on every task but 9, where it stays at 0; no table is published).
pub const CRAFT_OURS: [[f64; 7]; 10] = [
    [32.1, 85.2, 97.4, 99.1, 99.6, 99.6, 99.0],
    [14.1, 80.4, 98.3, 99.3, 99.9, 98.9, 98.8],
    [12.6, 79.3, 97.8, 99.2, 99.2, 99.8, 98.8],
    [27.8, 90.7, 98.9, 99.3, 99.5, 100.0, 99.7],
    [0.0, 37.6, 91.0, 99.0, 99.4, 99.7, 99.8],
    [0.0, 13.8, 70.7, 95.3, 97.3, 97.9, 98.1],
    [0.0, 4.5, 56.5, 89.3, 97.8, 98.7, 99.1],
    [0.0, 7.2, 40.7, 84.0, 95.9, 96.6, 98.4],
    [0.0, 0.0, 14.7, 69.1, 94.8, 98.5, 99.4],
    [0.0, 0.1, 14.3, 64.0, 90.4, 97.4, 97.7],
];

/// What the anchors cost, measured on a 2-core machine like ours (results-in-paper.md):
/// the published implementations, against which "time to solve" is also judged.
pub const ANCHOR_COSTS: [(&str, &str); 4] = [
    (
        "the paper's code (Python, TensorFlow, 100 simulations a step)",
        "12–88 s to 100% on deterministic sequential delivery (three seeds); 568 s for 50 episodes at p = 0.8, 0 zones, ending at 87.8%",
    ),
    (
        "CSRL (Python)",
        "27k–38k Q-learning steps/s on one core; its 3 million episodes of 100 steps take 2–3 hours per case",
    ),
    ("CRM (Python, tabular)", "6k–9.5k steps/s on the office world"),
    (
        "known faults, not copied here",
        "CRM's office tasks pay the goal reward on a forbidden cell; CSRL explores the LDBA's epsilon moves; the paper's code makes the craft world's bridge retroactive",
    ),
];

/// The paper's published success of its method on `case` at `horizon` (p = 0.8), if any.
pub fn ours(case: &str, horizon: usize) -> Option<f64> {
    if let Some(zones) = case.strip_prefix("sequential_delivery_") {
        return (horizon == 50).then(|| zones.parse::<usize>().ok().and_then(|z| SEQUENTIAL_OURS.get(z).copied()))?;
    }
    if let Some(task) = case.strip_prefix("craft_world_") {
        let row = CRAFT_OURS.get(task.parse::<usize>().ok()?.checked_sub(1)?)?;
        return CRAFT_HORIZONS.iter().position(|&t| t == horizon).map(|i| row[i]);
    }
    if case == "office_world" {
        return OFFICE_HORIZONS.iter().position(|&t| t == horizon).map(|i| OFFICE_OURS[i]);
    }
    None
}

/// CSRL's published success on `case` at `horizon` (p = 0.8), if a number is published.
pub fn csrl(case: &str, horizon: usize) -> Option<f64> {
    if let Some(zones) = case.strip_prefix("sequential_delivery_") {
        return (horizon == 50).then(|| zones.parse::<usize>().ok().and_then(|z| SEQUENTIAL_CSRL.get(z).copied()))?;
    }
    if case == "office_world" {
        return OFFICE_HORIZONS.iter().position(|&t| t == horizon).map(|i| OFFICE_CSRL[i]);
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The rows of the markdown table under `heading`: first cell, then the numbers.
    fn table(text: &str, heading: &str) -> Vec<(String, Vec<f64>)> {
        let start = text.find(heading).unwrap_or_else(|| panic!("no section `{heading}`"));
        text[start..]
            .lines()
            .skip_while(|l| !l.starts_with('|'))
            .take_while(|l| l.starts_with('|'))
            .filter(|l| !l.starts_with("|---"))
            .map(|l| {
                let cells: Vec<&str> = l.trim_matches('|').split('|').map(str::trim).collect();
                (cells[0].to_string(), cells[1..].iter().filter_map(|c| c.parse().ok()).collect())
            })
            .collect()
    }

    #[test]
    fn transcription_matches_results_in_paper() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/paper/results-in-paper.md");
        let Ok(text) = std::fs::read_to_string(path) else {
            eprintln!("skipped: {path} is not beside the checkout");
            return;
        };
        let sequential = table(&text, "## Sequential delivery, p = 0.8");
        assert_eq!(sequential[1], ("Ours".into(), SEQUENTIAL_OURS.to_vec()));
        assert_eq!(sequential[2].1, SEQUENTIAL_CSRL.to_vec());
        let office = table(&text, "## Office world, p = 0.8");
        let horizons: Vec<f64> = OFFICE_HORIZONS.iter().map(|&t| t as f64).collect();
        assert_eq!(office[0].1, horizons);
        assert_eq!(office[1].1, OFFICE_OURS.to_vec());
        assert_eq!(office[2].1, OFFICE_CSRL.to_vec());
        let craft = table(&text, "## Craft world, p = 0.8");
        let horizons: Vec<f64> = CRAFT_HORIZONS.iter().map(|&t| t as f64).collect();
        assert_eq!(craft[0].1, horizons);
        for (task, row) in CRAFT_OURS.iter().enumerate() {
            assert_eq!(craft[task + 1], ((task + 1).to_string(), row.to_vec()), "task {}", task + 1);
        }
    }

    #[test]
    fn lookups_find_the_published_cells() {
        assert_eq!(ours("sequential_delivery_4", 50), Some(43.0));
        assert_eq!(ours("sequential_delivery_4", 30), None);
        assert_eq!(ours("craft_world_9", 40), Some(69.1));
        assert_eq!(ours("craft_world_9", 45), None);
        assert_eq!(ours("office_world", 150), Some(44.0));
        assert_eq!(csrl("office_world", 200), Some(72.0));
        assert_eq!(csrl("craft_world_1", 40), None);
    }
}
