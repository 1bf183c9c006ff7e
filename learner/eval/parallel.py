"""Matches spread over CPUs as Ray tasks: a thin shell over ``learner.eval.matchup.play``.

Each match is cut into chunks of consecutive episodes; every chunk is a Ray task
that plays its episodes from their own start states, and the tallies are summed.
Episode ``k`` starts from the same state in whichever chunk it lands, so the result
does not depend on the number of workers (a test checks this).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

from learner.eval.matchup import Side, Tally, play


@dataclass
class Match:
    env: str
    env_config: dict[str, Any]
    sides: dict[str, Side]
    episodes: int
    seed: int


def chunks(episodes: int, parts: int) -> list[tuple[int, int]]:
    """``(start, count)`` pieces of ``range(episodes)``, at most ``parts`` of them."""
    parts = max(1, min(parts, episodes))
    base, extra = divmod(episodes, parts)
    out, start = [], 0
    for i in range(parts):
        n = base + (i < extra)
        out.append((start, n))
        start += n
    return [c for c in out if c[1] > 0]


def play_matches(matches: list[Match], workers: int | None = None) -> list[dict[str, Tally]]:
    """Every match's tallies. ``workers=1`` plays here, in order; otherwise Ray tasks over
    ``workers`` CPUs (default: all), on the running Ray or an embedded one."""
    workers = workers or os.cpu_count() or 1
    if workers == 1:
        return [play(m.env, m.env_config, m.sides, m.episodes, m.seed) for m in matches]
    import ray

    from learner.service.ray_init import init_ray

    # the running Ray, RAY_ADDRESS's cluster, or an embedded instance of ``workers`` CPUs
    started = init_ray(None, num_cpus=workers, dashboard=False)
    try:
        task = ray.remote(num_cpus=1)(play)
        refs: list[tuple[int, Any]] = []
        per_match = max(1, workers * 2 // max(len(matches), 1))  # a few chunks per CPU
        for i, m in enumerate(matches):
            sides = ray.put(m.sides)
            for start, n in chunks(m.episodes, per_match):
                refs.append((i, task.remote(m.env, m.env_config, sides, n, m.seed, start)))
        totals: list[dict[str, Tally]] = [{} for _ in matches]
        for i, ref in refs:
            for agent, tally in ray.get(ref).items():
                totals[i].setdefault(agent, Tally()).add(tally)
        return totals
    finally:
        if started:
            ray.shutdown()
