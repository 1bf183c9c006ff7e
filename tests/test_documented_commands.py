"""Every command of the README and the guides, run as a user would run it, with tiny budgets.

Each page is one scenario in a fresh working directory (three pages run at once): the files
its code blocks name (```` ```python title="chase.py" ````) are written first, then every
line of its ```` ```bash ```` blocks runs in order, in ``bash``, with the project's
``.venv/bin`` first on the ``PATH``. What changes from the page is only the budget: ``mpo
train`` gets ``--steps 3000`` (in the background: a time limit of at most 40 s) and a few
evaluation episodes (the periodic ones too, ``BUDGET_FILES``), ``mpo eval`` and ``mpo
crossplay`` a few episodes, the paper's experiments three thousandths of their budget
(``BUDGET`` below) on their first seed. A line ending in ``&`` runs in the background, as in
a shell, and the lines after it are retried until they succeed (a user waits for the learner
to come up). A server (``mpo serve``, ``tensorboard``) is started, must answer its health
check, and is stopped again.

A command that needs what a test machine does not have (a Kubernetes cluster, a cloud
account, a Docker daemon, a GPU, a Ray cluster of its own) is not run; ``NOT_RUN`` names
each such kind with its reason, and the test fails on a command it can neither run nor
place there. The README's two commands are what ``.ci/run`` runs, and the test checks
that it runs them exactly.
"""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import pytest
import yaml

from learner.contract.config import TrainConfig
from learner.contract.tuned import with_tuned

ROOT = Path(__file__).resolve().parents[1]
VENV_BIN = Path(sys.executable).parent

PAGES = [
    "README.md",
    "docs/getting-started.md",
    "docs/guides/training.md",
    "docs/guides/own-env.md",
    "docs/guides/evaluating.md",
    "docs/guides/monitoring.md",
    "docs/guides/serving.md",
    "deploy/README.md",  # the cluster guide
]

# (pattern on the command, why it is not run here)
NOT_RUN = [
    (r"^kubectl\b|\$\(kubectl\b|^HEAD=\$\(kubectl", "needs a Kubernetes cluster with KubeRay"),
    (r"^docker\b", "needs a Docker daemon and a registry"),
    (r"^ray (up|down|dashboard|exec|attach|job)\b", "needs a cloud account or SSH nodes (ray up)"),
    (r"^grpc_health_probe\b", "needs the port-forward of a KubeRay RayService"),
    (
        r"^grafana\b|RAY_METRICS_GRAFANA|RAY_PROMETHEUS_HOST|RAY_GRAFANA_HOST",
        "sets up Grafana beside a Ray head of its own",
    ),
    (r"^ray start\b", "starts a Ray head of its own (tests/learner/app/test_multinode.py does)"),
    (r"--address auto", "needs a running Ray cluster (the multi-node tests run one)"),
    (r"benchmarks/device_check\.sh", "needs the GPU machine"),
]
# run by .ci/run itself, not by this test
CI_COMMANDS = {
    "bash deploy/setup.sh": "the install, .ci/run's first step",
    "bash deploy/setup.sh --test": "the install, .ci/run's first step",
    ".venv/bin/python -m pytest -q": "the test suite itself, .ci/run's second step",
}

# the calls on what an earlier command started (a run, a dashboard): after a command of the
# block that is not run, there is nothing for them to talk to
RUN_CONTROL = r"^(mpo (status|scale|checkpoint)|curl)\b"

TRAIN_STEPS, EVAL_EPISODES, BUDGET = 3000, 8, 0.003
# the budgets a flag does not set, in a config file written to each page's working
# directory and passed with --config to an `mpo train` that has none: the periodic
# evaluation against the scripted players plays 4 episodes a side (eval_every_episodes, 50
# by default)
BUDGET_FILES = {"ci-budget.yaml": "eval_every_episodes: 4\n"}
BACKGROUND_TRAIN_LIMIT = 40  # seconds: a run in the background lives this long at most
COMMAND_TIMEOUT, RETRY_FOR, SERVER_READY = 300, 120, 120
# pages run at once: an `mpo train` of the pages' budget uses about half the wall-clock it
# takes in CPU (the rest is waiting for Ray and the workers to come up), so on 2 cores a
# third page fills that wait (measured: 14 s of CPU, 11.4 user and 2.3 system, in 27 s for
# the default job's 3,000 steps)
PAGE_JOBS = 3
PAGE_TIMEOUT = 1800  # seconds a page may take, waiting for the pages before it included
# each page's seconds alone on a 2-core machine (pytest --durations, 2026-12-23): the pool
# starts the longest first
PAGE_SECONDS = {
    "docs/guides/training.md": 345,
    "docs/guides/evaluating.md": 254,
    "docs/guides/serving.md": 214,
    "README.md": 158,
    "docs/guides/monitoring.md": 129,
    "docs/getting-started.md": 64,
    "docs/guides/own-env.md": 60,
}


@dataclass
class Block:
    lang: str
    title: str | None
    text: str
    line: int


@dataclass
class Tally:
    ran: list[str] = field(default_factory=list)
    seconds: dict[str, float] = field(default_factory=dict)  # ran command -> its wall-clock
    by_ci: list[str] = field(default_factory=list)
    not_run: dict[str, list[str]] = field(default_factory=dict)


TALLY = Tally()


def blocks(page: Path) -> list[Block]:
    """The fenced code blocks of a Markdown page."""
    out, lines, i = [], page.read_text().splitlines(), 0
    while i < len(lines):
        m = re.match(r"^```(\w*)(.*)$", lines[i])
        if m and m.group(1):
            title = re.search(r'title="([^"]+)"', m.group(2))
            body, start = [], i + 1
            i += 1
            while i < len(lines) and not lines[i].startswith("```"):
                body.append(lines[i])
                i += 1
            out.append(Block(m.group(1), title.group(1) if title else None, "\n".join(body), start))
        i += 1
    return out


def strip_comment(line: str) -> str:
    """The line without its trailing ``# comment`` (a ``#`` outside quotes after a space)."""
    quote, depth = None, 0
    for k, ch in enumerate(line):
        if quote:
            if ch == quote:
                quote = None
        elif ch in "'\"":
            quote = ch
        elif line.startswith("$(", k):
            depth += 1
        elif ch == ")" and depth:
            depth -= 1
        elif ch == "#" and depth == 0 and (k == 0 or line[k - 1].isspace()):
            return line[:k].rstrip()
    return line.rstrip()


def commands(block: Block) -> list[str]:
    """A bash block's commands: continuation lines joined, comments and blank lines dropped."""
    out, pending = [], ""
    for raw in block.text.splitlines():
        line = strip_comment(raw)
        if line.endswith("\\"):
            pending += line[:-1].strip() + " "
            continue
        line = (pending + line.strip()).strip()
        pending = ""
        if line:
            out.append(line)
    return out


def not_run_reason(cmd: str) -> str | None:
    for pattern, reason in NOT_RUN:
        if re.search(pattern, cmd):
            return reason
    return None


def with_budget(cmd: str, background: bool) -> str:
    """The command with a test's budget; the page's other flags stay as written."""
    cmd = re.sub(r"(^|\s)\.venv/bin/", r"\1", cmd)
    if re.match(r"^mpo train\b", cmd):
        if not re.search(r"--(config|resume)\b", cmd):
            cmd += " --config ci-budget.yaml"
        if background:
            if "--time-limit" not in cmd:
                cmd += f" --time-limit {BACKGROUND_TRAIN_LIMIT}"
            return re.sub(r"--time-limit\s+(\S+)", _capped, cmd) + " --eval-episodes 4"
        steps = 2 * TRAIN_STEPS if "--resume" in cmd else TRAIN_STEPS
        return cmd + f" --steps {steps} --eval-episodes 4 --no-progress"
    if re.match(r"^mpo (eval|crossplay)\b", cmd):
        return cmd + f" --episodes {EVAL_EPISODES}"
    m = re.match(r"^python benchmarks/paper/run\.py (\w+)", cmd)
    if m:
        return cmd + (
            f" --budget {BUDGET} --episodes 4 --jobs 1 --seeds 1"
            f" --runs-dir runs/paper --out paper-results/{m.group(1)}"
        )
    return cmd


def _capped(flag: re.Match) -> str:
    """A ``--time-limit S`` flag with S at most ``BACKGROUND_TRAIN_LIMIT``."""
    return f"--time-limit {min(float(flag.group(1)), BACKGROUND_TRAIN_LIMIT):g}"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def serve_port(cmd: str) -> tuple[str, int]:
    """A server command with a free port of its own, and that port."""
    port = free_port()
    if cmd.startswith("tensorboard"):
        return cmd + f" --host 127.0.0.1 --port {port}", port
    return re.sub(r"\s--port\s+\d+", "", cmd) + f" --port {port}", port


def tls_ca(cmd: str, cwd: Path) -> str:
    """The certificate a client of ``mpo serve`` trusts: ``--tls-cert``'s, or the one
    ``--tls-self-signed`` writes beside the export; "" for a plain-TCP front."""
    m = re.search(r"--tls-cert\s+(\S+)", cmd)
    if m:
        return str(cwd / m.group(1))
    if "--tls-self-signed" in cmd:
        return str(cwd / cmd.split()[2] / "tls" / "cert.pem")
    return ""


def answers(cmd: str, port: int, ca: str = "") -> bool:
    """Whether the server of ``cmd`` answers its health check on ``port`` (over TLS,
    trusting ``ca``, where given)."""
    if cmd.startswith("tensorboard"):
        import urllib.request

        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=2) as r:
                return r.status == 200
        except OSError:
            return False
    import grpc
    from grpc_health.v1 import health_pb2, health_pb2_grpc

    from learner.contract.client import channel as grpc_channel

    with grpc_channel(f"127.0.0.1:{port}", ca if ca and Path(ca).exists() else "") as channel:
        try:
            reply = health_pb2_grpc.HealthStub(channel).Check(
                health_pb2.HealthCheckRequest(), timeout=2
            )
        except grpc.RpcError:
            return False
    return reply.status == health_pb2.HealthCheckResponse.SERVING


class Scenario:
    """One page's commands in one working directory."""

    def __init__(self, cwd: Path):
        self.cwd = cwd
        self.env = dict(os.environ, PATH=f"{VENV_BIN}{os.pathsep}{os.environ['PATH']}")
        self.env.setdefault("MUJOCO_GL", "egl")
        self.env.pop("RAY_ADDRESS", None)
        self.background: list[tuple[str, subprocess.Popen]] = []
        for name in ("benchmarks", "deploy", "tests", "docs"):
            (cwd / name).symlink_to(ROOT / name)
        for name, text in BUDGET_FILES.items():
            (cwd / name).write_text(text)

    def _popen(self, cmd: str) -> subprocess.Popen:
        return subprocess.Popen(
            ["bash", "-c", cmd], cwd=self.cwd, env=self.env, start_new_session=True,
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        )  # fmt: skip

    def _once(self, cmd: str) -> subprocess.CompletedProcess:
        return subprocess.run(
            ["bash", "-c", cmd], cwd=self.cwd, env=self.env, capture_output=True, text=True,
            timeout=COMMAND_TIMEOUT,
        )  # fmt: skip

    def run(self, cmd: str) -> None:
        background = cmd.endswith("&")
        cmd = with_budget(cmd.rstrip("&").strip(), background)
        if cmd.startswith(("mpo serve", "tensorboard")):
            return self.serve(cmd)
        if background:
            self.background.append((cmd, self._popen(cmd)))
            return
        deadline = time.monotonic() + (RETRY_FOR if self.live() else 0)
        while True:
            done = self._once(cmd)
            if done.returncode == 0 or time.monotonic() > deadline:
                break
            time.sleep(2)
        assert done.returncode == 0, f"`{cmd}` exited {done.returncode}:\n{_tail(done)}"

    def live(self) -> bool:
        return any(p.poll() is None for _, p in self.background)

    def serve(self, cmd: str) -> None:
        cmd, port = serve_port(cmd)
        proc = self._popen(cmd)
        try:
            deadline = time.monotonic() + SERVER_READY
            while not answers(cmd, port, tls_ca(cmd, self.cwd)):
                ended = proc.poll()
                assert ended is None, f"`{cmd}` ended {ended}:\n{proc.stdout.read()}"
                assert time.monotonic() < deadline, f"`{cmd}` did not answer in {SERVER_READY} s"
                time.sleep(1)
        finally:
            stop(proc)

    def finish(self) -> None:
        for cmd, proc in self.background:
            try:
                out, _ = proc.communicate(timeout=BACKGROUND_TRAIN_LIMIT + 180)
            except subprocess.TimeoutExpired:
                stop(proc)
                raise AssertionError(f"`{cmd}` did not end") from None
            assert proc.returncode == 0, f"`{cmd}` exited {proc.returncode}:\n{out[-4000:]}"


def stop(proc: subprocess.Popen) -> None:
    """SIGINT (what Ctrl-C sends), then SIGKILL, to the command's whole process group."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def _tail(done: subprocess.CompletedProcess) -> str:
    return (done.stdout + done.stderr)[-4000:]


def classify(cmd: str) -> tuple[str, str]:
    """("ci" | "not_run" | "run", the command to run or the reason)."""
    parts = [p.strip() for p in cmd.split("&&")]
    if parts[0] in CI_COMMANDS:
        if len(parts) == 1 or parts[1] in CI_COMMANDS:
            return "ci", " && ".join(parts)
        return "run", " && ".join(parts[1:])
    reason = not_run_reason(cmd)
    return ("not_run", reason) if reason else ("run", cmd)


def test_the_readme_second_command_is_what_ci_runs():
    first_block = next(b for b in blocks(ROOT / "README.md") if b.lang == "bash")
    second = strip_comment(first_block.text.splitlines()[1]).strip()
    ci = (ROOT / ".ci" / "run").read_text()
    assert second in ci, f".ci/run does not run the README's second command {second!r}"
    assert "bash deploy/setup.sh" in ci


def run_page(page: str, cwd: Path) -> int:
    """Every command of ``page`` in the working directory ``cwd``, in order; how many ran.
    Raises the first command's failure."""
    scenario = Scenario(cwd)
    page_blocks = blocks(ROOT / page)
    for block in page_blocks:
        if block.title:
            (cwd / block.title).write_text(block.text + "\n")
    ran = 0
    try:
        for block in page_blocks:
            if block.lang != "bash":
                continue
            held_back = None  # a command of this block that is not run here, and why
            for cmd in commands(block):
                kind, what = classify(cmd)
                if kind == "run" and held_back and re.match(RUN_CONTROL, what):
                    kind, what = (
                        "not_run",
                        f"talks to what a command not run here starts: {held_back}",
                    )
                if kind == "not_run":
                    held_back = held_back or what
                if kind == "ci":
                    TALLY.by_ci.append(cmd)
                    continue
                if kind == "not_run":
                    TALLY.not_run.setdefault(what, []).append(f"{page}: {cmd}")
                    continue
                started = time.monotonic()
                scenario.run(what)
                TALLY.ran.append(f"{page}: {what}")
                TALLY.seconds[TALLY.ran[-1]] = time.monotonic() - started
                ran += 1
        started = time.monotonic()
        scenario.finish()
        if scenario.background:
            TALLY.seconds[f"{page}: (the background runs' end)"] = time.monotonic() - started
    finally:
        for _, proc in scenario.background:
            stop(proc)
    return ran


@pytest.fixture(scope="module")
def pages_running(request, tmp_path_factory):
    """The selected pages started at once, ``PAGE_JOBS`` at a time, longest first (each in
    a working directory of its own, so they share nothing but the machine): much of a
    page's time is waiting for processes to come up, which the pages overlap."""
    selected = {
        item.callspec.params["page"]
        for item in request.session.items
        if getattr(item, "originalname", "") == "test_every_command_of_the_page_runs"
    }
    order = sorted(selected, key=lambda p: -PAGE_SECONDS.get(p, 0))
    pool = ThreadPoolExecutor(max_workers=PAGE_JOBS, thread_name_prefix="page")
    futures = {
        page: pool.submit(run_page, page, tmp_path_factory.mktemp(Path(page).stem))
        for page in order
    }
    yield futures
    pool.shutdown(wait=True, cancel_futures=True)


@pytest.mark.slow
@pytest.mark.parametrize("page", PAGES)
def test_every_command_of_the_page_runs(page, pages_running):
    started = time.monotonic()
    ran = pages_running[page].result(timeout=PAGE_TIMEOUT)
    print(f"\n{page}: {ran} commands run (waited {time.monotonic() - started:.0f} s here)")


def test_the_classifier_runs_what_a_user_types_and_names_why_not():
    assert classify("bash deploy/setup.sh && .venv/bin/mpo train") == ("run", ".venv/bin/mpo train")
    assert classify("bash deploy/setup.sh --test && .venv/bin/python -m pytest -q")[0] == "ci"
    assert classify("kubectl apply -f deploy/kuberay/raycluster.yaml")[0] == "not_run"
    assert classify("mpo train --env soccer")[0] == "run"
    assert with_budget("mpo train --seed 3 --steps 1000000", False).endswith(
        f"--steps {TRAIN_STEPS} --eval-episodes 4 --no-progress"
    )
    limited = with_budget("mpo train --steps 10000000 --time-limit 60", True)
    assert f"--time-limit {BACKGROUND_TRAIN_LIMIT}" in limited and "60" not in limited
    assert "--time-limit 20" in with_budget("mpo train --time-limit 20", True)
    assert "--config ci-budget.yaml" in with_budget("mpo train --env soccer", False)
    assert "--config ci-budget.yaml" in with_budget("mpo train --env soccer --no-tuned", False)
    assert "ci-budget" not in with_budget("mpo train --config my.yaml", False)
    for env in ("usv", "soccer"):  # a config mpo train accepts, as meant
        settings, _ = with_tuned({"env": env, **yaml.safe_load(BUDGET_FILES["ci-budget.yaml"])})
        cfg = TrainConfig.from_dict(settings)
        assert cfg.eval_every_episodes == 4
    assert strip_comment('curl -H "a # b" x   # c') == 'curl -H "a # b" x'
    assert strip_comment("echo $(cat x) # y") == "echo $(cat x)"


def documented_commands_summary() -> list[str]:
    """The tally's lines, for tests/conftest.py's terminal summary."""
    lines = [f"documented commands: {len(TALLY.ran)} run, {len(TALLY.by_ci)} run by .ci/run"]
    for reason, cmds in TALLY.not_run.items():
        lines.append(f"  not run ({reason}): {len(cmds)}")
    slowest = sorted(TALLY.seconds.items(), key=lambda kv: -kv[1])[:10]
    if slowest:
        lines.append("  slowest commands (s):")
        lines += [f"    {s:6.1f}  {cmd[:110]}" for cmd, s in slowest]
    return lines
