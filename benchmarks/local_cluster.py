"""A real Ray cluster of several nodes on one machine, started with ``ray start``: a head
and ``ray start --address`` nodes, each with its own temp dir and ports, so that any other
Ray on the machine is left alone. No ``ray stop`` (which stops every Ray on the machine):
``stop`` ends exactly this cluster's processes, and ``kill_node`` SIGKILLs one node's, as a
machine that loses power. Used by ``benchmarks/chaos.py`` (imported by name, beside it)
and ``tests/learner/app/test_multinode.py``.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import ray  # noqa: F401  (puts Ray's bundled psutil on the path; no ray.init here)

BIN = Path(sys.executable).parent  # the ray and mpo commands of this environment


def _free_ports(n: int) -> list[int]:
    socks = []
    try:
        for _ in range(n):
            s = socket.socket()
            s.bind(("127.0.0.1", 0))
            socks.append(s)
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


class TwoNodes:
    """``ray start --head`` (resource ``scenes``: 2) and a second ``ray start --address``
    node (``learner``: 1, ``scenes``: 2) on this machine; ``add_node`` adds more.

    Socket paths must stay under ~107 characters, so the temp dirs are short ones of
    the system's temp folder, not pytest's ``tmp_path``."""

    def __init__(self) -> None:
        self.root = Path(tempfile.mkdtemp(prefix="mpo-mn-"))
        ports = iter(_free_ports(24))  # 2 + 1 + 6 per node: three nodes
        self.gcs_port, self.dashboard_port = next(ports), next(ports)
        self.env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
        self.env["RAY_USAGE_STATS_ENABLED"] = "0"
        self._ports = ports

    @property
    def dashboard(self) -> str:
        return f"http://127.0.0.1:{self.dashboard_port}"

    def _node_ports(self) -> list[str]:
        p = self._ports
        return [
            f"--node-manager-port={next(p)}",
            f"--object-manager-port={next(p)}",
            f"--runtime-env-agent-port={next(p)}",
            f"--dashboard-agent-listen-port={next(p)}",
            f"--dashboard-agent-grpc-port={next(p)}",
            f"--metrics-export-port={next(p)}",
        ]

    def _ray(self, *args: str, timeout: float = 90) -> str:
        done = subprocess.run(
            [str(BIN / "ray"), *args],
            cwd=self.root,  # also the job driver's working directory
            env=self.env,
            capture_output=True,
            text=True,
            timeout=timeout,
        )
        assert done.returncode == 0, f"ray {args[0]} failed:\n{done.stdout}\n{done.stderr}"
        return done.stdout

    COMMON = ("--node-ip-address=127.0.0.1", "--object-store-memory=200000000")

    def start(self) -> None:
        # `ray start` with token authentication refuses to run without a token; the first
        # `ray.init()` would make one, a fresh machine has none yet. Made once, then kept.
        self._ray("get-auth-token", "--generate")
        common = list(self.COMMON)
        self._ray(
            "start",
            "--head",
            f"--port={self.gcs_port}",
            "--num-cpus=4",
            "--resources=" + json.dumps({"scenes": 2}),
            f"--temp-dir={self.root}",
            "--include-dashboard=true",
            "--dashboard-host=127.0.0.1",
            f"--dashboard-port={self.dashboard_port}",
            f"--ray-client-server-port={next(self._ports)}",
            "--disable-usage-stats",
            *common,
            *self._node_ports(),
        )
        self._ray(
            "start",
            f"--address=127.0.0.1:{self.gcs_port}",
            "--num-cpus=4",
            "--resources=" + json.dumps({"learner": 1, "scenes": 2}),
            f"--temp-dir={self.root / 'b'}",
            "--disable-usage-stats",
            *common,
            *self._node_ports(),
        )

    def add_node(self, name: str, resources: dict[str, float], cpus: int = 4) -> Path:
        """Another ``ray start --address`` node; its temp dir (which names its processes)."""
        temp = self.root / name
        self._ray(
            "start",
            f"--address=127.0.0.1:{self.gcs_port}",
            f"--num-cpus={cpus}",
            "--resources=" + json.dumps(resources),
            f"--temp-dir={temp}",
            "--disable-usage-stats",
            *self.COMMON,
            *self._node_ports(),
        )
        return temp

    def nodes(self, want: int, timeout: float = 60) -> list[dict]:
        """The alive nodes (state API over the dashboard), once ``want`` have joined."""
        deadline = time.monotonic() + timeout
        while True:
            out = self._ray("list", "nodes", f"--address={self.dashboard}", "--format=json")
            nodes = [n for n in json.loads(out) if n["state"] == "ALIVE"]
            if len(nodes) >= want or time.monotonic() > deadline:
                return nodes
            time.sleep(1)

    def processes(self, temp: Path | None = None) -> list:
        """Every process of this cluster: those naming its temp dir or its GCS port (the
        Ray client server), and all their descendants (workers rename themselves); with
        ``temp``, only those of the node with that temp dir (its raylet's workers)."""
        import psutil

        mine: dict[int, psutil.Process] = {}
        gcs = f":{self.gcs_port}"
        for proc in psutil.process_iter(["cmdline"]):
            try:
                cmd = " ".join(proc.info["cmdline"] or [])
                if temp is not None:
                    hit = f"{temp}/" in cmd or cmd.endswith(str(temp))
                else:
                    hit = str(self.root) in cmd or ("ray" in cmd and gcs in cmd)
                if hit:
                    mine[proc.pid] = proc
                    for child in proc.children(recursive=True):
                        mine[child.pid] = child
            except psutil.Error:
                continue
        mine.pop(os.getpid(), None)
        return list(mine.values())

    def submit_train(self, *args: str) -> subprocess.Popen:
        """``ray job submit -- mpo train --address=auto --env=usv ARGS --no-progress`` to this
        cluster, its output piped."""
        return subprocess.Popen(
            [
                str(BIN / "ray"),
                "job",
                "submit",
                f"--address={self.dashboard}",
                "--",
                str(BIN / "mpo"),
                "train",
                "--address=auto",
                "--env=usv",
                *args,
                "--no-progress",
            ],  # fmt: skip
            cwd=self.root,
            env=self.env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )

    def kill_node(self, temp: Path) -> int:
        """SIGKILL every process of one node (its raylet, agents and workers), as a machine
        that loses power; how many there were."""
        import psutil

        procs = self.processes(temp)
        for proc in procs:
            with contextlib.suppress(psutil.Error):  # already gone
                proc.kill()
        psutil.wait_procs(procs, timeout=10)
        return len(procs)

    def stop(self) -> list:
        """End this cluster's processes (SIGTERM, then SIGKILL); returns any survivors."""
        import psutil

        procs = self.processes()
        for proc in procs:
            with contextlib.suppress(psutil.Error):  # already gone
                proc.terminate()
        _, alive = psutil.wait_procs(procs, timeout=10)
        for proc in alive:
            with contextlib.suppress(psutil.Error):
                proc.kill()
        psutil.wait_procs(alive, timeout=5)
        left = self.processes()
        shutil.rmtree(self.root, ignore_errors=True)
        return left


@contextlib.contextmanager
def three_nodes(name: str, resources: dict[str, float], cpus: int = 4):
    """The two nodes and a third, ``name`` with ``resources`` (``cluster.third``: its temp
    dir), and the GCS's health checks every second, so that a dead node is known in a few
    seconds (Ray's defaults: every 3 s, 5 failures); ended when the block is left."""
    cluster = TwoNodes()
    cluster.env.update(RAY_health_check_period_ms="1000", RAY_health_check_failure_threshold="3")
    cluster.env["RAY_raylet_start_wait_time_s"] = "120"  # three raylets on 2 busy cores
    try:
        cluster.start()
        cluster.third = cluster.add_node(name, resources, cpus=cpus)
        yield cluster
    finally:
        cluster.stop()
