"""The learner's two tokens and its health service, on 127.0.0.1 in this process (no Ray):
the control calls need the operator token (the scene token is PERMISSION_DENIED, a wrong
or missing one UNAUTHENTICATED), and ``grpc.health.v1`` says SERVING while the learner is
up, NOT_SERVING once it drains, without a token."""

import socket
import threading
import time

import grpc
import pytest
from grpc_health.v1 import health_pb2, health_pb2_grpc

import envs
from learner.app.cli.main import main
from learner.contract.client import (
    ADDRESS_FILE,
    OPERATOR_TOKEN_FILE,
    TOKEN_FILE,
    LearnerClient,
    LearnerUnavailable,
)
from learner.contract.wire import encode_episode
from learner.service.server import serve
from scene_workers.client import SceneClient
from tests.support.helpers import TOY, counts_add_up, toy_core, toy_episodes

SCENE, OPERATOR = "scene-token", "operator-token"
SERVING = health_pb2.HealthCheckResponse.SERVING
NOT_SERVING = health_pb2.HealthCheckResponse.NOT_SERVING


@pytest.fixture
def service(tmp_path):
    core = toy_core(tmp_path)
    server, port = serve(core, SCENE, "127.0.0.1", 0, operator_token=OPERATOR)
    clients = {}

    def client(token):
        clients[token] = clients.get(token) or LearnerClient(f"127.0.0.1:{port}", token)
        return clients[token]

    yield core, server, port, client
    for c in clients.values():
        c.close()
    core.stop()
    server.stop(grace=0)


def _code(call) -> grpc.StatusCode:
    with pytest.raises(grpc.RpcError) as err:
        call()
    return err.value.code()


def _health(port: int, service: str = "mpo.v1.Learner") -> int:
    with grpc.insecure_channel(f"127.0.0.1:{port}") as channel:
        stub = health_pb2_grpc.HealthStub(channel)
        return stub.Check(health_pb2.HealthCheckRequest(service=service), timeout=5).status


def _until(check, timeout: float = 5.0):
    deadline = time.monotonic() + timeout
    while not check():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.02)


def test_the_operator_token_makes_the_control_calls(service, tmp_path):
    core, _, _, client = service
    assert client(OPERATOR).scale(3).target_scenes == 3 and core.target_scenes == 3
    reply = client(OPERATOR).checkpoint()
    assert reply.version == 0 and reply.path.endswith("ckpt-000000.pt")
    assert client(OPERATOR).status().target_scenes == 3  # the status too
    assert core.status()["episodes_rejected"] == 0


def test_the_scene_token_is_denied_the_control_calls(service):
    core, _, _, client = service
    scene = client(SCENE)
    assert _code(lambda: scene.scale(5)) == grpc.StatusCode.PERMISSION_DENIED
    assert _code(lambda: scene.checkpoint()) == grpc.StatusCode.PERMISSION_DENIED
    assert core.target_scenes == 2 and core.run.latest_checkpoint() is None  # nothing changed
    # and it keeps its own calls: push an episode, read the status
    ep = toy_episodes(core, 1)[0]
    assert scene.push([encode_episode(ep, "inc", 0)]).accepted == 1
    s = scene.status()
    assert s.rejected_by_reason["permission_denied"] == 2 and s.episodes_rejected == 2
    assert s.episodes_buffered == 1 and counts_add_up(core.status())


@pytest.mark.parametrize("token", ["not-a-token", "", f"{OPERATOR}x", f"{SCENE} "])
def test_wrong_and_missing_tokens_are_unauthenticated(service, token):
    core, _, port, client = service
    intruder = client(token)
    if token == "":  # no authorization header at all
        intruder.metadata = ()
    for call in (
        lambda: intruder.scale(1),
        lambda: intruder.checkpoint(),
        lambda: intruder.status(),
    ):
        assert _code(call) == grpc.StatusCode.UNAUTHENTICATED
    assert core.target_scenes == 2 and core.run.latest_checkpoint() is None
    assert core.status()["rejected_by_reason"] == {"unauthenticated": 3}


def test_without_an_operator_token_nobody_may_scale(tmp_path):
    core = toy_core(tmp_path)
    server, port = serve(core, SCENE, "127.0.0.1", 0)
    scene = LearnerClient(f"127.0.0.1:{port}", SCENE)
    try:
        assert _code(lambda: scene.scale(1)) == grpc.StatusCode.PERMISSION_DENIED
    finally:
        scene.close()
        server.stop(grace=0)
    with pytest.raises(ValueError, match="must differ"):
        serve(core, SCENE, "127.0.0.1", 0, operator_token=SCENE)


def test_health_serving_while_up_not_serving_while_draining(service):
    core, server, port, client = service
    assert _health(port) == SERVING and _health(port, "") == SERVING  # no token sent
    assert _code(lambda: _health(port, "other.Service")) == grpc.StatusCode.NOT_FOUND
    assert client(SCENE).wait_serving(5.0) is True
    core.stop()  # the run is over: the learner drains, and says so within its poll
    _until(lambda: _health(port) == NOT_SERVING)
    assert _health(port, "") == NOT_SERVING
    assert client(SCENE).status().done  # still answering while it drains
    assert client(SCENE).wait_serving(5.0) is False


def test_health_not_serving_once_the_server_drains(service):
    _, server, port, _ = service
    assert _health(port) == SERVING
    server.drain()  # what LearnerActor.shutdown does first
    assert _health(port) == NOT_SERVING


def test_a_scene_waits_for_serving_and_plays_nothing_for_a_drained_learner(service):
    core, server, port, _ = service
    server.drain()
    client = SceneClient(envs.make(TOY), core.problem.mapping, 0, 0, f"127.0.0.1:{port}", SCENE)
    stats = client.run()
    assert stats["episodes"] == 0 and client.done.is_set()
    assert core.status()["episodes_received"] == 0


def test_no_learner_is_a_clear_error_after_the_timeout():
    with socket.socket() as s:  # a port of 127.0.0.1 that nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    client = LearnerClient(f"127.0.0.1:{port}", SCENE)
    started = time.monotonic()
    with pytest.raises(LearnerUnavailable, match=rf"127.0.0.1:{port} is not serving after 1 s"):
        client.wait_serving(1.0)
    assert time.monotonic() - started < 3.0
    stop = threading.Event()
    stop.set()
    assert client.wait_serving(30.0, stop.is_set) is False  # asked to stop: no wait
    client.close()


def test_mpo_operator_commands_read_the_operator_token(service, tmp_path, capsys):
    core, _, port, _ = service
    run = tmp_path / "live"
    run.mkdir()
    (run / ADDRESS_FILE).write_text(f"127.0.0.1:{port}")
    (run / TOKEN_FILE).write_text(SCENE)
    assert main(["scale", "--run", str(run), "--scenes", "4"]) == 2  # no operator token
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "operator token" in err[0] and OPERATOR_TOKEN_FILE in err[0]
    (run / OPERATOR_TOKEN_FILE).write_text(OPERATOR + "\n")
    assert main(["scale", "--run", str(run), "--scenes", "4"]) == 0 and core.target_scenes == 4
    assert main(["checkpoint", "--run", str(run)]) == 0
    assert "checkpoint of version 0" in capsys.readouterr().out
    assert main(["status", "--run", str(run)]) == 0
    assert "scene workers (target 4)" in capsys.readouterr().out
    (run / OPERATOR_TOKEN_FILE).write_text(SCENE)  # the scene token where the operator's goes
    assert main(["scale", "--run", str(run), "--scenes", "1"]) == 2
    err = capsys.readouterr().err
    assert "PERMISSION_DENIED" in err and core.target_scenes == 4
