"""Settings tuned per env, the way ML-Agents ships a trainer config with each example env:
``mpo train --env soccer`` starts from these, under ``--config`` and the flags (which win,
key by key, ``env_config`` included), over ``TrainConfig``'s defaults. The CLI says which it
applied; the run's ``config.yaml`` holds the result. ``mpo train --no-tuned``, ``tuned: false``
in a config, or the absence of an entry here means ``TrainConfig``'s defaults alone.

What each setting buys was measured on this repository's benchmarks; docs/results.md has the
numbers.
"""

from __future__ import annotations

from typing import Any

from learner.contract.config import merge

ON_POLICY = ("mpo", "ippo")

TUNED: dict[str, dict[str, Any]] = {
    "soccer": {
        # the periodic evaluation (6 matches of eval_every_episodes episodes of up to 1000
        # steps, in the driver) took as long as the training between two of them at
        # eval_every 20 and 50 episodes
        "eval_every": 100,
        "eval_every_episodes": 40,
    },
}
# only where the algorithm is on-policy (mpo, ippo): maddpg has none of these
TUNED_ON_POLICY: dict[str, dict[str, Any]] = {
    # soccer from random weights (docs/results.md, "Soccer from random weights"): one network
    # per kind shared by both teams (the observations are egocentric and name goals by team,
    # tests/learner/contract/test_soccer_shared_policy.py), ML-Agents' SoccerTwos update
    # (3 epochs of 2,048-step minibatches), and potential-based shaping of the ball's and
    # the striker's distances with shaping_gamma 1 (the plain difference of distances: its
    # sum over an episode is the ball's progress towards the goal, whatever the episode's
    # length). Without the shaping not one goal was scored in the 2,103 training episodes
    # of nine from-scratch runs; with it and shaping_gamma 0.99 the strikers' returns were
    # the (1 - gamma) * distance term. The warm start of the one-hour run of 2026-12-18
    # (imitation.episodes: 100, league.scripted_ratio: 0.3) stays an option.
    # league.start_env_steps acts only with a network per team (policy_mapping: team_kind):
    # with one per kind both teams play the same policies, the league seats no snapshot and
    # the selector has no donor (mpo train says so when it starts).
    "soccer": {
        "policy_mapping": "kind",
        "ppo": {"epochs": 3, "minibatch_size": 2048},
        "env_config": {
            "striker_ball_approach": 0.1,
            "striker_ball_progress": 0.1,
            "goalie_ball_progress": 0.05,
            "shaping_gamma": 1.0,
        },
        "league": {"start_env_steps": 0},
    },
}


def tuned_defaults(env: str, algo: str) -> dict[str, Any]:
    """The tuned settings of ``env`` for ``algo`` ({} where there are none)."""
    out = dict(TUNED.get(env, {}))
    if algo in ON_POLICY:
        out = merge(out, TUNED_ON_POLICY.get(env, {}), env_config_by_key=True)
    return out


def with_tuned(data: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """``data`` (a config's settings) over its env's tuned settings; returns the merged
    settings and the tuned ones that take effect (those ``data`` does not set).
    ``data["tuned"] = False`` turns them off (the key is removed either way)."""
    data = dict(data)
    if not data.pop("tuned", True):
        return data, {}
    tuned = tuned_defaults(str(data.get("env", "usv")), str(data.get("algo", "mpo")))
    league = data.get("league") if isinstance(data.get("league"), dict) else {}
    if data.get("scripted_opponents") or league.get("enabled") is False:
        # the league's scripted share would clash with the user's choice: theirs wins (and
        # a league turned off takes none of the league's tuned settings)
        drop = (
            {"scripted_ratio"}
            if league.get("enabled") is not False
            else set(tuned.get("league", {}))
        )
        tuned = {**tuned, "league": {k: v for k, v in tuned.get("league", {}).items()
                                     if k not in drop}}  # fmt: skip
        if not tuned["league"]:
            del tuned["league"]
    return merge(tuned, data, env_config_by_key=True), _not_set(tuned, data)


def _not_set(tuned: dict[str, Any], data: dict[str, Any]) -> dict[str, Any]:
    """The tuned settings ``data`` does not set itself (those that take effect)."""
    out = {}
    for key, value in tuned.items():
        if isinstance(value, dict) and isinstance(data.get(key), dict):
            rest = _not_set(value, data[key])
            if rest:
                out[key] = rest
        elif key not in data:
            out[key] = value
    return out
