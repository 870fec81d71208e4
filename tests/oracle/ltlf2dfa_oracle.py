#!/usr/bin/env python3
"""Independent LTLf -> DFA oracle built on LTLf2DFA (PyPI `ltlf2dfa`) and MONA.

Used by LTLZero's differential test. See README.md next to this file.

Protocol
--------
stdin:  a JSON array of requests
            {"formula": "<formula in ltlf2dfa syntax>", "atoms": ["a", "b", ...]}
        `atoms` is the alphabet (sorted; may be a superset of the formula's atoms).
stdout: one JSON array with, for each request in order, either
            {"states": N, "initial": i, "accepting": [...],
             "delta": [[to for letter 0, to for letter 1, ...] for each state]}
        or {"error": "<message>"}.
        Letter k is the bitmask over `atoms`: bit j set <=> atoms[j] true.
        Every state has 2**len(atoms) successors; states are 0..N-1.

What the DFA is
---------------
ltlf2dfa encodes the formula in MONA's M2L-Str (`MonaProgram`), and we run
`mona -q -u -n -w` ourselves (in a temporary directory, several at a time;
ltlf2dfa's own `to_dfa` writes into its package directory and is not safe to
run concurrently).  MONA prints a minimal, complete DFA whose state 0 is a
dummy: it reads one letter that carries no trace position ("X" guard) and then
goes to the real initial state.  We report MONA's DFA unchanged except that we
start at the dummy's successor and drop state 0 when it is unreachable from
there (then MONA state k becomes k-1).  State 0 stays only when MONA merged it
with a real state (e.g. `false`: one rejecting sink).

The result is the minimal DFA of MONA's language, which agrees with LTLf over
non-empty traces on every non-empty word.  Whether the initial state accepts is
MONA's verdict on the empty trace (e.g. `true`, `G a`, `!a`, `WX a` accept it),
which LTLZero's semantics ignores: compare the languages on non-empty words only.
"""

import json
import os
import re
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor

from ltlf2dfa.base import MonaProgram
from ltlf2dfa.parser.ltlf import LTLfParser

MONA = os.environ.get("MONA", "mona")
TIMEOUT_S = 120
ATOM_RE = re.compile(r"[a-z][a-z0-9_]*")
TRANSITION_RE = re.compile(r"State (\d+): ([01X]*) -> state (\d+)")


def parse_mona(text, atoms):
    """Turn MONA's `-w` automaton dump into the protocol's DFA dictionary."""
    free = re.search(r"free variables:(.*)", text).group(1).split()
    bit = [1 << atoms.index(v.lower()) for v in free]  # guard position -> letter bit
    n = int(re.search(r"Automaton has (\d+) state", text).group(1))
    init = int(re.search(r"Initial state: (\d+)", text).group(1))
    accepting = {int(s) for s in re.search(r"Accepting states:(.*)", text).group(1).split()}
    letters = 1 << len(atoms)
    delta = [[None] * letters for _ in range(n)]
    for src, guard, dst in TRANSITION_RE.findall(text):
        mask = value = 0
        for b, g in zip(bit, guard):
            if g != "X":
                mask |= b
                value |= b if g == "1" else 0
        row = delta[int(src)]
        for letter in range(letters):
            if letter & mask == value:
                row[letter] = int(dst)
    if any(None in row for row in delta):
        raise ValueError("incomplete MONA automaton")
    start = set(delta[init])
    if len(start) != 1:
        raise ValueError("MONA's initial state reads a non-dummy letter")
    start = start.pop()
    keep = list(range(n))
    if init == 0 and start != 0 and all(0 not in row for row in delta[1:]):
        keep = keep[1:]  # drop MONA's dummy initial state
    index = {s: i for i, s in enumerate(keep)}
    return {
        "states": len(keep),
        "initial": index[start],
        "accepting": [index[s] for s in keep if s in accepting],
        "delta": [[index[t] for t in delta[s]] for s in keep],
    }


def translate(program, atoms, path):
    with open(path, "w", encoding="utf-8") as f:
        f.write(program)
    run = subprocess.run([MONA, "-q", "-u", "-n", "-w", path], capture_output=True,
                         text=True, timeout=TIMEOUT_S, check=False)
    if run.returncode != 0 or "Automaton has" not in run.stdout:
        raise RuntimeError(f"mona failed ({run.returncode}): {(run.stdout + run.stderr).strip()[-500:]}")
    return parse_mona(run.stdout, atoms)


def main():
    requests = json.load(sys.stdin)
    parser = LTLfParser()
    results = [None] * len(requests)
    jobs = []
    with tempfile.TemporaryDirectory(prefix="ltlf2dfa_oracle_") as tmp:
        for i, req in enumerate(requests):
            try:
                atoms = list(req["atoms"])
                bad = [a for a in atoms if not ATOM_RE.fullmatch(a)]
                if bad or len(set(atoms)) != len(atoms):
                    raise ValueError(f"bad atoms list: {atoms}")
                formula = parser(req["formula"])
                missing = sorted(set(formula.find_labels()) - set(atoms))
                if missing:
                    raise ValueError(f"formula atoms not in atoms list: {missing}")
                program = MonaProgram(formula).mona_program()
                jobs.append((i, program, atoms, os.path.join(tmp, f"f{i}.mona")))
            except Exception as e:  # pylint: disable=broad-except
                results[i] = {"error": f"{type(e).__name__}: {e}"}

        def work(job):
            i, program, atoms, path = job
            try:
                results[i] = translate(program, atoms, path)
            except Exception as e:  # pylint: disable=broad-except
                results[i] = {"error": f"{type(e).__name__}: {e}"}

        with ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
            list(pool.map(work, jobs))
    json.dump(results, sys.stdout, separators=(",", ":"))
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
