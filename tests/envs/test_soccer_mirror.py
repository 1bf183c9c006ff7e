"""The soccer pitch is fair: each team is the other's mirror image.

Blue defends the goal at -x, red the one at +x. A half-turn of the pitch about its centre,
``(x, y, yaw) -> (-x, -y, yaw +- pi)``, takes every blue player onto its red counterpart
(goalie onto goalie, striker onto striker), the goals onto each other and the walls onto
themselves. So the game is fair if and only if everything commutes with that turn: the
spawns, the physics, the rays, the scripted players and the rewards. The env has no
colour swap of its own; "the teams' players swapped" is this turn applied to a start state
(``mirror``): blue starts where red started, and the other way round.

Exact checks (seconds, deterministic):

- with no jitter the spawn is its own mirror, and counterparts see the same observation;
- with jitter, red's spawn positions turned by pi are distributed as blue's (a two-sample
  Kolmogorov-Smirnov distance over 2,000 seeded resets, per kind and coordinate, and the
  ball's position against its own turn);
- from a start state and its mirror, counterparts see the same observations, the scripted
  players choose the same actions, get the same rewards and stay on each other's mirror
  image for the first 100 steps (20 seeds; the ball is kicked in all of them by then).
  Measured here: the mirrored states differ by 1e-17 m after one step and at most 7e-11
  after 100; past that the floating-point error of the two mirrored simulations grows
  until a ray's reading or a discrete action flips (the first observation that differed
  came at step 137 in 40 seeds), and from there on the two episodes are different games.
  So whole episodes cannot be compared one to one, and the statistical test below is
  needed for them. (This test found an asymmetry: the end walls shared a face with the
  goals' side boxes, and a ray hitting that face reported wall or goal by rounding,
  differently at the two ends, the first difference at step 13; soccer.xml now has no
  shared faces.);
- a goal at either end gives the same rewards and outcomes, team for team.

Statistical (slow, about two minutes of CPU): all four players scripted, 300 seeded episodes from
``reset`` and the same 300 from their mirrored starts. In each set, among the episodes
that end with a goal, blue's share must pass an exact two-sided binomial test of 1/2 at
the 1 % level. Over 300 episodes it flags a gap like an earlier measurement's 21 % against
8 % (72 % of the goals to one team) with probability 0.95 in each set; fair teams fail a
set with probability 0.007 (both computed exactly for the multinomial of blue goal, red
goal, timeout). The first set catches asymmetric physics, rays or players (then blue and
red differ in both sets the same way) and biased spawns (then the gap reverses in the
mirrored set); the mirrored set repeats the check with the spawns exchanged. The test
prints each team's rate with its Wilson 95 % interval. It does not assert that each rate
lies inside the other's interval: for fair teams at 300 episodes and rates of 15 %, that
fails with probability 0.23. Measured (this model, seeds 0 to 299): from resets blue 17.7 %
[13.8, 22.4], red 13.7 % [10.2, 18.0], 94 goals, p = 0.26; from the mirrored starts blue
14.7 % [11.1, 19.1], red 14.7 % [11.1, 19.1], 88 goals, p = 1.0.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from envs.soccer import AGENTS, SoccerEnv, agent_team, make_scripted

COUNTERPART = {
    a: ("red" if agent_team(a) == "blue" else "blue") + a[a.index("_") :] for a in AGENTS
}
MIRROR_STEPS = 100
MIRROR_SEEDS = range(20)
EPISODES = 300
ALPHA = 0.01


def pose(env: SoccerEnv, name: str) -> tuple[float, float, float]:
    """``(x, y, yaw)`` of a player, or ``(x, y, 0)`` of the ball."""
    q = env.data.joint
    if name == "ball":
        return float(q("ball_x").qpos[0]), float(q("ball_y").qpos[0]), 0.0
    return (
        float(q(f"{name}_x").qpos[0]),
        float(q(f"{name}_y").qpos[0]),
        float(q(f"{name}_yaw").qpos[0]),
    )


def mirror(env: SoccerEnv, state: dict[str, tuple[float, float, float]]) -> dict:
    """Put ``env`` (reset, at rest) in ``state`` turned by pi: each player at the turned
    pose of its counterpart, the ball at the turned position. Returns the observations."""
    for agent in AGENTS:
        x, y, yaw = state[agent]
        turned = yaw + math.pi if agent_team(agent) == "blue" else yaw - math.pi
        env.place(COUNTERPART[agent], -x, -y, turned)
    bx, by, _ = state["ball"]
    env.place("ball", -bx, -by)
    return env.observations()


def state_of(env: SoccerEnv) -> dict[str, tuple[float, float, float]]:
    return {name: pose(env, name) for name in (*AGENTS, "ball")}


def mirror_error(a: SoccerEnv, b: SoccerEnv) -> float:
    """How far ``b``'s state is from ``a``'s turned by pi (m, and rad for the headings)."""
    err = 0.0
    for agent in AGENTS:
        xa, ya, yaw_a = pose(a, agent)
        xb, yb, yaw_b = pose(b, COUNTERPART[agent])
        turn = math.remainder(yaw_b - yaw_a - math.pi, 2 * math.pi)
        err = max(err, abs(xa + xb), abs(ya + yb), abs(turn))
    (xa, ya, _), (xb, yb, _) = pose(a, "ball"), pose(b, "ball")
    return max(err, abs(xa + xb), abs(ya + yb))


def step_mirrored(env: SoccerEnv, turned: SoccerEnv, actions: dict, tactions: dict, where: str):
    """Step a game and its mirror image with counterparts' actions, and check that they stay
    mirrored: the same actions, rewards, ends and (to 1e-8) states. The new observations."""
    assert {a: tactions[COUNTERPART[a]] for a in AGENTS} == actions, where
    obs, rewards, terms, truncs, _ = env.step(actions)
    tobs, trewards, tterms, ttruncs, _ = turned.step(tactions)
    assert {a: trewards[COUNTERPART[a]] for a in AGENTS} == rewards, where
    assert terms == tterms and truncs == ttruncs, where
    assert mirror_error(env, turned) < 1e-8, where
    return obs, tobs


def test_counterparts_pair_the_agents_across_teams():
    assert COUNTERPART == {
        "blue_goalie": "red_goalie",
        "blue_striker": "red_striker",
        "red_goalie": "blue_goalie",
        "red_striker": "blue_striker",
    }


def test_spawn_without_jitter_is_its_own_mirror():
    env = SoccerEnv(spawn_jitter=0.0, ball_jitter=0.0)
    obs, _ = env.reset(seed=0)
    for agent in AGENTS:
        x, y, yaw = pose(env, agent)
        cx, cy, cyaw = pose(env, COUNTERPART[agent])
        assert (cx, cy) == (-x, -y)
        assert abs(abs(cyaw - yaw) - math.pi) < 1e-12
        np.testing.assert_allclose(obs[agent], obs[COUNTERPART[agent]], atol=1e-6)
    assert pose(env, "ball") == (0.0, 0.0, 0.0)


def _ks_distance(a: np.ndarray, b: np.ndarray) -> float:
    """The two-sample Kolmogorov-Smirnov statistic: the largest gap of the two CDFs."""
    grid = np.sort(np.concatenate([a, b]))
    cdf_a = np.searchsorted(np.sort(a), grid, side="right") / len(a)
    cdf_b = np.searchsorted(np.sort(b), grid, side="right") / len(b)
    return float(np.max(np.abs(cdf_a - cdf_b)))


def test_jittered_spawns_of_red_are_blues_turned_by_pi():
    env = SoccerEnv()
    n = 2000
    samples = {name: [] for name in (*AGENTS, "ball")}
    for k in range(n):
        env.reset(seed=k)
        for name in samples:
            samples[name].append(pose(env, name))
    s = {name: np.asarray(v) for name, v in samples.items()}
    # alpha = 0.001 for two samples of n: c(alpha) * sqrt(2 / n), c = 1.949
    bound = 1.949 * math.sqrt(2.0 / n)
    for kind in ("goalie", "striker"):
        blue, red = s[f"blue_{kind}"], s[f"red_{kind}"]
        turned_yaw = np.vectorize(math.remainder)(red[:, 2] - math.pi, 2 * math.pi)
        for name, b, r in (("x", blue[:, 0], -red[:, 0]), ("y", blue[:, 1], -red[:, 1])):
            assert _ks_distance(b, r) < bound, (kind, name)
        assert _ks_distance(blue[:, 2], turned_yaw) < bound, (kind, "yaw")
        # each side of the centre line, and the same ranges
        assert blue[:, 0].max() < 0 < red[:, 0].min()
        np.testing.assert_allclose(
            [blue[:, 0].min(), blue[:, 0].max()], [-red[:, 0].max(), -red[:, 0].min()], atol=0.05
        )
    ball = s["ball"]
    for i in (0, 1):
        assert _ks_distance(ball[:, i], -ball[:, i]) < bound


def test_mirrored_start_plays_the_mirrored_game_step_for_step():
    kicked = 0
    for seed in MIRROR_SEEDS:
        env, turned = SoccerEnv(), SoccerEnv()
        obs, _ = env.reset(seed=seed)
        turned.reset(seed=seed + 1)  # another spawn, then moved onto the mirror image
        tobs = mirror(turned, state_of(env))
        players = {a: make_scripted(a) for a in AGENTS}
        tplayers = {a: make_scripted(a) for a in AGENTS}
        ball_start = pose(env, "ball")
        for step in range(MIRROR_STEPS):
            where = f"seed {seed}, step {step}"
            seen = np.stack([obs[a] for a in AGENTS])
            tseen = np.stack([tobs[COUNTERPART[a]] for a in AGENTS])
            assert np.abs(seen - tseen).max() <= 1e-6, where
            actions = {a: players[a](obs[a]) for a in AGENTS}
            tactions = {a: tplayers[a](tobs[a]) for a in AGENTS}
            obs, tobs = step_mirrored(env, turned, actions, tactions, where)
            if not env.agents:
                break
        ball = pose(env, "ball")
        kicked += math.hypot(ball[0] - ball_start[0], ball[1] - ball_start[1]) > 0.3
    assert kicked >= 15  # the window holds contacts with the ball (all 20, measured)


@pytest.mark.parametrize("scorer", ["blue", "red"])
def test_a_goal_at_either_end_is_rewarded_alike_team_for_team(scorer):
    env, turned = SoccerEnv(), SoccerEnv()
    env.reset(seed=0)
    turned.reset(seed=1)
    # players out of the way (a layout that is its own mirror), the ball rolling into the
    # goal that ``scorer`` attacks; the other env is its mirror image, ball velocity too
    for a, (x, y) in zip(AGENTS, [(-8, 8), (-4, 8), (8, -8), (4, -8)], strict=True):
        env.place(a, x, y)
    sign = 1.0 if scorer == "blue" else -1.0  # blue attacks +x
    env.place("ball", sign * 15.0, 0.5, velocity=(sign * 8.0, 0.0))
    mirror(turned, state_of(env))
    turned.place("ball", -sign * 15.0, -0.5, velocity=(-sign * 8.0, 0.0))
    still = dict.fromkeys(AGENTS, 0)
    for _ in range(20):
        _, rewards, _, _, infos = env.step(still)
        _, trewards, _, _, tinfos = turned.step(still)
        assert {a: trewards[COUNTERPART[a]] for a in AGENTS} == rewards
        if not env.agents:
            break
    assert not env.agents and not turned.agents
    for agent in AGENTS:
        mine = agent_team(agent) == scorer
        assert infos[agent]["outcome"] == ("scored" if mine else "conceded")
        assert tinfos[COUNTERPART[agent]] == infos[agent]


# -- statistical: whole episodes ----------------------------------------------------------
def play(episodes: int, mirrored: bool, seed: int = 0) -> dict[str, int]:
    """Goals of each team over ``episodes`` episodes of four scripted players; episode
    ``k`` starts from ``reset(seed=seed + k)``, turned by pi when ``mirrored``. Two
    processes play half each (an episode's outcome depends only on its seed)."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    half = episodes // 2
    parts = [(half, mirrored, seed), (episodes - half, mirrored, seed + half)]
    with ProcessPoolExecutor(max_workers=2, mp_context=mp.get_context("spawn")) as pool:
        results = list(pool.map(_play_part, *zip(*parts, strict=True)))
    return {k: sum(r[k] for r in results) for k in results[0]}


def _play_part(episodes: int, mirrored: bool, seed: int) -> dict[str, int]:
    """``play`` in one process: episodes ``seed`` .. ``seed + episodes - 1``."""
    env, spare = SoccerEnv(), SoccerEnv()
    players = {a: make_scripted(a) for a in AGENTS}
    goals = {"blue": 0, "red": 0, "timeout": 0}
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        if mirrored:
            spare.reset(seed=seed + k)
            obs = mirror(env, state_of(spare))
        for p in players.values():
            p.reset(seed=seed + k)
        while env.agents:
            obs, _, _, _, infos = env.step({a: players[a](obs[a]) for a in AGENTS})
        outcome = infos["blue_striker"]["outcome"]
        goals[{"scored": "blue", "conceded": "red"}.get(outcome, "timeout")] += 1
    return goals


def binomial_two_sided_p(k: int, n: int) -> float:
    """Exact two-sided p-value of ``k`` successes in ``n`` fair coin flips (the outcomes
    no likelier than ``k``)."""
    if n == 0:
        return 1.0
    pmf = [math.comb(n, i) / 2**n for i in range(n + 1)]
    return min(1.0, sum(p for p in pmf if p <= pmf[k] * (1 + 1e-9)))


def wilson(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return centre - half, centre + half


def test_binomial_p_value_against_hand_computed_values():
    assert binomial_two_sided_p(5, 10) == pytest.approx(1.0)
    assert binomial_two_sided_p(0, 10) == pytest.approx(2 / 1024)
    assert binomial_two_sided_p(8, 10) == pytest.approx(2 * (1 + 10 + 45) / 1024)
    assert binomial_two_sided_p(2, 10) == binomial_two_sided_p(8, 10)


@pytest.mark.slow
@pytest.mark.parametrize("start", ["reset", "mirrored"])
def test_identical_scripted_teams_score_alike(start):
    goals = play(EPISODES, mirrored=start == "mirrored")
    decisive = goals["blue"] + goals["red"]
    p = binomial_two_sided_p(goals["blue"], decisive)
    line = [f"\n{start} starts, {EPISODES} episodes, all four scripted:"]
    for team in ("blue", "red"):
        low, high = wilson(goals[team], EPISODES)
        line.append(
            f"{team} {100 * goals[team] / EPISODES:.1f} % [{100 * low:.1f}, {100 * high:.1f}]"
        )
    print(
        " ".join(line),
        f"timeouts {goals['timeout']}; blue's share of {decisive} goals:",
        f"{goals['blue'] / max(decisive, 1):.2f}, binomial p = {p:.3f}",
    )
    assert decisive >= 50  # enough goals for the test to have its power
    assert p >= ALPHA, goals
