"""Tests of the self-play league: cadence, pool bound, draw frequencies, PFSP, Elo,
checkpoint round trip and config validation. Expected numbers are computed by hand in
the comments."""

from __future__ import annotations

import pickle
from collections import Counter

import numpy as np
import pytest

from learner.algo.league import League
from learner.algo.ratings import elo_expected, elo_update, pfsp_weights
from learner.contract.config import LeagueConfig
from learner.contract.players import parse_player
from learner.contract.seating import Assignment

USV = [["attacker"], ["defender"]]
SOCCER = [["blue-goalie", "blue-striker"], ["red-goalie", "red-striker"]]


def weights_for(sides: list[list[str]], version: int) -> dict[str, dict[str, int]]:
    """Stand-in actor weights: any object; the league stores it as given."""
    return {pid: {"version": version} for side in sides for pid in side}


def filled_league(sides: list[list[str]], cfg: LeagueConfig, versions: int) -> League:
    """A league with a snapshot at versions 1..versions (cfg.snapshot_every must be 1)."""
    league = League(sides, cfg, seed=0, has_scripted=cfg.scripted_ratio > 0)
    for v in range(1, versions + 1):
        league.snapshot(v, weights_for(sides, v))
    return league


# ------------------------------------------------------------------------------ snapshots


def test_snapshots_exactly_every_k_updates_and_start_with_latest_rating() -> None:
    league = League(USV, LeagueConfig(snapshot_every=10), seed=0, has_scripted=False)
    league.rate_match("attacker@latest", "scripted:defender", 1.0)  # attacker -> 1208
    taken = {v: league.snapshot(v, weights_for(USV, v)) for v in range(36)}

    assert {v: ids for v, ids in taken.items() if ids} == {
        10: ["attacker@v10", "defender@v10"],
        20: ["attacker@v20", "defender@v20"],
        30: ["attacker@v30", "defender@v30"],
    }
    assert [v for v in range(36) if league.should_snapshot(v)] == [10, 20, 30]
    assert league.pool() == {
        "attacker": ["attacker@v10", "attacker@v20", "attacker@v30"],
        "defender": ["defender@v10", "defender@v20", "defender@v30"],
    }
    assert league.ratings()["attacker@v10"] == pytest.approx(1208.0)
    assert league.ratings()["defender@v10"] == pytest.approx(1200.0)
    with pytest.raises(ValueError, match="not newer"):
        league.snapshot(30, weights_for(USV, 30))


def test_disabled_league_takes_no_snapshot_and_draws_all_latest() -> None:
    league = League(USV, LeagueConfig(enabled=False, snapshot_every=1), seed=0)
    assert league.snapshot(5, weights_for(USV, 5)) == []
    assert {league.draw().kind for _ in range(50)} == {"latest"}


def test_pool_keeps_the_newest_pool_size_snapshots() -> None:
    cfg = LeagueConfig(snapshot_every=1, pool_size=10)
    league = filled_league(USV, cfg, versions=25)

    assert league.pool()["attacker"] == [f"attacker@v{v}" for v in range(16, 26)]
    assert league.pool()["defender"] == [f"defender@v{v}" for v in range(16, 26)]
    assert league.weights_of("defender@v16") == {"version": 16}
    assert "attacker@v15" not in league.ratings()
    with pytest.raises(KeyError, match="evicted"):
        league.weights_of("attacker@v15")
    with pytest.raises(KeyError, match="latest player"):
        league.weights_of("attacker@latest")
    with pytest.raises(KeyError, match="unknown policy"):
        league.weights_of("goalie@v20")
    with pytest.raises(KeyError, match="expected"):
        league.weights_of("attacker-v20")
    stats = league.stats()
    assert stats["league/attacker/pool_size"] == 10.0
    assert stats["league/attacker@v25/elo"] == 1200.0


# ---------------------------------------------------------------------------------- draws


def test_draw_frequencies_match_the_config() -> None:
    cfg = LeagueConfig(snapshot_every=1, latest_ratio=0.5, scripted_ratio=0.2)
    league = filled_league(USV, cfg, versions=3)
    draws = [league.draw() for _ in range(20_000)]

    kinds = Counter(a.kind for a in draws)
    assert kinds["latest"] / 20_000 == pytest.approx(0.5, abs=0.01)
    assert kinds["scripted"] / 20_000 == pytest.approx(0.2, abs=0.01)
    assert kinds["snapshot"] / 20_000 == pytest.approx(0.3, abs=0.01)
    assert set(kinds) == {"latest", "scripted", "snapshot"}
    for a in draws:
        if a.kind == "latest":
            assert a.learning == {"attacker", "defender"}
        else:  # one learning side at its latest weights, the other frozen
            assert len(a.learning) == 1
            (learner,) = a.learning
            assert a.seats[learner] == f"{learner}@latest"
            assert set(a.opponents()) == {"attacker", "defender"} - {learner}
    learners = Counter(next(iter(a.learning)) for a in draws if a.kind != "latest")
    assert learners["attacker"] / sum(learners.values()) == pytest.approx(0.5, abs=0.01)


def test_soccer_team_plays_one_version_together() -> None:
    cfg = LeagueConfig(snapshot_every=1, latest_ratio=0.2, scripted_ratio=0.3)
    league = filled_league(SOCCER, cfg, versions=4)
    seen = set()
    for _ in range(5_000):
        a = league.draw()
        for team in SOCCER:
            # (kind, version) of both players: one snapshot version, or both latest,
            # or both scripted; and the two learn together or not at all.
            seated = {parse_player(a.seats[pid])[::2] for pid in team}
            assert len(seated) == 1, a.seats
            assert (team[0] in a.learning) == (team[1] in a.learning)
            seen |= seated
    snapshots = {("snapshot", v) for v in (1, 2, 3, 4)}
    assert seen == snapshots | {("latest", None), ("scripted", None)}


def test_empty_pool_without_scripted_players_means_plain_self_play() -> None:
    league = League(SOCCER, LeagueConfig(latest_ratio=0.0), seed=0)
    a = league.draw()
    assert a.kind == "latest"
    assert a.learning == {"blue-goalie", "blue-striker", "red-goalie", "red-striker"}


def test_draws_are_reproducible_from_the_seed() -> None:
    cfg = LeagueConfig(snapshot_every=1, scripted_ratio=0.2)
    first = filled_league(USV, cfg, versions=5)
    second = filled_league(USV, cfg, versions=5)
    assert [first.draw() for _ in range(200)] == [second.draw() for _ in range(200)]


# ----------------------------------------------------------------------------------- PFSP


def test_pfsp_weights_by_hand() -> None:
    # hard, p = 2: (1 - 0.9)^2 = 0.01 and (1 - 0.1)^2 = 0.81, normalised by 0.82.
    expected = [0.01 / 0.82, 0.81 / 0.82]
    np.testing.assert_allclose(pfsp_weights([0.9, 0.1], "hard", 2.0), expected)
    # variance: 0.9 * 0.1 = 0.1 * 0.9 = 0.09 each.
    np.testing.assert_allclose(pfsp_weights([0.9, 0.1], "variance"), [0.5, 0.5])
    np.testing.assert_allclose(pfsp_weights([0.9, 0.1, 0.3], "uniform"), [1 / 3] * 3)
    # all weights zero -> uniform.
    np.testing.assert_allclose(pfsp_weights([1.0, 1.0], "hard"), [0.5, 0.5])
    np.testing.assert_allclose(pfsp_weights([0.0, 1.0], "variance"), [0.5, 0.5])
    with pytest.raises(ValueError, match="mode"):
        pfsp_weights([0.5], "greedy")


def pfsp_league(mode: str) -> League:
    """Both sides hold snapshots v1 (= "A") and v2 (= "B"); each learner has won 8 of 8
    games against the other side's v1 and lost 8 of 8 against its v2, so with the prior
    x_A = (8 + 1) / (8 + 2) = 0.9 and x_B = (0 + 1) / (8 + 2) = 0.1."""
    cfg = LeagueConfig(snapshot_every=1, latest_ratio=0.0, pfsp=mode, pfsp_power=2.0)
    league = filled_league(USV, cfg, versions=2)
    for learner, opponent in (("attacker", "defender"), ("defender", "attacker")):
        for version, won in ((1, 1.0), (2, 0.0)):
            a = Assignment(
                seats={
                    learner: f"{learner}@latest",
                    opponent: f"{opponent}@v{version}",
                },
                learning=frozenset({learner}),
            )
            for _ in range(8):
                league.record(a, {learner: won, opponent: 1.0 - won})
    return league


# n draws: the binomial standard deviation sqrt(q (1 - q) / n) is 0.0035 for q = 0.5 at
# n = 20,000 and 0.0015 for q = 0.988 at n = 5,000, so 0.01 is about 3 and 6 of them.
@pytest.mark.parametrize(
    ("mode", "share_of_b", "n"),
    [("hard", 0.81 / 0.82, 5_000), ("variance", 0.5, 20_000), ("uniform", 0.5, 20_000)],
)
def test_pfsp_draws_follow_the_win_record(mode: str, share_of_b: float, n: int) -> None:
    league = pfsp_league(mode)
    stats = league.stats()
    assert stats["league/attacker/games_vs_pool"] == 16.0
    assert stats["league/attacker/win_rate_vs_pool"] == 0.5
    opponents = [league.draw().opponents() for _ in range(n)]
    drawn_b = sum(v.endswith("@v2") for o in opponents for v in o.values())
    assert drawn_b / n == pytest.approx(share_of_b, abs=0.01)


def test_pfsp_prior_counts_as_one_win_and_one_loss() -> None:
    # One attacker win against defender@v1, nothing against v2:
    # x_1 = (1 + 1) / (1 + 2) = 2/3 and x_2 = (0 + 1) / (0 + 2) = 1/2; "hard" with p = 2
    # weighs them (1/3)^2 = 1/9 and (1/2)^2 = 1/4, so v2 is drawn 9/13 = 0.692 of the time.
    cfg = LeagueConfig(snapshot_every=1, latest_ratio=0.0)
    league = filled_league(USV, cfg, versions=2)
    a = Assignment(
        seats={"attacker": "attacker@latest", "defender": "defender@v1"},
        learning=frozenset({"attacker"}),
    )
    league.record(a, {"attacker": 1.0, "defender": 0.0})
    opponents = [league.draw().opponents() for _ in range(10_000)]
    vs_defender = [o["defender"] for o in opponents if "defender" in o]
    share = vs_defender.count("defender@v2") / len(vs_defender)
    assert share == pytest.approx(9 / 13, abs=0.02)  # sd about 0.0065 for ~5,000 draws


def test_evicting_a_snapshot_drops_its_win_record() -> None:
    # the pfsp_league state in a league that keeps 2 snapshots, then a third snapshot:
    # v1 (8 attacker wins) goes, v2 (8 attacker losses) stays.
    small = League(USV, LeagueConfig(snapshot_every=1, pool_size=2), seed=0)
    small.load_state_dict(pfsp_league("hard").state_dict())
    small.snapshot(3, weights_for(USV, 3))
    assert small.pool()["defender"] == ["defender@v2", "defender@v3"]
    assert "defender@v1" not in small.ratings()
    assert small.stats()["league/attacker/games_vs_pool"] == 8.0
    assert small.stats()["league/attacker/win_rate_vs_pool"] == 0.0
    # a smaller pool_size on resume trims the restored pool, oldest first.
    tiny = League(USV, LeagueConfig(snapshot_every=1, pool_size=1), seed=0)
    tiny.load_state_dict(small.state_dict())
    assert tiny.pool() == {"attacker": ["attacker@v3"], "defender": ["defender@v3"]}
    assert "league/attacker/games_vs_pool" not in tiny.stats()


def test_keep_best_keeps_the_highest_rated_versions_past_the_window() -> None:
    """pool_size 4, keep_best 2: v2 and v3 of the defender's side rated up (v3 highest),
    v5..v12 taken after; the pool keeps v3 and v2 however old, and the 2 newest."""
    cfg = LeagueConfig(snapshot_every=1, pool_size=4, keep_best=2, latest_ratio=0.0)
    league = filled_league(USV, cfg, versions=4)
    for version, wins in ((2, 3), (3, 6)):  # the defender snapshot beats the attacker
        a = Assignment(
            seats={"attacker": "attacker@latest", "defender": f"defender@v{version}"},
            learning=frozenset({"attacker"}),
        )
        for _ in range(wins):
            league.record(a, {"attacker": 0.0, "defender": 1.0})
    rated = league.ratings()
    assert rated["defender@v3"] > rated["defender@v2"] > 1200.0 == rated["defender@v4"]
    for v in range(5, 13):
        league.snapshot(v, weights_for(USV, v))
    assert league.pool()["defender"] == ["defender@v2", "defender@v3", "defender@v11",
                                         "defender@v12"]  # fmt: skip
    # the attacker's side: its latest lost 9 games, so every later snapshot starts lower
    # than v1..v4 (1200): those four are its best, and v1 (older of the tied) goes first
    assert rated["attacker@latest"] < 1200.0
    assert league.pool()["attacker"] == ["attacker@v3", "attacker@v4", "attacker@v11",
                                         "attacker@v12"]  # fmt: skip
    # the PFSP record of the kept versions stays (the attacker lost 6 of 6 to v3)
    assert league.stats()["league/attacker/games_vs_pool"] == 9.0
    # a restored league trims as snapshot() does
    again = League(USV, LeagueConfig(snapshot_every=1, pool_size=3, keep_best=1), seed=0)
    again.load_state_dict(league.state_dict())
    assert again.pool()["defender"] == ["defender@v3", "defender@v11", "defender@v12"]


def test_keep_best_keeps_a_soccer_sides_players_together() -> None:
    """A side's goalie and striker keep the same versions: the side's mean Elo ranks them."""
    cfg = LeagueConfig(snapshot_every=1, pool_size=2, keep_best=1, latest_ratio=0.0)
    league = filled_league(SOCCER, cfg, versions=2)
    a = Assignment(
        seats={"blue-goalie": "blue-goalie@latest", "blue-striker": "blue-striker@latest",
               "red-goalie": "red-goalie@v1", "red-striker": "red-striker@v1"},
        learning=frozenset({"blue-goalie", "blue-striker"}),
    )  # fmt: skip
    league.record(a, {"blue-goalie": 0.0, "blue-striker": 0.0, "red-goalie": 1.0,
                      "red-striker": 1.0})  # fmt: skip
    league.snapshot(3, weights_for(SOCCER, 3))
    pool = league.pool()
    assert pool["red-goalie"] == ["red-goalie@v1", "red-goalie@v3"]
    assert pool["red-striker"] == ["red-striker@v1", "red-striker@v3"]
    # blue's v1 and v2 tie at 1200 (v3 starts at its latest's lower rating): v2, the newer
    assert pool["blue-goalie"] == ["blue-goalie@v2", "blue-goalie@v3"]
    assert pool["blue-striker"] == ["blue-striker@v2", "blue-striker@v3"]


# ------------------------------------------------------------------------------------ Elo


def test_elo_by_hand() -> None:
    assert elo_update(1200.0, 1200.0, 1.0, 16.0) == (1208.0, 1192.0)
    assert elo_update(1200.0, 1200.0, 0.5, 16.0) == (1200.0, 1200.0)
    # 1 / (1 + 10^(-200/400)) = 1 / (1 + 0.316228) = 0.759747
    assert elo_expected(1400.0, 1200.0) == pytest.approx(0.7597, abs=1e-4)
    # the favourite wins: +16 * (1 - 0.759747) = +3.844
    new_a, new_b = elo_update(1400.0, 1200.0, 1.0, 16.0)
    assert (new_a, new_b) == (
        pytest.approx(1403.844, abs=1e-3),
        pytest.approx(1196.156, abs=1e-3),
    )


def test_self_play_game_and_draw_update_latest_ratings() -> None:
    league = League(USV, LeagueConfig(), seed=0)
    latest = Assignment(
        seats={"attacker": "attacker@latest", "defender": "defender@latest"},
        learning=frozenset({"attacker", "defender"}),
    )
    league.record(latest, {"attacker": 1.0, "defender": 0.0})
    assert league.ratings() == {"attacker@latest": 1208.0, "defender@latest": 1192.0}
    # both lose = draw: E = 1 / (1 + 10^(-16/400)) = 0.523013; delta = 16 * -0.023013
    league.record(latest, {"attacker": 0.0, "defender": 0.0})
    assert league.ratings()["attacker@latest"] == pytest.approx(1207.632, abs=1e-3)
    assert league.ratings()["defender@latest"] == pytest.approx(1192.368, abs=1e-3)


def test_team_rating_is_the_mean_and_teammates_move_together() -> None:
    league = League(SOCCER, LeagueConfig(), seed=0)
    # an evaluation game first, so that the two blue players differ: goalie 1208.
    assert league.rate_match("blue-goalie@latest", "scripted:red-goalie", 1.0) == (
        1208.0,
        1192.0,
    )
    everyone = frozenset(pid for team in SOCCER for pid in team)
    seats = {pid: f"{pid}@latest" for pid in everyone}
    latest = Assignment(seats=seats, learning=everyone)
    blue_wins = {"blue-goalie": 1, "blue-striker": 1, "red-goalie": 0, "red-striker": 0}
    league.record(latest, blue_wins)
    # blue (1208 + 1200) / 2 = 1204 beats red 1200: E = 1 / (1 + 10^(-4/400)) = 0.505756,
    # delta = 16 * (1 - 0.505756) = 7.9079 for each blue player, -7.9079 for each red one.
    r = league.ratings()
    assert r["blue-goalie@latest"] == pytest.approx(1215.908, abs=1e-3)
    assert r["blue-striker@latest"] == pytest.approx(1207.908, abs=1e-3)
    assert r["red-goalie@latest"] == pytest.approx(1192.092, abs=1e-3)
    assert r["red-striker@latest"] == pytest.approx(1192.092, abs=1e-3)
    assert r["scripted:red-goalie"] == 1192.0  # not in the episode
    with pytest.raises(ValueError, match="teammates"):
        league.record(
            latest,
            {"blue-goalie": 1, "blue-striker": 0, "red-goalie": 0, "red-striker": 0},
        )


def test_snapshot_game_rates_the_snapshot_and_a_late_result_is_skipped() -> None:
    league = filled_league(USV, LeagueConfig(snapshot_every=1, pool_size=1), versions=1)
    vs_snapshot = Assignment(
        seats={"attacker": "attacker@latest", "defender": "defender@v1"},
        learning=frozenset({"attacker"}),
    )
    league.record(vs_snapshot, {"attacker": 0.0, "defender": 1.0})
    assert league.ratings()["defender@v1"] == 1208.0
    assert league.ratings()["defender@latest"] == 1200.0
    assert league.ratings()["attacker@latest"] == 1192.0
    league.snapshot(2, weights_for(USV, 2))  # v1 evicted while the episode ran
    before = league.ratings()
    league.record(vs_snapshot, {"attacker": 1.0, "defender": 0.0})
    assert league.ratings() == before
    with pytest.raises(KeyError, match="not in this league"):
        league.rate_match("attacker@latest", "defender@v1", 1.0)


# ----------------------------------------------------------------------------- checkpoint


def play(league: League, versions: range) -> list[Assignment]:
    """One draw, one result and one snapshot call per version; results depend only on
    the version and the seats, so two leagues in the same state stay in step."""
    drawn = []
    for v in versions:
        a = league.draw()
        blue = {0: 1.0, 1: 0.0, 2: 0.5}[(v * 7 + len(a.learning)) % 3]
        scores = {p: blue if p.startswith("blue") else 1 - blue for p in a.seats}
        league.record(a, scores)
        league.snapshot(v, {pid: np.full(3, float(v)) for pid in a.seats})
        drawn.append(a)
    return drawn


def test_state_dict_round_trip_resumes_the_same_run() -> None:
    cfg = LeagueConfig(
        snapshot_every=5,
        pool_size=3,
        latest_ratio=0.3,
        scripted_ratio=0.2,
    )
    straight = League(SOCCER, cfg, seed=7, has_scripted=True)
    straight_draws = play(straight, range(1, 101))

    first = League(SOCCER, cfg, seed=7, has_scripted=True)
    first_draws = play(first, range(1, 51))
    saved = pickle.dumps(first.state_dict())
    resumed = League(SOCCER, cfg, seed=12345, has_scripted=True)  # seed is restored too
    resumed.load_state_dict(pickle.loads(saved))
    resumed_draws = play(resumed, range(51, 101))

    assert first_draws + resumed_draws == straight_draws
    assert {a.kind for a in straight_draws} == {"latest", "scripted", "snapshot"}
    assert resumed.ratings() == straight.ratings()
    assert resumed.stats() == straight.stats()
    assert resumed.pool() == straight.pool()
    assert resumed.pool()["red-goalie"] == [f"red-goalie@v{v}" for v in (90, 95, 100)]
    for p in resumed.pool()["blue-striker"]:
        np.testing.assert_array_equal(resumed.weights_of(p), straight.weights_of(p))
    usv = League(USV, cfg, seed=0, has_scripted=True)
    with pytest.raises(ValueError, match="sides"):
        usv.load_state_dict(straight.state_dict())


# --------------------------------------------------------------------------------- config


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("enabled", 1),
        ("snapshot_every", 0),
        ("snapshot_every", 2.5),
        ("pool_size", -1),
        ("pool_size", True),
        ("keep_best", -1),
        ("keep_best", 10),
        ("latest_ratio", 1.5),
        ("latest_ratio", float("nan")),
        ("scripted_ratio", -0.1),
        ("pfsp", "greedy"),
        ("pfsp_power", 0.0),
        ("elo_k", -16.0),
        ("initial_rating", float("inf")),
    ],
)
def test_config_errors_name_the_field(field: str, value: object) -> None:
    from learner.contract.config import ConfigError, TrainConfig

    with pytest.raises(ConfigError, match=f"^league.{field}: ") as err:
        TrainConfig.from_dict({"league": {field: value}})
    assert "\n" not in str(err.value)


def test_config_ratios_must_leave_room_for_each_other() -> None:
    with pytest.raises(
        ValueError,
        match=r"^league.scripted_ratio: must be <= 1 - latest_ratio = 0.3, got 0.4$",
    ):
        LeagueConfig(latest_ratio=0.7, scripted_ratio=0.4).check()
    LeagueConfig(latest_ratio=0.7, scripted_ratio=0.3).check()


def test_league_refuses_bad_sides_and_scripted_ratio_without_scripted_players() -> None:
    with pytest.raises(ValueError, match="^league.scripted_ratio: "):
        League(USV, LeagueConfig(scripted_ratio=0.2), seed=0)
    with pytest.raises(ValueError, match="^sides: "):
        League([["attacker"], ["attacker"]], LeagueConfig(), seed=0)
    with pytest.raises(ValueError, match="^sides: "):
        League([["attacker", "defender"]], LeagueConfig(), seed=0)
    with pytest.raises(ValueError, match="^sides: "):
        League([["a@b"], ["c"]], LeagueConfig(), seed=0)


def test_parse_player() -> None:
    assert parse_player("blue-striker@latest") == ("latest", "blue-striker", None)
    assert parse_player("blue-striker@v120") == ("snapshot", "blue-striker", 120)
    assert parse_player("scripted:defender") == ("scripted", "defender", None)
    with pytest.raises(ValueError):
        parse_player("defender@v")


def test_a_seating_seen_before_is_still_checked_for_extra_or_missing_seats() -> None:
    league = filled_league(USV, LeagueConfig(snapshot_every=1, pool_size=1), versions=1)
    seats = {"attacker": "attacker@latest", "defender": "defender@v1"}
    good = Assignment(seats=dict(seats), learning=frozenset({"attacker"}))
    league.record(good, {"attacker": 0.0, "defender": 1.0})  # its work is kept from here
    before = league.ratings()
    extra = Assignment(seats={**seats, "stranger": "x@latest"}, learning=good.learning)
    missing = Assignment(seats={"attacker": "attacker@latest"}, learning=good.learning)
    for bad in (extra, missing):
        with pytest.raises(ValueError, match="expected"):
            league.record(bad, {"attacker": 0.0, "defender": 1.0})
    assert league.ratings() == before
    league.record(good, {"attacker": 0.0, "defender": 1.0})  # the kept work, booked again
    assert league.ratings()["defender@v1"] == pytest.approx(before["defender@v1"] + 7.6, abs=0.1)
