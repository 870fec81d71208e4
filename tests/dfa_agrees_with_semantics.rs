//! The DFA translation against the direct semantics: for hundreds of generated formulas
//! over up to three atoms, the automaton and the reference evaluator agree on every trace
//! of length 1 to 6.

use ltlzero::Letter;
use ltlzero::dfa::Dfa;
use ltlzero::ltlf::semantics::{Evaluator, Satisfaction};
use ltlzero::ltlf::{Formula, parse};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};

const MAX_LENGTH: usize = 6;

fn formula() -> impl Strategy<Value = Formula> {
    let leaf = prop_oneof![
        1 => Just(Formula::True),
        1 => Just(Formula::False),
        1 => Just(Formula::Last),
        6 => prop::sample::select(vec!["a", "b", "c"]).prop_map(|a| Formula::Atom(a.to_string())),
    ];
    leaf.prop_recursive(5, 20, 2, |inner| {
        let b = |f: Formula| Box::new(f);
        prop_oneof![
            inner.clone().prop_map(move |x| Formula::Not(b(x))),
            inner.clone().prop_map(move |x| Formula::Next(b(x))),
            inner.clone().prop_map(move |x| Formula::WeakNext(b(x))),
            inner.clone().prop_map(move |x| Formula::Eventually(b(x))),
            inner.clone().prop_map(move |x| Formula::Always(b(x))),
            (inner.clone(), inner.clone()).prop_map(move |(x, y)| Formula::And(b(x), b(y))),
            (inner.clone(), inner.clone()).prop_map(move |(x, y)| Formula::Or(b(x), b(y))),
            (inner.clone(), inner.clone()).prop_map(move |(x, y)| Formula::Implies(b(x), b(y))),
            (inner.clone(), inner.clone()).prop_map(move |(x, y)| Formula::Iff(b(x), b(y))),
            (inner.clone(), inner.clone()).prop_map(move |(x, y)| Formula::Until(b(x), b(y))),
            (inner.clone(), inner.clone()).prop_map(move |(x, y)| Formula::Release(b(x), b(y))),
            (inner.clone(), inner.clone()).prop_map(move |(x, y)| Formula::WeakUntil(b(x), b(y))),
            (inner.clone(), inner.clone()).prop_map(move |(x, y)| Formula::StrongRelease(b(x), b(y))),
        ]
    })
}

/// Checks every trace of length 1..=MAX_LENGTH by building traces back to front: the
/// evaluator extends what holds at the later positions, and for the automaton we carry,
/// for every DFA state, whether reading the suffix from that state ends accepting.
/// Returns the number of traces checked.
fn agree_on_all_traces(formula: &Formula) -> Result<usize, String> {
    let dfa = Dfa::from_formula(formula).map_err(|e| e.to_string())?;
    let evaluator = Evaluator::new(formula, dfa.atoms());
    let letters: Vec<Letter> = dfa.letters().to_vec();
    let accepting: Vec<bool> = (0..dfa.states() as u32).map(|q| dfa.is_accepting(q)).collect();
    let mut later: Vec<Satisfaction> = Vec::new();
    let mut suffix: Vec<Letter> = Vec::new();
    let mut checked = 0;
    fn go(
        dfa: &Dfa,
        evaluator: &Evaluator,
        letters: &[Letter],
        accepts_from: &[bool],
        later: &mut Vec<Satisfaction>,
        suffix: &mut Vec<Letter>,
        checked: &mut usize,
    ) -> Result<(), String> {
        if later.len() == MAX_LENGTH {
            return Ok(());
        }
        for (index, &letter) in letters.iter().enumerate() {
            let here = evaluator.position(letter, later);
            let from: Vec<bool> = (0..dfa.states() as u32).map(|q| accepts_from[dfa.step(q, index) as usize]).collect();
            suffix.push(letter);
            if from[dfa.initial() as usize] != evaluator.root(&here) {
                let trace: Vec<Letter> = suffix.iter().rev().copied().collect();
                return Err(format!(
                    "trace {trace:?}: dfa {}, semantics {}",
                    from[dfa.initial() as usize],
                    evaluator.root(&here)
                ));
            }
            *checked += 1;
            later.push(here);
            go(dfa, evaluator, letters, &from, later, suffix, checked)?;
            later.pop();
            suffix.pop();
        }
        Ok(())
    }
    go(&dfa, &evaluator, &letters, &accepting, &mut later, &mut suffix, &mut checked)?;
    Ok(checked)
}

#[test]
fn dfa_accepts_exactly_the_traces_that_satisfy_the_formula() {
    let config = Config { cases: 700, failure_persistence: None, ..Config::default() };
    let rng = TestRng::from_seed(RngAlgorithm::ChaCha, &[7; 32]);
    let mut runner = TestRunner::new_with_rng(config, rng);
    let atom_counts = std::cell::RefCell::new([0usize; 4]);
    let total = std::cell::Cell::new(0usize);
    runner
        .run(&formula(), |f| {
            atom_counts.borrow_mut()[f.atoms().len()] += 1;
            // The printer and the parser agree on every generated tree.
            prop_assert_eq!(parse(&f.to_string()).map_err(|e| e.message), Ok(f.clone()));
            let checked = agree_on_all_traces(&f).map_err(|e| TestCaseError::fail(format!("{f}: {e}")))?;
            total.set(total.get() + checked);
            Ok(())
        })
        .unwrap();
    // The generator really exercised three-atom formulas over long traces.
    let (atom_counts, total) = (atom_counts.into_inner(), total.get());
    assert!(atom_counts[3] >= 50, "atom counts {atom_counts:?}");
    assert!(total > 10_000_000, "{total} traces");
}

#[test]
fn known_tricky_formulas() {
    for f in [
        "X true",
        "WX false",
        "!last U last",
        "G (a -> X b)",
        "F G a & G F !a",
        "(a W b) <-> (b R (a | b))",
        "a M b",
        "X[!] a | N b",
        "(G !d) & ((!c) U b) & ((!b) U a) & (F G c)",
    ] {
        let parsed = parse(f).unwrap();
        agree_on_all_traces(&parsed).unwrap_or_else(|e| panic!("{f}: {e}"));
    }
}
