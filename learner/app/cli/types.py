"""argparse value types shared by every ``mpo`` subcommand: a bad value ends the
command with one line naming the flag and what it wanted."""

from __future__ import annotations

import argparse
import re


def int_at_least(minimum: int, wanted: str):
    """An integer (``1_000`` allowed) of at least ``minimum``."""

    def parse(text: str) -> int:
        try:
            value = int(text.replace("_", ""))
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {wanted}, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"expected {wanted}, got {text!r}")
        return value

    return parse


positive_int = int_at_least(1, "a positive integer")
non_negative_int = int_at_least(0, "an integer >= 0")


def float_above(minimum: float, inclusive: bool, wanted: str):
    """A finite number above ``minimum`` (or equal to it when ``inclusive``)."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = float("nan")
        ok = value >= minimum if inclusive else value > minimum
        if not ok or value == float("inf"):
            raise argparse.ArgumentTypeError(f"expected {wanted}, got {text!r}")
        return value

    return parse


non_negative_float = float_above(0.0, True, "a number >= 0")
positive_float = float_above(0.0, False, "a number > 0")

_SIZE = re.compile(r"(\d{2,5})x(\d{2,5})")


def pixels(text: str) -> tuple[int, int]:
    """``WIDTHxHEIGHT`` in pixels."""
    m = _SIZE.fullmatch(text)
    if not m:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT in pixels, got {text!r}")
    return int(m.group(1)), int(m.group(2))
