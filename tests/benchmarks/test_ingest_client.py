"""benchmarks/ingest_client.py: light client processes replaying recorded episodes into
a learner on 127.0.0.1 (the toy walk scene; one and several episodes per message)."""

from __future__ import annotations

from pathlib import Path

import pytest

from learner.contract.blocks import encode_block
from learner.contract.wire import encode_episode
from learner.service.server import serve
from tests.support.helpers import counts_add_up, toy_core, toy_episodes
from tests.support.scripts import load_script

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "ingest_client.py"
TOKEN = "bench-token"


def _module():
    return load_script(SCRIPT, "ingest_client")


def test_templates_file_round_trip(tmp_path):
    mod = _module()
    path = tmp_path / "t.bin"
    mod.write_templates(path, [b"ab", b"", b"\x00\x01\x02"], [3, 0, 7])
    assert mod.read_templates(path) == ([b"ab", b"", b"\x00\x01\x02"], [3, 0, 7])


def test_stream_messages_batches_and_numbers_the_episodes(tmp_path):
    mod = _module()
    from protos import mpo_pb2 as pb

    core = toy_core(tmp_path)
    try:
        eps = toy_episodes(core, 2)
        templates = [encode_episode(ep).SerializeToString() for ep in eps]
        steps = [ep.num_steps for ep in eps]
        out, n_steps, _ = mod.stream_messages(templates, steps, 5, 7, 3)
    finally:
        core.stop()
    assert len(out) == 3  # 3 + 3 + 1
    batches = [pb.EpisodeBatch.FromString(b) for b in out]
    assert [len(b.episodes) for b in batches] == [3, 3, 1]
    msgs = [pb.Episode.FromString(e) for b in batches for e in b.episodes]
    assert [m.episode_index for m in msgs] == list(range(7))
    assert {m.worker_id for m in msgs} == {"bench-5"} == {m.incarnation for m in msgs}
    assert n_steps == sum(steps[(5 + i) % 2] for i in range(7))


def test_block_messages_hold_what_encode_block_would(tmp_path):
    mod = _module()
    from protos import mpo_pb2 as pb

    core = toy_core(tmp_path)
    try:
        eps = toy_episodes(core, 3)
        templates = [encode_episode(ep, packed=True).SerializeToString() for ep in eps]
        out, n_steps, _ = mod.stream_messages(templates, [1, 2, 3], 1, 5, 3, "blocks")
        unpacked = [encode_episode(ep).SerializeToString() for ep in eps]
        with pytest.raises(ValueError, match="packed"):
            mod.stream_messages(unpacked, [1, 2, 3], 1, 5, 3, "blocks")
    finally:
        core.stop()
    blocks = [pb.EpisodeBlock.FromString(b) for b in out]
    assert [len(b.scene_id) for b in blocks] == [3, 2]
    assert [i for b in blocks for i in b.episode_index] == list(range(5))
    order = [eps[(1 + i) % 3] for i in range(5)]
    for block, episodes in ((blocks[0], order[:3]), (blocks[1], order[3:])):
        want = encode_block(episodes, "bench-1")
        want.worker_id = "bench-1"
        want.episode_index[:] = block.episode_index
        assert block == want
    assert n_steps == 2 + 3 + 1 + 2 + 3  # templates 1, 2, 0, 1, 2 of steps [1, 2, 3]


@pytest.mark.parametrize(("batch", "form"), [(1, "episodes"), (4, "episodes"), (4, "blocks")])
def test_client_processes_push_every_episode_once(tmp_path, batch, form):
    mod = _module()
    core = toy_core(tmp_path, runtime={"buffer_rounds": 1000.0, "credits": False})
    server, port = serve(core, TOKEN)
    try:
        eps = toy_episodes(core, 3)
        path = tmp_path / "templates.bin"
        mod.write_templates(
            path,
            [encode_episode(ep, packed=form == "blocks").SerializeToString() for ep in eps],
            [ep.num_steps for ep in eps],
        )

        def publish() -> int:
            core.algo.version += 1
            core.publish()
            return core.algo.version

        versions = 0 if batch == 1 else 3  # and the weights fan-out once
        result = mod.run_clients(
            f"127.0.0.1:{port}", TOKEN, str(path), 3, 2, 10, batch,
            publish=publish, versions=versions, gap=0.05, form=form,
        )  # fmt: skip
        status = core.status()
    finally:
        core.stop()
        server.stop(grace=0)
    assert result["errors"] == []
    assert result["procs"] == 2 and result["episodes"] == 30 and result["form"] == form
    assert result["accepted"] == 30 == status["episodes_received"]
    assert result["messages"] == 3 * -(-10 // batch)
    assert status["env_steps"] == result["env_steps"]
    assert counts_add_up(status)
    assert result["env_steps_per_s"] > 0
    if versions:
        b = result["broadcast"]
        assert b["errors"] == [] and b["versions_missing"] == 0
        assert len(b["to_all_seconds"]) == 3 and all(0 < t < 30 for t in b["to_all_seconds"])
    else:
        assert result["broadcast"] is None
