"""The cross-play matrix of the paper's Tables 2 and 3.

Row ``X``, column ``Y``: the row agent (the attacker; the blue striker) played by
method ``X`` against the column agent (the defender; the red goalie) played by
method ``Y``, every other agent scripted; the cell is the row agent's success
rate over the match, with its Wilson 95 % interval. ``scripted`` is a method
like the others, as a row and as a column.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from learner.contract.stats import SCRIPTED
from learner.eval.matchup import Side, SideError
from learner.eval.parallel import Match

# per env: (row agent, column agent) of the paper's tables
DUELS = {"usv": ("attacker", "defender"), "soccer": ("blue_striker", "red_goalie")}


@dataclass
class Crossplay:
    env: str
    row_agent: str
    col_agent: str
    methods: list[str]  # rows and columns, in this order
    episodes: int
    seed: int
    cells: dict[str, dict[str, dict[str, Any]]] = field(default_factory=dict)  # row -> col ->

    def to_dict(self) -> dict[str, Any]:
        return {
            "env": self.env,
            "row_agent": self.row_agent,
            "col_agent": self.col_agent,
            "methods": self.methods,
            "episodes": self.episodes,
            "seed": self.seed,
            "cells": self.cells,
        }


def duel_agents(env: str, agents: list[str], row: str | None, col: str | None) -> tuple[str, str]:
    row_agent, col_agent = DUELS.get(env, (row, col))
    row_agent, col_agent = row or row_agent, col or col_agent
    if row_agent is None or col_agent is None:
        raise SideError(f"env {env!r}: name the two agents with --row-agent and --col-agent")
    for name in (row_agent, col_agent):
        if name not in agents:
            raise SideError(f"agent {name!r} is not in env {env!r}; agents: {', '.join(agents)}")
    if row_agent == col_agent:
        raise SideError(f"--row-agent and --col-agent are both {row_agent!r}")
    return row_agent, col_agent


def matches(
    methods: dict[str, Side],
    env: str,
    env_config: dict[str, Any],
    agents: list[str],
    row_agent: str,
    col_agent: str,
    episodes: int,
    seed: int,
) -> tuple[list[tuple[str, str]], list[Match]]:
    """One match per cell, ``scripted`` appended as the last row and column."""
    sides = dict(methods)
    sides.setdefault(SCRIPTED, Side(SCRIPTED))
    scripted = sides[SCRIPTED]
    cells, out = [], []
    for r in sides:
        for c in sides:
            seats = {a: scripted for a in agents}
            seats[row_agent], seats[col_agent] = sides[r], sides[c]
            cells.append((r, c))
            out.append(Match(env, env_config, seats, episodes, seed))
    return cells, out


def to_markdown(cp: Crossplay) -> str:
    """The matrix as a markdown table: rate % [low, high] per cell."""
    head = f"| {cp.row_agent} \\ {cp.col_agent} | " + " | ".join(cp.methods) + " |"
    lines = [head, "|" + "---|" * (len(cp.methods) + 1)]
    for r in cp.methods:
        cells = []
        for c in cp.methods:
            s = cp.cells[r][c]
            lo, hi = s["ci95"]
            cells.append(f"{100 * s['success_rate']:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}]")
        lines.append(f"| **{r}** | " + " | ".join(cells) + " |")
    lines.append("")
    lines.append(
        f"Success rate of the {cp.row_agent} (row method) against the {cp.col_agent} "
        f"(column method), other agents scripted; {cp.episodes} episodes per cell, "
        f"seed {cp.seed}, Wilson 95 % intervals."
    )
    return "\n".join(lines) + "\n"


def heatmap(cp: Crossplay, path: str | Path, size: tuple[int, int] = (800, 640)) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    path = Path(path)
    n = len(cp.methods)
    rates = np.array(
        [[100 * cp.cells[r][c]["success_rate"] for c in cp.methods] for r in cp.methods]
    )
    dpi = 100
    fig, ax = plt.subplots(figsize=(size[0] / dpi, size[1] / dpi), dpi=dpi)
    im = ax.imshow(rates, cmap="viridis", vmin=0, vmax=100)
    ax.set_xticks(range(n), cp.methods)
    ax.set_yticks(range(n), cp.methods)
    ax.set_xlabel(f"{cp.col_agent} (column method)")
    ax.set_ylabel(f"{cp.row_agent} (row method)")
    ax.set_title(f"{cp.env}: {cp.row_agent} success rate (%), {cp.episodes} episodes per cell")
    for i, r in enumerate(cp.methods):
        for j, c in enumerate(cp.methods):
            lo, hi = cp.cells[r][c]["ci95"]
            colour = "black" if rates[i, j] > 60 else "white"
            ax.text(
                j,
                i,
                f"{rates[i, j]:.1f}\n[{100 * lo:.1f}, {100 * hi:.1f}]",
                ha="center",
                va="center",
                color=colour,
                fontsize=9,
            )
    fig.colorbar(im, ax=ax, label="success rate (%)")
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
