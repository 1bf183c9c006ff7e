"""``mpo``: the command line, one module per subcommand group.

    mpo train [--serial] [--env usv] [--algo mpo] [--scenes M] [--steps N] ...   (train.py)
    mpo status / mpo scale / mpo checkpoint --run DIR                           (ops.py)
    mpo eval / mpo crossplay SEAT=SIDE ...                                      (evaluate.py)
    mpo plot curves / trajectory / video ...                                    (plot.py)
    mpo scene --connect HOST:PORT ...                                           (scene.py)
    mpo export RUN --out DIR / mpo serve DIR [--replicas N] ...                 (serve.py)

A bad value ends the command with one line naming it (exit code 2).
"""

from __future__ import annotations

import argparse
import sys

from learner import __version__
from learner.app.cli import evaluate, ops, plot, scene, serve, train
from learner.contract.config import ConfigError

GROUPS = {
    "train": train,
    "status": ops,
    "scale": ops,
    "checkpoint": ops,
    "eval": evaluate,
    "crossplay": evaluate,
    "plot": plot,
    "scene": scene,
    "export": serve,
    "serve": serve,
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mpo",
        description="MPO: multi-agent PPO over many parallel MuJoCo scenes.",
    )
    parser.add_argument("--version", action="version", version=f"mpo {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    train.add_parser(sub)
    ops.add_parsers(sub)
    evaluate.add_parsers(sub)
    plot.add_parser(sub)
    scene.add_parser(sub)
    serve.add_parsers(sub)
    _no_abbreviations(parser)
    return parser


def _no_abbreviations(parser: argparse.ArgumentParser) -> None:
    """A misspelt flag is an error, never a prefix of another (``--scene`` is not ``--scenes``)."""
    parser.allow_abbrev = False
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for child in action.choices.values():
                _no_abbreviations(child)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return GROUPS[args.command].run(args)
    except ConfigError as err:
        print(f"mpo {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
