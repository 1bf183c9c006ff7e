"""The learner's gRPC service on 127.0.0.1, in this process (no Ray)."""

import grpc
import numpy as np
import pytest

from learner.contract.client import LearnerClient
from learner.contract.wire import decode_weights, encode_episode, to_tensor
from learner.service.server import serve
from tests.learner.service.conftest import TOKEN
from tests.support.helpers import counts_add_up, toy_core, toy_episodes


def _buffer(core):
    return [id(ep) for ep in core._buffer], core._buffer_steps


def test_push_counts_and_weights_stream(service):
    core, client, _ = service
    episodes = toy_episodes(core, 5)
    reply = client.push(encode_episode(ep, "inc-a", i) for i, ep in enumerate(episodes))
    assert (reply.accepted, reply.stale) == (5, 0)
    s = core.status()
    assert s["episodes_received"] == 5 and s["episodes_buffered"] == 5
    assert s["env_steps"] == sum(ep.num_steps for ep in episodes)
    assert s["workers"]["scene-0"]["next_episode_index"] == 5

    stream = client.weights("scene-0", -1)
    first = next(stream)
    assert first.version == 0 and not first.done
    more = toy_episodes(core, 60, seed=1)
    client.push(encode_episode(ep, "inc-a", 5 + i) for i, ep in enumerate(more))
    row = core.train_once(timeout=5)
    assert row is not None and row["updates"] == 1
    second = next(stream)
    assert second.version == 1
    version, weights, _ = decode_weights(second)
    np.testing.assert_array_equal(
        weights["walker"].arrays["w0"], core.algo.actor_weights()["walker"].arrays["w0"]
    )
    stream.cancel()
    # a re-sent episode (same incarnation and index) is not trained twice
    client.push([encode_episode(more[-1], "inc-a", 64)])
    assert core.status()["episodes_duplicate"] == 1


def test_wrong_token_is_refused(service):
    core, _, port = service
    intruder = LearnerClient(f"127.0.0.1:{port}", "not-the-token")
    before = _buffer(core)
    with pytest.raises(grpc.RpcError) as err:
        intruder.push([encode_episode(toy_episodes(core, 1)[0], "x", 0)])
    assert err.value.code() == grpc.StatusCode.UNAUTHENTICATED
    with pytest.raises(grpc.RpcError) as err:
        intruder.status()
    assert err.value.code() == grpc.StatusCode.UNAUTHENTICATED
    assert core.status()["rejected_by_reason"]["unauthenticated"] == 2
    assert _buffer(core) == before
    intruder.close()


def test_malformed_episode_is_refused_and_changes_nothing(service):
    core, client, _ = service
    good, bad = toy_episodes(core, 2)
    client.push([encode_episode(good, "inc", 0)])
    before = _buffer(core)
    msg = encode_episode(bad, "inc", 1)
    T = len(bad.trajectories["walker_0"])
    to_tensor(np.full((T, 3), np.inf, np.float32), msg.trajectories[0].obs)
    with pytest.raises(grpc.RpcError) as err:
        client.push([msg])
    assert err.value.code() == grpc.StatusCode.INVALID_ARGUMENT
    assert "not_finite" in err.value.details()
    assert _buffer(core) == before
    s = core.status()
    assert s["rejected_by_reason"] == {"not_finite": 1}
    assert s["workers"]["scene-0"]["next_episode_index"] == 1  # the refused one left no trace


def test_oversized_episode_is_refused(service):
    core, client, _ = service
    ep = toy_episodes(core, 1)[0]
    msg = encode_episode(ep, "inc", 0)
    msg.trajectories[0].outcome = "x" * 300_000  # over the 200 kB limit
    with pytest.raises(grpc.RpcError) as err:
        client.push([msg])
    assert err.value.code() == grpc.StatusCode.RESOURCE_EXHAUSTED
    assert core.status()["rejected_by_reason"] == {"too_large": 1}
    assert core.status()["episodes_buffered"] == 0


def test_stale_episodes_are_not_trained(tmp_path):
    core = toy_core(tmp_path, max_policy_lag=0)
    old = toy_episodes(core, 80)  # acted with version 0
    for i, ep in enumerate(old[:60]):
        core.ingest(ep, "inc", i)
    core.train_once(timeout=5)  # version 1
    results = [core.ingest(ep, "inc", 60 + i) for i, ep in enumerate(old[60:])]
    assert results == ["stale"] * 20
    s = core.status()
    assert s["episodes_stale"] == 20
    assert (
        s["episodes_received"]
        == s["episodes_trained"] + s["episodes_stale"] + s["episodes_buffered"]
    )


def _self_signed(tmp_path):
    """A self-signed pair for localhost and 127.0.0.1 (the one ``mpo serve
    --tls-self-signed`` makes), as PEM files."""
    from learner.serve.tls import write_self_signed

    _, cert = write_self_signed(tmp_path, "127.0.0.1")
    return str(cert), str(cert.parent / "key.pem")


def test_tls(tmp_path):
    cert, key = _self_signed(tmp_path)
    core = toy_core(tmp_path)
    server, port = serve(core, TOKEN, "127.0.0.1", 0, tls_cert=cert, tls_key=key)
    try:
        secure = LearnerClient(f"localhost:{port}", TOKEN, tls_ca=cert)
        episodes = toy_episodes(core, 3)
        reply = secure.push(encode_episode(ep, "inc", i) for i, ep in enumerate(episodes))
        assert reply.accepted == 3
        plain = LearnerClient(f"localhost:{port}", TOKEN)
        with pytest.raises(grpc.RpcError) as err:
            plain.status(timeout=3)
        assert err.value.code() in (grpc.StatusCode.UNAVAILABLE, grpc.StatusCode.DEADLINE_EXCEEDED)
        assert core.status()["episodes_received"] == 3
        secure.close()
        plain.close()
    finally:
        core.stop()
        server.stop(grace=0)


def test_full_buffer_refuses_at_once_and_a_round_takes_it_all(service):
    core, client, _ = service
    core._max_buffer_steps = 150  # 1.5 rounds of 100 steps
    core.cfg.steps_per_round = 100
    stream = client.weights("scene-0", -1)
    assert next(stream).version == 0
    episodes = toy_episodes(core, 80)
    results = [core.ingest(ep, "inc", i) for i, ep in enumerate(episodes)]
    kept = [ep for ep, r in zip(episodes, results, strict=True) if r == "accepted"]
    steps = sum(ep.num_steps for ep in kept)
    # the buffer accepts until it holds 1.5 rounds (150 steps), then refuses: bounded
    assert 150 <= steps < 150 + max(ep.num_steps for ep in episodes)
    assert results[: len(kept)] == ["accepted"] * len(kept)
    assert set(results[len(kept) :]) == {"overflow"}
    s = core.status()
    assert s["episodes_overflow"] == 80 - len(kept) and counts_add_up(s)
    notice = next(stream)  # the weights stream tells the worker to pause
    assert notice.buffer_full and notice.version == 0 and len(notice.actors) == 0
    round_ = core.take_round(timeout=1)
    assert [id(e) for e in round_] == [id(e) for e in kept]  # the whole buffer, in order
    assert core.status()["episodes_buffered"] == 0
    more = toy_episodes(core, 1, seed=9)[0]
    assert core.ingest(more, "inc", 80) == "accepted"  # room again
    stream.cancel()


def test_a_resumed_learner_keeps_the_runs_episode_accounting(tmp_path):
    """The checkpoint keeps the counts, so that a resumed run's status (and summary.json)
    covers the whole run; the episodes buffered at the checkpoint went with the learner's
    process and are counted lost."""
    from learner.service.core import LearnerCore

    core = toy_core(tmp_path)
    episodes = toy_episodes(core, 40)
    for i, ep in enumerate(episodes[:30]):
        core.ingest(ep, "inc-a", i)
    assert core.train_once(timeout=5) is not None
    trained = core.status()["episodes_trained"]
    for i, ep in enumerate(episodes[30:33], start=30):
        assert core.ingest(ep, "inc-a", i) == "accepted"
    assert core.ingest(episodes[32], "inc-a", 32) == "duplicate"
    core.count_reject("unauthenticated")
    before = core.status()
    assert before["episodes_buffered"] == 3 and counts_add_up(before)
    core.checkpoint()

    resumed = LearnerCore(
        core.cfg, core.algo, core.problem, core.run, state=core.run.load_checkpoint()
    )
    s = resumed.status()
    assert s["episodes_trained"] == trained == 30
    assert s["episodes_received"] == before["episodes_received"] - 3 == 32
    assert s["episodes_lost"] == before["episodes_lost"] + 3 == 3
    assert s["episodes_duplicate"] == 1 and s["rejected_by_reason"] == {"unauthenticated": 1}
    assert s["episodes_buffered"] == 0 and counts_add_up(s)
