"""The exact optimum of a task, and the exact success of any policy on it.

The exact figures come from the solver (backward induction over the product MDP with the
world's true probabilities), not from rollouts; sampled rollouts are reported beside them
with a 95% Wilson interval, and the two must agree within it.
"""

import numpy as np

from . import _native
from .envs import _observation, task_of


def optimum(case, slip=None, horizon=None, semantics=None):
    """The exact optimal probability of success, as a dict: ``optimum`` (the mean over the
    valid starts, the paper's figure), ``valid_starts`` and ``per_start`` {(row, col): p}."""
    task = task_of(case, slip, horizon, semantics)
    mean, per_start = task.optimum()
    return {
        "optimum": mean,
        "valid_starts": len(task.valid_starts),
        "per_start": {(r, c): p for r, c, p in per_start},
    }


class Run:
    """A run directory written by ``learner train`` or ``learner baseline``.

    Call it with an observation of an environment made with :meth:`env` to get its move.
    """

    def __init__(self, path):
        self._run = _native.Run(str(path))

    case = property(lambda self: self._run.case)
    slip = property(lambda self: self._run.slip)
    horizon = property(lambda self: self._run.horizon)
    semantics = property(lambda self: self._run.semantics)
    method = property(lambda self: self._run.method)

    def env(self, horizon=None, render_mode=None):
        """An environment of the run's case at its slip and semantics (its horizon unless told)."""
        from .envs import LtlzeroEnv

        return LtlzeroEnv(self.case, slip=self.slip, horizon=horizon or self.horizon,
                          semantics=self.semantics, render_mode=render_mode)

    def __call__(self, observation):
        return self._run.act(int(observation["state"]), int(observation["moves_left"]))

    def __repr__(self):
        return f"Run({self.method} on {self.case.name}, p = {self.slip}, T = {self.horizon})"


def load_run(path):
    """A saved run (see :class:`Run`)."""
    return Run(path)


def _asker(task, policy):
    """``policy`` as the solver asks it: (state index, moves left) -> action."""
    shape = task.grid_shape
    if isinstance(policy, np.ndarray):
        table = policy
        if table.ndim == 1 and table.shape[0] == task.states:
            return lambda state, left: int(table[state])
        if table.ndim == 2 and table.shape == (task.horizon, task.states):
            return lambda state, left: int(table[left, state])
        raise _native.LtlzeroError(
            f"a policy table of shape {table.shape}: expected ({task.states},) (a move per state) "
            f"or ({task.horizon}, {task.states}) (per moves left and state)"
        )
    if callable(policy):
        act = policy
    elif hasattr(policy, "predict"):
        act = lambda obs: policy.predict(obs, deterministic=True)[0]
    else:
        raise _native.LtlzeroError(f"a policy of type {type(policy).__name__}: expected a callable, a table or a Run")

    def ask(state, left):
        answer = act(_observation(task.observation(state, left), shape))
        if isinstance(answer, np.ndarray) and answer.size == 1:
            answer = answer.reshape(())
        if isinstance(answer, (bool, np.bool_)) or not isinstance(answer, (int, np.integer, np.ndarray)):
            raise _native.LtlzeroError(f"the policy answered {answer!r}: an int from 0 (up) to 3 (left)")
        return int(answer)

    return ask


def evaluate(policy, case=None, slip=None, horizon=None, semantics=None, sampled=1000, seed=None):
    """The exact success of ``policy``, mean over the valid starts, beside the optimum.

    ``policy``: a callable from an observation to an action; an object with a
    Stable-Baselines3-style ``predict(obs, deterministic=True)``; a table of actions
    (numpy, by ``state``, or by ``moves_left`` and ``state``); or a :class:`Run` (scored as
    ``learner eval`` scores it, on its own case unless ``case`` is given). The policy is
    asked once about every (state, moves left) it can reach. Returns a dict: ``exact``,
    ``optimum``, ``ratio``, ``sampled`` (the fraction of ``sampled`` rollouts that succeeded),
    ``interval`` (its 95% Wilson interval), ``runs`` and ``valid_starts``. ``seed`` seeds the
    rollouts (default 0; for a run, ``learner eval``'s).
    """
    if isinstance(policy, Run) and case is None:
        if slip is not None or semantics is not None:
            raise _native.LtlzeroError("a run is scored at its own slip and semantics: give case= to score it elsewhere")
        exact, fraction, best, valid = policy._run.evaluate(horizon, sampled, seed)
        successes = round(fraction * sampled)
    else:
        if case is None:
            raise _native.LtlzeroError("evaluate(policy, case): which case?")
        task = task_of(case, slip, horizon, semantics)
        if isinstance(policy, Run):
            run = policy
            policy = lambda obs: run._run.act(int(obs["state"]), int(obs["moves_left"]))
        exact, successes, _ = task.score(_asker(task, policy), sampled, 0 if seed is None else seed)
        best = task.optimum()[0]
        valid = len(task.valid_starts)
    low, high = _native.wilson(successes, sampled)
    return {
        "exact": exact,
        "optimum": best,
        "ratio": exact / best if best > 0 else 0.0,
        "sampled": successes / sampled if sampled else 0.0,
        "interval": (low, high),
        "runs": sampled,
        "valid_starts": valid,
    }
