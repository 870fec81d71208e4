"""LTLZero's grid worlds and LTLf tasks as Gymnasium environments, each with its exact optimum.

    import gymnasium, ltlzero
    env = gymnasium.make("ltlzero/office_world-v0")          # a shipped case study
    env = ltlzero.make_env("my_case.toml", slip=0.8)           # any case file
    env = ltlzero.make_env(ltlzero.generate("maze", size=12))  # a generated world
    ltlzero.optimum(case)                  # the exact optimum, mean over the valid starts
    ltlzero.evaluate(policy, case)         # the exact success of any policy, beside sampled runs

Everything is computed by the Rust library the `learner` and `actor` binaries use; bad
input raises :class:`LtlzeroError` (a ``ValueError``) with the library's located message.
"""

import json as _json

from . import _native
from ._native import LtlzeroError, Case, wilson
from .envs import LtlzeroEnv, LtlzeroVectorEnv, make_env, make_vec, task_of
from .scoring import evaluate, optimum, Run, load_run
from .control import Client

__all__ = [
    "LtlzeroError", "Case", "Client", "LtlzeroEnv", "LtlzeroVectorEnv", "Run", "cases", "dfa",
    "evaluate", "generate", "load_case", "load_run", "make_env", "make_vec", "optimum", "task_of",
    "wilson",
]


def load_case(source):
    """A case: a path to a case file, a shipped case's name (see :func:`cases`), or a case file's text."""
    if isinstance(source, Case):
        return source
    return _native.load_case(str(source))


def cases():
    """The names of the case files shipped with the package (the paper's case studies)."""
    return list(_native.shipped_cases())


def generate(family, size, seed=0, targets=None, order=None, hazards=None, slip=0.8):
    """A generated world and task, as ``learner generate FAMILY --size N --seed S`` writes it.

    family: "warehouse", "rooms" or "maze"; order: "ordered" or "unordered" targets.
    """
    return _native.generate(family, size, seed, targets, order, hazards, slip)


def dfa(formula):
    """The minimal DFA of an LTLf formula, as the dict ``learner dfa FORMULA`` prints."""
    return _json.loads(_native.dfa_json(formula))


def _register():
    import gymnasium

    for name in _native.shipped_cases():
        env_id = f"ltlzero/{name}-v0"
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point="ltlzero.envs:LtlzeroEnv", kwargs={"case": name})


_register()
