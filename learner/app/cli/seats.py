"""Seats of a match: which side (a run, a checkpoint, the scripted players) plays which
agent, from ``SEAT=SIDE`` arguments; shared by ``mpo eval`` and ``mpo plot``."""

from __future__ import annotations

import argparse
from typing import Any

from learner.app.cli.types import non_negative_int, positive_int
from learner.contract.config import ConfigError
from learner.contract.mapping import agent_kind

SEATS_HELP = """\
A seat SEAT=SIDE puts a side in a seat: SEAT is an agent (attacker), a kind
(striker: every striker) or all; SIDE is scripted, a run directory (its latest
checkpoint) or a checkpoint file. A bare SIDE means all=SIDE; seats nobody names get
--others (default scripted). More specific seats win: agent over kind over all."""


def match_flags(p: argparse.ArgumentParser, episodes: bool = True) -> None:
    p.add_argument("--env", help="the env (default: the one the runs were trained on)")
    p.add_argument(
        "--others",
        default="scripted",
        metavar="SIDE",
        help="who plays the seats nobody names (default scripted)",
    )
    p.add_argument("--seed", type=non_negative_int, default=0, help="match seed (default 0)")
    p.add_argument(
        "--member",
        type=non_negative_int,
        default=0,
        help="population member of the runs that plays (default 0)",
    )
    if episodes:
        p.add_argument(
            "--episodes", type=positive_int, default=1000, help="episodes (default 1000)"
        )
        p.add_argument(
            "--workers",
            type=positive_int,
            default=None,
            help="parallel Ray workers (default: the CPU count; 1: no Ray)",
        )


def parse_seats(items: list[str]) -> list[tuple[str, str]]:
    out = []
    for item in items:
        seat, sep, side = item.partition("=")
        if not sep or "/" in seat or not seat:
            seat, side = "all", item
        if not side:
            raise ConfigError(f"{item!r}: expected SEAT=SIDE (e.g. attacker=runs/a)")
        out.append((seat, side))
    return out


def assign_seats(
    env, named: dict[str, Any], default: Any, env_name: str = "the env"
) -> dict[str, Any]:
    """Each agent of ``env``'s side: the one named for the agent, else for its kind
    (``learner.contract.mapping.agent_kind``, as in training), else for ``"all"``, else
    ``default``. A seat that is neither an agent, a kind nor ``"all"`` is a ``ConfigError``."""
    agents = list(env.possible_agents)
    kinds = {a: agent_kind(env, a) for a in agents}
    for seat in named:
        if seat != "all" and seat not in agents and seat not in kinds.values():
            raise ConfigError(
                f"seat {seat!r}: not an agent or kind of {env_name}; agents: {', '.join(agents)}; "
                f"kinds: {', '.join(sorted(set(kinds.values())))}; or 'all'"
            )
    seats = {}
    for agent in agents:
        key = next((k for k in (agent, kinds[agent], "all") if k in named), None)
        seats[agent] = named[key] if key is not None else default
    return seats


def build_seats(items: list[str], others: str, env_name: str | None, member: int):
    """``(env, env_config, {agent: Side})`` from the command's seats."""
    import envs
    from learner.eval.matchup import load_side, resolve_env

    pairs = parse_seats(items)
    cache: dict[str, Any] = {}

    def side(spec: str):
        if spec not in cache:
            cache[spec] = load_side(spec, member)
        return cache[spec]

    named = {seat: side(spec) for seat, spec in pairs}
    default = side(others)
    env, env_config = resolve_env({**named, "--others": default}, env_name)
    try:
        envs.validate_name(env)
        instance = envs.make(env, **env_config)
    except ValueError as err:
        raise ConfigError(str(err)) from None
    try:
        seats = assign_seats(instance, named, default, env)
    finally:
        instance.close()
    return env, env_config, seats


def check_seats(env: str, env_config: dict[str, Any], seats) -> None:
    """Fail here, with one line, before any worker starts."""
    import envs
    from learner.eval.matchup import seat_policies

    instance = envs.make(env, **env_config)
    try:
        seat_policies(instance, seats)
    finally:
        instance.close()


def named_items(items: list[str], wanted: str) -> list[tuple[str, str]]:
    """``NAME=VALUE`` arguments as pairs, each name once (split at the first ``=``)."""
    pairs: list[tuple[str, str]] = []
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name or not value:
            raise ConfigError(f"{item!r}: expected {wanted}")
        if name in dict(pairs):
            raise ConfigError(f"{name!r}: named twice")
        pairs.append((name, value))
    return pairs
