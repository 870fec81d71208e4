"""The learner's control service from Python, against a real `learner serve`."""

import subprocess

import pytest

import ltlzero

TOKEN = "python-test-token"


@pytest.fixture
def served(learner, tmp_path):
    process = subprocess.Popen(
        [learner, "serve", "--listen", "127.0.0.1:0", "--data-dir", str(tmp_path)],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env={"LTLZERO_TOKEN": TOKEN, "PATH": ""},
    )
    line = process.stdout.readline()
    assert line.startswith("listening on "), line
    yield "http://" + line.split()[-1]
    process.kill()
    process.wait()


def test_a_notebook_starts_watches_and_stops_an_experiment(served):
    client = ltlzero.Client(served, token=TOKEN)
    experiment = client.start("sequential_delivery_0", {"slip": 0.8, "horizon": 50, "max_seconds": 120})
    status = client.status(experiment)
    assert status["state"] == "running" and status["case_name"] == "sequential_delivery_0"
    assert experiment in [s["experiment_id"] for s in client.status()]
    stopped = client.stop(experiment)
    assert stopped["state"] == "stopped"
    assert client.wait(experiment, timeout=10)["state"] == "stopped"


def test_a_wrong_token_and_an_unreachable_learner_raise(served):
    with pytest.raises(ltlzero.LtlzeroError, match="refused"):
        ltlzero.Client(served, token="wrong").status()
    with pytest.raises(ltlzero.LtlzeroError, match="cannot reach"):
        ltlzero.Client("http://127.0.0.1:1")
