"""What both drivers print and write about a run: the evaluations against the scripted
players (and their videos, to TensorBoard), ``summary.json`` with the learning-curve PNG, the
progress bar and the end-of-run table."""

from __future__ import annotations

from typing import Any

from learner.contract.config import TrainConfig
from learner.contract.inference import ActorWeights
from learner.contract.problem import Problem, has_scripted
from learner.eval.evaluate import evaluate, evaluate_teams, reports_success
from learner.eval.matchup import Side
from learner.eval.plots import plot_learning_curve
from learner.eval.recording import Recording, record_episode
from learner.eval.video import gif_bytes
from learner.service.rundir import RunDir

VIDEO_EVERY_FRAME = 2  # evaluation videos keep every 2nd frame, at half the env's frame size


def scripted_eval(
    cfg: TrainConfig, problem: Problem, weights: dict[str, ActorWeights] | None
) -> dict[str, Any]:
    """Each agent learned (``weights``; ``None``: scripted) against the scripted others,
    ``cfg.eval_episodes`` seeded episodes (``{}`` when that is 0)."""
    if cfg.eval_episodes == 0:
        return {}
    return evaluate(cfg.env, cfg.env_config, problem.mapping, weights, cfg.eval_episodes, cfg.seed)


def periodic_eval(
    cfg: TrainConfig, problem: Problem, weights: dict[str, ActorWeights]
) -> tuple[dict[str, float], dict[str, Any]]:
    """The evaluation during training: ``eval/<agent>/success_rate`` (and its interval)
    of each agent learned against the scripted others, ``cfg.eval_every_episodes`` seeded
    episodes per side, and for an env with teams (soccer) ``eval/team_<team>/
    goal_difference`` (and its interval) of each whole team learned; also the raw
    results of the agents."""
    if not cfg.eval_every:
        return {}, {}
    results = evaluate(
        cfg.env, cfg.env_config, problem.mapping, weights, cfg.eval_every_episodes, cfg.seed
    )
    row = {}
    for agent, r in results.items():
        row[f"eval/{agent}/success_rate"] = r["success_rate"]
        row[f"eval/{agent}/ci95_low"], row[f"eval/{agent}/ci95_high"] = r["ci95"]
        row[f"eval/{agent}/return"] = r["return_mean"]
    team_results = evaluate_teams(
        cfg.env, cfg.env_config, problem.mapping, weights, cfg.eval_every_episodes, cfg.seed
    )
    for team, r in team_results.items():  # soccer: the whole team learned
        g = r["goal_difference"]
        row[f"eval/team_{team}/goal_difference"] = g["mean"]
        row[f"eval/team_{team}/ci95_low"], row[f"eval/team_{team}/ci95_high"] = g["ci95"]
    return row, results


def periodic_video(
    cfg: TrainConfig, problem: Problem, weights: dict[str, ActorWeights]
) -> dict[str, Recording]:
    """The evaluation's first episode of each agent learned against the scripted others,
    rendered with its HUD: ``eval/<agent>/video`` (``eval/video``, every agent learned,
    for an env without scripted players)."""
    agents = list(problem.mapping.agents)
    learned = Side("trained", mapping=problem.mapping, weights=weights)
    size = _half_frame(cfg)
    if not has_scripted(cfg.env, agents):
        sides = {a: learned for a in agents}
        rec = record_episode(
            cfg.env, cfg.env_config, sides, cfg.seed, 0, VIDEO_EVERY_FRAME, size=size
        )
        return {"eval/video": rec}
    videos = {}
    for agent in agents:
        sides = {a: Side("scripted") for a in agents}
        sides[agent] = learned
        videos[f"eval/{agent}/video"] = record_episode(
            cfg.env, cfg.env_config, sides, cfg.seed, 0, VIDEO_EVERY_FRAME, size=size
        )
    return videos


def log_videos(run: RunDir, videos: dict[str, Recording], env_steps: int) -> None:
    """Each recording to TensorBoard (the run ``tb/videos``) as an animated GIF."""
    for tag, rec in videos.items():
        height, width = rec.frames[0].shape[:2]
        run.log_video(tag, gif_bytes(rec.frames, rec.fps), (width, height), env_steps)


def _half_frame(cfg: TrainConfig) -> tuple[int, int] | None:
    """Half the env's frame size (``render_width`` x ``render_height``), or None."""
    import envs

    env = envs.make(cfg.env, **cfg.env_config)
    try:
        config = getattr(env, "config", None)
        if not hasattr(config, "render_width"):
            return None
        return (max(64, config.render_width // 2), max(64, config.render_height // 2))
    finally:
        env.close()


# how the episodes of a run ended (learner.service.core): the first seven add up to
# received; lost and abandoned never arrived
OUTCOMES = ("trained", "stale", "rejected", "duplicate", "overflow", "buffered")
ACCOUNTING = ("received", *OUTCOMES, "lost", "abandoned")


def episode_accounting(status: dict[str, Any]) -> dict[str, Any]:
    """``summary.json``'s ``counts``: the learner's final ``episodes_<outcome>`` counts
    (``ACCOUNTING``) and ``rejected_by_reason``, from its last status."""
    counts: dict[str, Any] = {f"episodes_{k}": int(status[f"episodes_{k}"]) for k in ACCOUNTING}
    counts["rejected_by_reason"] = dict(status.get("rejected_by_reason", {}))
    return counts


def write_summary(
    cfg: TrainConfig,
    problem: Problem,
    run: RunDir,
    weights: dict[str, ActorWeights],
    counters: dict[str, Any],
    untrained: dict[str, Any] | None,
    extra: dict[str, Any] | None = None,
    counts: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The end of a run: evaluate the trained and the scripted players, write
    ``summary.json`` (``counters``, the episode accounting ``counts`` of
    ``episode_accounting``, the evaluations, then ``extra``) and the learning curve.
    Without ``counts`` (the serial trainer: no wire, nothing refused or lost), every
    episode of ``counters["episodes"]`` was received and trained.

    ``measure``: ``"success_rate"``, or ``"return"`` for an env that reports no success
    (``reports_success``: ``gym:InvertedPendulum-v5``, say): then each evaluation gives
    the mean episode return with its spread (``return_std``, ``return_ci95``) and no
    success rate."""
    if counts is None:
        n = int(counters["episodes"])
        counts = episode_accounting(
            {f"episodes_{k}": n if k in ("received", "trained") else 0 for k in ACCOUNTING}
        )
    rows = run.metrics()
    evaluations = {
        "untrained": untrained,
        "trained": scripted_eval(cfg, problem, weights),
        "scripted": scripted_eval(cfg, problem, None),
    }
    measure = "success_rate"
    if not reports_success(cfg.env, problem.agents, rows, *evaluations.values()):
        measure = "return"
        evaluations = {key: _returns_only(e) for key, e in evaluations.items()}
    summary = {
        **counters,
        "counts": counts,
        "eval_episodes": cfg.eval_episodes,
        "measure": measure,
        **evaluations,
        **(extra or {}),
    }
    run.write_json("summary.json", summary)
    plot_learning_curve(rows, run.path / "learning_curve.png", summary["scripted"])
    return summary


SUCCESS_KEYS = ("success_rate", "ci95", "successes")  # what an env without success lacks


def _returns_only(evaluation: dict[str, Any] | None) -> dict[str, Any] | None:
    """An evaluation's results without their success rates (all 0: nothing reported one)."""
    if evaluation is None:
        return None
    return {
        agent: {k: v for k, v in r.items() if k not in SUCCESS_KEYS}
        for agent, r in evaluation.items()
    }


def progress_bar(total: int, initial: int = 0, enabled: bool = True):
    """The tqdm bar both drivers show, in env steps."""
    from tqdm import tqdm

    return tqdm(
        total=total,
        initial=initial,
        unit="step",
        disable=not enabled,
        dynamic_ncols=True,
        smoothing=0.1,
    )


def progress_text(row: dict[str, Any]) -> str:
    """``v12 1,234 sps | attacker R -3.1 S 24% | defender ...`` for the bar."""
    parts = [f"v{row['updates']}", f"{row['charts/SPS']:,.0f} sps"]
    for key, value in row.items():
        if key.endswith("/charts/episodic_return"):
            pid = key.split("/")[0]
            rate = row.get(f"{pid}/charts/success_rate", float("nan"))
            parts.append(f"{pid} R {value:.2f} S {100 * rate:.0f}%")
    return " | ".join(parts)


def format_summary(summary: dict[str, Any]) -> str:
    """The end-of-run table: success rate per agent, untrained vs trained vs scripted; for
    an env that reports no success (``measure`` ``"return"``), the mean episode return with
    its 95 % interval instead."""
    lines = [
        f"env steps {summary['env_steps']:,}  updates {summary['updates']}  "
        f"wall {summary['wall_seconds']:.0f}s  eval episodes {summary['eval_episodes']}"
    ]
    counts = summary.get("counts") or {}
    if counts:
        lines.append(
            "episodes: " + "  ".join(f"{k} {counts.get(f'episodes_{k}', 0)}" for k in ACCOUNTING)
        )
    for name, f in (summary.get("failed_workers") or {}).items():
        lines.append(f"scene worker {name} failed after {f['restarts']} restarts: {f['error']}")
    trained = summary.get("trained") or {}
    if not trained:
        return "\n".join(lines)
    if summary.get("measure") == "return":
        return "\n".join(lines + _return_table(summary))
    lines.append(
        f"{'agent (vs scripted others)':<30}{'untrained':>10}{'trained':>10}{'scripted':>10}"
    )
    for agent in trained:
        cells = []
        for key in ("untrained", "trained", "scripted"):
            r = (summary.get(key) or {}).get(agent)
            cells.append(f"{100 * r['success_rate']:9.1f}%" if r else f"{'-':>10}")
        lines.append(f"{agent:<30}{''.join(cells)}")
    return "\n".join(lines)


def _return_table(summary: dict[str, Any]) -> list[str]:
    """Mean episode return ± the half width of its 95 % interval, per agent: untrained vs
    trained (vs scripted, where the env has scripted players)."""
    columns = ["untrained", "trained"] + (["scripted"] if summary.get("scripted") else [])
    lines = [
        "mean episode return ± its 95 % interval (the env reports no success)",
        f"{'agent':<30}" + "".join(f"{c:>22}" for c in columns),
    ]
    for agent in summary["trained"]:
        cells = []
        for key in columns:
            r = (summary.get(key) or {}).get(agent)
            if not r:
                cells.append(f"{'-':>22}")
                continue
            mean = r["return_mean"]
            low, high = r.get("return_ci95", [mean, mean])
            cell = f"{mean:.2f} ± {(high - low) / 2:.2f}"
            cells.append(f"{cell:>22}")
        lines.append(f"{agent:<30}{''.join(cells)}")
    return lines
