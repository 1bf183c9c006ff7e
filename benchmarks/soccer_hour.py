"""The default distributed ``mpo train --env soccer`` for at most an hour, then 1000
episodes per match against the scripted players, whose rates are the bar.

    python benchmarks/soccer_hour.py                            # the defaults
    python benchmarks/soccer_hour.py --config shaping.yaml      # plus your settings

Runs ``mpo train --env soccer --steps N --time-limit SECONDS --eval-episodes 0`` from the
repository root (everything else at its defaults or from ``--config``), then plays four
matches of ``--episodes`` episodes on the same seeded start states (over Ray, ``--workers``
CPUs): every player scripted; the learned blue striker, the others scripted; the learned
blue goalie, the others scripted; the learned blue team (goalie and striker) against the
scripted red team. The bars:

- the learned striker's success (blue scores) with its Wilson 95 % lower bound above the
  scripted blue striker's rate;
- the learned goalie's success (blue does not concede) likewise above the scripted blue
  goalie's;
- the learned team's goals scored minus conceded per episode (an episode ends on its first
  goal: +1, -1 or 0) with the 95 % interval of ``learner.eval.matchup.goal_difference``
  above 0.

"First crossed": the first evaluation point during training (``eval_every_episodes``
episodes each, so noisy) of ``eval/<agent>/success_rate`` at or above the scripted rate,
and of ``eval/team_blue/ci95_low`` above 0.

Prints a table and writes JSON (``--out``); nothing is asserted.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

import envs
from learner.eval.curves import eval_curve, first_crossing
from learner.eval.matchup import Side, goal_difference, load_side
from learner.eval.parallel import Match, play_matches

DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "soccer_hour.json"
DEFAULT_FIGURE = Path(__file__).resolve().parent.parent / "docs" / "soccer_hour_curve.png"
BLUE = ("blue_goalie", "blue_striker")
RED = ("red_goalie", "red_striker")


def _when(crossed: dict | None) -> str:
    if not crossed:
        return "never"
    return f"{crossed['env_steps']:,} steps, {crossed['seconds'] / 60:.1f} min"


def final_matches(run: Path, episodes: int, seed: int, workers: int | None) -> dict:
    """On the same seeded start states: every player scripted, the learned blue striker
    with the others scripted, the learned blue goalie likewise, and the learned blue team
    against the scripted red team. Per match the blue players' summaries and blue's goal
    difference."""
    learned = load_side(str(run))
    scripted = Side("scripted")
    agents = (*BLUE, *RED)
    seatings = {
        "scripted": {},
        "learned_striker": {"blue_striker": learned},
        "learned_goalie": {"blue_goalie": learned},
        "learned_team": {a: learned for a in BLUE},
    }
    matches = [
        Match("soccer", learned.env_config, {a: seats.get(a, scripted) for a in agents},
              episodes, seed)
        for seats in seatings.values()
    ]  # fmt: skip
    out = {}
    for name, tallies in zip(seatings, play_matches(matches, workers), strict=True):
        first = tallies["blue_striker"]
        out[name] = {
            "goal_difference": goal_difference(
                first.outcomes.get("scored", 0), first.outcomes.get("conceded", 0), first.episodes
            ),
            "players": {a: tallies[a].summary() for a in BLUE},
        }
    return out


def draw(result: dict, path: Path) -> None:
    """The evaluations during training (blue striker and goalie success, blue team goal
    difference, ``eval_every_episodes`` each) against the scripted players' final rates."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    curve = result["curve"]
    minutes = [p["time"] / 60 for p in curve]
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.4))
    panels = (
        ("blue_striker", "success_rate", "blue striker scores (%)", 100),
        ("blue_goalie", "success_rate", "blue goalie clean sheets (%)", 100),
        ("blue_team", "goal_difference", "blue team goals - conceded", 1),
    )
    for ax, (bar, key, title, scale) in zip(axes, panels, strict=True):
        name = "team_blue" if bar == "blue_team" else bar
        y = [scale * p[f"eval/{name}/{key}"] for p in curve]
        lo = [scale * p[f"eval/{name}/ci95_low"] for p in curve]
        hi = [scale * p[f"eval/{name}/ci95_high"] for p in curve]
        ax.fill_between(minutes, lo, hi, alpha=0.2, label="95 % interval")
        ax.plot(minutes, y, marker="o", ms=3, label="learned (during training)")
        b = result["bars"][bar]
        ax.axhline(scale * b["scripted"], color="grey", ls="--", label="scripted (final, 1000 ep.)")
        ax.plot([result["train_seconds"] / 60], [scale * b["learned"]], "k*", ms=10,
                label="learned (final, 1000 ep.)")  # fmt: skip
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("wall-clock minutes")
    axes[0].legend(fontsize=7, loc="lower right")
    fig.suptitle(
        f"mpo train --env soccer, seed {result.get('seed', 0)}: evaluations during training, "
        "against the scripted players", fontsize=10
    )  # fmt: skip
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--minutes", type=float, default=55.0, help="training time limit")
    parser.add_argument("--steps", type=int, default=50_000_000, help="env-step budget")
    parser.add_argument("--episodes", type=int, default=1000, help="final evaluation, per bar")
    parser.add_argument("--config", type=Path, help="a YAML config for mpo train")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=None, help="evaluation workers")
    parser.add_argument("--run", type=Path, default=Path("runs/bench-soccer-hour"))
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument(
        "--skip-train", action="store_true", help="evaluate --run as it is (no training)"
    )
    parser.add_argument("--figure", type=Path, default=DEFAULT_FIGURE, help="the curves (PNG)")
    parser.add_argument(
        "--redraw", action="store_true", help="only draw --figure again from the --out JSON"
    )
    args = parser.parse_args(argv)
    if args.redraw:
        draw(json.loads(args.out.read_text()), args.figure)
        print(f"written: {args.figure}")
        return 0

    config = yaml.safe_load(args.config.read_text()) if args.config else {}
    with tempfile.NamedTemporaryFile("w", suffix=".yaml", delete=False) as f:
        yaml.safe_dump(config or {}, f)
    cmd = [
        sys.executable, "-m", "learner", "train",
        "--env", "soccer",
        "--steps", str(args.steps),
        "--time-limit", str(args.minutes * 60),
        "--eval-episodes", "0",  # the final matches below, blue seats only, over Ray
        "--seed", str(args.seed),
        "--config", f.name,
        "--out", str(args.run),
        "--no-progress",
    ]  # fmt: skip
    start = time.monotonic()
    if not args.skip_train:
        subprocess.run(cmd, check=True)
    train_total = time.monotonic() - start
    summary = json.loads((args.run / "summary.json").read_text())
    rows = [json.loads(line) for line in (args.run / "metrics.jsonl").read_text().splitlines()]
    final = final_matches(args.run, args.episodes, args.seed, args.workers)
    base = final["scripted"]
    team, team_base = final["learned_team"]["goal_difference"], base["goal_difference"]
    result = {
        "command": " ".join(cmd[1:]).replace(f.name, "config.yaml"),
        "config": config,
        "env_version": envs.make("soccer").metadata.get("version"),
        "seed": args.seed,
        "wall_seconds_total": time.monotonic() - start,
        "wall_seconds_train_command": train_total,
        "train_seconds": summary["wall_seconds"],
        "env_steps": summary["env_steps"],
        "updates": summary["updates"],
        "episodes": args.episodes,
        "matches": final,
        "bars": {},
        "curve": eval_curve(rows),
    }
    warm = args.run / "imitation.json"  # the warm start: its play and cloning are in the time
    if warm.exists():
        w = json.loads(warm.read_text())
        result["imitation"] = {
            k.split("/", 1)[1]: v for k, v in w.items() if k.startswith("imitation/")
        }
    print(f"{'bar':<36}{'learned':>9}  {'95 % CI':<16}{'scripted':>9}  met  first crossed")
    player_bars = (
        ("blue_striker", "learned_striker", "scores (others scripted)"),
        ("blue_goalie", "learned_goalie", "keeps a clean sheet"),
    )
    for agent, match, what in player_bars:
        learned, scripted = final[match]["players"][agent], base["players"][agent]
        crossed = first_crossing(rows, agent, scripted["success_rate"])
        met = learned["ci95"][0] > scripted["success_rate"]  # the Wilson lower bound
        result["bars"][agent] = {
            "learned": learned["success_rate"],
            "ci95": learned["ci95"],
            "scripted": scripted["success_rate"],
            "met": met,
            "first_crossed": crossed,
        }
        lo, hi = learned["ci95"]
        print(
            f"{agent + ' ' + what:<36}{100 * learned['success_rate']:8.1f}%  "
            f"[{100 * lo:4.1f}, {100 * hi:4.1f}]   {100 * scripted['success_rate']:7.1f}%  "
            f"{'yes' if met else 'no ':<4} {_when(crossed)}"
        )
    crossed = first_crossing(rows, "team_blue", 0.0, key="ci95_low", strict=True)
    result["bars"]["blue_team"] = {
        "learned": team["mean"],
        "ci95": team["ci95"],
        "scripted": team_base["mean"],
        "met": team["ci95"][0] > 0.0,
        "first_crossed": crossed,
    }
    print(
        f"{'blue team goals - conceded per ep.':<36}{team['mean']:+9.3f}  "
        f"[{team['ci95'][0]:+.3f}, {team['ci95'][1]:+.3f}] {team_base['mean']:+8.3f}  "
        f"{'yes' if team['ci95'][0] > 0 else 'no ':<4} {_when(crossed)}"
    )
    print(f"{summary['env_steps']:,} env steps, {summary['wall_seconds'] / 60:.1f} min training")
    if "imitation" in result:
        w = result["imitation"]
        print(
            f"of which the imitation warm start: {w['seconds']:.0f} s, {w['env_steps']:,.0f} env "
            f"steps of {w['episodes']:.0f} scripted episodes (not in the env steps above)"
        )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2))
    draw(result, args.figure)
    print(f"written: {args.out}, {args.figure}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
