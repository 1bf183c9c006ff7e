"""The Grafana board's queries against a real Prometheus scraping a live run.

A distributed USV run trains in the test session's Ray (with an evaluation every update,
so the success gauges exist, the league on, and one refused message, so the rejects counter
does); Debian's ``prometheus`` scrapes the node's metrics export port with the scrape config
of docs/guides/monitoring.md (its ``prometheus.yml`` block, with this node's port, this
machine's token file and a 1 s interval); then every PromQL expression of
``deploy/grafana/mpo_dashboard.json``, with Grafana's variables filled in as Grafana would
(``$SessionName`` from the board's own ``label_values`` query, ``$__rate_interval`` as
4 scrape intervals), must return a non-empty series through Prometheus' HTTP API.

Skipped, saying so, where the ``prometheus`` binary is missing (``setup.sh --test`` installs
it with apt-get where it can).
"""

from __future__ import annotations

import json
import re
import shutil
import socket
import subprocess
import threading
import time
import urllib.parse
import urllib.request
from pathlib import Path

import grpc
import pytest
import ray

from learner.app.job import Job
from learner.contract.client import LearnerClient
from learner.contract.config import TrainConfig
from protos import mpo_pb2 as pb

pytestmark = [pytest.mark.ray, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[2]
DASHBOARD = ROOT / "deploy" / "grafana" / "mpo_dashboard.json"
GUIDE = ROOT / "docs" / "guides" / "monitoring.md"
PROMETHEUS = shutil.which("prometheus")
SCRAPE = 1  # seconds
RATE_INTERVAL = f"{4 * SCRAPE}s"  # Grafana's $__rate_interval: at least 4 scrape intervals
TRAIN_SECONDS = 75  # the run's time limit
READY = 70  # seconds for every query to answer (Ray reports application metrics every 10 s)


def guide_scrape_config() -> str:
    """The ``prometheus.yml`` block of the monitoring guide, as written there."""
    text = GUIDE.read_text()
    m = re.search(r'```yaml title="prometheus.yml"\n(.*?)```', text, re.S)
    assert m, f"{GUIDE.name} has no prometheus.yml block"
    return m.group(1)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def query(port: int, expr: str) -> list[dict]:
    url = f"http://127.0.0.1:{port}/api/v1/query?" + urllib.parse.urlencode({"query": expr})
    with urllib.request.urlopen(url, timeout=5) as r:
        reply = json.loads(r.read())
    assert reply["status"] == "success", (expr, reply)
    return reply["data"]["result"]


def dashboard_queries() -> tuple[list[tuple[str, str]], str]:
    """(panel title, expr) of every target, and the ``SessionName`` variable's query."""
    board = json.loads(DASHBOARD.read_text())
    panels = []
    for p in board["panels"]:
        panels += [p] + p.get("panels", [])
    exprs = [(p["title"], t["expr"]) for p in panels for t in p.get("targets", [])]
    var = next(v for v in board["templating"]["list"] if v["name"] == "SessionName")
    return exprs, var["query"]["query"]


def label_values(port: int, var_query: str) -> list[str]:
    """Grafana's ``label_values(metric, label)``: the label's values on the metric's series."""
    m = re.fullmatch(r"label_values\((\w+),\s*(\w+)\)", var_query.strip())
    assert m, var_query
    return sorted(
        {s["metric"][m.group(2)] for s in query(port, m.group(1)) if m.group(2) in s["metric"]}
    )


def test_the_guides_scrape_config_is_the_one_filled_in_here():
    config = guide_scrape_config()
    assert "credentials_file: /home/you/.ray/auth_token" in config
    assert 'targets: ["127.0.0.1:8080"]' in config and "scrape_interval: 5s" in config


@pytest.mark.skipif(
    PROMETHEUS is None, reason="needs Debian's prometheus package (setup.sh --test installs it)"
)
def test_every_dashboard_query_returns_a_series(ray_session, tmp_path):
    node = ray.nodes()[0]
    target = f"127.0.0.1:{node['MetricsExportPort']}"
    token = Path.home() / ".ray" / "auth_token"
    config = guide_scrape_config().replace("127.0.0.1:8080", target)
    config = config.replace("scrape_interval: 5s", f"scrape_interval: {SCRAPE}s")
    if token.exists():
        config = config.replace("/home/you/.ray/auth_token", str(token))
    else:  # a Ray without token authentication: no authorization block
        config = re.sub(r"\n\s*authorization: \{[^}]*\}", "", config)
    (tmp_path / "prometheus.yml").write_text(config)
    port = free_port()
    prom = subprocess.Popen(
        [
            PROMETHEUS,
            f"--config.file={tmp_path / 'prometheus.yml'}",
            f"--storage.tsdb.path={tmp_path / 'tsdb'}",
            f"--web.listen-address=127.0.0.1:{port}",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    cfg = TrainConfig.from_dict(
        {
            "env": "usv",
            "scenes": 2,
            "steps": 10**8,
            "time_limit": TRAIN_SECONDS,  # the queries are made while it trains
            "steps_per_round": 2048,
            "eval_every": 1,
            "eval_every_episodes": 2,
            "eval_episodes": 0,
            "league": {"snapshot_every": 1, "start_env_steps": 0},
        }
    )
    started = time.monotonic()
    job = Job(cfg, tmp_path / "run", resume=False)
    ended: dict = {}
    driver = threading.Thread(target=lambda: ended.update(job.wait(progress=False)), daemon=True)
    driver.start()
    exprs, var_query = dashboard_queries()
    answers: dict[str, int] = {}
    try:
        # one refused message, so that the rejects counter has a series
        client = LearnerClient(job.address, job.token)
        bad = pb.Episode(worker_id="scene-x", trajectories=[pb.AgentTrajectory(agent="nobody")])
        with pytest.raises(grpc.RpcError):
            client.push([bad], timeout=10)
        client.close()
        deadline = time.monotonic() + READY
        while True:
            assert prom.poll() is None, prom.stderr.read()[-3000:]
            try:
                sessions = label_values(port, var_query)
            except OSError:  # Prometheus still starting
                sessions = []
            if sessions:
                regex = "|".join(sessions)  # session_<date>_<time>_<pid>: no regex syntax
                for title, expr in exprs:
                    filled = expr.replace("$SessionName", regex)
                    filled = filled.replace("$__rate_interval", RATE_INTERVAL)
                    answers[f"{title}: {expr}"] = len(query(port, filled))
                if all(answers.values()):
                    break
            assert time.monotonic() < deadline, {k: v for k, v in answers.items() if not v}
            time.sleep(2)
        ready = time.monotonic() - started
    finally:
        prom.terminate()
        prom.wait(timeout=30)
        driver.join(timeout=TRAIN_SECONDS + 120)  # the run ends at its time limit
        end = job.shutdown()
    print(
        f"\n{len(answers)} dashboard queries answered {ready:.0f} s after the run started, "
        f"series each: {sorted(set(answers.values()))}"
    )
    assert ended.get("done"), "the run did not reach its time limit"
    assert len(answers) == len(exprs) and all(answers.values())
    assert end["status"]["episodes_rejected"] >= 1
