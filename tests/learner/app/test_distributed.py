"""The distributed runtime on one local Ray: 2 scene workers and the learner."""

import json
import os
import re
import signal
import time
import urllib.request
from pathlib import Path

import pytest
import ray

from learner.app.distributed import launch
from learner.app.job import Job
from learner.app.summary import ACCOUNTING
from tests.support.helpers import counts_add_up, toy_cfg

pytestmark = [pytest.mark.ray, pytest.mark.slow]


def _check_counts(status, workers):
    pushed = sum(w["pushed"] for w in workers.values())
    assert status["episodes_received"] == pushed
    assert counts_add_up(status)


def test_short_run_counts_add_up(ray_session, tmp_path):
    cfg = toy_cfg(steps=3_000, steps_per_round=300)
    out = tmp_path / "run"
    summary = launch(cfg, out, progress=False)
    assert summary["env_steps"] >= 3_000
    counts = summary["counts"]
    assert counts["episodes_rejected"] == 0 and counts["episodes_lost"] == 0
    # what a user reads after the run: every outcome, and the refusals' reasons
    written = json.loads((out / "summary.json").read_text())["counts"]
    assert written == counts and counts["rejected_by_reason"] == {}
    assert set(written) == {f"episodes_{k}" for k in ACCOUNTING} | {"rejected_by_reason"}
    status = {**counts}
    _check_counts(status, summary["workers"])
    assert sorted(summary["workers"]) == ["scene-0", "scene-1"]
    assert all(w["episodes"] > 0 for w in summary["workers"].values())
    # flow control by credits: the scenes played only promised episodes, none refused
    flow = json.loads((out / "summary.json").read_text())["flow_control"]
    assert counts["episodes_overflow"] == 0 and flow["env_steps_overflow"] == 0
    assert flow["episodes_unpromised"] == 0 and flow["episodes_promised"] > 0
    assert all("credit_waits" in w for w in summary["workers"].values())
    rows = [json.loads(x) for x in (out / "metrics.jsonl").read_text().splitlines()]
    assert [r["updates"] for r in rows] == list(range(1, summary["updates"] + 1))
    assert (out / "checkpoints" / "latest.pt").exists()
    assert (out / "learning_curve.png").stat().st_size > 5_000
    assert oct((out / "token").stat().st_mode & 0o777) == "0o600"
    assert oct((out / "operator_token").stat().st_mode & 0o777) == "0o600"
    assert (out / "operator_token").read_text() != (out / "token").read_text()

    # resume: the same run continues to a larger budget from its checkpoint
    more = toy_cfg(steps=6_000, steps_per_round=300)
    again = launch(more, out, resume=True, progress=False)
    assert again["env_steps"] >= 6_000
    assert again["updates"] > summary["updates"]
    # the summary's accounting covers both parts of the run, and still adds up
    assert again["counts"]["episodes_trained"] > counts["episodes_trained"]
    # the episodes the learner still buffered at the first part's last checkpoint move from
    # received to lost (records.saved_counts: they went with its process), so received alone
    # may shrink when the buffer held many (credits promise room for episodes in play);
    # received + lost never does, and the lost are exactly those buffered ones
    first, second = counts, again["counts"]
    assert second["episodes_received"] + second["episodes_lost"] >= (
        first["episodes_received"] + first["episodes_lost"]
    )
    assert second["episodes_lost"] - first["episodes_lost"] <= first["episodes_buffered"]
    assert counts_add_up(again["counts"])
    rows = [json.loads(x) for x in (out / "metrics.jsonl").read_text().splitlines()]
    assert [r["updates"] for r in rows] == list(range(1, again["updates"] + 1))


def _metrics_text() -> str:
    node = ray.nodes()[0]
    url = f"http://{node['NodeManagerAddress']}:{node['MetricsExportPort']}/metrics"
    req = urllib.request.Request(url)
    token_file = Path.home() / ".ray" / "auth_token"
    if token_file.exists():
        req.add_header("Authorization", f"Bearer {token_file.read_text().strip()}")
    with urllib.request.urlopen(req, timeout=5) as resp:
        return resp.read().decode()


def test_killed_worker_comes_back_and_metrics_appear(ray_session, tmp_path, capsys):
    cfg = toy_cfg(steps=40_000, steps_per_round=500)
    job = Job(cfg, tmp_path / "run", resume=False)
    try:
        deadline = time.monotonic() + 60
        while job.status()["version"] < 2:
            assert time.monotonic() < deadline, "no training progress"
            time.sleep(0.2)
        pid = ray.get(job.workers[0].stats.remote())["pid"]
        os.kill(pid, signal.SIGKILL)
        killed_at = time.monotonic()
        # the restarted worker reconnects: its restarts count goes to 1
        while True:
            s = job.status()
            if s["workers"].get("scene-0", {}).get("restarts", 0) == 1:
                break
            assert time.monotonic() - killed_at < 60, "scene-0 did not come back"
            time.sleep(0.2)
        restart_seconds = time.monotonic() - killed_at
        assert ray.get(job.workers[0].stats.remote())["pid"] != pid
        text = ""
        deadline = time.monotonic() + 60
        while "ray_mpo_env_steps" not in text or "ray_mpo_weights_version" not in text:
            assert time.monotonic() < deadline, "mpo_ metrics never reached the endpoint"
            time.sleep(2)
            text = _metrics_text()
        # mpo status reads the live state through the run directory's address and token
        from learner.app.cli.main import main
        from learner.contract.client import LearnerClient

        assert main(["status", "--run", str(tmp_path / "run")]) == 0
        shown = capsys.readouterr().out
        assert "scene-0" in shown and "scene-1" in shown and "restarts 1" in shown
        # scale down to one worker while training: scene-1 finishes its episode and leaves
        client = LearnerClient(job.address, job.operator_token)
        assert client.scale(1).target_scenes == 1
        client.close()
        final = job.wait(progress=False)
    finally:
        end = job.shutdown()
    print(f"scene worker restart (kill to first episode): {restart_seconds:.1f}s")
    status = end["status"]
    assert final["done"] and status["trained_env_steps"] >= 40_000
    assert status["target_scenes"] == 1 and sorted(end["workers"]) == ["scene-0"]
    removed = end["removed"]["scene-1"]
    assert removed is not None and removed["error"] is None and removed["done"]
    assert removed["pushed"] == removed["episodes"]  # it finished and pushed every episode
    assert status["episodes_lost"] == 1
    # exact names, as deploy/grafana's board and Ray's dashboards query them (a mismatched
    # opentelemetry exporter once wrote ray_mpo_policy_lag_1, ray_mpo_env_steps_1_total)
    names = {
        re.split(r"[{ ]", line, maxsplit=1)[0] for line in text.splitlines() if line[:1] != "#"
    }
    for name in (
        "ray_mpo_env_steps_total",
        "ray_mpo_episodes_total",
        "ray_mpo_weights_version",
        "ray_mpo_steps_per_second",
        "ray_mpo_policy_return",
        "ray_mpo_policy_lag",
    ):
        assert name in names, (name, sorted(n for n in names if "mpo" in n))
    # the killed incarnation's pushed count died with it: check the learner's own sum
    assert counts_add_up(status)
