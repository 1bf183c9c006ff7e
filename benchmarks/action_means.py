"""Where a trained run's Gaussian action means sit against the action bounds.

Each learned agent plays against the scripted others (deterministic actions, seed 0
starts, as ``mpo eval``); per action dimension it prints the 5, 25, 50, 75 and 95 %
quantiles of the policy's mean over all its steps and the fraction of steps whose mean lies
beyond the bounds (the env clips the sampled action there, so the sample's noise does not
change what the boat does). docs/results.md ("A bound on the Gaussian means") used it:

    python benchmarks/action_means.py runs/usv-mpo-s0 --episodes 100
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from learner.contract.inference import NumpyActor
from learner.eval.matchup import SCRIPTED, Side, SideError, load_side, play

QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)


def mean_stats(side: Side, agent: str, episodes: int) -> dict:
    """``agent`` played by ``side``'s policy against the scripted others for ``episodes``
    episodes: its wins, its policy's std, and per action dimension the quantiles of the
    mean and the fractions of steps beyond the bounds and beyond twice them."""
    import envs

    env = envs.make(side.env, **side.env_config)
    try:
        space = env.action_space(agent)
        others = [a for a in env.possible_agents if a != agent]
    finally:
        env.close()
    low, high = np.asarray(space.low, np.float64), np.asarray(space.high, np.float64)
    seen: list[np.ndarray] = []

    class Recording(NumpyActor):
        def act(self, obs, rng, deterministic=False):
            seen.append(self.forward(obs).copy())
            return super().act(obs, rng, deterministic)

    sides = {agent: side, **{a: Side(SCRIPTED) for a in others}}
    tallies = play(side.env, side.env_config, sides, episodes, seed=0,
                   make_actor=lambda pid, w: Recording(w))  # fmt: skip
    means = np.concatenate(seen).astype(np.float64)
    centre, half = (high + low) / 2, (high - low) / 2
    reach = np.abs(means - centre) / half  # 1 at a bound, 2 at twice its distance
    weights = side.weights[side.mapping.policy_for(agent, side.member)]
    return {
        "agent": agent,
        "episodes": episodes,
        "steps": int(means.shape[0]),
        "wins": tallies[agent].successes,
        "std": np.exp(weights.arrays["log_std"]).round(4).tolist(),
        "dims": [
            {
                "quantiles": dict(
                    zip(
                        map(str, QUANTILES),
                        np.quantile(means[:, k], QUANTILES).round(3).tolist(),
                        strict=True,
                    )
                ),
                "beyond_bounds": float(np.mean(reach[:, k] > 1.0)),
                "beyond_twice": float(np.mean(reach[:, k] > 2.0)),
            }
            for k in range(means.shape[1])
        ],
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", help="a run directory, or a checkpoint .pt inside one")
    parser.add_argument("--episodes", type=int, default=100, help="episodes per agent")
    parser.add_argument("--out", type=Path, default=None, help="JSON of the table")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error("--episodes must be >= 1")
    try:
        side = load_side(args.run)
    except SideError as err:
        print(f"action_means: {err}", file=sys.stderr)
        return 2
    heads = {
        a: side.weights[side.mapping.policy_for(a, side.member)].head for a in side.mapping.agents
    }
    gaussian = [a for a, head in heads.items() if head == "gaussian"]
    if not gaussian:
        print(
            f"action_means: {args.run} has no Gaussian policy (discrete actions)", file=sys.stderr
        )
        return 2
    rows = [mean_stats(side, agent, args.episodes) for agent in gaussian]
    print(f"{'agent':<10} {'dim':>3} {'q05':>6} {'q25':>6} {'q50':>6} {'q75':>6} {'q95':>6}"
          f" {'beyond':>7} {'beyond 2x':>9}  wins")  # fmt: skip
    for row in rows:
        for k, dim in enumerate(row["dims"]):
            q = " ".join(f"{v:6.2f}" for v in dim["quantiles"].values())
            wins = f"{row['wins']}/{row['episodes']}" if k == 0 else ""
            print(f"{row['agent']:<10} {k:>3} {q} {dim['beyond_bounds']:7.1%}"
                  f" {dim['beyond_twice']:9.1%}  {wins}")  # fmt: skip
    if args.out:
        args.out.write_text(json.dumps({"run": args.run, "agents": rows}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
