"""Flow control by credits at the learner service: a promised episode is never refused as
overflow, the refusal stays for clients that ignore credits, and many scene streams
against a small buffer, with a learner that trains, throw nothing away as overflow."""

import threading

import envs
from learner.app.cli.main import main
from learner.contract.client import ADDRESS_FILE, OPERATOR_TOKEN_FILE, LearnerClient
from learner.service.server import serve
from scene_workers.client import SceneClient
from tests.support.helpers import TOY, counts_add_up, toy_core, toy_episodes

TOKEN = "credit-token"


def _follow_credit(core, worker_id: str, episodes, incarnation: str) -> int:
    """Push episodes as a scene that follows its credit: each only once promised. Returns
    how many were pushed; all must have been buffered."""
    i = 0
    while i < len(episodes) and i < core.credits.until(worker_id):
        assert core.ingest(episodes[i], incarnation, i) == "accepted"
        i += 1
    return i


def test_promised_episodes_are_buffered_and_the_others_meet_the_refusal(tmp_path):
    core = toy_core(tmp_path, steps_per_round=100, runtime={"buffer_rounds": 1.5})
    assert core.status()["buffer_limit_steps"] == 150
    ticket = core.join_credits("scene-0")
    # no episode seen yet: a slot holds a round (100 steps); room for a round and a slot
    assert (core.credits.reserve, core.credits.until("scene-0")) == (100, 2)
    assert core.buffer_full  # the promises fill the room: nothing for an unpromised one

    episodes = toy_episodes(core, 40)
    pushed = _follow_credit(core, "scene-0", episodes, "inc-0")
    # the credit grew with the room as episodes (8 steps) arrived, and stopped with the
    # buffer within a slot of its bound, never over it
    s = core.status()
    assert pushed == core.credits.until("scene-0") and pushed > 2
    assert 150 - 8 < s["buffer_steps"] <= 150 and s["episodes_overflow"] == 0
    # past the promise: the old refusal judges, once the buffer is full
    refused = 0
    for i in range(pushed, pushed + 3):
        full = core.buffer_full
        result = core.ingest(episodes[i], "inc-0", i)
        assert result == ("overflow" if full else "accepted")
        refused += result == "overflow"
    s = core.status()
    assert refused >= 2 and s["episodes_overflow"] == refused and counts_add_up(s)
    assert s["credits"]["episodes_promised"] == pushed
    assert s["credits"]["episodes_unpromised"] == 3
    assert s["workers"]["scene-0"]["credit"] == 0 and s["credits"]["waiting"] == 1

    # a taken round grants the room again; the stream's leave frees its credit
    assert core.take_round(timeout=1) is not None
    assert core.credits.until("scene-0") > pushed + 3
    assert core.status()["credits"]["waits"] == 1
    core.leave_credits("scene-0", ticket)
    assert core.credits.until("scene-0") is None and not core.buffer_full
    other = toy_episodes(core, 1, scene_id=1)[0]  # scene-1 asked for no credit: room now
    assert core.ingest(other, "inc-1", 0) == "accepted"


def test_the_weights_stream_carries_the_credit_and_sends_notices(tmp_path):
    core = toy_core(tmp_path, steps_per_round=100, runtime={"buffer_rounds": 1.5})
    server, port = serve(core, TOKEN, "127.0.0.1", 0)
    client = LearnerClient(f"127.0.0.1:{port}", TOKEN)
    try:
        stream = client.weights("scene-0", -1, credits=True)
        first = next(stream)  # the version, with this stream's credit merged in
        assert first.version == 0 and first.actors and first.credit.until == 2
        assert core.status()["credits"]["streams"] == 1
        _follow_credit(core, "scene-0", toy_episodes(core, 40), "inc")
        notice = next(stream)  # the credit grew: a notice, no actors
        assert notice.credit.until > 2 and not notice.actors and notice.version == 0
        plain = next(client.weights("scene-1", -1))  # no credits asked: none sent
        assert not plain.HasField("credit") and plain.actors
        stream.cancel()
    finally:
        client.close()
        core.stop()
        server.stop(grace=0)


def test_many_streams_against_a_small_buffer_throw_nothing_away(tmp_path, capsys):
    """16 scenes (SceneClient over gRPC) against a buffer of 1.25 rounds of 200 steps while
    the learner trains 3,000 env steps: zero overflow, every episode accounted for."""
    core = toy_core(tmp_path, scenes=16, steps=3_000, runtime={"buffer_rounds": 1.25})
    server, port = serve(core, TOKEN, "127.0.0.1", 0, operator_token="operator")
    (core.run.path / ADDRESS_FILE).write_text(f"127.0.0.1:{port}")
    (core.run.path / OPERATOR_TOKEN_FILE).write_text("operator")
    scenes = [
        SceneClient(envs.make(TOY), core.problem.mapping, i, i, f"127.0.0.1:{port}", TOKEN)
        for i in range(16)
    ]
    stop = threading.Event()
    trainer = threading.Thread(target=core.train_forever, args=(stop,), daemon=True)
    results: list[dict] = [{}] * len(scenes)

    def play(k: int) -> None:
        results[k] = scenes[k].run()

    threads = [threading.Thread(target=play, args=(k,), daemon=True) for k in range(16)]
    try:
        trainer.start()
        for t in threads:
            t.start()
        for t in threads:
            t.join(timeout=120)
        assert not any(t.is_alive() for t in threads)
        assert main(["status", "--run", str(core.run.path)]) == 0
        shown = capsys.readouterr().out
    finally:
        stop.set()
        for scene in scenes:
            scene.stop_event.set()
        trainer.join(timeout=30)
        core.stop()
        server.stop(grace=0)

    s = core.status()
    assert s["done"] and s["trained_env_steps"] >= 3_000
    assert s["episodes_overflow"] == 0 and sum(r["overflow"] for r in results) == 0
    assert counts_add_up(s) and s["episodes_rejected"] == 0
    assert s["episodes_received"] == sum(r["episodes"] for r in results)
    assert s["credits"]["episodes_unpromised"] == 0
    # the buffer stayed within its bound: each slot reserved the longest episode (8 steps)
    assert s["buffer_peak_steps"] <= s["buffer_limit_steps"]
    # the learner was the bottleneck: scenes waited for credit instead of playing in vain
    assert sum(r["credit_waits"] for r in results) > 0 and s["credits"]["waits"] > 0
    assert "flow control: 16 credit streams" in shown  # the run ended: promises stand
    assert f"promised {s['credits']['episodes_promised']}, unpromised 0" in shown
    assert "overflow 0" in shown and "credit 0 (waited " in shown
    # stale episodes stay few: each scene picks up the newest weights before an episode
    assert s["episodes_stale"] <= 0.05 * s["episodes_received"]


def test_buffered_episodes_gone_stale_give_their_room_back(tmp_path):
    """Episodes that went stale in the buffer free their steps for new promises: the round
    still fills (no learner waiting forever on scenes that wait for credit)."""
    core = toy_core(tmp_path, steps_per_round=100, max_policy_lag=0, runtime={"buffer_rounds": 1.5})
    core.join_credits("scene-0")
    pushed = _follow_credit(core, "scene-0", toy_episodes(core, 14), "inc")
    until = core.credits.until("scene-0")
    assert pushed == 14 and 100 <= core.status()["buffer_steps"] < 150
    core.algo.version += 1  # as if an update had been published: the buffer is stale
    assert core.take_round(timeout=0.2) is None  # dropped, no round yet
    s = core.status()
    assert s["episodes_stale"] == 14 and s["buffer_steps"] == 0 and counts_add_up(s)
    assert core.credits.until("scene-0") > until  # their room, promised again
