"""Env steps per second of each scene, in one process, with random actions.

One env step is one ``ParallelEnv.step`` of all live agents (observations, rewards and infos
included). Actions are drawn with numpy before the clock starts; the env is reset whenever
its episode ends (resets are timed too).

    python benchmarks/env_speed.py                      # usv and soccer
    python benchmarks/env_speed.py --envs usv --steps 200000 --out /tmp/speed.json
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

import envs

DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "env_speed.json"


def random_actions(space: spaces.Space, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` uniform samples of ``space`` (Box or Discrete), one row per step."""
    if isinstance(space, spaces.Box):
        return rng.uniform(space.low, space.high, (n, *space.shape)).astype(space.dtype)
    if isinstance(space, spaces.Discrete):
        return (space.start + rng.integers(space.n, size=n)).astype(np.int64)
    raise ValueError(f"env_speed: no random actions for space {space}")


def measure(name: str, steps: int, seed: int, repeats: int) -> dict[str, Any]:
    """Best steps/s over ``repeats`` runs of ``steps`` env steps of env ``name``."""
    env = envs.make(name)
    rng = np.random.default_rng(seed)
    actions = {a: random_actions(env.action_space(a), steps, rng) for a in env.possible_agents}
    rates, episodes = [], 0
    for r in range(repeats):
        env.reset(seed=seed + r)
        start = time.perf_counter()
        for i in range(steps):
            env.step({a: actions[a][i] for a in env.agents})
            if not env.agents:
                episodes += 1
                env.reset()
        rates.append(steps / (time.perf_counter() - start))
    env.close()
    return {
        "env": name,
        "agents": len(env.possible_agents),
        "steps": steps,
        "repeats": repeats,
        "steps_per_s": max(rates),
        "steps_per_s_all": rates,
        "episodes": episodes,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", nargs="+", default=list(envs.ENV_NAMES))
    parser.add_argument("--steps", type=int, default=100_000, help="env steps per repeat")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)

    results, skipped = [], {}
    for name in args.envs:
        try:
            envs.make(name).close()
        except Exception as err:  # an env being written may not import yet
            print(f"skipping {name}: {type(err).__name__}: {err}")
            skipped[name] = f"{type(err).__name__}: {err}"
            continue
        results.append(measure(name, args.steps, args.seed, args.repeats))

    print(f"{'env':<10} {'agents':>6} {'steps':>9} {'steps/s':>10} {'us/step':>8}")
    for r in results:
        rate = r["steps_per_s"]
        print(f"{r['env']:<10} {r['agents']:>6} {r['steps']:>9} {rate:>10.0f} {1e6 / rate:>8.1f}")
    report = {
        "results": results,
        "skipped": skipped,
        "python": platform.python_version(),
        "machine": platform.machine(),
        "processor": platform.processor(),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
