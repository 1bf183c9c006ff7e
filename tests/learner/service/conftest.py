"""The learner's gRPC service on 127.0.0.1, in this process (no Ray), for the door's tests."""

import pytest

from learner.contract.client import LearnerClient
from learner.service.server import serve
from tests.support.helpers import toy_core

TOKEN = "test-token"


@pytest.fixture
def service(tmp_path):
    """A toy learner core (200 kB episode limit, a buffer of 20 rounds) served with
    ``TOKEN``, and a client: ``(core, client, port)``."""
    core = toy_core(tmp_path, runtime={"max_episode_bytes": 200_000, "buffer_rounds": 20.0})
    server, port = serve(core, TOKEN, "127.0.0.1", 0, max_episode_bytes=200_000)
    client = LearnerClient(f"127.0.0.1:{port}", TOKEN)
    yield core, client, port
    client.close()
    core.stop()
    server.stop(grace=0)
