"""When the learner writes a checkpoint: every ``checkpoint_every`` rounds, and also once
``checkpoint_seconds`` have passed since the last one; how long each took is logged."""

from __future__ import annotations

import time

import pytest

from learner.contract.config import ConfigError, TrainConfig
from learner.service.rundir import checkpoint_due
from tests.support.helpers import toy_core, toy_episodes


def test_due_by_rounds_or_by_seconds():
    assert [checkpoint_due(r, 3, 0.0, 0.0) for r in range(1, 7)] == [0, 0, 1, 0, 0, 1]
    assert not checkpoint_due(5, 0, 1e9, 0.0)  # 0 rounds: never by rounds, no seconds
    assert checkpoint_due(1, 0, 30.0, 30.0) and not checkpoint_due(1, 0, 29.9, 30.0)
    assert checkpoint_due(1, 10, 31.0, 30.0)  # whichever comes first
    with pytest.raises(ConfigError, match="checkpoint_seconds"):
        TrainConfig.from_dict({"checkpoint_seconds": -1})


def _rounds(core, n):
    rows = []
    for _ in range(n):
        while core.status()["buffer_steps"] < core.cfg.steps_per_round:
            for ep in toy_episodes(core, 4):
                core.ingest(ep)
        rows.append(core.train_once(timeout=5))
    return rows


def test_the_core_checkpoints_by_seconds_and_logs_the_cost(tmp_path):
    core = toy_core(tmp_path, checkpoint_every=0, checkpoint_seconds=600.0, steps=100_000)
    ckpts = core.run.ckpt_dir
    _rounds(core, 1)
    assert not list(ckpts.glob("ckpt-*.pt"))  # no rounds cadence, 600 s not passed yet
    core._checkpointed = time.monotonic() - 600.0  # as if ten minutes had passed
    rows = _rounds(core, 2)
    assert [p.name for p in sorted(ckpts.glob("ckpt-*.pt"))] == ["ckpt-000002.pt"]
    assert 0 < rows[1]["charts/checkpoint_seconds"] < 5  # in the row after the checkpoint
    assert "charts/checkpoint_seconds" not in rows[0]
