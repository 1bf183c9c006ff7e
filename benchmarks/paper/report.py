"""The eval and figures stages of ``benchmarks/paper/run.py``.

eval: every run's row agent (attacker / blue striker) and column agent (defender / red
goalie) against the scripted players, and the scripted pair as the bar, all in one
batch of Ray tasks (``learner.parallel_eval``); the cross-play matrix of the seed-0
runs (``mpo crossplay``). figures: ``mpo plot curves`` (one line per method or per M),
trajectory plots in the manner of the paper's Fig 10, and a GIF of one episode.
"""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from learner.cli import main as mpo_main
from learner.crossplay import DUELS
from learner.matchup import Side, load_side
from learner.parallel_eval import Match, play_matches

SCRIPTED = Side("scripted")


def _label(exp: dict[str, Any], run) -> str:
    """A group's name in tables and legends: the method, or M when M varies."""
    if len(exp["scenes"]) > 1 and len(exp["methods"]) == 1:
        return f"M={run.scenes}"
    if len(exp["scenes"]) > 1:
        return f"{run.method} M={run.scenes}"
    return run.method


def _call(argv: list[str]) -> None:
    print("  $ mpo " + " ".join(argv), flush=True)
    rc = mpo_main(argv)
    if rc != 0:
        raise SystemExit(f"mpo {argv[0]} failed (exit {rc})")


def evaluate_runs(exp: dict[str, Any], runs: list, out: Path, episodes: int, _mpo) -> None:
    row, col = DUELS[exp["env"]]
    agents = {
        "usv": ["attacker", "defender"],
        "soccer": ["blue_goalie", "blue_striker", "red_goalie", "red_striker"],
    }[exp["env"]]
    matches, keys = [], []
    for run in runs:
        side = load_side(str(run.path))
        for seat in (row, col):
            seats = {a: SCRIPTED for a in agents}
            seats[seat] = side
            matches.append(Match(exp["env"], {}, seats, episodes, seed=0))
            keys.append((run.label, seat))
    matches.append(Match(exp["env"], {}, {a: SCRIPTED for a in agents}, episodes, seed=0))
    keys.append(("scripted", None))
    print(f"eval: {len(matches)} matches of {episodes} episodes", flush=True)
    results = play_matches(matches)
    table: dict[str, dict[str, Any]] = defaultdict(dict)
    for (label, seat), tallies in zip(keys, results, strict=True):
        if seat is None:
            table["scripted"] = {row: tallies[row].summary(), col: tallies[col].summary()}
        else:
            table[label][seat] = tallies[seat].summary()
    groups: dict[str, list] = defaultdict(list)
    for run in runs:
        groups[_label(exp, run)].append(run)
    summary = {
        "row_agent": row,
        "col_agent": col,
        "episodes": episodes,
        "runs": {
            r.label: {"group": _label(exp, r), "steps": r.config["steps"], **table[r.label]}
            for r in runs
        },
        "scripted": table["scripted"],
        "groups": {},
    }
    for name, members in groups.items():
        g = {}
        for seat in (row, col):
            rates = [table[r.label][seat]["success_rate"] for r in members]
            g[seat] = {
                "mean": float(np.mean(rates)),
                "min": float(np.min(rates)),
                "max": float(np.max(rates)),
                "n": len(rates),
            }
        summary["groups"][name] = g
    (out / "eval.json").write_text(json.dumps(summary, indent=2))
    (out / "eval.md").write_text(eval_markdown(exp, summary, runs))
    print((out / "eval.md").read_text())
    if exp.get("crossplay"):
        first = {}
        for run in runs:
            first.setdefault(run.method, run)
        argv = [
            "crossplay",
            *(f"{m}={r.path}" for m, r in first.items()),
            "--episodes",
            str(episodes),
            "--out",
            str(out),
        ]
        _call(argv)


def _pct(s: dict[str, Any]) -> str:
    lo, hi = s["ci95"]
    return f"{100 * s['success_rate']:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}]"


def eval_markdown(exp: dict[str, Any], summary: dict[str, Any], runs: list) -> str:
    row, col = summary["row_agent"], summary["col_agent"]
    n = summary["episodes"]
    lines = [
        f"Learned {row} against the scripted {col}, and learned {col} against the scripted "
        f"{row}; {n} episodes each, seed 0, Wilson 95 % intervals.",
        "",
        f"| run | env steps | {row} vs scripted | {col} vs scripted |",
        "|---|---|---|---|",
    ]
    for r in runs:
        res = summary["runs"][r.label]
        lines.append(f"| {r.label} | {r.config['steps']:,} | {_pct(res[row])} | {_pct(res[col])} |")
    s = summary["scripted"]
    lines.append(f"| scripted pair | - | {_pct(s[row])} | {_pct(s[col])} |")
    lines += [
        "",
        "Mean over seeds (min - max):",
        "",
        f"| group | runs | {row} | {col} |",
        "|---|---|---|---|",
    ]
    for name, g in summary["groups"].items():
        cells = [
            f"{100 * g[a]['mean']:.1f} % ({100 * g[a]['min']:.1f} - {100 * g[a]['max']:.1f})"
            for a in (row, col)
        ]
        lines.append(f"| {name} | {g[row]['n']} | {cells[0]} | {cells[1]} |")
    return "\n".join(lines) + "\n"


def draw_figures(exp: dict[str, Any], runs: list, out: Path, _mpo) -> None:
    groups: dict[str, list[str]] = defaultdict(list)
    for run in runs:
        groups[_label(exp, run)].append(str(run.path))
    xs = "updates,env_steps,time" if len(exp["scenes"]) > 1 else "env_steps,time"
    size = "2100x900" if len(exp["scenes"]) > 1 else "1600x900"
    _call(
        [
            "plot",
            "curves",
            *(f"{g}={','.join(p)}" for g, p in groups.items()),
            "--x",
            xs,
            "--size",
            size,
            "--title",
            exp["title"],
            "--out",
            str(out / "curves.png"),
        ]
    )
    if exp["env"] != "usv":
        return
    first: dict[str, Any] = {}  # the first (seed-0) run of each group
    for run in runs:
        first.setdefault(_label(exp, run), run)
    if len(first) > 1 and "mpo" in first:
        # Fig 10: MPO's attacker against each other method's defender, and the reverse
        lead = first["mpo"]
        pairs = [p for n, r in first.items() if r is not lead for p in ((lead, r), (r, lead))]
    else:  # the largest M: its attacker against the scripted defender, and the reverse
        lead = first[list(first)[-1]]
        pairs = [(lead, None), (None, lead)]
    for attacker, defender in pairs:
        a, d = _tag(exp, attacker), _tag(exp, defender)
        seats = [
            f"attacker={attacker.path if attacker else 'scripted'}",
            f"defender={defender.path if defender else 'scripted'}",
        ]
        title = f"{a} attacker vs {d} defender (episode 0)"
        png = out / f"trajectory-{a}-attacker-vs-{d}-defender.png"
        _call(["plot", "trajectory", *seats, "--title", title, "--out", str(png)])
    gif = out / f"episode-{_tag(exp, lead)}.gif"
    _call(["plot", "video", str(lead.path), "--every", "2", "--out", str(gif)])


def _tag(exp: dict[str, Any], run) -> str:
    return "scripted" if run is None else _label(exp, run).replace(" ", "_").replace("=", "")
