"""Throughput of the actor-learner runtime on the USV duel (attacker and defender, actors
and critics of the ``PPOConfig`` defaults, 3 x 128; each result file under
``benchmarks/results/`` records its width in ``config.ppo``). Each number, what it measures:

1. ``tight``: one ``SceneRunner`` in this process playing whole episodes with ``NumpyActor``
   inference of ``PPOAlgorithm``'s exported weights, sampling and recording included, no
   transport: env steps/s over ``--seconds``. Also, for the breakdown: the env alone with
   pre-drawn random actions, and one ``NumpyActor.act`` call on one observation.
2. ``system``: the real distributed job (``Job`` on a local Ray instance) with
   ``runtime.ingest_only`` (the learner only accepts and counts episodes), for each M of
   ``--scenes``: accepted env steps/s from the ``env_steps`` of two ``job.status()`` reads
   ``--seconds`` apart, the window opening once every worker has delivered an episode;
   and its ratio to M x the tight-loop rate.
3. ``train``: the same job training with the default settings, for each M of
   ``--train-scenes``: accepted and trained env steps/s over ``--seconds`` from the first
   update on, and whether collection overlapped learning. The update intervals come from
   the run's ``metrics.jsonl`` (``time``, ``charts/update_seconds``) placed on this
   process's clock; ``status()`` is polled every 0.1 s, and the accepted steps of each poll
   interval are split between "during an update" and "between updates".
4. ``update``: samples/s (transitions x epochs / s) of ``PPOAlgorithm.train_batch`` on the
   batches ``update`` would build from one round of episodes (selection, GAE and batching
   not timed; ``update()`` as a whole is timed once, apart), against a bare torch loop over
   copies of the same ``Actor``/``Critic``, same minibatch size, epochs, loss terms, Adam and
   gradient clip; and against ``ppo_fast.train_stacked`` (``ppo.fast_update``: the policies
   stacked, the same math) on a copy of the algorithm. ``torch.set_num_threads(1)`` for all
   three (``--torch-threads``), on the torch device ``--device`` (cpu, or cuda where torch
   sees one: the batches and the networks live there, and each timing ends with
   ``torch.cuda.synchronize()``). Also the floor (``gemm_floor``): the matrix products of
   the same pass alone; bare loop over floor bounds what any update at the same math can
   gain over the bare loop here.
5. ``broadcast``: one weights version: exporting the actors, ``encode_weights`` +
   ``SerializeToString``, and, with ``serve()`` in this process and a ``LearnerClient``
   weights stream open on loopback, the time from ``core.publish()`` of a bumped version
   until the client's iterator yields it.
6. ``ingest``: ``--episodes`` episodes pushed through ``LearnerClient.push_future`` in
   ``--streams`` concurrent streams into ``serve()`` in this process, with an
   ``ingest_only`` core drained by its own ``train_forever`` thread: episodes/s, env steps/s,
   MB/s of serialised messages. The episodes are ``--templates`` real USV episodes (version
   0, the run's policy ids) reused with distinct ``worker_id``/``episode_index`` values.
   Client and server share this process (and its GIL). With ``--ingest-procs P`` also the
   same streams from P light client processes (``benchmarks/ingest_client.py``: grpc and
   the protos only, every message serialised before the clock starts), ``--ingest-batch
   B`` episodes per message (``PushEpisodeBatches`` for B > 1), ``--ingest-repeats`` runs
   each (the median reported), once with each trajectory's columns as one ``Tensor`` each
   (the older wire), once packed (``Columns``, as scene workers send them) and, for B > 1,
   once as ``EpisodeBlock`` messages (``PushEpisodeBlocks``: the B episodes column by
   column), the block row against the target of 1,000,000 env steps/s; all rows in the
   table.

    python benchmarks/throughput.py                              # everything, ~5 minutes
    python benchmarks/throughput.py --only tight,update --seconds 5
    python benchmarks/throughput.py --only system --scenes 1 2 --seconds 10
    python benchmarks/throughput.py --skip train --out /tmp/throughput.json
    python benchmarks/throughput.py --only update --device cuda --update-repeats 3
    python benchmarks/throughput.py --only ingest --ingest-procs 1 --streams 2 --ingest-batch 32
    python benchmarks/throughput.py --env soccer --only tight,train,update --out soccer.json
    python benchmarks/throughput.py --env soccer --only train --set ppo.epochs=3 --out e3.json

``--set KEY=VALUE`` (repeatable) puts a ``TrainConfig`` setting under every measurement, over
the defaults; the env's tuned settings of ``learner/contract/tuned.py`` (what ``mpo train
--env soccer`` starts from) are applied with ``--tuned``, without their evaluation cadence
and warm start, and ``--set`` goes over them. The JSON records the settings.

    python benchmarks/throughput.py --env soccer --only train --tuned   # mpo train --env soccer

Ray is started here with ``num_cpus=max(4, M)`` logical CPUs (``--ray-cpus``) so that M scene
workers of one CPU each (``runtime.scene_cpus``) can be scheduled on a smaller machine; the
dashboard is off. Nothing is asserted: the final table reports each number against its
target, and the JSON (``--out``) holds every raw number and the settings used.
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import dataclasses
import json
import math
import os
import platform
import re
import shutil
import statistics
import tempfile
import threading
import time
import traceback
from pathlib import Path
from typing import Any

import numpy as np
import torch
import yaml

import envs
from learner.algo.factory import make_algorithm
from learner.algo.ppo_fast import train_stacked
from learner.contract.config import PPOConfig, TrainConfig, merge
from learner.contract.inference import NumpyActor
from learner.contract.problem import Problem, build_problem
from learner.contract.runner import SceneRunner, collect
from learner.contract.tuned import tuned_defaults
from learner.contract.wire import decode_weights, encode_episode, encode_weights
from learner.service.core import LearnerCore
from learner.service.rundir import RunDir

DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "throughput.json"
ENV = "usv"
MEASUREMENTS = ("tight", "system", "train", "update", "broadcast", "ingest")
TOKEN = "benchmark-token"
TIGHT_TARGET = 15_000.0  # env steps/s of one scene on one core
INGEST_TARGET = 1_000_000  # env steps/s into one learner from client processes
SYSTEM_TARGET = 0.80  # accepted steps/s of M = 2 ingesting, over 2 x tight
TRAIN_TARGET = 2_000.0  # env steps/s end to end, training
UPDATE_TARGET = 0.90  # learner samples/s over bare torch samples/s
FAST_TARGET = 2.0  # fast-path samples/s over bare torch samples/s
COLUMNS = ("measurement", "value", "unit", "target", "ratio/pass")
LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


# -- helpers ------------------------------------------------------------------
SETTINGS: dict[str, Any] = {}  # --set's settings, over TrainConfig's defaults


def usv_cfg(**over: Any) -> TrainConfig:
    """The run of ``ENV`` (``--env``, USV by default) with the defaults, ``--set``'s
    settings, no evaluation, and ``over`` merged in."""
    return TrainConfig.from_dict(merge(merge({"env": ENV, "eval_episodes": 0}, SETTINGS), over))


def training_settings(env: str) -> dict[str, Any]:
    """The tuned settings of ``env`` for mpo (``learner/contract/tuned.py``) that shape the
    training loop: without the periodic evaluation and the imitation warm start, which a
    throughput window leaves out."""
    tuned = tuned_defaults(env, "mpo")
    return {k: v for k, v in tuned.items() if k not in ("eval_every", "eval_every_episodes",
                                                          "imitation")}  # fmt: skip


def parse_setting(text: str) -> dict[str, Any]:
    """``--set`` ``KEY=VALUE``: a nested settings dict (``ppo.epochs=3`` -> {"ppo": {"epochs":
    3}}), the value read as YAML (numbers, booleans, strings; ``1e-4``, a string to YAML
    1.1, is the number)."""
    key, sep, value = text.partition("=")
    if not sep or not key.strip() or any(not part for part in key.strip().split(".")):
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE (ppo.epochs=3), got {text!r}")
    out: dict[str, Any] = {}
    node = out
    *parents, leaf = key.strip().split(".")
    for part in parents:
        node = node.setdefault(part, {})
    parsed = yaml.safe_load(value)
    if isinstance(parsed, str):
        with contextlib.suppress(ValueError):
            parsed = float(parsed)
    node[leaf] = parsed
    return out


def record_episodes(problem: Problem, weights, steps: int, scenes: int, seed: int):
    """Complete episodes of version 0 from ``scenes`` runners, round robin, >= ``steps``."""
    runners = [
        SceneRunner(envs.make(ENV), problem.mapping, i, seed, worker_id=f"scene-{i}")
        for i in range(scenes)
    ]
    for runner in runners:
        runner.set_weights(weights, 0)
    return collect(runners, steps)


def load() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


def median(xs: list[float]) -> float:
    return float(statistics.median(xs)) if xs else float("nan")


# -- 1. the tight loop ----------------------------------------------------------
def measure_tight(seconds: float, seed: int) -> dict[str, Any]:
    cfg = usv_cfg(seed=seed)
    problem = build_problem(cfg)
    algo = make_algorithm(cfg, problem.specs, problem.mapping)
    weights = algo.actor_weights()
    env = envs.make(ENV)
    runner = SceneRunner(env, problem.mapping, 0, seed)
    runner.set_weights(weights, algo.version)
    runner.run_episode()  # warm-up
    steps = episodes = 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        steps += runner.run_episode().num_steps
        episodes += 1
    elapsed = time.perf_counter() - start
    rate = steps / elapsed

    # the env alone, with pre-drawn random actions (as benchmarks/env_speed.py)
    rng = np.random.default_rng(seed)
    n = 20_000
    actions = {}
    for agent in env.possible_agents:
        space = env.action_space(agent)
        if hasattr(space, "n"):  # Discrete (soccer)
            actions[agent] = rng.integers(0, space.n, n)
        else:
            actions[agent] = rng.uniform(space.low, space.high, (n, *space.shape))
            actions[agent] = actions[agent].astype(space.dtype)
    obs, _ = env.reset(seed=seed)
    env_seconds = min(5.0, max(seconds / 4, 1.0))
    env_steps = 0
    start = time.perf_counter()
    while time.perf_counter() - start < env_seconds:
        for _ in range(256):
            i = env_steps % n
            env.step({a: actions[a][i] for a in env.agents})
            env_steps += 1
            if not env.agents:
                env.reset()
    env_rate = env_steps / (time.perf_counter() - start)
    split = _physics_and_rays(env, seed)

    # one act call per policy per step: batch 1
    obs, _ = env.reset(seed=seed)
    act_us = {}
    for agent in env.possible_agents:
        pid = problem.mapping.policy_for(agent, 0)
        actor, x = NumpyActor(weights[pid]), obs[agent][None]
        calls = 5_000
        start = time.perf_counter()
        for _ in range(calls):
            actor.act(x, rng)
        act_us[pid] = 1e6 * (time.perf_counter() - start) / calls
    env.close()
    step_us = 1e6 / rate
    return {
        "steps_per_s": rate,
        "steps": steps,
        "episodes": episodes,
        "seconds": elapsed,
        "mean_episode_steps": steps / max(episodes, 1),
        "us_per_step": step_us,
        "env_only_steps_per_s": env_rate,
        "env_only_us_per_step": 1e6 / env_rate,
        "act_us_per_call": act_us,
        # what remains: building the action dicts, recording, the arrays at the episode end
        "runner_overhead_us_per_step": step_us - 1e6 / env_rate - sum(act_us.values()),
        **split,
    }


def _physics_and_rays(env, seed: int, calls: int = 2_000) -> dict[str, float]:
    """For a scene with ray sensors (soccer): microseconds of one decision step's physics
    (``mj_step`` of ``frame_skip`` steps) and of its observation (the rays), apart."""
    sensor = getattr(env, "_sensor", None)
    if sensor is None:
        return {}
    import mujoco

    env.reset(seed=seed)
    m, d, skip = env.model, env.data, env.config.frame_skip
    start = time.perf_counter()
    for _ in range(calls):
        mujoco.mj_step(m, d, nstep=skip)
        mujoco.mj_kinematics(m, d)
    physics = time.perf_counter() - start
    start = time.perf_counter()
    for _ in range(calls):
        sensor.observe(d)
    rays = time.perf_counter() - start
    return {"physics_us_per_step": 1e6 * physics / calls, "rays_us_per_step": 1e6 * rays / calls}


# -- 2, 3. the distributed job --------------------------------------------------
def start_ray(num_cpus: int) -> None:
    """A local Ray instance with ``num_cpus`` logical CPUs (``init_ray``, what ``launch()``
    uses: workers import from the working directory, the repository root)."""
    from learner.service.ray_init import init_ray

    init_ray(None, num_cpus=num_cpus, dashboard=False)


def _wait_names_free(timeout: float = 20.0) -> None:
    """The last job's named actors are gone (``ray.kill`` is asynchronous)."""
    import ray

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            ray.get_actor("learner")
        except ValueError:
            return
        time.sleep(0.2)


def _snap(job) -> dict[str, Any]:
    before = time.monotonic()
    s = job.status()
    return {
        "t": (before + time.monotonic()) / 2,
        "env_steps": s["env_steps"],
        "trained_env_steps": s["trained_env_steps"],
        "version": s["version"],
        "buffered": s["episodes_buffered"],
        "stale": s["episodes_stale"],
        "overflow": s["episodes_overflow"],
        "wasted_steps": s["env_steps_stale"] + s["env_steps_overflow"],
        "lag": s["mean_policy_lag"],
        "workers": {w: v["steps"] for w, v in s["workers"].items()},
    }


def run_job(
    cfg: TrainConfig, seconds: float, poll: float, warm_version: int = 0, timeout: float = 240.0
):
    """Start the job, wait until every scene has delivered (and the learner reached
    ``warm_version``), poll ``status()`` for ``seconds``, shut down. Returns the polls,
    the startup time, the metrics rows and the workers' final stats."""
    from learner.app.job import Job

    _wait_names_free()
    out = Path(tempfile.mkdtemp(prefix="mpo-throughput-"))
    started = time.monotonic()
    job = Job(cfg, out, resume=False)
    try:
        deadline = time.monotonic() + timeout
        while True:
            snap = _snap(job)
            delivered = sum(1 for v in snap["workers"].values() if v > 0)
            if delivered >= cfg.scenes and snap["version"] >= warm_version:
                break
            if time.monotonic() > deadline:
                raise TimeoutError(f"only {len(snap['workers'])} of {cfg.scenes} scenes delivered")
            time.sleep(0.1)
        startup = snap["t"] - started
        polls = [snap]
        while polls[-1]["t"] - polls[0]["t"] < seconds:
            time.sleep(poll)
            polls.append(_snap(job))
    finally:
        end = job.shutdown()
        metrics = []
        if (out / "metrics.jsonl").exists():
            metrics = [
                json.loads(line)
                for line in (out / "metrics.jsonl").read_text().splitlines()
                if line
            ]
        shutil.rmtree(out, ignore_errors=True)
    workers = {w: {k: v for k, v in s.items() if k != "node_id"} for w, s in end["workers"].items()}
    return polls, startup, metrics, workers


def _window(polls: list[dict[str, Any]]) -> dict[str, Any]:
    first, last = polls[0], polls[-1]
    dt = last["t"] - first["t"]
    return {
        "seconds": dt,
        "accepted_steps": last["env_steps"] - first["env_steps"],
        "accepted_steps_per_s": (last["env_steps"] - first["env_steps"]) / dt,
        "trained_steps_per_s": (last["trained_env_steps"] - first["trained_env_steps"]) / dt,
        "per_worker_steps_per_s": {
            w: (last["workers"][w] - first["workers"].get(w, 0)) / dt for w in last["workers"]
        },
    }


def measure_system(scenes: int, seconds: float, seed: int) -> dict[str, Any]:
    cfg = usv_cfg(
        seed=seed,
        scenes=scenes,
        steps=10**12,
        checkpoint_every=10**6,  # ingest-only rounds would otherwise save a checkpoint per 10
        runtime={"ingest_only": True},
    )
    polls, startup, _, workers = run_job(cfg, seconds, poll=0.5)
    return {"scenes": scenes, "startup_seconds": startup, **_window(polls), "workers": workers}


def _overlap(a0: float, a1: float, b0: float, b1: float) -> float:
    return max(0.0, min(a1, b1) - max(a0, b0))


def _samples(row: dict[str, Any]) -> dict[str, float]:
    """Transitions each policy trained on in one update (none: nothing was fresh)."""
    return {k.split("/")[0]: v for k, v in row.items() if k.endswith("/losses/samples")}


def measure_train(scenes: int, seconds: float, seed: int, threads: int = 1) -> dict[str, Any]:
    runtime = {"learner_threads": threads}  # the learner's torch threads (runtime.learner_threads)
    cfg = usv_cfg(seed=seed, scenes=scenes, steps=10**9, runtime=runtime)
    # the window opens after the first update: the pipeline is full and has turned once
    polls, startup, rows, workers = run_job(cfg, seconds, poll=0.1, warm_version=1)
    # place each update on this clock: it ended at offset + row["time"] (time since the
    # core started, on the same CLOCK_MONOTONIC), and offset is at most (first poll that
    # saw the version) - row["time"]; the smallest such bound is the tightest
    seen = {}
    for p in polls:
        seen.setdefault(p["version"], p["t"])
    bounds = [seen[r["updates"]] - r["time"] for r in rows if r["updates"] in seen]
    intervals, offset = [], 0.0
    if bounds:
        offset = min(bounds)
        for r in rows:
            end = offset + r["time"]
            intervals.append((end - r["charts/update_seconds"], end))
    during = {"t": 0.0, "steps": 0.0, "active": 0.0}
    between = {"t": 0.0, "steps": 0.0, "active": 0.0}
    for p0, p1 in zip(polls, polls[1:], strict=False):
        dt = p1["t"] - p0["t"]
        ds = p1["env_steps"] - p0["env_steps"]
        inside = min(dt, sum(_overlap(p0["t"], p1["t"], a, b) for a, b in intervals))
        for part, share in ((during, inside), (between, dt - inside)):
            part["t"] += share
            part["steps"] += ds * share / dt if dt > 0 else 0.0
            part["active"] += share if ds > 0 else 0.0
    in_window = [r for r in rows if r["updates"] in seen and r["updates"] > polls[0]["version"]]
    rounds = {}
    if len(in_window) >= 2:
        a = next(p for p in polls if p["version"] == in_window[0]["updates"])
        b = next(p for p in polls if p["version"] == in_window[-1]["updates"])
        if b["t"] > a["t"]:
            rounds = {
                "updates": in_window[-1]["updates"] - in_window[0]["updates"],
                "trained_steps_per_s": (b["trained_env_steps"] - a["trained_env_steps"])
                / (b["t"] - a["t"]),
            }
    window = _window(polls)
    t0 = polls[0]["t"]
    update_s = [r["charts/update_seconds"] for r in rows]
    trained_s = [r["charts/update_seconds"] for r in rows if _samples(r)]
    return {
        "scenes": scenes,
        "startup_seconds": startup,
        **window,
        "updates_in_window": polls[-1]["version"] - polls[0]["version"],
        "between_first_and_last_update": rounds,
        "update_seconds": update_s,
        "mean_update_seconds": sum(trained_s) / len(trained_s) if trained_s else float("nan"),
        "updates_without_samples": len(update_s) - len(trained_s),
        "fraction_of_wall_in_updates": during["t"] / max(window["seconds"], 1e-9),
        "fraction_of_update_time_collecting": during["active"] / during["t"]
        if during["t"]
        else float("nan"),
        "accepted_steps_per_s_during_updates": during["steps"] / during["t"]
        if during["t"]
        else float("nan"),
        "accepted_steps_per_s_between_updates": between["steps"] / between["t"]
        if between["t"]
        else float("nan"),
        "episodes_stale": polls[-1]["stale"],
        "episodes_stale_in_window": polls[-1]["stale"] - polls[0]["stale"],
        "episodes_overflow_in_window": polls[-1]["overflow"] - polls[0]["overflow"],
        # env steps of stale and overflow episodes, played in vain (flow control's waste)
        "wasted_env_steps_in_window": polls[-1]["wasted_steps"] - polls[0]["wasted_steps"],
        "mean_policy_lag": polls[-1]["lag"],
        "workers": workers,
        # raw: every update (its end on the window's clock) and every poll
        "updates": [
            {
                "version": r["updates"],
                "end_t": offset + r["time"] - t0 if bounds else None,
                "seconds": r["charts/update_seconds"],
                "trained_env_steps": r["charts/env_steps"],
                "samples": _samples(r),
            }
            for r in rows
        ],
        "polls": {
            "columns": ["t", "env_steps", "trained_env_steps", "version", "buffered", "stale"],
            "rows": [
                [
                    round(p["t"] - t0, 3),
                    p["env_steps"],
                    p["trained_env_steps"],
                    p["version"],
                    p["buffered"],
                    p["stale"],
                ]
                for p in polls
            ],
        },
    }


# -- 4. learner update vs bare torch -------------------------------------------------
def bare_train(actor, critic, optim, batch: dict[str, torch.Tensor], cfg: PPOConfig) -> None:
    """PPO epochs in the simplest form: clipped surrogate, value loss, entropy, clip, step.
    Diagonal Gaussian actor with state-independent log-std (Box actions, USV) or a
    categorical over logits (Discrete, soccer)."""
    n = int(batch["obs"].shape[0])
    mb = min(cfg.minibatch_size, n)
    eps = cfg.eps()
    params = [*actor.parameters(), *critic.parameters()]
    for _ in range(cfg.epochs):
        order = torch.randperm(n, device=batch["obs"].device)
        for start in range(0, n - mb + 1, mb):
            idx = order[start : start + mb]
            adv = batch["advantages"][idx]
            if cfg.norm_adv and mb > 1:
                adv = (adv - adv.mean()) / (adv.std() + 1e-8)
            out = actor.net(batch["obs"][idx])
            if actor.discrete:  # categorical over logits (soccer)
                logp_all = torch.log_softmax(out, -1)
                logp = logp_all.gather(-1, batch["actions"][idx].long().unsqueeze(-1))[:, 0]
                entropy = -(logp_all.exp() * logp_all).sum(-1).mean()
            else:  # diagonal Gaussian, state-independent log-std (USV)
                log_std = actor.log_std.clamp(-5.0, 2.0)
                z = (batch["actions"][idx] - out) / log_std.exp()
                logp = (-0.5 * z * z - log_std - LOG_SQRT_2PI).sum(-1)
                entropy = (0.5 + LOG_SQRT_2PI + log_std).sum()
            ratio = (logp - batch["logp"][idx].sum(-1)).exp()
            pg_loss = -torch.min(ratio * adv, ratio.clamp(1 - eps, 1 + eps) * adv).mean()
            v_loss = 0.5 * (critic(batch["critic_obs"][idx]) - batch["returns"][idx]).pow(2).mean()
            loss = pg_loss + cfg.vf_coef * v_loss - cfg.ent_coef * entropy
            optim.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(params, cfg.max_grad_norm)
            optim.step()


def gemm_floor(algo, batches: dict[str, dict[str, torch.Tensor]], cfg: PPOConfig) -> float:
    """Seconds of the matrix products alone of one pass of ``cfg.epochs`` over ``batches``:
    per minibatch step and layer of each actor and critic, the forward product and the two
    of the backward pass (the input's gradient, skipped at the first layer, and the
    weight's), on random data of the same shapes, without autograd, activations, losses
    or Adam. Any update computing the same losses and gradients does at least these
    products, so ``bare_seconds / gemm_floor`` bounds what a faster update at the same math
    can gain over the bare loop on this CPU and thread count."""
    products: list[tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor | None]] = []
    steps = 0
    for pid, batch in batches.items():
        n = int(batch["obs"].shape[0])
        mb = min(cfg.minibatch_size, n)
        steps_p = cfg.epochs * (n // mb)
        steps = max(steps, steps_p)
        for net in (algo.actors[pid], algo.critics[pid]):
            for i, layer in enumerate(m for m in net.modules() if isinstance(m, torch.nn.Linear)):
                w = layer.weight.detach()
                x = torch.randn(mb, w.shape[1], device=w.device)
                dy = torch.randn(mb, w.shape[0], device=w.device)
                products.extend([(x, w, dy, w if i else None)] * steps_p)
    with torch.no_grad():
        _sync(str(products[0][1].device))
        start = time.perf_counter()
        for x, w, dy, w_in in products:
            torch.mm(x, w.t())  # forward
            torch.mm(dy.t(), x)  # the weight's gradient
            if w_in is not None:
                torch.mm(dy, w_in)  # the input's gradient
        _sync(str(products[0][1].device))
    return time.perf_counter() - start


def _sync(device: str) -> None:
    """Wait for the queued kernels of ``device`` (a cuda timing ends here)."""
    if device.startswith("cuda"):
        torch.cuda.synchronize(device)


def measure_update(
    round_steps: int, repeats: int, seed: int, device: str = "cpu", threads: int = 1
) -> dict[str, Any]:
    torch.set_num_threads(threads)
    cfg = usv_cfg(seed=seed, steps_per_round=round_steps)
    problem = build_problem(cfg)
    algo = make_algorithm(cfg, problem.specs, problem.mapping, device=device)
    episodes = record_episodes(problem, algo.actor_weights(), round_steps, 2, seed)
    # the batches update() would train on (its preparation, not timed here)
    batches, _ = algo.batches(episodes)
    fast = copy.deepcopy(algo)  # the stacked update (ppo.fast_update) on its own copy
    fast_args = (fast.actors, fast.critics, fast.optims, fast.cfg, fast.rng, cfg.ppo.ent_coef)
    bare = {}
    for pid in batches:
        actor, critic = copy.deepcopy(algo.actors[pid]), copy.deepcopy(algo.critics[pid])
        optim = torch.optim.Adam(
            [*actor.parameters(), *critic.parameters()], lr=cfg.ppo.lr, eps=1e-5
        )
        bare[pid] = (actor, critic, optim)
    ppo = cfg.ppo
    learner_s, bare_s, fast_s = [], [], []
    samples = 0
    for batch in batches.values():
        n = int(batch["obs"].shape[0])
        mb = min(ppo.minibatch_size, n)
        samples += ppo.epochs * (n // mb) * mb
    cpu = {"learner": [], "bare": [], "fast": []}  # process CPU seconds: robust to a busy machine

    def timed(name: str, wall: list[float], run) -> None:
        _sync(device)
        start, start_cpu = time.perf_counter(), time.process_time()
        run()
        _sync(device)
        wall.append(time.perf_counter() - start)
        cpu[name].append(time.process_time() - start_cpu)

    for _ in range(repeats):  # alternate, so that a busy moment hits all alike
        timed("learner", learner_s, lambda: [algo.train_batch(p, b) for p, b in batches.items()])
        timed("bare", bare_s, lambda: [bare_train(*bare[p], b, ppo) for p, b in batches.items()])
        timed("fast", fast_s, lambda: train_stacked(batches, *fast_args))
    floor_s = [gemm_floor(algo, batches, ppo) for _ in range(repeats)]
    full_s = {}
    for fast_update in (False, True):
        algo.cfg = dataclasses.replace(algo.cfg, fast_update=fast_update)
        _sync(device)
        start = time.perf_counter()
        algo.update(episodes, 0.0)
        _sync(device)
        full_s[fast_update] = time.perf_counter() - start
    learner_rate, bare_rate = samples / min(learner_s), samples / min(bare_s)
    fast_rate = samples / min(fast_s)
    return {
        "timed": "PPOAlgorithm.train_batch(pid, batch) for each policy, on update()'s batches; "
        "fast: ppo_fast.train_stacked(batches, ...)",
        "round_env_steps": sum(ep.num_steps for ep in episodes),
        "episodes": len(episodes),
        "batch_transitions": {pid: int(b["obs"].shape[0]) for pid, b in batches.items()},
        "samples_per_pass": samples,
        "epochs": ppo.epochs,
        "minibatch_size": ppo.minibatch_size,
        "learner_seconds": learner_s,
        "bare_seconds": bare_s,
        "learner_samples_per_s": learner_rate,
        "bare_samples_per_s": bare_rate,
        "ratio": learner_rate / bare_rate,
        "fast_seconds": fast_s,
        "fast_samples_per_s": fast_rate,
        "fast_over_bare": fast_rate / bare_rate,
        "gemm_floor_seconds": floor_s,
        # the most any update at the same math could gain over the bare loop here
        "bare_over_gemm_floor": min(bare_s) / min(floor_s),
        "cpu_seconds": cpu,
        "fast_over_bare_cpu": min(cpu["bare"]) / min(cpu["fast"]),
        "fast_over_learner_cpu": min(cpu["learner"]) / min(cpu["fast"]),
        "load_average": load(),
        "full_update_seconds": full_s[False],
        "full_update_env_steps_per_s": sum(ep.num_steps for ep in episodes) / full_s[False],
        "full_fast_update_seconds": full_s[True],
        "torch_threads": torch.get_num_threads(),
        "device": device,
        "device_name": torch.cuda.get_device_name(device)
        if device.startswith("cuda")
        else platform.processor() or platform.machine(),
    }


# -- 5. one weights broadcast ----------------------------------------------------------
def measure_broadcast(repeats: int, seed: int) -> dict[str, Any]:
    from learner.contract.client import LearnerClient
    from learner.service.server import serve

    cfg = usv_cfg(seed=seed)
    problem = build_problem(cfg)
    algo = make_algorithm(cfg, problem.specs, problem.mapping)
    export_s, encode_s, decode_s = [], [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        weights = algo.actor_weights()
        t1 = time.perf_counter()
        data = encode_weights(algo.version, weights).SerializeToString()
        t2 = time.perf_counter()
        export_s.append(t1 - t0)
        encode_s.append(t2 - t1)
    tmp = Path(tempfile.mkdtemp(prefix="mpo-throughput-"))
    core = LearnerCore(cfg, algo, problem, RunDir(tmp, tensorboard=False))
    server, port = serve(core, TOKEN)
    client = LearnerClient(f"127.0.0.1:{port}", TOKEN)
    publish_s, delivery_s, total_s = [], [], []
    try:
        stream = client.weights("bench", -1)
        first = next(stream)
        assert first.version == algo.version
        for _ in range(repeats):
            algo.version += 1
            t0 = time.perf_counter()
            core.publish()
            t1 = time.perf_counter()
            msg = next(stream)
            t2 = time.perf_counter()
            if msg.version != algo.version:
                raise RuntimeError(f"stream yielded version {msg.version}, not {algo.version}")
            publish_s.append(t1 - t0)
            delivery_s.append(t2 - t1)
            total_s.append(t2 - t0)
            start = time.perf_counter()
            version, weights, _ = decode_weights(msg)
            _actors = {pid: NumpyActor(w) for pid, w in weights.items()}
            decode_s.append(time.perf_counter() - start)
        stream.cancel()
    finally:
        client.close()
        core.stop()
        server.stop(grace=0)
        shutil.rmtree(tmp, ignore_errors=True)
    ms = 1e3
    return {
        "bytes": len(data),
        "repeats": repeats,
        "export_ms": ms * median(export_s),
        "encode_serialise_ms": ms * median(encode_s),
        "publish_ms": ms * median(publish_s),
        "publish_to_received_ms": ms * median(total_s),
        "publish_to_received_ms_min": ms * min(total_s),
        "delivery_ms": ms * median(delivery_s),
        "worker_decode_ms": ms * median(decode_s),
        "raw_seconds": {
            "export": export_s,
            "encode_serialise": encode_s,
            "publish": publish_s,
            "delivery": delivery_s,
        },
    }


# -- 6. ingest through gRPC -------------------------------------------------------------
def measure_ingest(
    episodes: int,
    streams: int,
    templates: int,
    seed: int,
    procs: int = 0,
    batch: int = 1,
    packed: bool = True,
    repeats: int = 1,
    form: str = "episodes",
) -> dict[str, Any]:
    """gRPC ingest into an ``ingest_only`` learner served from this process: ``streams``
    streams in this process's threads (``procs`` 0, the older measurement: client and
    server share the GIL), or spread over ``procs`` light client processes
    (``benchmarks/ingest_client.py``), ``batch`` episodes per message, their columns
    ``packed`` (as scene workers send them) or one ``Tensor`` each, in ``form``
    (``EpisodeBatch`` or ``EpisodeBlock`` messages); ``repeats`` runs of the client
    processes, the median reported."""
    if procs > 0:
        return _ingest_procs(
            episodes, streams, templates, seed, procs, batch, packed, repeats, form
        )
    if batch != 1:
        raise ValueError("ingest: --ingest-batch needs --ingest-procs > 0")
    import ingest_client

    from learner.contract.client import LearnerClient
    from protos import mpo_pb2 as pb

    per_stream = max(1, episodes // streams)
    with ingest_server(templates, seed) as (address, path, core, _):
        recorded, steps_of = ingest_client.read_templates(path)
        messages, total_steps, total_bytes = [], 0, 0
        for s in range(streams):
            data, n_steps, n_bytes = ingest_client.stream_messages(
                recorded, steps_of, s, per_stream, 1
            )
            messages.append([pb.Episode.FromString(d) for d in data])  # the stub serialises
            total_steps += n_steps
            total_bytes += n_bytes
        clients = [LearnerClient(address, TOKEN) for _ in range(streams)]
        try:
            start = time.perf_counter()
            futures = [c.push_future(msgs) for c, msgs in zip(clients, messages, strict=True)]
            replies = [f.result() for f in futures]
            elapsed = time.perf_counter() - start
            status = core.status()
        finally:
            for c in clients:
                c.close()
    n = per_stream * streams
    return {
        "episodes": n,
        "streams": streams,
        "templates": templates,
        "how": "templates re-sent with distinct worker_id/episode_index, version 0",
        "env_steps": total_steps,
        "bytes": total_bytes,
        "mean_episode_bytes": total_bytes / n,
        "seconds": elapsed,
        "episodes_per_s": n / elapsed,
        "env_steps_per_s": total_steps / elapsed,
        "mb_per_s": total_bytes / 1e6 / elapsed,
        "accepted": sum(r.accepted for r in replies),
        "stale": sum(r.stale for r in replies),
        "counts": {k: v for k, v in status.items() if k.startswith("episodes_")},
        "rejected_by_reason": status["rejected_by_reason"],
    }


@contextlib.contextmanager
def ingest_server(
    templates: int,
    seed: int,
    max_calls: int = 1024,
    buffer_rounds: float = 1.25,
    packed: bool = True,
):
    """An ``ingest_only`` learner served on 127.0.0.1 from this process, drained by its own
    ``train_forever`` thread, and a file of ``templates`` recorded USV episodes for
    ``benchmarks/ingest_client.py`` (their columns ``packed`` as scene workers send them,
    or one ``Tensor`` each): yields ``(address, templates_path, core, publish)``,
    ``publish()`` publishing a new weights version and returning its number."""
    import ingest_client

    from learner.service.server import serve

    runtime = {"ingest_only": True, "buffer_rounds": buffer_rounds}
    cfg = usv_cfg(seed=seed, steps=10**12, checkpoint_every=10**6, runtime=runtime)
    problem = build_problem(cfg)
    algo = make_algorithm(cfg, problem.specs, problem.mapping)
    runner = SceneRunner(envs.make(ENV), problem.mapping, 0, seed, worker_id="scene-0")
    runner.set_weights(algo.actor_weights(), 0)
    recorded = [runner.run_episode() for _ in range(templates)]
    tmp = Path(tempfile.mkdtemp(prefix="mpo-throughput-"))
    path = tmp / "templates.bin"
    ingest_client.write_templates(
        path,
        [encode_episode(ep, packed=packed).SerializeToString() for ep in recorded],
        [ep.num_steps for ep in recorded],
    )
    core = LearnerCore(cfg, algo, problem, RunDir(tmp / "run", tensorboard=False))
    stop = threading.Event()
    drain = threading.Thread(target=core.train_forever, args=(stop,), daemon=True)
    drain.start()
    server, port = serve(core, TOKEN, max_workers=max_calls + 4)

    def publish() -> int:
        algo.version += 1
        core.publish()
        return algo.version

    try:
        yield f"127.0.0.1:{port}", path, core, publish
    finally:
        stop.set()
        core.stop()
        drain.join(timeout=10)
        server.stop(grace=0)
        shutil.rmtree(tmp, ignore_errors=True)


def _ingest_procs(
    episodes: int,
    streams: int,
    templates: int,
    seed: int,
    procs: int,
    batch: int,
    packed: bool = True,
    repeats: int = 1,
    form: str = "episodes",
) -> dict[str, Any]:
    """``repeats`` runs, each into a fresh learner: the median run's figures, and every
    run's accepted env steps/s (``runs``)."""
    import ingest_client

    # a buffer that holds every episode sent: the clients ask for no credits, and an
    # episode that found the buffer full would be refused (overflow), not ingested
    rounds = 2.0 * episodes * 200 / TrainConfig().steps_per_round + 2.0
    runs = []
    for _ in range(max(1, repeats)):
        server = ingest_server(templates, seed, buffer_rounds=rounds, packed=packed)
        with server as (address, path, core, _):
            per_stream = max(1, episodes // streams)
            result = ingest_client.run_clients(
                address, TOKEN, path, streams, procs, per_stream, batch, form=form
            )
            status = core.status()
        result["accepted_env_steps_per_s"] = status["env_steps"] / result["seconds"]
        runs.append((result, status))
    runs.sort(key=lambda r: r[0]["accepted_env_steps_per_s"])
    result, status = runs[len(runs) // 2]
    wire = "packed columns (Columns)" if packed else "one Tensor a column"
    if form == "blocks" and batch > 1:
        wire = "column by column (EpisodeBlock)"
    return {
        **result,
        "templates": templates,
        "wire": "blocks" if form == "blocks" and batch > 1 else "packed" if packed else "tensors",
        "runs": [r["accepted_env_steps_per_s"] for r, _ in runs],
        "how": f"{procs} client processes (benchmarks/ingest_client.py), {batch} episodes per "
        f"message, {wire}, templates re-sent with distinct worker_id/episode_index, "
        f"version 0; the median of {len(runs)} runs",
        "mean_episode_bytes": result["bytes"] / result["episodes"],
        "counts": {k: v for k, v in status.items() if k.startswith("episodes_")},
        "rejected_by_reason": status["rejected_by_reason"],
    }


# -- the table ---------------------------------------------------------------------
def _judge(value: float, target: float | None) -> str:
    if target is None or not math.isfinite(value):
        return "-"
    ratio = value / target
    return f"{ratio:.2f} {'pass' if ratio >= 1 else 'below'}"


def table(results: dict[str, Any], cores: int) -> list[tuple[str, str, str, str, str]]:
    """Rows of (measurement, value, unit, target, ratio/pass)."""
    rows: list[tuple[str, str, str, str, str]] = []

    def row(name, value, unit, target="-", judged="-", fmt=",.0f"):
        text = "error" if value is None else format(value, fmt)
        rows.append((name, text, unit, target, judged))

    tight = results.get("tight", {})
    tight_rate = tight.get("steps_per_s")
    if "error" in tight:
        row("tight loop", None, "", "", tight["error"])
    elif tight:
        row(
            "tight loop, 1 scene",
            tight_rate,
            "steps/s",
            f">= {TIGHT_TARGET:,.0f}",
            _judge(tight_rate, TIGHT_TARGET),
        )
        row("  env alone (random actions)", tight["env_only_steps_per_s"], "steps/s")
        for pid, us in tight["act_us_per_call"].items():
            row(f"  NumpyActor.act, {pid}", us, "us/call", fmt=".1f")
        row("  runner overhead", tight["runner_overhead_us_per_step"], "us/step", fmt=".1f")
        if "physics_us_per_step" in tight:  # a scene with rays: its step apart
            row("  env step: physics", tight["physics_us_per_step"], "us/step", fmt=".1f")
            row("  env step: rays (observation)", tight["rays_us_per_step"], "us/step", fmt=".1f")
    for r in results.get("system", []):
        m = r.get("scenes")
        if "error" in r:
            row(f"system ingest-only, M={m}", None, "", "", r["error"])
            continue
        rate = r["accepted_steps_per_s"]
        ratio = rate / (m * tight_rate) if tight_rate else float("nan")
        target = f">= {SYSTEM_TARGET:.0%} of M x tight" if m == 2 else "-"
        if m > cores:
            target = f"- ({m} workers on {cores} cores)"
        judged = f"{ratio:.2f}" if math.isfinite(ratio) else "-"
        if m == 2 and math.isfinite(ratio):
            judged += " pass" if ratio >= SYSTEM_TARGET else " below"
        row(f"system ingest-only, M={m}", rate, "steps/s", target, judged)
    for r in results.get("train", []):
        m = r.get("scenes")
        if "error" in r:
            row(f"system training, M={m}", None, "", "", r["error"])
            continue
        trained = r["between_first_and_last_update"].get(
            "trained_steps_per_s", r["trained_steps_per_s"]
        )
        row(f"system training, M={m}: accepted", r["accepted_steps_per_s"], "steps/s")
        row(
            f"system training, M={m}: trained",
            trained,
            "steps/s",
            f">= {TRAIN_TARGET:,.0f}",
            _judge(trained, TRAIN_TARGET),
        )
        row("  update seconds (mean)", r["mean_update_seconds"], "s", fmt=".2f")
        row("  updates that trained on nothing", r["updates_without_samples"], "updates")
        row("  wall time in updates", r["fraction_of_wall_in_updates"], "fraction", fmt=".2f")
        row(
            "  update time with collection",
            r["fraction_of_update_time_collecting"],
            "fraction",
            fmt=".2f",
        )
        row("  accepted during updates", r["accepted_steps_per_s_during_updates"], "steps/s")
        row("  accepted between updates", r["accepted_steps_per_s_between_updates"], "steps/s")
        row("  episodes gone stale in window", r["episodes_stale_in_window"], "episodes")
        row("  episodes refused (overflow)", r["episodes_overflow_in_window"], "episodes")
        row("  env steps thrown away", r["wasted_env_steps_in_window"], "steps")
    up = results.get("update", {})
    if "error" in up:
        row("learner update", None, "", "", up["error"])
    elif up:
        row(f"learner train_batch ({up['device']})", up["learner_samples_per_s"], "samples/s")
        row(
            "bare torch loop",
            up["bare_samples_per_s"],
            "samples/s",
            f"learner >= {UPDATE_TARGET:.0%}",
            f"{up['ratio']:.2f} {'pass' if up['ratio'] >= UPDATE_TARGET else 'below'}",
        )
        row(
            "fast path (ppo.fast_update)",
            up["fast_samples_per_s"],
            "samples/s",
            f">= {FAST_TARGET:.0f} x bare",
            _judge(up["fast_over_bare"], FAST_TARGET),
        )
        row("  fast over bare, by CPU time", up["fast_over_bare_cpu"], "x", fmt=".2f")
        row("  fast over train_batch, by CPU time", up["fast_over_learner_cpu"], "x", fmt=".2f")
        row("  matrix products alone (the floor)", min(up["gemm_floor_seconds"]), "s", fmt=".3f")
        row("  bare over the floor (max gain)", up["bare_over_gemm_floor"], "x", fmt=".2f")
        row("  whole update() of the round", up["full_update_seconds"], "s", fmt=".2f")
        row("  whole update(), fast path", up["full_fast_update_seconds"], "s", fmt=".2f")
    b = results.get("broadcast", {})
    if "error" in b:
        row("weights broadcast", None, "", "", b["error"])
    elif b:
        row("weights message", b["bytes"], "bytes")
        row("  export actors", b["export_ms"], "ms", fmt=".2f")
        row("  encode + serialise", b["encode_serialise_ms"], "ms", fmt=".2f")
        row("  publish -> client has it", b["publish_to_received_ms"], "ms", fmt=".2f")
        row("  worker decode + NumpyActor", b["worker_decode_ms"], "ms", fmt=".2f")
    g = results.get("ingest", {})
    if "error" in g:
        row("gRPC ingest", None, "", "", g["error"])
    elif g:
        name = f"gRPC ingest {g['episodes']:,} eps, {g['streams']} streams"
        row(name, g["episodes_per_s"], "episodes/s")
        row("  env steps", g["env_steps_per_s"], "steps/s")
        row("  bytes", g["mb_per_s"], "MB/s", fmt=".1f")
    for key in ("ingest_procs_tensors", "ingest_procs", "ingest_procs_blocks"):
        g = results.get(key, {})
        if "error" in g:
            row("gRPC ingest, client processes", None, "", "", g["error"])
        elif g:
            name = (
                f"gRPC ingest {g['episodes']:,} eps, {g['streams']} streams in {g['procs']} "
                f"processes, {g['batch']} eps/message, {g.get('wire', 'tensors')}"
            )
            row(name, g["episodes_per_s"], "episodes/s")
            judged = g.get("wire") == "blocks"  # the learner's cheapest form: the target's row
            row(
                f"  env steps accepted (median of {len(g.get('runs', [0]))})",
                g["accepted_env_steps_per_s"],
                "steps/s",
                f">= {INGEST_TARGET:,.0f}" if judged else "-",
                _judge(g["accepted_env_steps_per_s"], INGEST_TARGET) if judged else "-",
            )
            if g.get("runs"):
                row("  slowest run", min(g["runs"]), "steps/s")
            row("  bytes", g["mb_per_s"], "MB/s", fmt=".1f")
    return rows


def print_table(rows: list[tuple[str, str, str, str, str]]) -> None:
    head = COLUMNS
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(5)]
    for r in [head, *rows]:
        print(
            f"{r[0]:<{widths[0]}}  {r[1]:>{widths[1]}}  {r[2]:<{widths[2]}}  "
            f"{r[3]:<{widths[3]}}  {r[4]}"
        )


# -- main -----------------------------------------------------------------------------
def _guard(name: str, fn, *args) -> dict[str, Any]:
    """Run one measurement; an error is reported, and the others still run."""
    print(f"[{time.strftime('%H:%M:%S')}] {name} ...", flush=True)
    try:
        return fn(*args)
    except Exception as err:
        traceback.print_exc()
        return {"error": f"{type(err).__name__}: {err}"}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", choices=("usv", "soccer"), default="usv", help="the scene")
    parser.add_argument("--only", default=",".join(MEASUREMENTS), help="comma-separated subset")
    parser.add_argument("--skip", default="", help="comma-separated measurements to leave out")
    parser.add_argument("--seconds", type=float, default=20.0, help="tight loop, system, train")
    parser.add_argument("--scenes", type=int, nargs="+", default=[1, 2, 4])
    parser.add_argument("--train-scenes", type=int, nargs="+", default=[2])
    parser.add_argument("--round-steps", type=int, default=TrainConfig().steps_per_round)
    parser.add_argument("--update-repeats", type=int, default=2)
    parser.add_argument("--device", default="cpu", help="torch device of update: cpu, cuda[:N]")
    parser.add_argument(
        "--torch-threads",
        type=int,
        default=1,
        help="torch threads of update, and of train's learner (runtime.learner_threads)",
    )
    parser.add_argument("--broadcast-repeats", type=int, default=20)
    parser.add_argument("--episodes", type=int, default=10_000, help="ingest")
    parser.add_argument("--streams", type=int, default=4, help="ingest")
    parser.add_argument("--templates", type=int, default=32, help="distinct recorded episodes")
    parser.add_argument(
        "--ingest-procs", type=int, default=0, help="ingest: client processes (0: threads here)"
    )
    parser.add_argument("--ingest-batch", type=int, default=1, help="ingest: episodes/message")
    parser.add_argument(
        "--ingest-repeats", type=int, default=3, help="ingest: runs of the client processes"
    )
    parser.add_argument("--ray-cpus", type=int, default=None, help="default max(4, M)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--set",
        dest="settings",
        type=parse_setting,
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a TrainConfig setting for every measurement (repeatable): ppo.epochs=3, "
        "policy_mapping=kind",
    )
    parser.add_argument(
        "--tuned",
        action="store_true",
        help="start from the env's tuned settings, as mpo train --env ENV does (without "
        "their evaluation cadence and warm start); --set goes over them",
    )
    parser.add_argument(
        "--out", type=Path, default=None, help="JSON (results/throughput[_soccer].json)"
    )
    args = parser.parse_args(argv)
    global ENV, SETTINGS
    ENV = args.env
    SETTINGS = training_settings(ENV) if args.tuned else {}
    for setting in args.settings:
        SETTINGS = merge(SETTINGS, setting, env_config_by_key=True)
    try:
        measured = usv_cfg()  # the settings every measurement starts from
    except ValueError as err:  # ConfigError: an unknown key or a bad value, named
        parser.error(f"--set: {err}")
    if args.out is None:
        suffix = "" if ENV == "usv" else f"_{ENV}"
        args.out = DEFAULT_OUT.with_name(f"throughput{suffix}.json")
    chosen = [m.strip() for m in args.only.split(",") if m.strip()]
    skipped = {m.strip() for m in args.skip.split(",") if m.strip()}
    unknown = (set(chosen) | skipped) - set(MEASUREMENTS)
    if unknown:
        parser.error(f"unknown measurements {sorted(unknown)}; known: {', '.join(MEASUREMENTS)}")
    todo = [m for m in MEASUREMENTS if m in chosen and m not in skipped]
    if not re.fullmatch(r"cpu|cuda(:\d+)?", args.device):
        parser.error(f"--device: expected cpu, cuda or cuda:N, got {args.device!r}")
    if args.device.startswith("cuda") and not torch.cuda.is_available():
        parser.error(f"--device {args.device}: torch {torch.__version__} sees no CUDA device")
    if args.torch_threads < 1:
        parser.error("--torch-threads must be >= 1")

    cores = os.cpu_count() or 1
    load_start = load()
    started = time.perf_counter()
    results: dict[str, Any] = {}
    # in-process measurements first, while no Ray processes run beside them
    if "tight" in todo:
        results["tight"] = _guard("tight", measure_tight, args.seconds, args.seed)
    if "update" in todo:
        results["update"] = _guard(
            "update",
            measure_update,
            args.round_steps,
            args.update_repeats,
            args.seed,
            args.device,
            args.torch_threads,
        )
    if "broadcast" in todo:
        results["broadcast"] = _guard(
            "broadcast", measure_broadcast, args.broadcast_repeats, args.seed
        )
    if "ingest" in todo:
        results["ingest"] = _guard(
            "ingest", measure_ingest, args.episodes, args.streams, args.templates, args.seed
        )
        if args.ingest_procs > 0:  # the new figures beside the older one, in one run
            forms = (
                ("ingest_procs_tensors", False, "episodes"),
                ("ingest_procs", True, "episodes"),
                ("ingest_procs_blocks", True, "blocks"),
            )
            for key, packed, form in forms:
                if form == "blocks" and args.ingest_batch == 1:
                    continue  # a block is several episodes
                results[key] = _guard(
                    f"ingest from client processes, {form if packed else 'tensors'}",
                    measure_ingest,
                    args.episodes,
                    args.streams,
                    args.templates,
                    args.seed,
                    args.ingest_procs,
                    args.ingest_batch,
                    packed,
                    args.ingest_repeats,
                    form,
                )
    ray_cpus = None
    if "system" in todo or "train" in todo:
        import ray

        wanted = [*(args.scenes if "system" in todo else []), *args.train_scenes]
        ray_cpus = args.ray_cpus or max(4, *wanted)
        start_ray(ray_cpus)
        try:
            if "system" in todo:
                results["system"] = [
                    {
                        "scenes": m,
                        **_guard(f"system M={m}", measure_system, m, args.seconds, args.seed),
                    }
                    for m in args.scenes
                ]
            if "train" in todo:
                results["train"] = [
                    {
                        "scenes": m,
                        **_guard(
                            f"train M={m}",
                            measure_train,
                            m,
                            args.seconds,
                            args.seed,
                            args.torch_threads,
                        ),
                    }
                    for m in args.train_scenes
                ]
        finally:
            ray.shutdown()

    rows = table(results, cores)
    print()
    print_table(rows)
    report = {
        "config": {
            "env": ENV,
            "measurements": todo,
            "seconds": args.seconds,
            "scenes": args.scenes,
            "train_scenes": args.train_scenes,
            "round_steps": args.round_steps,
            "update_repeats": args.update_repeats,
            "update_device": args.device,
            "update_torch_threads": args.torch_threads,
            "broadcast_repeats": args.broadcast_repeats,
            "ingest_episodes": args.episodes,
            "ingest_streams": args.streams,
            "ingest_templates": args.templates,
            "ingest_procs": args.ingest_procs,
            "ingest_batch": args.ingest_batch,
            "seed": args.seed,
            "ray_num_cpus": ray_cpus,
            "ray_dashboard": False,
            "settings": SETTINGS,
            "ppo": dataclasses.asdict(measured.ppo),
            "steps_per_round": measured.steps_per_round,
            "policy_mapping": measured.policy_mapping,
            "system_overrides": {
                "runtime.ingest_only": True,
                "eval_episodes": 0,
                "steps": 10**12,
                "checkpoint_every": 10**6,
            },
            "train_overrides": {"eval_episodes": 0, "steps": 10**9},
        },
        "targets": {
            "tight_steps_per_s": TIGHT_TARGET,
            "system_m2_ratio": SYSTEM_TARGET,
            "train_steps_per_s": TRAIN_TARGET,
            "update_ratio": UPDATE_TARGET,
            "fast_update_over_bare": FAST_TARGET,
            "ingest_procs_steps_per_s": INGEST_TARGET,
        },
        "results": results,
        "table": [dict(zip(COLUMNS, r, strict=True)) for r in rows],
        "wall_seconds": time.perf_counter() - started,
        "load_average_start": load_start,
        "load_average_end": load(),
        "cpu_count": cores,
        "python": platform.python_version(),
        "machine": platform.machine(),
        "processor": platform.processor(),
        "versions": _versions(),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2, default=float) + "\n")
    print(f"wrote {args.out}")
    return 0


def _versions() -> dict[str, str]:
    out = {"numpy": np.__version__, "torch": torch.__version__}
    for name in ("ray", "grpc", "mujoco"):
        try:
            out[name] = __import__(name).__version__
        except ImportError:
            out[name] = "missing"
    return out


if __name__ == "__main__":
    raise SystemExit(main())
