"""Exact scores from Python: the optimum, any Python policy, and saved runs as `learner eval`
scores them."""

import json
import os

import numpy as np
import pytest

import ltlzero
from conftest import run
from tabular_q import q_learning  # the example's agent, python/examples/tabular_q.py


def test_a_q_learner_is_scored_exactly_and_its_own_rollouts_agree_within_their_interval():
    env = ltlzero.make_env("sequential_delivery_0", slip=0.8, horizon=50)
    table = q_learning(env, episodes=3000, seed=0)
    scored = ltlzero.evaluate(table, "sequential_delivery_0", slip=0.8, horizon=50, sampled=2000)
    best = ltlzero.optimum("sequential_delivery_0", slip=0.8, horizon=50)
    assert scored["optimum"] == best["optimum"]
    assert 0.5 < scored["exact"] <= scored["optimum"] + 1e-12, scored
    low, high = scored["interval"]
    assert low <= scored["exact"] <= high, scored
    # The agent's own rollouts, in the environment, from its valid starts.
    successes, runs = 0, 2000
    for i in range(runs):
        obs, _ = env.reset(seed=10_000 + i)
        done = False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(int(table[obs["state"]]))
            done = terminated or truncated
        successes += int(reward == 1.0)
    low, high = ltlzero.wilson(successes, runs)
    assert low <= scored["exact"] <= high, (successes, runs, scored)
    # The same policy as a callable of the observation scores the same.
    assert ltlzero.evaluate(lambda o: table[o["state"]], "sequential_delivery_0", slip=0.8, horizon=50,
                            sampled=10)["exact"] == scored["exact"]


def test_the_optimum_policy_of_a_deterministic_corridor_scores_one():
    case = ltlzero.load_case('name = "c"\nformula = "F g"\nhorizon = 5\nslip = 1.0\n'
                             'starts = "free-unlabeled"\nmap = """\n. . . g\n"""\n\n[legend]\ng = "g"\n')
    right = ltlzero.evaluate(lambda obs: 1, case, sampled=100)
    assert right["exact"] == 1.0 and right["optimum"] == 1.0 and right["sampled"] == 1.0
    left = ltlzero.evaluate(lambda obs: 3, case, sampled=100)
    assert left["exact"] == 0.0 and left["ratio"] == 0.0
    per_start = ltlzero.optimum(case)["per_start"]
    assert per_start[(0, 0)] == 1.0


def test_a_policy_that_misbehaves_raises_with_where_it_did():
    with pytest.raises(ltlzero.LtlzeroError, match=r"answered 7 at cell \(\d+, \d+\), automaton state \d+"):
        ltlzero.evaluate(lambda obs: 7, "sequential_delivery_0", sampled=10)
    with pytest.raises(ltlzero.LtlzeroError, match="answered 'up'"):
        ltlzero.evaluate(lambda obs: "up", "sequential_delivery_0", sampled=10)

    class Broken(Exception):
        pass

    def broken(obs):
        raise Broken("inside the policy")

    with pytest.raises(Broken, match="inside the policy"):
        ltlzero.evaluate(broken, "sequential_delivery_0", sampled=10)
    with pytest.raises(ltlzero.LtlzeroError, match="shape"):
        ltlzero.evaluate(np.zeros(3, dtype=np.int64), "sequential_delivery_0")
    with pytest.raises(ltlzero.LtlzeroError, match="expected a callable"):
        ltlzero.evaluate(42, "sequential_delivery_0")


def test_the_dfa_and_the_optimum_are_the_learners(learner, workspace):
    formula = "(G !d) & ((!c) U b) & ((!b) U a)"
    assert ltlzero.dfa(formula) == json.loads(run(learner, "dfa", formula))
    case = os.path.join(workspace, "cases", "office_world.toml")
    solved = json.loads(run(learner, "solve", case, "--slip", "0.8", "--horizon", "60", "--json"))
    ours = ltlzero.optimum(case, slip=0.8, horizon=60)
    assert ours["optimum"] == solved["results"][0]["optimum"], (ours["optimum"], solved)
    assert ours["valid_starts"] == solved["results"][0]["valid_starts"]


@pytest.mark.parametrize("method", ["ours", "crm", "model"])
def test_a_saved_run_scores_in_python_exactly_as_learner_eval_scores_it(learner, workspace, tmp_path, method):
    case = os.path.join(workspace, "cases", "sequential_delivery_0.toml")
    out = str(tmp_path / method)
    if method == "ours":
        run(learner, "train", case, "--slip", "0.8", "--horizon", "50", "--max-seconds", "5", "--out", out)
    else:
        run(learner, "baseline", method, case, "--slip", "0.8", "--horizon", "50", "--seconds", "3", "--out", out)
    for horizon in (50, 30):
        evaluated = json.loads(run(learner, "eval", out, "--horizon", str(horizon), "--json"))[0]
        saved = ltlzero.load_run(out)
        scored = ltlzero.evaluate(saved, horizon=horizon)
        assert scored["exact"] == evaluated["success_exact"], (scored, evaluated)
        assert scored["optimum"] == evaluated["optimum"]
        assert scored["valid_starts"] == evaluated["valid_starts"]
    # Played in its environment, the run's policy succeeds about as often as scored.
    saved = ltlzero.load_run(out)
    env = saved.env()
    successes = 0
    for i in range(300):
        obs, _ = env.reset(seed=i)
        done = False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(saved(obs))
            done = terminated or truncated
        successes += int(reward == 1.0)
    low, high = ltlzero.wilson(successes, 300, z=3.29)
    assert low <= ltlzero.evaluate(saved)["exact"] <= high
    # And scored on its case through the environment's observations, it scores the same.
    assert ltlzero.evaluate(saved, saved.case, slip=saved.slip, horizon=saved.horizon,
                            semantics=saved.semantics, sampled=10)["exact"] == ltlzero.evaluate(saved)["exact"]


def test_a_run_directory_that_is_not_one_is_refused_by_name(tmp_path):
    with pytest.raises(ltlzero.LtlzeroError, match="baseline.json|config.json"):
        ltlzero.load_run(tmp_path)
    (tmp_path / "config.json").write_text("{not json")
    with pytest.raises(ltlzero.LtlzeroError, match="config.json: not a valid config.json"):
        ltlzero.load_run(tmp_path)
