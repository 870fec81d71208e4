"""The vectorised environment: batched like the single one, next-step autoreset, and bad
actions refused before any episode moves."""

import numpy as np
import pytest

import ltlzero


def test_a_batch_steps_every_copy_and_restarts_those_that_ended_at_the_next_step():
    envs = ltlzero.make_vec("sequential_delivery_0", num_envs=64, slip=0.8, horizon=12)
    obs, _ = envs.reset(seed=3)
    assert envs.observation_space.contains(obs)
    assert obs["grid"].shape == (64,) + tuple(envs.task.grid_shape)
    assert (obs["moves_left"] == 11).all()
    ended = np.zeros(64, dtype=bool)
    for step in range(30):
        actions = envs.action_space.sample()
        obs, rewards, terminated, truncated, _ = envs.step(actions)
        assert envs.observation_space.contains(obs)
        assert rewards.shape == (64,) and set(np.unique(rewards)) <= {0.0, 1.0}
        # Copies that ended at the last step restart now: a full horizon again, no verdict.
        assert (obs["moves_left"][ended] == 11).all()
        assert not (terminated[ended] | truncated[ended]).any()
        assert (rewards[ended] == 0).all()
        ended = terminated | truncated
    assert envs.step(np.zeros(64, dtype=np.int64))[0]["moves_left"].min() >= 0


def test_the_same_seed_gives_the_same_batch_and_grids_can_be_left_out():
    def trace(seed, grids):
        envs = ltlzero.make_vec("office_world", num_envs=8, grids=grids)
        obs, _ = envs.reset(seed=seed)
        cells = [obs["cell"].copy()]
        for i in range(20):
            obs, *_ = envs.step(np.full(8, i % 4))
            cells.append(obs["cell"].copy())
        return np.array(cells), obs

    a, with_grids = trace(5, True)
    b, without = trace(5, False)
    assert np.array_equal(a, b) and "grid" in with_grids and "grid" not in without
    assert not np.array_equal(a, trace(6, True)[0])


def test_bad_actions_are_refused_and_change_nothing():
    envs = ltlzero.make_vec("office_world", num_envs=4)
    with pytest.raises(ltlzero.LtlzeroError, match="reset"):
        envs.step(np.zeros(4))
    obs, _ = envs.reset(seed=0)
    with pytest.raises(ltlzero.LtlzeroError, match=r"actions\[2\]"):
        envs.step(np.array([0, 1, 9, 0]))
    with pytest.raises(ltlzero.LtlzeroError, match="shape"):
        envs.step(np.zeros(5))
    after, *_ = envs.step(np.array([0, 0, 0, 0]))
    assert (after["moves_left"] == obs["moves_left"] - 1).all(), "the refused step moved nothing"
    with pytest.raises(ltlzero.LtlzeroError, match="num_envs"):
        ltlzero.make_vec("office_world", num_envs=0)
