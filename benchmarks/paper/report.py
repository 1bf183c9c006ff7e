"""The eval and figures stages of ``benchmarks/paper/run.py``.

eval: every run's row agent (attacker / blue striker) and column agent (defender / red
goalie) against the scripted players, and the scripted pair as the bar, all in one
batch of Ray tasks (``learner.eval.parallel``); the cross-play matrix of the seed-0
runs (``mpo crossplay``). A match already played (``eval_matches.json`` beside eval.json
holds its result, keyed by the run's checkpoint bytes, the seat and the episodes) and a
cross-play newer than its runs' checkpoints with the same methods and episodes are not
played again. figures: ``mpo plot curves`` (one line per method or per M),
trajectory plots in the manner of the paper's Fig 10, and a GIF of one episode.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from learner.app.cli.main import main as mpo_main
from learner.eval.crossplay import DUELS
from learner.eval.matchup import Side, load_side
from learner.eval.parallel import Match, play_matches

SCRIPTED = Side("scripted")


def _label(exp: dict[str, Any], run) -> str:
    """A group's name in tables and legends: the method, or M when M varies."""
    scenes = f"M {run.scenes}"
    if len(exp["scenes"]) > 1 and len(exp["methods"]) == 1:
        return scenes
    if len(exp["scenes"]) > 1:
        return f"{run.method} {scenes}"
    return run.method


def _rel(path) -> str:
    """A run's path as the printed commands and the JSON should show it: relative to the
    working directory when it lies below it (no machine paths in results)."""
    try:
        return (
            os.path.relpath(path) if Path(path).resolve().is_relative_to(Path.cwd()) else str(path)
        )
    except ValueError:
        return str(path)


def _call(argv: list[str]) -> None:
    print("  $ mpo " + " ".join(argv), flush=True)
    rc = mpo_main(argv)
    if rc != 0:
        raise SystemExit(f"mpo {argv[0]} failed (exit {rc})")


def load_cache(out: Path) -> dict[str, Any]:
    """``out``'s ``eval_matches.json``: the matches played before ({} if none)."""
    path = out / "eval_matches.json"
    return json.loads(path.read_text()) if path.exists() else {}


def stored_keys(cache: dict[str, Any], run, seats, episodes: int) -> dict[str, str] | None:
    """The keys in ``cache`` (``load_cache``) of ``run``'s evaluation at ``episodes`` per
    seat, for a run whose folder is not on this machine (trained elsewhere, or removed):
    one stored match per seat, else None (none stored, or several from retrainings, which
    cannot be told apart without the folder)."""
    keys = {}
    for seat in seats:
        found = [k for k in cache if k.startswith(f"{run.label}|{seat}|{episodes}|")]
        if len(found) != 1:
            return None
        keys[seat] = found[0]
    return keys


def evaluate_runs(
    exp: dict[str, Any], runs: list, out: Path, episodes: int, _mpo, stored=()
) -> None:
    """Play each of ``runs`` against the scripted players, ``episodes`` per seat, unless
    ``eval_matches.json`` has that match of the same checkpoint; those also in ``stored``
    (their folders are not here) are taken from ``eval_matches.json`` as they were played
    (``stored_keys``). Writes ``eval.json`` and ``eval.md`` over all of ``runs``."""
    row, col = DUELS[exp["env"]]
    agents = {
        "usv": ["attacker", "defender"],
        "soccer": ["blue_goalie", "blue_striker", "red_goalie", "red_striker"],
    }[exp["env"]]
    cache_path = out / "eval_matches.json"
    cache = load_cache(out)
    matches, keys, todo = [], [], []
    for run in runs:
        if run in stored:
            found = stored_keys(cache, run, (row, col), episodes)
            keys += [(run.label, seat, key) for seat, key in found.items()]
            continue
        side = None
        for seat in (row, col):
            key = f"{run.label}|{seat}|{episodes}|{fingerprint(run.path)}"
            keys.append((run.label, seat, key))
            if key in cache:
                continue
            if side is None:
                side = load_side(str(run.path))
            seats = {a: SCRIPTED for a in agents}
            seats[seat] = side
            matches.append(Match(exp["env"], {}, seats, episodes, seed=0))
            todo.append(key)
    key = f"scripted|-|{episodes}|{exp['env']}"
    keys.append(("scripted", None, key))
    if key not in cache:
        matches.append(Match(exp["env"], {}, {a: SCRIPTED for a in agents}, episodes, seed=0))
        todo.append(key)
    played = len(keys) - len(todo)
    print(f"eval: {len(todo)} matches of {episodes} episodes ({played} played before)", flush=True)
    for key, tallies in zip(todo, play_matches(matches) if matches else [], strict=True):
        cache[key] = {agent: tallies[agent].summary() for agent in (row, col)}
    cache_path.write_text(json.dumps(cache, indent=2))
    # what the last eval.json said of each run: a stored run's trained env steps
    before = (
        json.loads((out / "eval.json").read_text())["runs"] if (out / "eval.json").exists() else {}
    )
    table: dict[str, dict[str, Any]] = defaultdict(dict)
    for label, seat, key in keys:
        if seat is None:
            table["scripted"] = {row: cache[key][row], col: cache[key][col]}
        else:
            table[label][seat] = cache[key][seat]
    groups: dict[str, list] = defaultdict(list)
    for run in runs:
        groups[_label(exp, run)].append(run)
    summary = {
        "row_agent": row,
        "col_agent": col,
        "episodes": episodes,
        "runs": {
            r.label: {
                "group": _label(exp, r),
                "steps": r.config["steps"],
                "env_steps": trained_env_steps(r, before.get(r.label)),
                **table[r.label],
            }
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
    summary["differences"] = differences(summary, groups, (row, col))
    (out / "eval.json").write_text(json.dumps(summary, indent=2))
    (out / "eval.md").write_text(eval_markdown(exp, summary, runs))
    print((out / "eval.md").read_text())
    if exp.get("crossplay"):
        first = {}
        for run in runs:
            if run not in stored:  # cross-play loads the policies: the runs here only
                first.setdefault(run.method, run)
        if crossplay_done(out / "crossplay.json", first, episodes):
            print("crossplay: played before (crossplay.json is newer than its runs)")
            return
        argv = [
            "crossplay",
            *(f"{m}={_rel(r.path)}" for m, r in first.items()),
            "--episodes",
            str(episodes),
            "--out",
            _rel(out),
        ]
        _call(argv)


def differences(summary: dict[str, Any], groups: dict[str, list], seats) -> dict[str, Any]:
    """The first group (the experiment's first method) minus each other, per seat, two ways: the
    pooled episodes' difference of proportions with its 95 % interval (Wald, two independent
    proportions), and a bootstrap over seeds of the difference of the seed means (10,000
    resamples of each group's seeds, percentile 95 % interval)."""
    names = list(groups)
    if len(names) < 2:
        return {}
    rng = np.random.default_rng(0)
    base = names[0]
    out: dict[str, Any] = {}
    for name in names[1:]:
        out[name] = {"from": base}
        for seat in seats:
            counts = {}
            for g in (name, base):
                res = [summary["runs"][r.label][seat] for r in groups[g]]
                k = sum(x["successes"] for x in res)
                n = sum(x["episodes"] for x in res)
                counts[g] = (k, n, np.array([x["success_rate"] for x in res]))
            (k1, n1, r1), (k2, n2, r2) = counts[base], counts[name]
            p1, p2 = k1 / n1, k2 / n2
            half = 1.96 * np.sqrt(p1 * (1 - p1) / n1 + p2 * (1 - p2) / n2)
            boot = rng.choice(r1, (10_000, len(r1))).mean(1) - rng.choice(
                r2, (10_000, len(r2))
            ).mean(1)
            out[name][seat] = {
                "pooled": p1 - p2,
                "pooled_ci95": [p1 - p2 - half, p1 - p2 + half],
                "seed_mean": float(r1.mean() - r2.mean()),
                "seed_bootstrap_ci95": [float(x) for x in np.percentile(boot, [2.5, 97.5])],
            }
    return out


def fingerprint(run_path: Path) -> str:
    """The run's final policies, by content: a hash of its latest checkpoint (of its summary
    where it has none), so that a retrained run is played again."""
    for name in ("checkpoints/latest.pt", "summary.json"):
        path = Path(run_path) / name
        if path.exists():
            return hashlib.sha256(path.read_bytes()).hexdigest()[:16]
    return "untrained"


def crossplay_done(path: Path, first: dict[str, Any], episodes: int) -> bool:
    """Whether ``path`` holds the cross-play of these methods at ``episodes`` a cell, newer
    than every one of their runs' checkpoints."""
    if not path.exists():
        return False
    done = json.loads(path.read_text())
    if done.get("episodes") != episodes or set(done.get("methods", [])) != {*first, "scripted"}:
        return False
    made = path.stat().st_mtime
    for run in first.values():
        for name in ("checkpoints/latest.pt", "summary.json"):
            source = Path(run.path) / name
            if source.exists() and source.stat().st_mtime > made:
                return False
    return True


def trained_env_steps(run, stored: dict[str, Any] | None = None) -> int:
    """The env steps ``run`` trained (its ``summary.json``; else what ``stored``, the last
    ``eval.json``'s entry of a run whose folder is not here, says), or its planned budget
    before it has either: a run with a wall-clock budget stops short of its plan."""
    summary = Path(run.path) / "summary.json"
    if summary.exists():
        return int(json.loads(summary.read_text())["env_steps"])
    if stored and "env_steps" in stored:
        return int(stored["env_steps"])
    return int(run.config["steps"])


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
        steps = f"{res['env_steps']:,}"
        lines.append(f"| {r.label} | {steps} | {_pct(res[row])} | {_pct(res[col])} |")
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
    diffs = summary.get("differences") or {}
    if diffs:
        base = next(iter(diffs.values()))["from"]
        lines += [
            "",
            f"{base} minus each group, in points: the pooled episodes (Wald 95 % interval), "
            "and the seed means (bootstrap over seeds, 95 %). The pooled interval counts "
            "every episode as independent; the seeds play the same start states and "
            "differ from each other by more than that, so read the seeds' interval:",
            "",
            f"| {base} minus | {row} pooled | {row} seeds | {col} pooled | {col} seeds |",
            "|---|---|---|---|---|",
        ]
        for name, d in diffs.items():
            cells = []
            for a in (row, col):
                lo, hi = d[a]["pooled_ci95"]
                blo, bhi = d[a]["seed_bootstrap_ci95"]
                cells += [
                    f"{100 * d[a]['pooled']:+.1f} [{100 * lo:+.1f}, {100 * hi:+.1f}]",
                    f"{100 * d[a]['seed_mean']:+.1f} [{100 * blo:+.1f}, {100 * bhi:+.1f}]",
                ]
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def learning_speed(exp: dict[str, Any], runs: list, out: Path, window: int = 5) -> None:
    """Per run: the first update (and env step) at which the row agent's training return,
    as a rolling mean over ``window`` updates, reaches the experiment's ``speed_level``."""
    from learner.eval.plots import merge_members
    from learner.service.rundir import RunDir

    level = exp.get("speed_level")
    if level is None:
        return
    row = DUELS[exp["env"]][0]
    key = f"{row}/charts/episodic_return"
    table = {}
    for run in runs:
        metrics = merge_members(RunDir(run.path, tensorboard=False).metrics())
        rows = [r for r in metrics if key in r]
        returns = np.array([r[key] for r in rows])
        smooth = np.convolve(returns, np.ones(window) / window, "valid")
        hit = np.flatnonzero(smooth >= level)
        at = rows[hit[0] + window - 1] if hit.size else None
        table[run.label] = {
            "group": _label(exp, run),
            "updates": at["updates"] if at else None,
            "env_steps": at["charts/env_steps"] if at else None,
        }
    lines = [
        f"First update at which the {row}'s training return (mean of {window} updates) "
        f"reaches {level}:",
        "",
        "| run | group | updates | env steps |",
        "|---|---|---|---|",
    ]
    for label, t in table.items():
        steps = f"{t['env_steps']:,}" if t["env_steps"] is not None else "never"
        lines.append(f"| {label} | {t['group']} | {t['updates'] or 'never'} | {steps} |")
    (out / "speed.json").write_text(json.dumps({"level": level, "runs": table}, indent=2))
    (out / "speed.md").write_text("\n".join(lines) + "\n")
    print((out / "speed.md").read_text())


def draw_figures(exp: dict[str, Any], runs: list, out: Path, _mpo) -> None:
    learning_speed(exp, runs, out)
    groups: dict[str, list[str]] = defaultdict(list)
    for run in runs:
        groups[_label(exp, run)].append(_rel(run.path))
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
            _rel(out / "curves.png"),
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
            f"attacker={_rel(attacker.path) if attacker else 'scripted'}",
            f"defender={_rel(defender.path) if defender else 'scripted'}",
        ]
        title = f"{a} attacker vs {d} defender (episode 0)"
        png = out / f"trajectory-{a}-attacker-vs-{d}-defender.png"
        _call(["plot", "trajectory", *seats, "--title", title, "--out", _rel(png)])
    gif = out / f"episode-{_tag(exp, lead)}.gif"
    _call(["plot", "video", _rel(lead.path), "--every", "2", "--out", _rel(gif)])


def _tag(exp: dict[str, Any], run) -> str:
    return "scripted" if run is None else _label(exp, run).replace(" ", "")
