"""Shared fixtures: the `learner` binary (tests/python.rs passes its path), scratch dirs."""

import os
import subprocess
import sys

import pytest

# The examples are importable from the tests, so that what they show is tested.
sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "examples"))


@pytest.fixture(scope="session")
def learner():
    """The path of the workspace's `learner` binary; the test is skipped without one."""
    path = os.environ.get("LTLZERO_LEARNER")
    if not path:
        pytest.skip("LTLZERO_LEARNER is not set (tests/python.rs sets it)")
    return path


@pytest.fixture(scope="session")
def workspace():
    return os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def run(*args, **kwargs):
    """Runs a command that must succeed; its stdout."""
    done = subprocess.run(args, capture_output=True, text=True, **kwargs)
    assert done.returncode == 0, f"{args}: {done.stderr}"
    return done.stdout
