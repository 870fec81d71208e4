"""Start, watch and stop experiments on a ``learner serve`` from Python (the gRPC service
``learner ctl`` uses)."""

import json
import time

from . import _native


class Client:
    """A connection to a learner: ``Client("http://127.0.0.1:50051", token=...)``.

    ``tls_ca``: a path to the PEM file of the CA that signed the learner's certificate
    (for ``https://`` URLs); ``tls_domain``: the name on the certificate, when it is not the
    URL's host.
    """

    def __init__(self, url, token=None, tls_ca=None, tls_domain=None):
        pem = None
        if tls_ca is not None:
            with open(tls_ca, encoding="utf-8") as f:
                pem = f.read()
        self._client = _native.Client(url, token, pem, tls_domain)

    def start(self, case, settings=None):
        """Starts an experiment on ``case`` (a Case, path, shipped name or text) with
        ``settings`` ({name: value}, as ``learner ctl start --set name=value``); its id."""
        from . import load_case

        pairs = [(str(k), str(v)) for k, v in (settings or {}).items()]
        return self._client.start(load_case(case), pairs)

    def stop(self, experiment_id):
        """Stops an experiment; its final status (a dict)."""
        return json.loads(self._client.stop(experiment_id))

    def status(self, experiment_id=None):
        """One experiment's status (a dict), or a list of all of them."""
        statuses = [json.loads(s) for s in self._client.status(experiment_id)]
        return statuses[0] if experiment_id is not None else statuses

    def wait(self, experiment_id, timeout=None, poll=1.0):
        """Waits until the experiment is no longer running; its final status."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            status = self.status(experiment_id)
            if status["state"] != "running":
                return status
            if deadline is not None and time.monotonic() > deadline:
                raise TimeoutError(f"{experiment_id} still running after {timeout} s")
            time.sleep(poll)
