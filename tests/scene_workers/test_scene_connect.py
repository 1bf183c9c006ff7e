"""``mpo scene --connect``: one scene in a plain process (no Ray) against a learner service
started in this test process; and a scene written from ``protos/README.md`` alone."""

from __future__ import annotations

import math
import os
import random
import signal
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import grpc
import numpy as np
import pytest

import envs
from learner.algo.factory import make_algorithm
from learner.app.cli.main import main
from learner.contract.client import LearnerClient
from learner.contract.config import TrainConfig
from learner.contract.problem import build_problem
from learner.contract.runner import SceneRunner
from learner.service.core import LearnerCore
from learner.service.rundir import RunDir
from learner.service.server import serve
from protos import mpo_pb2, mpo_pb2_grpc
from scene_workers.handshake import SceneMismatch
from scene_workers.standalone import SceneHost
from tests.support.helpers import TOY, counts_add_up, toy_core

TOKEN = "scene-token"
ROOT = Path(__file__).resolve().parents[2]


def _core(tmp_path, env: str) -> LearnerCore:
    cfg = TrainConfig.from_dict(
        {
            "env": env,
            "scenes": 1,
            "steps_per_round": 200,
            "eval_episodes": 0,
            "checkpoint_every": 1000,
            "ppo": {"hidden": 32, "epochs": 1, "minibatch_size": 128},
            # no training thread drains the buffer: room for every episode the tests push
            "runtime": {"buffer_rounds": 1000.0},
        }
    )
    problem = build_problem(cfg)
    algo = make_algorithm(cfg, problem.specs, problem.mapping)
    return LearnerCore(cfg, algo, problem, RunDir(tmp_path / "run", tensorboard=False))


@pytest.fixture
def usv(tmp_path):
    """A USV learner on 127.0.0.1 that has trained once: it serves weights version 1."""
    core = _core(tmp_path, "usv")
    runner = SceneRunner(envs.make("usv"), core.problem.mapping, 99, 0, worker_id="warmup")
    runner.set_weights(core.algo.actor_weights(), 0)
    while core.status()["env_steps"] < 200:
        core.ingest(runner.run_episode(), "warmup", runner.episode_index - 1)
    assert core.train_once(timeout=10)["updates"] == 1
    server, port = serve(core, TOKEN, "127.0.0.1", 0)
    yield core, port
    core.stop()
    server.stop(grace=0)


def _episodes_of(core: LearnerCore, worker_id: str):
    return [ep for ep in core._buffer if ep.worker_id == worker_id]


def _mpo(*args: str) -> list[str]:
    return [sys.executable, "-m", "learner", *args]


def _env() -> dict[str, str]:
    path = os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p)
    return {**os.environ, "PYTHONPATH": path}


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        _mpo(*args), cwd=ROOT, env=_env(), capture_output=True, text=True, timeout=120
    )


# -- mpo scene, as a process ---------------------------------------------------
def test_scene_plays_pushes_and_stops_after_its_episodes(usv):
    core, port = usv
    done = _run(
        *("scene", "--connect", f"127.0.0.1:{port}", "--token", TOKEN, "--env", "usv"),
        *("--episodes", "3", "--scene-id", "2", "--seed", "7"),
    )
    assert done.returncode == 0, done.stderr
    out = done.stdout.splitlines()
    assert "weights version 1" in out[0] and "attacker=attacker" in out[0]
    assert "scene-2: 3 episodes" in out[-1] and "accepted 3, stale 0, overflow 0" in out[-1]

    s = core.status()
    assert s["workers"]["scene-2"]["episodes"] == 3
    assert s["workers"]["scene-2"]["next_episode_index"] == 3
    assert s["episodes_rejected"] == 0 and counts_add_up(s)
    got = _episodes_of(core, "scene-2")
    assert len(got) == 3
    # acted with the version the learner served, not the initial 0
    assert {t.version for ep in got for t in ep.trajectories.values()} == {1}
    # exactly the episodes a SceneRunner of scene 2, seed 7 plays with those weights
    replay = SceneRunner(envs.make("usv"), core.problem.mapping, 2, 7, worker_id="scene-2")
    replay.set_weights(core.algo.actor_weights(), 1)
    for ep in got:
        want = replay.run_episode()
        assert ep.num_steps == want.num_steps > 0
        for agent, traj in ep.trajectories.items():
            np.testing.assert_array_equal(traj.obs, want.trajectories[agent].obs)
            np.testing.assert_array_equal(traj.actions, want.trajectories[agent].actions)
    assert s["workers"]["scene-2"]["steps"] == sum(ep.num_steps for ep in got)
    assert f"({s['workers']['scene-2']['steps']:,} env steps)" in out[-1]


def test_wrong_token_exits_with_one_line(usv):
    core, port = usv
    done = _run("scene", "--connect", f"127.0.0.1:{port}", "--token", "nope", "--env", "usv")
    assert done.returncode == 1
    err = done.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("mpo scene: error: ")
    assert "refused the token" in err[0] and "UNAUTHENTICATED" in err[0]
    s = core.status()
    assert s["rejected_by_reason"]["unauthenticated"] >= 1 and "scene-0" not in s["workers"]


def test_no_learner_or_a_drained_one_exits_with_one_line(usv):
    """``mpo scene`` waits for the learner's health service to say SERVING: with nothing
    on the port, one line after ``--connect-timeout``; a learner whose run is over
    (NOT_SERVING), one line at once. Neither plays an episode."""
    core, port = usv
    with socket.socket() as s:  # a port of 127.0.0.1 that nothing listens on
        s.bind(("127.0.0.1", 0))
        free = s.getsockname()[1]
    args = ("--token", TOKEN, "--env", "usv", "--connect-timeout", "1")
    done = _run("scene", "--connect", f"127.0.0.1:{free}", *args)
    err = done.stderr.strip().splitlines()
    assert done.returncode == 1 and len(err) == 1, done.stderr
    assert f"the learner at 127.0.0.1:{free} is not serving after 1 s" in err[0]
    assert "UNAVAILABLE" in err[0]
    core.stop()  # the run is over: the learner drains
    probe, deadline = LearnerClient(f"127.0.0.1:{port}", TOKEN), time.monotonic() + 5
    while probe.wait_serving(5.0):  # True at once while it still serves
        assert time.monotonic() < deadline
        time.sleep(0.05)
    probe.close()
    done = _run("scene", "--connect", f"127.0.0.1:{port}", *args)
    err = done.stderr.strip().splitlines()
    assert done.returncode == 1 and len(err) == 1, done.stderr
    assert "not serving (NOT_SERVING): its run is over" in err[0]
    assert core.status()["episodes_received"] == core.status()["workers"]["warmup"]["episodes"]


@pytest.mark.slow  # ~4 s alone; over 10 s on a loaded machine
def test_sigterm_finishes_the_episode_in_play_and_pushes_it(usv, tmp_path):
    core, port = usv
    token_file = tmp_path / "token"
    token_file.write_text(TOKEN + "\n")
    proc = subprocess.Popen(
        _mpo(
            *("scene", "--connect", f"127.0.0.1:{port}", "--token-file", str(token_file)),
            *("--env", "usv", "--scene-id", "1"),
        ),
        cwd=ROOT,
        env=_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 60
        while core.status()["workers"].get("scene-1", {}).get("episodes", 0) < 3:
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.05)
        proc.send_signal(signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 0, stderr
    lines = stdout.splitlines()
    assert any("SIGTERM: finishing episode" in x or "SIGTERM: stopping" in x for x in lines)
    assert "stopped on request after finishing episode" in lines[-1] or (
        "stopped on request between episodes" in lines[-1]
    )
    played = int(lines[-1].split("scene-1: ")[1].split(" episodes")[0])
    # every episode it played to the end reached the learner, the one in play included
    assert core.status()["workers"]["scene-1"]["episodes"] == played >= 3
    assert len(_episodes_of(core, "scene-1")) == played
    assert f"accepted {played}," in lines[-1]


# -- the host in this process: stop requests, mismatches ---------------------------
def _stop_at_step(host: SceneHost, after_episodes: int, step: int, times: int) -> None:
    """Ask ``host`` to stop ``times`` times at ``step`` of the episode after
    ``after_episodes`` finished ones, from inside the env (as a signal handler would)."""
    inner = host.env.env
    env_step = inner.step

    def step_and_stop(actions):
        if host._finished == after_episodes and host.env.step_count == step:
            for _ in range(times):
                host.request_stop("test")
        return env_step(actions)

    inner.step = step_and_stop


@pytest.mark.parametrize("times, stopped, pushed", [(1, "stopped", 3), (2, "abandoned", 2)])
def test_a_stop_finishes_the_episode_in_play_a_second_abandons_it(usv, times, stopped, pushed):
    core, port = usv
    said: list[str] = []
    host = SceneHost(f"127.0.0.1:{port}", TOKEN, "usv", scene_id=4, say=said.append)
    host.connect()
    _stop_at_step(host, after_episodes=2, step=5, times=times)
    result = host.run()
    assert result["stopped"] == stopped
    assert result["episodes"] == result["accepted"] == pushed
    assert len(_episodes_of(core, "scene-4")) == pushed
    assert core.status()["workers"]["scene-4"]["episodes"] == pushed
    assert said[0] == (
        "test: finishing episode 2 (at step 5) and pushing it; signal again to abandon it"
    )
    if times == 2:
        assert result["abandoned"] == "episode 2 at step 5"
        assert said[1] == "test again: abandoning episode 2 at step 5"


def test_a_learner_of_another_env_is_refused_before_playing(tmp_path):
    core = toy_core(tmp_path)
    server, port = serve(core, TOKEN, "127.0.0.1", 0)
    try:
        host = SceneHost(f"127.0.0.1:{port}", TOKEN, "usv")
        with pytest.raises(SceneMismatch, match="serves policies walker; env 'usv'"):
            host.connect()
        ok = SceneHost(f"127.0.0.1:{port}", TOKEN, TOY, episodes=2)
        result = ok.run()
        assert result["stopped"] == "episodes" and result["accepted"] == 2
    finally:
        core.stop()
        server.stop(grace=0)


def test_a_learner_of_other_spaces_is_refused_with_one_line(tmp_path, capsys):
    core = _core(tmp_path, "gym:CartPole-v1")  # policy "agent": 4 observations, 2 actions
    server, port = serve(core, TOKEN, "127.0.0.1", 0)
    try:
        argv = ["scene", "--connect", f"127.0.0.1:{port}", "--token", TOKEN]
        assert main([*argv, "--env", "gym:Acrobot-v1"]) == 1  # 6 observations, 3 actions
        err = capsys.readouterr().err.strip().splitlines()
        assert err == [
            "mpo scene: error: policy 'agent': the learner's actor takes 4 observations, "
            "this env's agents have 6"
        ]
        assert core.status()["episodes_received"] == 0
    finally:
        core.stop()
        server.stop(grace=0)


# -- flags, at the door -------------------------------------------------------------
GOOD = {"--connect": "127.0.0.1:50051", "--token": "t", "--env": "usv"}


@pytest.mark.parametrize(
    "change, field",
    [
        ({"--connect": "localhost"}, "--connect"),
        ({"--connect": "localhost:99999"}, "--connect"),
        ({"--connect": "http://localhost:5"}, "--connect"),
        ({"--connect": None}, "--connect"),
        ({"--token": None}, "--token"),
        ({"--token": " "}, "--token"),
        ({"--token": None, "--token-file": "missing"}, "--token-file"),
        ({"--env": "chess"}, "--env"),
        ({"--env": None}, "--env"),
        ({"--scene-id": "-1"}, "--scene-id"),
        ({"--seed": "x"}, "--seed"),
        ({"--episodes": "0"}, "--episodes"),
        ({"--tls-ca": "missing.pem"}, "--tls-ca"),
        ({"--config": "missing.yaml"}, "--config"),
        ({"--connect-timeout": "0"}, "--connect-timeout"),
    ],
)
def test_bad_flags_end_with_one_line_and_code_2(change, field, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    flags = {**GOOD, **change}
    argv = ["scene"] + [x for k, v in flags.items() if v is not None for x in (k, v)]
    with pytest.raises(SystemExit) as exc:
        raise SystemExit(main(argv))
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("mpo scene: error: ") and field in err[-1]


def test_config_of_another_env_is_refused(tmp_path, capsys):
    cfg = tmp_path / "config.yaml"
    cfg.write_text("env: soccer\n")
    argv = ["scene", *[x for kv in GOOD.items() for x in kv], "--config", str(cfg)]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["mpo scene: error: --config: its env is 'soccer', but --env is 'usv'"]


# -- a scene written from protos/README.md alone -------------------------------
# Everything below uses only the generated stubs, grpc and the byte layout the README
# gives: no learner.contract.wire, no numpy, no scene_workers. A scene in another language does
# the same with its own protobuf and gRPC libraries.
def _floats(t: mpo_pb2.Tensor) -> list[float]:
    assert t.dtype == "float32"
    return list(struct.unpack(f"<{len(t.data) // 4}f", t.data))


def _tensor(dtype: str, shape: list[int], values: list) -> mpo_pb2.Tensor:
    code = {"float32": "f", "int64": "q", "bool": "?"}[dtype]
    data = struct.pack(f"<{len(values)}{code}", *values)  # little-endian, C order
    return mpo_pb2.Tensor(dtype=dtype, shape=shape, data=data)


class _GaussianActor:
    """The README's forward pass: tanh hidden layers, a linear output, plus std * noise."""

    def __init__(self, actor: mpo_pb2.ActorWeights):
        assert actor.head == "gaussian"
        self.layers = []
        i = 0
        while f"w{i}" in actor.arrays:
            w, b = actor.arrays[f"w{i}"], actor.arrays[f"b{i}"]
            rows, cols = w.shape
            flat = _floats(w)  # [in, out], C order: row r is flat[r * cols:(r + 1) * cols]
            self.layers.append((rows, cols, flat, _floats(b)))
            i += 1
        self.log_std = _floats(actor.arrays["log_std"])
        self.obs_dim, self.act_dim = self.layers[0][0], self.layers[-1][1]

    def act(self, obs: list[float], rng: random.Random) -> tuple[list[float], list[float]]:
        x = obs
        for n, (rows, cols, w, b) in enumerate(self.layers):
            y = [b[c] + sum(x[r] * w[r * cols + c] for r in range(rows)) for c in range(cols)]
            x = [math.tanh(v) for v in y] if n < len(self.layers) - 1 else y
        eps = [rng.gauss(0.0, 1.0) for _ in x]
        action = [m + math.exp(s) * e for m, s, e in zip(x, self.log_std, eps, strict=True)]
        logp = [
            -s - 0.5 * math.log(2 * math.pi) - 0.5 * e * e
            for s, e in zip(self.log_std, eps, strict=True)
        ]
        return action, logp


def _handmade_episode(weights: mpo_pb2.Weights, steps: int, index: int) -> mpo_pb2.Episode:
    """One episode of a make-believe USV scene: agents attacker and defender, each played
    by the policy of its kind (the learner's default mapping), ``steps`` steps, truncated."""
    rng = random.Random(index)
    actors = {a.policy_id: _GaussianActor(a) for a in weights.actors}
    ep = mpo_pb2.Episode(scene_id=0, worker_id="handmade", incarnation="run-1", episode_index=index)
    for agent in ("attacker", "defender"):  # the env's agent order
        actor = actors[agent]
        obs, acts, logps = [], [], []
        for _ in range(steps):
            o = [rng.uniform(-1, 1) for _ in range(actor.obs_dim)]
            a, lp = actor.act(o, rng)
            obs += o
            acts += a
            logps += lp
        last = [rng.uniform(-1, 1) for _ in range(actor.obs_dim)]
        T, D, K = steps, actor.obs_dim, actor.act_dim
        ep.trajectories.add(
            agent=agent,
            policy_id=agent,
            version=weights.version,
            obs=_tensor("float32", [T, D], obs),
            actions=_tensor("float32", [T, K], acts),
            logp=_tensor("float32", [T, K], logps),
            rewards=_tensor("float32", [T], [0.01] * T),
            terminated=_tensor("bool", [T], [False] * T),
            truncated=_tensor("bool", [T], [False] * (T - 1) + [True]),
            success=_tensor("bool", [T], [False] * T),
            last_obs=_tensor("float32", [D], last),
            outcome="timeout",
        )
    return ep


def test_a_scene_written_from_the_readme_gets_an_episode_accepted(usv):
    core, port = usv
    readme = (ROOT / "protos" / "README.md").read_text()
    for fact in ("`authorization`", "Bearer <token>", "little-endian", "C order", "0x01"):
        assert fact in readme  # what this client relies on is written down

    channel = grpc.insecure_channel(f"127.0.0.1:{port}")
    stub = mpo_pb2_grpc.LearnerStub(channel)
    meta = (("authorization", f"Bearer {TOKEN}"),)
    try:
        stream = stub.StreamWeights(
            mpo_pb2.WeightsRequest(worker_id="handmade", have_version=-1), metadata=meta
        )
        weights = next(stream)
        stream.cancel()
        assert weights.version == 1 and {a.policy_id for a in weights.actors} == {
            "attacker",
            "defender",
        }
        ep = _handmade_episode(weights, steps=4, index=0)
        reply = stub.PushEpisodes(iter([ep]), metadata=meta, timeout=30)
        assert (reply.accepted, reply.stale, reply.overflow) == (1, 0, 0)
        # the learner holds exactly the numbers this client wrote
        (got,) = _episodes_of(core, "handmade")
        np.testing.assert_array_equal(
            got.trajectories["defender"].obs.ravel(),
            np.array(_floats(ep.trajectories[1].obs), np.float32),
        )
        assert got.trajectories["attacker"].truncated.tolist() == [False, False, False, True]
        # sent again (same incarnation and index, as after a dropped connection): not kept twice
        again = stub.PushEpisodes(iter([ep]), metadata=meta, timeout=30)
        assert again.accepted == 0 and core.status()["episodes_duplicate"] == 1
        # a NaN is refused: INVALID_ARGUMENT, the reason first in the details
        bad = _handmade_episode(weights, steps=4, index=1)
        bad.trajectories[0].rewards.CopyFrom(_tensor("float32", [4], [0.0, float("nan"), 0, 0]))
        with pytest.raises(grpc.RpcError) as err:
            stub.PushEpisodes(iter([bad]), metadata=meta, timeout=30)
        assert err.value.code() == grpc.StatusCode.INVALID_ARGUMENT
        assert err.value.details().startswith("not_finite: ")
        assert len(_episodes_of(core, "handmade")) == 1
    finally:
        channel.close()


def test_the_league_snapshots_in_the_weights_do_not_break_the_handshake():
    """A scene that connects mid-run gets the league's snapshots with the newest actors."""
    from learner.contract.config import TrainConfig
    from learner.contract.problem import build_problem
    from scene_workers.handshake import fit_mapping

    cfg = TrainConfig.from_dict({"env": "usv"})
    problem = build_problem(cfg)
    algo = make_algorithm(cfg, problem.specs, problem.mapping)
    served = algo.actor_weights()
    served["defender@v40"] = served["defender"]
    assert fit_mapping(envs.make("usv"), "usv", served) == ("kind", 1)
