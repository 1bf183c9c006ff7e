"""``RunDir.log``: ``metrics.jsonl`` keeps the Elo of every league player; TensorBoard gets a
bounded set of tags, however many snapshots the league has taken: each policy's latest Elo,
the scripted players' and its pool's best and mean, not one tag per snapshot."""

from __future__ import annotations

import pytest

from learner.algo.league import League
from learner.contract.config import LeagueConfig
from learner.service.rundir import RunDir, tensorboard_scalars

USV = [["attacker"], ["defender"]]


def _tags(run: RunDir) -> set[str]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    run.close()
    acc = EventAccumulator(str(run.path / "tb"), size_guidance={"scalars": 0})
    acc.Reload()
    return set(acc.Tags()["scalars"])


def _league_run(path, snapshots: int) -> tuple[RunDir, list[dict]]:
    """A run that logs a row after each of ``snapshots`` snapshots (pool of 4), each row
    the league's stats after the latest attacker beat its pool's newest snapshot."""
    league = League(USV, LeagueConfig(snapshot_every=1, pool_size=4), seed=0, has_scripted=True)
    run = RunDir(path)
    rows = []
    for version in range(1, snapshots + 1):
        league.snapshot(version, {"attacker": {}, "defender": {}})
        league.rate_series("attacker@latest", f"defender@v{version}", 3.0, 4)
        league.rate_series("attacker@latest", "scripted:defender", 1.0, 2)
        row = {"charts/env_steps": 1000 * version, "updates": version, **league.stats()}
        run.log(row)
        rows.append(row)
    return run, rows


def test_tensorboard_tags_do_not_grow_with_the_snapshots(tmp_path):
    few, _ = _league_run(tmp_path / "few", 5)
    many, rows = _league_run(tmp_path / "many", 60)
    tags_few, tags_many = _tags(few), _tags(many)
    assert tags_many == tags_few
    elo = sorted(t for t in tags_many if t.endswith("elo") or "/pool_elo_" in t)
    assert elo == [
        "league/attacker/pool_elo_best",
        "league/attacker/pool_elo_mean",
        "league/attacker@latest/elo",
        "league/defender/pool_elo_best",
        "league/defender/pool_elo_mean",
        "league/defender@latest/elo",
        "league/scripted:attacker/elo",
        "league/scripted:defender/elo",
    ]
    assert len(tags_many) == 2 + len(elo) + 2  # updates, env steps; pool_size per policy
    # metrics.jsonl: every player's Elo, the 4 pooled snapshots of each policy among them
    last = many.metrics()[-1]
    snapshots = sorted(k for k in last if "@v" in k)
    assert len(snapshots) == 8
    assert [k for k in snapshots if k.startswith("league/defender")] == [
        f"league/defender@v{v}/elo" for v in (57, 58, 59, 60)
    ]
    assert len({k for r in many.metrics() for k in r if "@v" in k}) == 2 * 60


def test_the_pool_numbers_are_its_best_and_mean_elo():
    row = {
        "charts/env_steps": 10,
        "league/attacker@latest/elo": 1250.0,
        "league/attacker@v1/elo": 1200.0,
        "league/attacker@v2/elo": 1230.0,
        "league/attacker@v3/elo": 1180.0,
        "league/scripted:defender/elo": 1100.0,
        "league/attacker/pool_size": 3.0,
        "attacker/losses/approx_kl": 0.01,
        "eval/attacker/success_rate": None,  # a non-finite value, as log cleans it
    }
    assert tensorboard_scalars(row) == {
        "charts/env_steps": 10,
        "league/attacker@latest/elo": 1250.0,
        "league/scripted:defender/elo": 1100.0,
        "league/attacker/pool_size": 3.0,
        "attacker/losses/approx_kl": 0.01,
        "league/attacker/pool_elo_best": 1230.0,
        "league/attacker/pool_elo_mean": pytest.approx(1203.333333),
    }
