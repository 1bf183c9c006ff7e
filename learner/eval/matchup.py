"""Matches between policies of different origins: trained runs, checkpoints and
the env's scripted players, seat by seat.

A *side* is what plays one agent's seat: ``"scripted"`` (the env's scripted
player), a run directory (its latest checkpoint) or a checkpoint file. ``play``
runs episodes with every learned seat acting deterministically (its mean
action, or its most likely discrete action), and tallies each agent's
successes, returns and outcomes. Episode ``k`` of a match with seed ``s``
starts from the same state whoever plays it (common random numbers), so two
sides compared on the same seed differ by their play alone, and the episodes
can be split over processes (``learner.eval.parallel``) without changing the
result.

No Ray and no gRPC here.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import envs
from learner.contract.inference import ActorWeights
from learner.contract.mapping import PolicyMapping
from learner.contract.runner import SceneRunner
from learner.contract.stats import SCRIPTED

EVAL_SEED_OFFSET = 1_000_003  # eval episodes never reuse a training episode's seed


class SideError(ValueError):
    """A side that cannot play: a missing run, a checkpoint of another env, ..."""


def wilson(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The Wilson score interval of a success rate (95 % for z = 1.96)."""
    if n <= 0:
        return (0.0, 1.0)
    if not 0 <= successes <= n:
        raise ValueError(f"wilson: successes must be within [0, {n}], got {successes}")
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def goal_difference(scored: int, conceded: int, n: int, z: float = 1.96) -> dict[str, Any]:
    """Mean goals scored minus conceded per episode, each episode ending on its first goal
    (+1, -1 or 0), with a normal (Wald) 95 % interval for z = 1.96: mean +- z * sd / sqrt(n),
    sd the episodes' sample standard deviation (n - 1). Fine for n in the hundreds."""
    if n <= 0:
        raise ValueError(f"goal_difference: n must be > 0, got {n}")
    if scored < 0 or conceded < 0 or scored + conceded > n:
        raise ValueError(
            f"goal_difference: need 0 <= scored + conceded <= n = {n}, got {scored} + {conceded}"
        )
    mean = (scored - conceded) / n
    second = (scored + conceded) / n  # mean of the squares (+-1 or 0)
    var = max(second - mean * mean, 0.0) * n / max(n - 1, 1)
    half = z * math.sqrt(var / n)
    return {
        "mean": mean,
        "ci95": [mean - half, mean + half],
        "scored": scored,
        "conceded": conceded,
        "episodes": n,
    }


@dataclass
class Side:
    """Who plays a seat: scripted (``weights is None``) or a trained policy set."""

    spec: str  # as the user wrote it
    env: str | None = None
    env_config: dict[str, Any] = field(default_factory=dict)
    mapping: PolicyMapping | None = None
    weights: dict[str, ActorWeights] | None = None
    version: int | None = None
    algo: str | None = None
    member: int = 0  # population member that plays (policy ``<kind>.<member>``)

    @property
    def scripted(self) -> bool:
        return self.weights is None

    @property
    def label(self) -> str:
        if self.scripted:
            return SCRIPTED
        return f"{self.spec} ({self.algo}, v{self.version})"


def load_side(spec: str, member: int = 0) -> Side:
    """``"scripted"``, a run directory, or a checkpoint ``.pt`` inside one."""
    if spec == SCRIPTED:
        return Side(SCRIPTED)
    path = Path(spec)
    if path.is_dir():
        run, ckpt = path, path / "checkpoints" / "latest.pt"
    elif path.is_file():
        run, ckpt = path.parent.parent, path  # <run>/checkpoints/<file>.pt
    else:
        raise SideError(f"{spec}: no such run directory or checkpoint (or say 'scripted')")
    if not (run / "config.yaml").exists():
        raise SideError(f"{spec}: {run} has no config.yaml (not a run directory)")
    if not ckpt.exists():
        raise SideError(f"{spec}: no checkpoint ({ckpt} is missing; has the run saved one?)")
    import torch
    import yaml

    from learner.algo.factory import make_algorithm
    from learner.contract.config import ConfigError, TrainConfig
    from learner.contract.problem import build_problem

    try:
        cfg = TrainConfig.from_dict(yaml.safe_load((run / "config.yaml").read_text()))
    except ConfigError as err:
        raise SideError(f"{spec}: its config.yaml is not valid: {err}") from None
    if not 0 <= member < cfg.population:
        raise SideError(f"{spec}: member {member} asked for, the run has {cfg.population}")
    problem = build_problem(cfg)
    algo = make_algorithm(cfg, problem.specs, problem.mapping)
    try:
        state = torch.load(ckpt, map_location="cpu", weights_only=False)
        algo.load_state_dict(state["algo"])
    except Exception as err:  # a truncated or foreign file: say which
        raise SideError(f"{spec}: cannot load {ckpt.name}: {err}") from None
    return Side(
        spec=spec,
        env=cfg.env,
        env_config=cfg.env_config,
        mapping=problem.mapping,
        weights=algo.actor_weights(),
        version=algo.version,
        algo=cfg.algo,
        member=member,
    )


def resolve_env(sides: dict[str, Side], env: str | None) -> tuple[str, dict[str, Any]]:
    """The env every trained side was trained on (and ``env`` if given)."""
    trained = [s for s in sides.values() if not s.scripted]
    names = {s.env for s in trained}
    if env is not None:
        names.add(env)
    if not names:
        raise SideError("no env: every side is scripted; name one with --env")
    if len(names) > 1:
        detail = ", ".join(f"{s.spec} ({s.env})" for s in trained)
        raise SideError(f"the sides were trained on different envs: {detail}")
    configs = [s.env_config for s in trained]
    if any(c != configs[0] for c in configs):
        raise SideError("the sides were trained with different env_config settings")
    return names.pop(), (configs[0] if configs else {})


class _Seats:
    """A ``PolicyMapping`` stand-in for ``SceneRunner``: a fixed policy per agent."""

    def __init__(self, policy_of: dict[str, str]):
        self._policy_of = policy_of

    def policy_for(self, agent: str, scene_id: int = 0) -> str:
        return self._policy_of[agent]


@dataclass
class Tally:
    """One agent's record over a match."""

    episodes: int = 0
    successes: int = 0
    return_sum: float = 0.0
    return_sq_sum: float = 0.0  # the sum of the squared returns, for their spread
    outcomes: Counter = field(default_factory=Counter)

    def add(self, other: Tally) -> None:
        self.episodes += other.episodes
        self.successes += other.successes
        self.return_sum += other.return_sum
        self.return_sq_sum += other.return_sq_sum
        self.outcomes.update(other.outcomes)

    def add_return(self, episode_return: float) -> None:
        self.return_sum += episode_return
        self.return_sq_sum += episode_return * episode_return

    def summary(self) -> dict[str, Any]:
        """The success rate with its Wilson interval, and the mean episode return with its
        sample standard deviation and normal 95 % interval (``return_interval``)."""
        n = max(self.episodes, 1)
        lo, hi = wilson(self.successes, self.episodes)
        spread = return_interval(self.return_sum, self.return_sq_sum, self.episodes)
        return {
            "success_rate": self.successes / n,
            "ci95": [lo, hi],
            "successes": self.successes,
            "episodes": self.episodes,
            "return_mean": self.return_sum / n,
            "return_std": spread["std"],
            "return_ci95": spread["ci95"],
            "outcomes": dict(sorted(self.outcomes.items())),
        }


def return_interval(total: float, sq_total: float, n: int, z: float = 1.96) -> dict[str, Any]:
    """The mean of ``n`` episode returns from their sum and their sum of squares: its sample
    standard deviation (n - 1) and the normal 95 % interval mean +- z * sd / sqrt(n) (for
    z = 1.96). One episode, or none: a spread of 0."""
    mean = total / max(n, 1)
    var = max(sq_total - n * mean * mean, 0.0) / (n - 1) if n > 1 else 0.0
    std = math.sqrt(var)
    half = z * std / math.sqrt(max(n, 1))
    return {"mean": mean, "std": std, "ci95": [mean - half, mean + half]}


def seat_policies(env, sides: dict[str, Side]) -> tuple[dict[str, str], dict[str, ActorWeights]]:
    """Each learned seat's policy id (``<agent>:<policy>``) and weights; checks that the
    policy fits the env's spaces."""
    policy_of: dict[str, str] = {}
    weights: dict[str, ActorWeights] = {}
    for agent in env.possible_agents:
        side = sides[agent]
        if side.scripted:
            policy_of[agent] = SCRIPTED
            continue
        if agent not in side.mapping.agents:
            raise SideError(f"{agent}={side.spec}: that run has no agent {agent!r}")
        pid = side.mapping.policy_for(agent, side.member)
        w = side.weights[pid]
        obs_dim = int(np.prod(env.observation_space(agent).shape))
        if w.arrays["w0"].shape[0] != obs_dim:
            raise SideError(
                f"{agent}={side.spec}: its policy {pid!r} takes {w.arrays['w0'].shape[0]} "
                f"observation floats, the env gives {obs_dim}"
            )
        policy_of[agent] = f"{agent}:{pid}"
        weights[policy_of[agent]] = w
    return policy_of, weights


def play(
    env_name: str,
    env_config: dict[str, Any],
    sides: dict[str, Side],
    episodes: int,
    seed: int,
    start: int = 0,
    make_actor: Callable[[str, ActorWeights], Any] | None = None,
) -> dict[str, Tally]:
    """Episodes ``start .. start + episodes - 1`` of the match; a tally per agent.
    ``make_actor(policy_id, weights)``, if given, builds what acts for each learned seat
    in place of a ``NumpyActor`` (anything with its ``act(obs, rng, deterministic)``:
    ``mpo serve``'s parity check plays through a remote one)."""
    env = envs.make(env_name, **env_config)
    try:
        agents = list(env.possible_agents)
        missing = [a for a in agents if a not in sides]
        if missing:
            raise SideError(f"no side for agent(s) {', '.join(missing)}")
        policy_of, weights = seat_policies(env, sides)
        runner = SceneRunner(
            env,
            _Seats(policy_of),
            scene_id=0,
            seed=seed + EVAL_SEED_OFFSET,
            worker_id="eval",
            deterministic=True,
        )
        runner.set_weights(weights, version=-1)
        if make_actor is not None:
            for agent, seat in policy_of.items():
                if seat in weights:
                    side = sides[agent]
                    pid = side.mapping.policy_for(agent, side.member)
                    runner.actors[seat] = make_actor(pid, weights[seat])
        runner.episode_index = start
        scripted_agents = [a for a in agents if sides[a].scripted]
        tallies = {a: Tally() for a in agents}
        for _ in range(episodes):
            # fresh scripted players each episode: some keep state within an episode
            scripted = {a: envs.scripted(env_name, a) for a in scripted_agents}
            ep = runner.run_episode(scripted=scripted)
            for agent in agents:
                traj, t = ep.trajectories[agent], tallies[agent]
                t.episodes += 1
                t.successes += int(traj.succeeded)
                t.add_return(traj.episode_return)
                t.outcomes[ep.outcome.get(agent, "")] += 1
        return tallies
    finally:
        env.close()


def rollout(
    env, sides: dict[str, Side], env_name: str, seed: int, episode: int = 0, on_step=None
) -> dict[str, str]:
    """Play one episode of the match step by step (for trajectory plots and videos):
    ``on_step(env, actions, ending)`` is called after the reset (``actions`` ``{}``) and
    after every step with that step's actions; ``ending`` is ``{}`` until the episode is
    over, then each agent's last ``infos`` (``outcome``, ``success``). Returns the outcome
    per agent. Same start state as episode ``episode`` of ``play``."""
    from learner.contract.inference import NumpyActor
    from learner.contract.runner import episode_seeds

    policy_of, weights = seat_policies(env, sides)
    actors = {a: NumpyActor(weights[p]) for a, p in policy_of.items() if p != SCRIPTED}
    players = {a: envs.scripted(env_name, a) for a, p in policy_of.items() if p == SCRIPTED}
    env_seed, rng = episode_seeds(seed + EVAL_SEED_OFFSET, 0, episode)
    for player in players.values():
        if hasattr(player, "reset"):
            player.reset(seed=env_seed)
    obs, _ = env.reset(seed=env_seed)
    if on_step:
        on_step(env, {}, {})
    outcome: dict[str, str] = {}
    ending: dict[str, dict[str, Any]] = {}
    while env.agents:
        actions = {}
        for agent in env.agents:
            if agent in actors:
                actions[agent] = actors[agent].act(obs[agent][None], rng, True)[0][0]
            else:
                actions[agent] = players[agent](obs[agent])
        obs, _, terms, truncs, infos = env.step(actions)
        for agent, info in infos.items():
            if terms.get(agent) or truncs.get(agent):
                outcome[agent] = str((info or {}).get("outcome", ""))
                ending[agent] = {
                    "outcome": outcome[agent],
                    "success": bool((info or {}).get("success")),
                }
        if on_step:
            on_step(env, actions, ending if not env.agents else {})
    return outcome
