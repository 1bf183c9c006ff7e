"""``mpo eval``, ``mpo crossplay`` and ``mpo plot`` on two tiny USV runs."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from PIL import Image

from learner.app.cli.main import main
from learner.app.serial import SerialTrainer
from learner.contract.config import TrainConfig
from learner.eval.matchup import Side, goal_difference, load_side, play, wilson
from learner.eval.parallel import Match, chunks, play_matches


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Two USV runs of 3,000 env steps: mpo (seed 0) and ippo (seed 1)."""
    out = {}
    for name, algo, seed in (("a", "mpo", 0), ("b", "ippo", 1)):
        path = tmp_path_factory.mktemp(f"run-{name}")
        cfg = TrainConfig.from_dict(
            {
                "env": "usv",
                "algo": algo,
                "seed": seed,
                "scenes": 1,
                "steps": 3000,
                "steps_per_round": 1000,
                "eval_episodes": 0,
            }
        ).with_algo_defaults()
        SerialTrainer(cfg, path, progress=False).train()
        out[name] = path
    return out


def test_wilson_hand_computed():
    # 3 of 10: p = 0.3, z^2 = 3.8416; centre = (0.3 + 0.19208) / 1.38416 = 0.355508,
    # half = 1.96 * sqrt(0.021 + 0.009604) / 1.38416 = 0.247719
    lo, hi = wilson(3, 10)
    assert lo == pytest.approx(0.107789, abs=1e-5)
    assert hi == pytest.approx(0.603227, abs=1e-5)
    # 0 of n: the upper bound is z^2 / (n + z^2)
    assert wilson(0, 1000) == pytest.approx((0.0, 3.8416 / 1003.8416), abs=1e-9)
    assert wilson(1000, 1000)[0] == pytest.approx(1000 / 1003.8416, abs=1e-9)
    with pytest.raises(ValueError):
        wilson(11, 10)


def test_goal_difference_hand_computed():
    # 30 won, 10 lost, 60 timeouts of 100: mean 0.2; the episodes' sample variance
    # (0.4 - 0.04) * 100 / 99; half-width 1.96 * sqrt(var / 100) = 0.118193
    g = goal_difference(30, 10, 100)
    assert g["mean"] == pytest.approx(0.2)
    assert g["ci95"] == pytest.approx([0.2 - 0.118193, 0.2 + 0.118193], abs=1e-6)
    goals = np.array([1] * 30 + [-1] * 10 + [0] * 60)  # the same from the episodes
    half = 1.96 * goals.std(ddof=1) / np.sqrt(goals.size)
    assert g["ci95"] == pytest.approx([goals.mean() - half, goals.mean() + half], abs=1e-12)
    assert goal_difference(0, 0, 50)["ci95"] == [0.0, 0.0]
    for bad in ((60, 50, 100), (-1, 0, 10), (0, 0, 0)):
        with pytest.raises(ValueError, match="goal_difference"):
            goal_difference(*bad)


def test_chunks_cover_every_episode_once():
    assert chunks(10, 3) == [(0, 4), (4, 3), (7, 3)]
    assert chunks(2, 8) == [(0, 1), (1, 1)]
    assert sum(n for _, n in chunks(1000, 7)) == 1000


def test_match_counts_add_up_and_do_not_depend_on_the_split(runs):
    side = load_side(str(runs["a"]))
    sides = {"attacker": side, "defender": Side("scripted")}
    whole = play("usv", {}, sides, 30, seed=4)
    parts = [play("usv", {}, sides, n, seed=4, start=s) for s, n in chunks(30, 4)]
    for agent in ("attacker", "defender"):
        assert whole[agent].episodes == 30
        assert sum(whole[agent].outcomes.values()) == 30
        assert sum(p[agent].successes for p in parts) == whole[agent].successes
        assert math.isclose(
            sum(p[agent].return_sum for p in parts), whole[agent].return_sum, rel_tol=1e-9
        )
    # the duel has one winner: the two success counts add up to the episodes
    assert whole["attacker"].successes + whole["defender"].successes == 30


@pytest.mark.ray
def test_ray_workers_give_the_same_result(runs, ray_session):
    sides = {"attacker": load_side(str(runs["a"])), "defender": load_side(str(runs["b"]))}
    match = Match("usv", {}, sides, 24, seed=2)
    (serial,) = play_matches([match], workers=1)
    (parallel,) = play_matches([match], workers=3)
    for agent in sides:
        got, want = parallel[agent].summary(), serial[agent].summary()
        spread = ("return_mean", "return_std", "return_ci95")  # sums in another order
        assert {k: v for k, v in got.items() if k not in spread} == {
            k: v for k, v in want.items() if k not in spread
        }
        assert got["return_mean"] == pytest.approx(want["return_mean"], rel=1e-9)
        assert got["return_std"] == pytest.approx(want["return_std"], rel=1e-9)
        assert got["return_ci95"] == pytest.approx(want["return_ci95"], rel=1e-9)


def test_eval_writes_rates_with_intervals(runs, tmp_path, capsys):
    out = tmp_path / "e.json"
    argv = [
        "eval",
        f"attacker={runs['a']}",
        "--episodes",
        "40",
        "--workers",
        "1",
        "--seed",
        "3",
        "--out",
        str(out),
    ]
    assert main(argv) == 0
    report = json.loads(out.read_text())
    att, dfn = report["agents"]["attacker"], report["agents"]["defender"]
    assert att["episodes"] == dfn["episodes"] == 40
    assert att["side"].startswith(str(runs["a"])) and dfn["side"] == "scripted"
    assert att["successes"] + dfn["successes"] == 40
    assert att["ci95"] == pytest.approx(list(wilson(att["successes"], 40)))
    assert sum(att["outcomes"].values()) == 40
    assert "attacker" in capsys.readouterr().out


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["eval", "/no/such/run"], "no such run directory"),
        (["eval", "scripted"], "name one with --env"),
        (["eval", "striker=scripted", "--env", "usv"], "seat 'striker'"),
        (["eval", "scripted", "--env", "usv", "--episodes", "0"], "positive integer"),
        (["crossplay", "mpo"], "NAME=RUN"),
        (["plot", "curves", "x=/no/such/run"], "not a run directory"),
        (["plot", "curves", "--size", "12", "x=y"], "WIDTHxHEIGHT"),
    ],
)
def test_bad_input_is_one_line(argv, needle, capsys):
    try:
        rc = main(argv)
    except SystemExit as exit_:  # argparse's own checks
        rc = exit_.code
    assert rc == 2
    err = capsys.readouterr().err.strip()
    assert needle in err
    assert "Traceback" not in err


def test_crossplay_matrix_shape_and_labels(runs, tmp_path, capsys):
    out = tmp_path / "cp"
    argv = [
        "crossplay",
        f"mpo={runs['a']}",
        f"ppo={runs['b']}",
        "--episodes",
        "12",
        "--workers",
        "1",
        "--out",
        str(out),
    ]
    assert main(argv) == 0
    data = json.loads((out / "crossplay.json").read_text())
    assert data["methods"] == ["mpo", "ppo", "scripted"]
    assert (data["row_agent"], data["col_agent"]) == ("attacker", "defender")
    assert set(data["cells"]) == {"mpo", "ppo", "scripted"}
    for row in data["cells"].values():
        assert list(row) == ["mpo", "ppo", "scripted"]
        assert all(cell["episodes"] == 12 for cell in row.values())
    table = (out / "crossplay.md").read_text().splitlines()
    assert table[0] == "| attacker \\ defender | mpo | ppo | scripted |"
    assert [line.split("|")[1].strip() for line in table[2:5]] == [
        "**mpo**",
        "**ppo**",
        "**scripted**",
    ]
    # the scripted cell is the scripted pair's match: the same as mpo eval on that seed
    assert (
        main(
            [
                "eval",
                "scripted",
                "--env",
                "usv",
                "--episodes",
                "12",
                "--workers",
                "1",
                "--out",
                str(tmp_path / "s.json"),
            ]
        )
        == 0
    )
    s = json.loads((tmp_path / "s.json").read_text())["agents"]["attacker"]
    assert data["cells"]["scripted"]["scripted"]["successes"] == s["successes"]
    assert Image.open(out / "crossplay.png").size == (800, 640)


def _non_blank(path) -> np.ndarray:
    img = np.asarray(Image.open(path).convert("RGB"))
    assert img.std() > 10  # not one flat colour
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 20
    return img


def test_plot_curves_png_size(runs, tmp_path):
    out = tmp_path / "c.png"
    argv = [
        "plot",
        "curves",
        f"mpo={runs['a']}",
        f"ppo={runs['b']},{runs['a']}",
        "--size",
        "1200x700",
        "--smooth",
        "1",
        "--out",
        str(out),
    ]
    assert main(argv) == 0
    assert Image.open(out).size == (1200, 700)
    _non_blank(out)


def test_plot_trajectory_and_video(runs, tmp_path):
    png = tmp_path / "t.png"
    assert main(["plot", "trajectory", f"attacker={runs['a']}", "--out", str(png)]) == 0
    assert Image.open(png).size == (800, 800)
    img = _non_blank(png)
    # the target circle is drawn in green: some pixels are clearly green
    r, g, b = (img[..., i].astype(int) for i in range(3))
    assert ((g - r > 40) & (g - b > 40)).sum() > 100
    gif = tmp_path / "e.gif"
    assert main(["plot", "video", str(runs["a"]), "--every", "5", "--out", str(gif)]) == 0
    with Image.open(gif) as im:
        assert im.n_frames > 2
        im.seek(im.n_frames // 2)
        assert np.asarray(im.convert("RGB")).std() > 5


def test_seats_by_kind_follow_the_training_kinds():
    """PettingZoo-style names (``adversary_0``) without ``agent_kind``: a seat given by kind
    is the kind training maps to a policy (the name without ``_<n>``)."""
    from learner.app.cli.seats import assign_seats
    from learner.contract.config import ConfigError
    from learner.contract.mapping import PolicyMapping
    from tests.support.toy_env import PlainWalkEnv

    env = PlainWalkEnv()
    assert set(PolicyMapping(env, "kind").specs(env)) == {"adversary", "agent"}
    seats = assign_seats(env, {"adversary": "A"}, "B")
    assert seats == {"adversary_0": "A", "adversary_1": "A", "agent_0": "B"}
    seats = assign_seats(env, {"adversary": "A", "adversary_1": "C", "all": "D"}, "B")
    assert seats == {"adversary_0": "A", "adversary_1": "C", "agent_0": "D"}
    with pytest.raises(ConfigError, match="not an agent or kind"):
        assign_seats(env, {"adversary_": "A"}, "B")


def test_learning_curve_draws_the_evaluation_against_the_scripted_players(tmp_path):
    from PIL import Image

    from learner.eval.plots import plot_learning_curve

    rows = [
        {
            "charts/env_steps": 1000 * i,
            "attacker/charts/episodic_return": float(i),
            "attacker/charts/success_rate": 0.1 * i,
        }
        for i in range(1, 6)
    ]
    rows[2].update({"eval/attacker/success_rate": 0.3, "eval/attacker/ci95_low": 0.2})
    rows[2]["eval/attacker/ci95_high"] = 0.4
    two = plot_learning_curve(rows[:2], tmp_path / "two.png")  # no evaluation yet: 2 panels
    three = plot_learning_curve(rows, tmp_path / "three.png", {"attacker": {"success_rate": 0.6}})
    assert Image.open(two).size == (1100, 400)
    assert Image.open(three).size == (1650, 400)


def test_learning_curve_has_no_success_panel_when_nothing_succeeded(tmp_path):
    """gym:InvertedPendulum-v5 reports no success: its curve is the return alone (and the
    evaluation panel where the run has one), not an empty success panel."""
    from PIL import Image

    from learner.eval.plots import plot_learning_curve

    rows = [
        {
            "charts/env_steps": 1000 * i,
            "agent/charts/episodic_return": float(i),
            "agent/charts/success_rate": 0.0,
        }
        for i in range(1, 6)
    ]
    rows[1]["agent/charts/success_rate"] = None  # a row without the rate counts alike
    alone = plot_learning_curve(rows, tmp_path / "alone.png")
    assert Image.open(alone).size == (550, 400)
    rows[2].update(
        {"eval/agent/success_rate": 0.0, "eval/agent/ci95_low": 0.0, "eval/agent/ci95_high": 0.1}
    )
    with_eval = plot_learning_curve(rows, tmp_path / "with_eval.png")
    assert Image.open(with_eval).size == (1100, 400)
    rows[4]["agent/charts/success_rate"] = 0.2  # one success: the panel is back
    back = plot_learning_curve(rows, tmp_path / "back.png")
    assert Image.open(back).size == (1650, 400)
