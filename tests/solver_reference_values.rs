//! The exact solver against values worked out independently of it, and the claims the
//! paper makes about minimum horizons.

use ltlzero::product::{Product, Semantics};
use ltlzero::solver::{self, StartValues};
use ltlzero::world::Case;
use ltlzero_tests::case_path;

fn starts(name: &str, slip: f64, horizon: usize) -> StartValues {
    let case = Case::load(case_path(name)).unwrap();
    let product = Product::new(case.world.with_slip(slip), &case.formula).unwrap();
    solver::solve(&product, horizon, Semantics::FirstAcceptance).start_values(&product)
}

#[test]
fn sequential_delivery_without_unsafe_zones_at_p_0_8() {
    let s = starts("sequential_delivery_0", 0.8, 50);
    assert_eq!(s.valid().len(), 20);
    assert!((s.mean_over_valid() - 0.9862).abs() < 5e-5, "{}", s.mean_over_valid());
}

#[test]
fn office_world_deterministic_t40_has_104_valid_starts_of_110() {
    let s = starts("office_world", 1.0, 40);
    assert_eq!((s.valid().len(), s.values.len()), (104, 110));
    assert_eq!(s.mean_over_valid(), 1.0);
}

#[test]
fn worst_sequential_delivery_start_needs_25_states() {
    for zones in [5, 6] {
        let name = format!("sequential_delivery_{zones}");
        let needed = starts(&name, 1.0, 25);
        assert_eq!(needed.valid().len(), needed.values.len(), "{name}: every start solvable in 25");
        let short = starts(&name, 1.0, 24);
        assert!(short.valid().len() < short.values.len(), "{name}: some start needs all 25");
    }
}

#[test]
fn every_case_is_solved_deterministically_at_the_papers_claimed_horizon() {
    for (family, count, horizon) in [("sequential_delivery_", 0..7, 30), ("craft_world_", 1..11, 40)] {
        for i in count {
            let s = starts(&format!("{family}{i}"), 1.0, horizon);
            assert_eq!(s.valid().len(), s.values.len(), "{family}{i}");
        }
    }
    let s = starts("office_world", 1.0, 70);
    assert_eq!(s.valid().len(), s.values.len());
}

#[test]
fn optimum_grows_with_the_horizon_and_never_exceeds_one() {
    let mut previous = 0.0;
    for horizon in [60, 70, 80, 100, 150, 200] {
        let s = starts("office_world", 0.8, horizon);
        let mean = s.mean_over(&(0..s.values.len()).map(|i| s.values[i].0).collect::<Vec<_>>());
        assert!(mean >= previous && mean <= 1.0, "T={horizon}: {mean} after {previous}");
        previous = mean;
    }
}

#[test]
fn the_bridge_is_needed_for_gold() {
    // Task 9 crosses water to the gold: impossible without the bridge rule, which the
    // solver sees only through the world's unlock.
    let case = Case::load(case_path("craft_world_9")).unwrap();
    let product = Product::new(case.world.clone().with_slip(1.0), &case.formula).unwrap();
    let with_bridge = solver::solve(&product, 40, Semantics::FirstAcceptance).start_values(&product);
    assert_eq!(with_bridge.valid().len(), 78);
    // The same file up to its [[unlock]] rule, with `br` declared but never shown.
    let cut = format!("{}\nbr = \"br\"\n", case.source.split("\n[[unlock]]").next().unwrap());
    let without = Case::parse(&cut, "no-bridge.toml", "no_bridge").unwrap();
    let product = Product::new(without.world.with_slip(1.0), &without.formula).unwrap();
    let s = solver::solve(&product, 40, Semantics::FirstAcceptance).start_values(&product);
    assert!(s.valid().is_empty());
}
