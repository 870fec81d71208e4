"""The environments: Gymnasium's own checker on every shipped case and on generated worlds,
and their behaviour at the edges (starts, the horizon, closing, bad input)."""

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import ltlzero


@pytest.mark.parametrize("name", ltlzero.cases())
@pytest.mark.parametrize("render_mode", [None, "rgb_array"])
def test_gymnasiums_checker_passes_on_every_shipped_case(name, render_mode):
    env = ltlzero.make_env(name, render_mode=render_mode)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a checker warning is a failure here
        check_env(env, skip_render_check=render_mode is None)


@pytest.mark.parametrize("family", ["warehouse", "rooms", "maze"])
@pytest.mark.parametrize("render_mode", [None, "rgb_array"])
def test_gymnasiums_checker_passes_on_generated_worlds(family, render_mode):
    env = ltlzero.make_env(ltlzero.generate(family, size=10, seed=3), render_mode=render_mode)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env, skip_render_check=render_mode is None)


def test_every_shipped_case_is_registered_for_gymnasium_make():
    for name in ltlzero.cases():
        assert f"ltlzero/{name}-v0" in gymnasium.registry
    env = gymnasium.make("ltlzero/office_world-v0")
    obs, info = env.reset(seed=1)
    assert obs["grid"].shape == env.observation_space["grid"].shape
    assert info["status"] == "running"


CORRIDOR = '''
name = "corridor"
formula = "F g"
horizon = 4
slip = 1.0
starts = "free-unlabeled"
map = """
. . . g
"""

[legend]
g = "g"
'''


def test_a_run_ends_at_success_with_reward_one_or_at_the_horizon():
    # Deterministic moves: walk right along a corridor to the goal.
    case = ltlzero.load_case(CORRIDOR)
    env = ltlzero.make_env(case)
    obs, info = env.reset(seed=0, options={"start": (0, 0)})
    assert obs["moves_left"] == 3 and list(obs["cell"]) == [0, 0]
    rewards = []
    for _ in range(3):
        obs, reward, terminated, truncated, info = env.step(1)
        rewards.append(reward)
    assert rewards == [0.0, 0.0, 1.0] and terminated and not truncated
    assert info["letter"] == ["g"] and info["status"] == "succeeded"
    with pytest.raises(ltlzero.LtlzeroError, match="call reset"):
        env.step(1)
    # Walking the wrong way uses up the horizon: truncated, reward 0.
    env.reset(seed=0, options={"start": (0, 0)})
    for _ in range(3):
        obs, reward, terminated, truncated, info = env.step(3)
    assert (reward, terminated, truncated) == (0.0, False, True)
    # A start on the goal has succeeded already: the first step says so without moving.
    obs, info = env.reset(seed=0, options={"start": (0, 3)})
    assert info["status"] == "succeeded"
    obs, reward, terminated, truncated, info = env.step(3)
    assert (reward, terminated, list(obs["cell"])) == (1.0, True, [0, 3])


def test_the_same_seed_gives_the_same_episode():
    def episode(seed):
        env = ltlzero.make_env("office_world", slip=0.8)
        obs, _ = env.reset(seed=seed)
        cells = [tuple(obs["cell"])]
        for i in range(40):
            obs, *_ = env.step(i % 4)
            cells.append(tuple(obs["cell"]))
        return cells

    assert episode(7) == episode(7)
    assert episode(7) != episode(8)


def test_bad_input_raises_a_located_error_and_never_crashes():
    with pytest.raises(ltlzero.LtlzeroError, match=r"<text>:\d+:\d+"):
        ltlzero.load_case('map = """\nS . x\n"""\nformula = "F g"\nhorizon = 4\n')
    unknown_atom = CORRIDOR.replace('"F g"', '"F g & F zz"')
    with pytest.raises(ltlzero.LtlzeroError, match=r"<text>:\d+:\d+: formula: atom `zz` is no label"):
        ltlzero.load_case(unknown_atom)
    with pytest.raises(ltlzero.LtlzeroError, match="neither a case file nor a shipped case"):
        ltlzero.load_case("no_such_case")
    with pytest.raises(ltlzero.LtlzeroError, match="missing.toml: cannot read"):
        ltlzero.load_case("/nonexistent/missing.toml")
    with pytest.raises(ltlzero.LtlzeroError, match="invalid formula"):
        ltlzero.dfa("F (a & ")
    with pytest.raises(ltlzero.LtlzeroError, match="size"):
        ltlzero.generate("maze", size=3)
    with pytest.raises(ltlzero.LtlzeroError, match="family"):
        ltlzero.generate("castle", size=10)
    with pytest.raises(ltlzero.LtlzeroError, match="slip"):
        ltlzero.make_env("office_world", slip=1.5)
    with pytest.raises(ltlzero.LtlzeroError, match="horizon"):
        ltlzero.make_env("office_world", horizon=0)
    with pytest.raises(ltlzero.LtlzeroError, match="semantics"):
        ltlzero.make_env("office_world", semantics="sometimes")
    with pytest.raises(ltlzero.LtlzeroError, match="render_mode"):
        ltlzero.make_env("office_world", render_mode="human")
    env = ltlzero.make_env("office_world")
    with pytest.raises(ltlzero.LtlzeroError, match="reset"):
        env.step(0)
    env.reset(seed=0)
    for bad in (4, -1, 2**70, 1.5, "up", None, np.array([1, 2])):
        with pytest.raises((ltlzero.LtlzeroError, OverflowError)):
            env.step(bad)
    env.step(np.int64(2))  # numpy integers are actions
    with pytest.raises(ltlzero.LtlzeroError, match="not a free cell"):
        env.reset(options={"start": (0, 99)})
    env.close()
    with pytest.raises(ltlzero.LtlzeroError, match="closed"):
        env.reset(seed=0)


def test_a_rendered_frame_shows_the_map_and_moves_with_the_robot():
    env = ltlzero.make_env("sequential_delivery_0", render_mode="rgb_array", slip=1.0)
    env.reset(seed=0, options={"start": (0, 0)})
    before = env.render()
    assert before.dtype == np.uint8 and before.shape[2] == 3
    assert before.shape[:2] == (env.task.grid_shape[1] * 16, env.task.grid_shape[2] * 16)
    env.step(1)
    assert not np.array_equal(before, env.render())
