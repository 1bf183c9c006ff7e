"""``mpo scene``: host one scene in this process, connected to a running learner.

    mpo scene --connect HOST:PORT --token-file RUN/token --env usv [--scene-id N]
              [--seed S] [--episodes N] [--tls-ca PEM] [--config RUN/config.yaml]

Every flag is checked before anything connects; a bad one ends the command with one
line naming it (exit code 2). A learner that refuses the token, cannot be reached, or
serves policies that do not fit the env ends it with one line and exit code 1.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path
from typing import Any

_HOST_PORT = re.compile(
    r"(?P<host>\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9](?:[A-Za-z0-9._-]*[A-Za-z0-9])?):(?P<port>\d{1,5})"
)
STOPPED = {
    "episodes": "played the episodes asked for",
    "done": "the learner's run is done",
    "stopped": "stopped on request {finishing}",
    "abandoned": "stopped on request; abandoned {abandoned} (not sent)",
    "refused": "the learner refused the token or an episode",
}


def host_port(text: str) -> str:
    """An argparse type: ``HOST:PORT`` (``[v6]:PORT`` too), port 1 to 65535."""
    m = _HOST_PORT.fullmatch(text)
    if m is None or not 1 <= int(m["port"]) <= 65535:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT with a port 1-65535, got {text!r}")
    return text


def add_parser(sub) -> argparse.ArgumentParser:
    """Add ``scene`` to the ``mpo`` subcommands ``sub``."""
    from learner.app.cli.types import non_negative_int, positive_float, positive_int

    p = sub.add_parser(
        "scene",
        help="host one scene in this process, connected to a running learner (no Ray)",
        description="Host one scene in this process: fetch the learner's weights, check "
        "that they fit the env, play episodes and push them, until the learner's run is "
        "done, --episodes are played, or SIGINT/SIGTERM (the first one finishes and pushes "
        "the episode in play, a second one abandons it).",
    )
    p.add_argument(
        "--connect",
        type=host_port,
        required=True,
        metavar="HOST:PORT",
        help="the learner's address (the run directory's learner_address file holds it)",
    )
    token = p.add_mutually_exclusive_group(required=True)
    token.add_argument("--token", help="the run token (visible to other users of this machine)")
    token.add_argument(
        "--token-file", type=Path, metavar="FILE", help="a file holding the run token"
    )
    p.add_argument(
        "--env", required=True, help="the scene's env: usv, soccer, gym:<id>, <module>:<callable>"
    )
    p.add_argument(
        "--scene-id",
        type=non_negative_int,
        default=0,
        help="this scene's id: its seeds and, with a population, its policies (default 0)",
    )
    p.add_argument("--seed", type=non_negative_int, help="the run's seed (default: --config's, 0)")
    p.add_argument(
        "--episodes",
        type=positive_int,
        help="stop after this many episodes (default: until the learner's run is done)",
    )
    p.add_argument("--tls-ca", type=Path, metavar="PEM", help="trust this CA: connect with TLS")
    p.add_argument(
        "--config",
        type=Path,
        metavar="YAML",
        help="the run's config (its config.yaml): env_config, league, opponents, seed",
    )
    p.add_argument(
        "--worker-id",
        help="the name the learner counts this scene's episodes under (default "
        "scene-<scene-id>); no other live scene of the run may use it",
    )
    p.add_argument(
        "--connect-timeout",
        type=positive_float,
        default=60.0,
        metavar="SECONDS",
        help="how long to wait for the learner to answer (default 60)",
    )
    return p


def _token(args: argparse.Namespace) -> str:
    from learner.contract.config import ConfigError

    if args.token is not None:
        if not args.token.strip():
            raise ConfigError("--token: the token is empty")
        return args.token.strip()
    try:
        token = args.token_file.read_text().strip()
    except OSError as err:
        raise ConfigError(f"--token-file: cannot read {args.token_file}: {err.strerror}") from None
    if not token:
        raise ConfigError(f"--token-file: {args.token_file} is empty")
    return token


def _settings(args: argparse.Namespace) -> dict[str, Any]:
    """``host_scene``'s settings from the flags and ``--config``, all checked."""
    import envs
    from learner.contract.config import ConfigError

    try:
        envs.validate_name(args.env)
    except ValueError as err:
        raise ConfigError(f"--env: {str(err).removeprefix('env: ')}") from None
    if args.tls_ca is not None and not args.tls_ca.is_file():
        raise ConfigError(f"--tls-ca: no such file {args.tls_ca}")
    if args.worker_id is not None and not args.worker_id.strip():
        raise ConfigError("--worker-id: the name is empty")
    settings: dict[str, Any] = {"env_config": {}, "scripted_opponents": 0.0, "seed": 0}
    if args.config is not None:
        import yaml

        from learner.contract.config import TrainConfig

        if not args.config.is_file():
            raise ConfigError(f"--config: no such file {args.config}")
        try:
            cfg = TrainConfig.from_dict(yaml.safe_load(args.config.read_text()) or {})
        except yaml.YAMLError:
            raise ConfigError(f"--config: {args.config} is not valid YAML") from None
        except ConfigError as err:
            raise ConfigError(f"--config: {err}") from None
        if cfg.env != args.env:
            raise ConfigError(f"--config: its env is {cfg.env!r}, but --env is {args.env!r}")
        settings = {
            "env_config": cfg.env_config,
            "scripted_opponents": cfg.scripted_opponents,
            "seed": cfg.seed,
        }
    if args.seed is not None:
        settings["seed"] = args.seed
    return settings


def _say(text: str) -> None:
    print(f"mpo scene: {text}", flush=True)


def run(args: argparse.Namespace) -> int:
    """``mpo scene``: raises ``ConfigError`` for a bad flag (exit code 2); returns 1 when
    the learner refuses the scene, 0 otherwise."""
    token = _token(args)
    settings = _settings(args)
    from scene_workers.handshake import LearnerRefused, SceneMismatch
    from scene_workers.standalone import host_scene

    try:
        result = host_scene(
            args.connect,
            token,
            args.env,
            args.scene_id,
            episodes=args.episodes,
            tls_ca=str(args.tls_ca or ""),
            worker_id=args.worker_id,
            connect_timeout=args.connect_timeout,
            say=_say,
            **settings,
        )
    except (LearnerRefused, SceneMismatch) as err:
        print(f"mpo scene: error: {err}", file=sys.stderr)
        return 1
    finishing = result["finishing"]
    how = STOPPED[result["stopped"]].format(
        finishing=f"after finishing {finishing}" if finishing else "between episodes",
        abandoned=result["abandoned"],
    )
    if result.get("credit_waits"):
        _say(
            f"{result['worker_id']}: waited {result['credit_waits']} times for the learner's "
            f"credit ({result['credit_wait_seconds']:.1f} s)"
        )
    _say(
        f"{result['worker_id']}: {result['episodes']} episodes ({result['env_steps']:,} env "
        f"steps), last with weights version {result['version']}; the learner accepted "
        f"{result['accepted']}, stale {result['stale']}, overflow {result['overflow']}; {how}"
    )
    if result["stopped"] == "refused":
        print("mpo scene: error: the learner refused the token or an episode", file=sys.stderr)
        return 1
    return 0
