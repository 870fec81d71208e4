"""Gymnasium environments over the product of a grid world and the automaton of its formula."""

import re

import numpy as np
import gymnasium
from gymnasium import spaces
from gymnasium.envs.registration import EnvSpec
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _native

ACTIONS = ("up", "right", "down", "left")


def task_of(case, slip=None, horizon=None, semantics=None):
    """The native task of a case (a Case, a path, a shipped name or a case file's text)."""
    from . import load_case

    if isinstance(case, _native.Task):
        return case
    return _native.Task(load_case(case), slip, horizon, semantics)


def observation_space(task):
    """The observation of one product state with the time left."""
    c, h, w = task.grid_shape
    return spaces.Dict(
        {
            # The network's encoding: agent, walls, traps, one plane per atom, unlock planes,
            # a one-hot plane per automaton state, and the fraction of moves left.
            "grid": spaces.Box(0.0, 1.0, shape=(c, h, w), dtype=np.float32),
            "cell": spaces.Box(low=0, high=np.array([h - 1, w - 1]), shape=(2,), dtype=np.int64),
            "automaton": spaces.Discrete(task.automaton_states),
            "moves_left": spaces.Discrete(task.horizon),
            # The product state's index (world state × automaton state): a tabular agent's key.
            "state": spaces.Discrete(task.states),
        }
    )


def _observation(raw, shape):
    grid, row, col, automaton, moves_left, state = raw
    return {
        "grid": np.frombuffer(grid, dtype=np.float32).reshape(shape),
        "cell": np.array([row, col], dtype=np.int64),
        "automaton": automaton,
        "moves_left": moves_left,
        "state": state,
    }


class LtlzeroEnv(gymnasium.Env):
    """A case as a Gymnasium environment.

    Actions: 0 up, 1 right, 2 down, 3 left; the intended move happens with probability
    ``slip``, else one of the two perpendicular moves. Reward 1 when the run satisfies the
    formula, else 0. ``terminated`` on success or on reaching the automaton's rejecting
    sink; ``truncated`` when the horizon's T − 1 moves are made. ``reset`` draws a start
    uniformly from the valid starts (those from which success is possible within T, as the
    paper's protocol does) unless ``options={"start": (row, col)}`` names one. A run whose
    start already decides it reports that at its first step, without moving.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 8}

    def __init__(self, case, slip=None, horizon=None, semantics=None, render_mode=None):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise _native.LtlzeroError(f"render_mode {render_mode!r}: expected None or 'rgb_array'")
        from . import load_case

        if not isinstance(case, _native.Task):
            case = load_case(case)
            # A spec, as gymnasium.make gives its environments, so that Gymnasium's tools can
            # make another of the same (the case travels as its text).
            name = re.sub(r"[^\w.-]", "_", case.name)
            self.spec = EnvSpec(
                id=f"ltlzero/{name}-v0",
                entry_point="ltlzero.envs:LtlzeroEnv",
                kwargs={"case": case.text, "slip": slip, "horizon": horizon, "semantics": semantics,
                        "render_mode": render_mode},
            )
        self.task = task_of(case, slip, horizon, semantics)
        self.render_mode = render_mode
        self.observation_space = observation_space(self.task)
        self.action_space = spaces.Discrete(4)
        self._episode = _native.Episode(self.task)
        self._shape = self.task.grid_shape

    def _observe(self):
        raw = self._episode.observation()
        letter, status = self._episode.letter()
        return _observation(raw, self._shape), {"letter": letter, "automaton": raw[3], "status": status}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        start = (options or {}).get("start")
        if start is not None:
            start = (int(start[0]), int(start[1]))
        self._episode.reset(int(self.np_random.integers(0, 2**63)), start)
        return self._observe()

    def step(self, action):
        if isinstance(action, np.ndarray) and action.shape == () and np.issubdtype(action.dtype, np.integer):
            action = int(action)
        if isinstance(action, (bool, np.bool_)) or not isinstance(action, (int, np.integer)):
            raise _native.LtlzeroError(f"action {action!r}: an int from 0 (up) to 3 (left)")
        reward, terminated, truncated = self._episode.step(int(action))
        obs, info = self._observe()
        return obs, reward, terminated, truncated, info

    def render(self):
        if self.render_mode is None:
            return None
        pixels, height, width = self._episode.render()
        return np.frombuffer(pixels, dtype=np.uint8).reshape(height, width, 3)

    def close(self):
        self._episode.close()


def make_env(case, slip=None, horizon=None, semantics=None, render_mode=None):
    """A :class:`LtlzeroEnv` of ``case`` (a Case, path, shipped name or case file text).

    ``slip``, ``horizon`` (T, states of a trajectory) and ``semantics`` ("first-acceptance"
    or "end-of-horizon") default to the case's own.
    """
    return LtlzeroEnv(case, slip=slip, horizon=horizon, semantics=semantics, render_mode=render_mode)


class LtlzeroVectorEnv(VectorEnv):
    """``num_envs`` copies of a case stepped together in Rust, one call a batch.

    Observations are batched like the single environment's; ``grids=False`` leaves out the
    encoding (``cell``, ``automaton``, ``moves_left`` and ``state`` remain), which is most
    of a step's cost. An episode that ended restarts at the next step, whose action it
    ignores (Gymnasium's next-step autoreset).
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, case, num_envs, slip=None, horizon=None, semantics=None, grids=True):
        self.task = task_of(case, slip, horizon, semantics)
        self.num_envs = num_envs
        self._episodes = _native.Episodes(self.task, num_envs, grids)
        self._grids = grids
        single = observation_space(self.task)
        if not grids:
            single = spaces.Dict({k: v for k, v in single.spaces.items() if k != "grid"})
        self.single_observation_space = single
        self.single_action_space = spaces.Discrete(4)
        self.observation_space = batch_space(single, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._seed = None

    def _observations(self, raw):
        cells, automata, left, states, grids = raw
        n = self.num_envs
        obs = {
            "cell": np.frombuffer(cells, dtype=np.int64).reshape(n, 2),
            "automaton": np.frombuffer(automata, dtype=np.int64),
            "moves_left": np.frombuffer(left, dtype=np.int64),
            "state": np.frombuffer(states, dtype=np.int64),
        }
        if grids is not None:
            obs["grid"] = np.frombuffer(grids, dtype=np.float32).reshape((n,) + tuple(self.task.grid_shape))
        return obs

    def reset(self, *, seed=None, options=None):
        if seed is None:
            seed = int(np.random.default_rng().integers(0, 2**63))
        elif not isinstance(seed, (int, np.integer)):
            raise _native.LtlzeroError("seed: one int for the batch (episode i draws from stream i)")
        return self._observations(self._episodes.reset(int(seed))), {}

    def step(self, actions):
        actions = np.ascontiguousarray(actions, dtype=np.int64)
        if actions.shape != (self.num_envs,):
            raise _native.LtlzeroError(f"actions of shape {actions.shape}: expected ({self.num_envs},)")
        raw, rewards, terminated, truncated = self._episodes.step(actions.tobytes())
        return (
            self._observations(raw),
            np.frombuffer(rewards, dtype=np.float64),
            np.frombuffer(terminated, dtype=np.bool_),
            np.frombuffer(truncated, dtype=np.bool_),
            {},
        )


def make_vec(case, num_envs, slip=None, horizon=None, semantics=None, grids=True):
    """A :class:`LtlzeroVectorEnv` of ``num_envs`` copies of ``case``."""
    return LtlzeroVectorEnv(case, num_envs, slip=slip, horizon=horizon, semantics=semantics, grids=grids)
