//! Differential test against an independent LTLf → DFA implementation: LTLf2DFA, which
//! encodes the formula in monadic second-order logic and has MONA build the automaton
//! (tests/oracle/). For 250 random formulas both automata must accept the same non-empty
//! traces, and have the same number of states unless MONA's verdict on the empty trace
//! explains a difference of one.

use ltlzero::Letter;
use ltlzero::dfa::{Dfa, atom_order};
use ltlzero::ltlf::{Formula, parse};
use ltlzero_tests::{in_ci, workspace};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{Value, json};
use std::collections::{HashSet, VecDeque};
use std::io::Write;
use std::process::{Command, Stdio};

const FORMULAS: usize = 250;

/// A random formula over `a`, `b`, `c` in the operators both tools read.
fn random_formula(rng: &mut ChaCha8Rng, depth: u32) -> Formula {
    let b = Box::new;
    if depth == 0 || rng.random_bool(0.25) {
        return match rng.random_range(0..10) {
            0 => Formula::True,
            1 => Formula::False,
            2 => Formula::Last,
            i => Formula::Atom(["a", "b", "c"][i % 3].to_string()),
        };
    }
    let choice = rng.random_range(0..14);
    let mut sub = || random_formula(rng, depth - 1);
    match choice {
        0 => Formula::Not(b(sub())),
        1 => Formula::Next(b(sub())),
        2 => Formula::WeakNext(b(sub())),
        3 => Formula::Eventually(b(sub())),
        4 => Formula::Always(b(sub())),
        5 | 6 => Formula::And(b(sub()), b(sub())),
        7 | 8 => Formula::Or(b(sub()), b(sub())),
        9 => Formula::Implies(b(sub()), b(sub())),
        10 => Formula::Iff(b(sub()), b(sub())),
        11 | 12 => Formula::Until(b(sub()), b(sub())),
        _ => Formula::Release(b(sub()), b(sub())),
    }
}

/// Whether the two automata (same atoms and letters) agree on every non-empty word.
fn same_nonempty_language(ours: &Dfa, theirs: &Dfa) -> Result<(), String> {
    let width = ours.letters().len();
    let mut seen = HashSet::new();
    let mut queue = VecDeque::new();
    for i in 0..width {
        let pair = (ours.step(ours.initial(), i), theirs.step(theirs.initial(), i), vec![ours.letters()[i]]);
        queue.push_back(pair);
    }
    while let Some((p, q, word)) = queue.pop_front() {
        if !seen.insert((p, q)) {
            continue;
        }
        if ours.is_accepting(p) != theirs.is_accepting(q) {
            return Err(format!(
                "they differ on {word:?}: ours {}, MONA {}",
                ours.is_accepting(p),
                theirs.is_accepting(q)
            ));
        }
        for i in 0..width {
            let mut longer = word.clone();
            longer.push(ours.letters()[i]);
            queue.push_back((ours.step(p, i), theirs.step(q, i), longer));
        }
    }
    Ok(())
}

/// Our automaton with the empty trace accepted or not, minimised again.
fn with_empty_trace(dfa: &Dfa, accepted: bool) -> Dfa {
    let width = dfa.letters().len();
    let mut accepting: Vec<bool> = (0..dfa.states() as u32).map(|q| dfa.is_accepting(q)).collect();
    // A fresh initial state, so that only the empty word changes.
    let fresh = dfa.states() as u32;
    accepting.push(accepted);
    let mut delta: Vec<u32> = (0..fresh).flat_map(|q| (0..width).map(move |i| dfa.step(q, i))).collect();
    delta.extend((0..width).map(|i| dfa.step(dfa.initial(), i)));
    Dfa::from_table(dfa.atoms().to_vec(), dfa.letters().to_vec(), fresh, accepting, delta).unwrap()
}

fn oracle_available() -> bool {
    let python = Command::new("python3").args(["-c", "import ltlf2dfa"]).status().is_ok_and(|s| s.success());
    let mona = Command::new("mona").arg("-h").stdout(Stdio::null()).stderr(Stdio::null()).status().is_ok();
    python && mona
}

#[test]
fn dfa_matches_ltlf2dfa_and_mona() {
    if !oracle_available() {
        assert!(!in_ci(), "CI must install MONA and ltlf2dfa (see .ci/run)");
        eprintln!("skipped: MONA or ltlf2dfa is not installed; `bash .ci/run` installs them");
        return;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(2013);
    let mut formulas: Vec<Formula> = Vec::new();
    while formulas.len() < FORMULAS {
        let f = random_formula(&mut rng, 4);
        // LTLf2DFA needs at least one atom to build an alphabet.
        if !f.atoms().is_empty() && !formulas.contains(&f) {
            formulas.push(f);
        }
    }
    let requests: Vec<Value> =
        formulas.iter().map(|f| json!({"formula": f.to_string(), "atoms": atom_order(f)})).collect();
    let mut child = Command::new("python3")
        .arg(workspace().join("tests/oracle/ltlf2dfa_oracle.py"))
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("python3 runs");
    child.stdin.take().unwrap().write_all(serde_json::to_string(&requests).unwrap().as_bytes()).unwrap();
    let output = child.wait_with_output().unwrap();
    assert!(output.status.success(), "the oracle failed");
    let answers: Vec<Value> = serde_json::from_slice(&output.stdout).expect("the oracle prints JSON");
    assert_eq!(answers.len(), formulas.len());

    let (mut equal_states, mut explained) = (0, 0);
    for (formula, answer) in formulas.iter().zip(&answers) {
        assert!(answer.get("error").is_none(), "{formula}: oracle error {}", answer["error"]);
        // The printed formula is what the oracle read; it must be the same tree for us.
        assert_eq!(&parse(&formula.to_string()).unwrap(), formula);
        let ours = Dfa::from_formula(formula).unwrap();
        let states = answer["states"].as_u64().unwrap() as usize;
        let accepting: HashSet<u64> =
            answer["accepting"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap()).collect();
        let delta: Vec<u32> = answer["delta"]
            .as_array()
            .unwrap()
            .iter()
            .flat_map(|row| row.as_array().unwrap().iter().map(|t| t.as_u64().unwrap() as u32).collect::<Vec<_>>())
            .collect();
        let letters: Vec<Letter> = (0..1u64 << ours.atoms().len()).map(Letter).collect();
        let table_accepting = (0..states as u64).map(|q| accepting.contains(&q)).collect();
        let initial = answer["initial"].as_u64().unwrap() as u32;
        let theirs = Dfa::from_table(ours.atoms().to_vec(), letters, initial, table_accepting, delta).unwrap();
        assert_eq!(theirs.states(), states, "{formula}: MONA's automaton is minimal");
        same_nonempty_language(&ours, &theirs).unwrap_or_else(|e| panic!("{formula}: {e}"));

        let mona_accepts_empty = theirs.is_accepting(theirs.initial());
        if !mona_accepts_empty {
            assert_eq!(ours.states(), states, "{formula}: state counts");
            equal_states += 1;
        } else {
            // Only the empty trace differs: our automaton, made to accept it too, is MONA's.
            let adjusted = with_empty_trace(&ours, true);
            assert_eq!(adjusted.states(), states, "{formula}: state counts once ε is accepted");
            assert!(ours.states().abs_diff(states) <= 1, "{formula}: {} vs {states}", ours.states());
            if ours.states() == states {
                equal_states += 1;
            } else {
                explained += 1;
            }
        }
    }
    eprintln!("{equal_states} formulas with equal state counts, {explained} differing by the empty trace");
    assert!(equal_states > FORMULAS / 2);
}
