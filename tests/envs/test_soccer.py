"""SoccerEnv: the PettingZoo API, seeding, config, rewards and outcomes, bad input, render."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

from envs.soccer import AGENTS, SoccerEnv, agent_kind, agent_team
from envs.soccer.rays import OBS_SIZE

NOOP = dict.fromkeys(AGENTS, 0)


def random_actions(n: int, seed: int) -> list[dict[str, int]]:
    rng = np.random.default_rng(seed)
    cols = {a: rng.integers(0, 5 if "goalie" in a else 7, n) for a in AGENTS}
    return [{a: int(cols[a][t]) for a in AGENTS} for t in range(n)]


def snapshot(env: SoccerEnv) -> tuple:
    d = env.data
    return (
        d.qpos.copy(),
        d.qvel.copy(),
        d.ctrl.copy(),
        d.time,
        env._steps,
        list(env.agents),
        env._rng.bit_generator.state,
    )


def assert_same_state(a: tuple, b: tuple) -> None:
    for x, y in zip(a, b, strict=True):
        if isinstance(x, np.ndarray):
            np.testing.assert_array_equal(x, y)
        else:
            assert x == y


def test_parallel_api():
    env = SoccerEnv()
    parallel_api_test(env, num_cycles=1000)


def test_parallel_seed():
    parallel_seed_test(lambda: SoccerEnv(max_steps=200))


def test_spaces_and_names():
    env = SoccerEnv()
    assert env.possible_agents == list(AGENTS)
    kinds = {a: env.agent_kind(a) for a in AGENTS}
    assert kinds == {
        "blue_goalie": "goalie",
        "blue_striker": "striker",
        "red_goalie": "goalie",
        "red_striker": "striker",
    }
    assert [agent_team(a) for a in AGENTS] == ["blue", "blue", "red", "red"]
    assert [agent_kind(a) for a in AGENTS] == list(kinds.values())
    for a in AGENTS:
        assert env.action_space(a).n == (5 if kinds[a] == "goalie" else 7)
        space = env.observation_space(a)
        assert space.shape == (OBS_SIZE,) == (112,)
        assert space.dtype == np.float32
    with pytest.raises(ValueError, match="green_goalie"):
        env.agent_team("green_goalie")
    obs, infos = env.reset(seed=1)
    assert set(obs) == set(infos) == set(AGENTS)
    for a in AGENTS:
        assert obs[a].dtype == np.float32 and obs[a].shape == (112,)
        assert env.observation_space(a).contains(obs[a])


def test_same_seed_same_actions_is_bit_identical():
    actions = random_actions(300, seed=7)
    runs = []
    for _ in range(2):
        env = SoccerEnv(max_steps=300)
        obs, _ = env.reset(seed=123)
        trace = [np.stack([obs[a] for a in AGENTS])]
        rewards = []
        for act in actions:
            obs, rew, term, trunc, _ = env.step(act)
            trace.append(np.stack([obs[a] for a in AGENTS]))
            rewards.append([rew[a] for a in AGENTS])
            if not env.agents:
                break
        runs.append((np.stack(trace), np.array(rewards), env.data.qpos.copy()))
    (o1, r1, q1), (o2, r2, q2) = runs
    assert o1.tobytes() == o2.tobytes()
    assert r1.tobytes() == r2.tobytes()
    assert q1.tobytes() == q2.tobytes()
    # a different seed spawns differently
    env = SoccerEnv()
    obs_other, _ = env.reset(seed=124)
    assert not np.array_equal(np.stack([obs_other[a] for a in AGENTS]), o1[0])


def test_reset_spawns_players_in_their_halves_and_ball_near_centre():
    env = SoccerEnv()
    xs = {a: [] for a in AGENTS}
    for seed in range(50):
        env.reset(seed=seed)
        for i, a in enumerate(AGENTS):
            xs[a].append(env.data.qpos[env._qpos_x[i]])
        bx, by = env.data.qpos[env._ball_qpos], env.data.qpos[env._ball_qpos_y]
        assert abs(bx) <= 1.0 and abs(by) <= 1.0
    for a in AGENTS:
        x = np.array(xs[a])
        assert np.all(x < -1.0) if agent_team(a) == "blue" else np.all(x > 1.0)
        assert x.std() > 0.1  # jittered
    assert max(abs(x) for x in xs["blue_goalie"]) > 13.0  # goalies near their goals


def test_episode_truncates_at_max_steps_with_timeout_outcome():
    env = SoccerEnv(max_steps=5)
    env.reset(seed=0)
    for t in range(5):
        obs, rew, term, trunc, infos = env.step(NOOP)
        assert not any(term.values())
        assert all(trunc.values()) == (t == 4)
    assert env.agents == []
    for a in AGENTS:
        assert infos[a]["outcome"] == "timeout"
        assert infos[a]["success"] is (agent_kind(a) == "goalie")
        step = 1.0 / 3000.0 if agent_kind(a) == "goalie" else -1.0 / 3000.0
        assert rew[a] == pytest.approx(step)
        assert infos[a]["reward_terms"] == {
            "scored": 0.0,
            "conceded": 0.0,
            "existential": step,
            "ball_progress": 0.0,  # shaping is off by default
            "ball_approach": 0.0,
            "ball_guard": 0.0,
        }
    with pytest.raises(ValueError, match="reset"):
        env.step(NOOP)


@pytest.mark.parametrize("scorer", ["blue", "red"])
def test_goal_terminates_with_spec_rewards(scorer):
    env = SoccerEnv()
    env.reset(seed=0)
    sign = 1.0 if scorer == "blue" else -1.0  # blue attacks +x
    for a, (x, y) in zip(AGENTS, [(-8, 8), (-4, 8), (8, -8), (4, -8)], strict=True):
        env.place(a, x, y)
    env.place("ball", sign * 15.0, 0.0, velocity=(sign * 8.0, 0.0))
    for _ in range(20):
        obs, rew, term, trunc, infos = env.step(NOOP)
        if not env.agents:
            break
    assert all(term.values()) and not any(trunc.values())
    step = 1.0 / 3000.0
    expected = {
        f"{scorer}_striker": 1.0 - step,
        f"{scorer}_goalie": 0.1 + step,
        f"{'red' if scorer == 'blue' else 'blue'}_striker": -0.1 - step,
        f"{'red' if scorer == 'blue' else 'blue'}_goalie": -1.0 + step,
    }
    for a in AGENTS:
        assert rew[a] == pytest.approx(expected[a], abs=1e-12)
        assert sum(infos[a]["reward_terms"].values()) == pytest.approx(rew[a], abs=1e-12)
        won = agent_team(a) == scorer
        assert infos[a]["outcome"] == ("scored" if won else "conceded")
        assert infos[a]["success"] is won
    assert infos[f"{scorer}_striker"]["reward_terms"]["scored"] == 1.0
    assert infos[f"{scorer}_goalie"]["reward_terms"]["scored"] == pytest.approx(0.1)


def test_reward_scales_come_from_config():
    env = SoccerEnv(max_steps=1, striker_existential=-0.5, goalie_existential=0.25)
    env.reset(seed=0)
    _, rew, _, _, infos = env.step(NOOP)
    assert rew["blue_striker"] == -0.5 and rew["red_goalie"] == 0.25
    assert infos["red_striker"]["reward_terms"]["existential"] == -0.5


def _segment_distance(p, a, b) -> float:
    """Distance of point p from the segment a-b (2-D), by sampling the segment finely."""
    t = np.linspace(0.0, 1.0, 200_001)[:, None]
    points = np.asarray(a) + t * (np.asarray(b) - np.asarray(a))
    return float(np.min(np.hypot(*(points - np.asarray(p)).T)))


def _ball_potentials(env):
    """Per agent: d(ball, goal attacked), d(agent, ball) and d(agent, segment from the goal
    defended to the ball), read from the state."""
    q = env.data.qpos
    bx, by = q[env._ball_qpos], q[env._ball_qpos_y]
    out = {}
    for i, a in enumerate(AGENTS):
        gx = 16.0 if agent_team(a) == "blue" else -16.0
        px, py = q[env._qpos_x[i]], q[env._qpos_y[i]]
        guard = _segment_distance((px, py), (-gx, 0.0), (bx, by))
        out[a] = (np.hypot(bx - gx, by), np.hypot(px - bx, py - by), guard)
    return out


@pytest.mark.parametrize("gamma", [1.0, 0.97])
def test_shaping_sums_to_the_potential_difference(gamma):
    # Potential-based: the discounted sum of F = gamma Phi(s') - Phi(s) over an episode is
    # gamma^T Phi(s_T) - Phi(s_0), Phi = -scale * d; gamma = 1: scale * (d_start - d_end).
    scales = {"striker_ball_progress": 0.05, "goalie_ball_progress": 0.02,
              "striker_ball_approach": 0.1, "goalie_ball_guard": 0.07}  # fmt: skip
    env = SoccerEnv(max_steps=300, shaping_gamma=gamma, **scales)
    env.reset(seed=3)
    start = _ball_potentials(env)
    rng = np.random.default_rng(0)
    sums = dict.fromkeys(AGENTS, np.zeros(3))
    t = 0
    while env.agents:
        actions = {a: int(rng.integers(env.action_space(a).n)) for a in AGENTS}
        _, rew, _, _, infos = env.step(actions)
        for a in AGENTS:
            terms = infos[a]["reward_terms"]
            sums[a] = sums[a] + gamma**t * np.array(
                [terms["ball_progress"], terms["ball_approach"], terms["ball_guard"]]
            )
            assert sum(terms.values()) == pytest.approx(rew[a], abs=1e-12)
        t += 1
    end = _ball_potentials(env)
    moved = 0.0
    for a in AGENTS:
        kind = agent_kind(a)
        progress = scales[f"{kind}_ball_progress"]
        approach = scales["striker_ball_approach"] if kind == "striker" else 0.0
        guard = scales["goalie_ball_guard"] if kind == "goalie" else 0.0
        want = (
            progress * (start[a][0] - gamma**t * end[a][0]),
            approach * (start[a][1] - gamma**t * end[a][1]),
            guard * (start[a][2] - gamma**t * end[a][2]),
        )
        np.testing.assert_allclose(sums[a], want, rtol=1e-6, atol=1e-6)  # sampled segment
        moved += abs(start[a][1] - end[a][1])
        if kind == "goalie":
            assert sums[a][2] != 0.0  # the guard term was paid
    assert moved > 1.0  # the players did move: the sums are not trivially 0


def test_ball_guard_pays_a_goalie_for_stepping_between_the_ball_and_its_goal():
    env = SoccerEnv(goalie_ball_guard=1.0, shaping_gamma=1.0)
    env.reset(seed=0)
    # blue defends x = -16; the ball at (-6, 4): the segment runs from (-16, 0) to (-6, 4)
    for a, (x, y) in zip(AGENTS, [(-11, -3), (-4, 8), (14, 0), (4, -8)], strict=True):
        env.place(a, x, y)
    env.place("ball", -6.0, 4.0)
    before = _ball_potentials(env)["blue_goalie"][2]
    assert env._shaping_distances()[2][0] == pytest.approx(before, abs=1e-4)
    _, rew, _, _, infos = env.step({**NOOP, "blue_goalie": 4})  # 4: push left (+y here)
    after = _ball_potentials(env)["blue_goalie"][2]
    assert after < before - 0.01  # it moved towards the segment
    gain = infos["blue_goalie"]["reward_terms"]["ball_guard"]
    assert gain == pytest.approx(before - after, abs=1e-4)
    assert infos["blue_striker"]["reward_terms"]["ball_guard"] == 0.0  # goalies only
    assert infos["red_striker"]["reward_terms"]["ball_guard"] == 0.0
    # beyond the segment's ends, the distance is to the nearer end
    d = env._guard_distances(np.array([-20.0, 0.0, 0.0, 30.0]), np.array([3.0, 0.0, 0.0, 0.0]),
                             0.0, 0.0)  # fmt: skip
    # blue's segment (-16, 0)-(0, 0); red's (16, 0)-(0, 0)
    np.testing.assert_allclose(d, [5.0, 0.0, 0.0, 14.0])


def test_ball_progress_rewards_the_team_the_ball_moves_towards():
    env = SoccerEnv(striker_ball_progress=1.0, goalie_ball_progress=0.5, shaping_gamma=1.0)
    env.reset(seed=0)
    for a, (x, y) in zip(AGENTS, [(-14, 8), (-4, 8), (14, -8), (4, -8)], strict=True):
        env.place(a, x, y)
    env.place("ball", 0.0, 0.0, velocity=(6.0, 0.0))  # towards red's goal (+x)
    _, rew, _, _, infos = env.step(NOOP)
    gain = infos["blue_striker"]["reward_terms"]["ball_progress"]
    assert gain > 0.1  # the ball got nearer the goal blue attacks
    assert infos["red_striker"]["reward_terms"]["ball_progress"] == pytest.approx(-gain, rel=1e-6)
    assert infos["blue_goalie"]["reward_terms"]["ball_progress"] == pytest.approx(gain / 2)
    assert infos["blue_goalie"]["reward_terms"]["ball_approach"] == 0.0  # strikers only


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"max_step": 10}, "max_step"),
        ({"max_steps": 0}, "max_steps"),
        ({"max_steps": 10.5}, "max_steps"),
        ({"frame_skip": True}, "frame_skip"),
        ({"ray_length": -1.0}, "ray_length"),
        ({"spawn_jitter": -0.1}, "spawn_jitter"),
        ({"ball_jitter": "big"}, "ball_jitter"),
        ({"striker_scored": math.nan}, "striker_scored"),
        ({"goalie_conceded": math.inf}, "goalie_conceded"),
        ({"render_width": 5000}, "render_width"),
        ({"striker_ball_progress": -0.1}, "striker_ball_progress"),
        ({"shaping_gamma": 0.0}, "shaping_gamma"),
        ({"shaping_gamma": 1.5}, "shaping_gamma"),
    ],
)
def test_bad_config_raises_naming_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        SoccerEnv(**kwargs)


def test_bad_render_mode():
    with pytest.raises(ValueError, match="render_mode"):
        SoccerEnv(render_mode="human")


BAD_ACTIONS = [
    ("blue_goalie", 5, "range"),
    ("blue_goalie", -1, "range"),
    ("blue_striker", 7, "range"),
    ("red_striker", 2.5, "integer"),
    ("red_striker", math.nan, "finite"),
    ("red_goalie", math.inf, "finite"),
    ("red_goalie", np.float32(-np.inf), "finite"),
    ("blue_striker", np.array([1, 2]), "shape"),
    ("blue_striker", np.zeros((2, 2), dtype=np.int64), "shape"),
    ("blue_striker", np.array([], dtype=np.int64), "shape"),
    ("blue_goalie", "1", "integer"),
    ("blue_goalie", None, "integer"),
    ("blue_goalie", True, "integer"),
    ("red_goalie", np.array([9]), "range"),
]


@pytest.mark.parametrize("agent, action, problem", BAD_ACTIONS)
def test_bad_action_raises_and_leaves_state_unchanged(agent, action, problem):
    env = SoccerEnv()
    env.reset(seed=3)
    for act in random_actions(10, seed=1):
        env.step(act)
    before = snapshot(env)
    actions = dict(NOOP)
    actions["blue_striker"] = 1  # a valid action earlier in the dict must not be applied
    actions[agent] = action
    with pytest.raises(ValueError, match=agent) as err:
        env.step(actions)
    assert problem in str(err.value)
    assert_same_state(before, snapshot(env))


def test_unknown_or_missing_agent_raises_and_leaves_state_unchanged():
    env = SoccerEnv()
    env.reset(seed=3)
    before = snapshot(env)
    with pytest.raises(ValueError, match="green_striker"):
        env.step({**NOOP, "green_striker": 0})
    missing = dict(NOOP)
    del missing["red_goalie"]
    with pytest.raises(ValueError, match="red_goalie"):
        env.step(missing)
    with pytest.raises(ValueError, match="dict"):
        env.step([0, 0, 0, 0])
    assert_same_state(before, snapshot(env))


def test_integer_like_actions_are_accepted_and_equal_to_ints():
    forms = [
        {
            "blue_goalie": np.int64(3),
            "blue_striker": np.array(1),
            "red_goalie": np.array([4]),
            "red_striker": 2.0,
        },
        {"blue_goalie": 3, "blue_striker": 1, "red_goalie": 4, "red_striker": 2},
    ]
    results = []
    for act in forms:
        env = SoccerEnv()
        env.reset(seed=5)
        for _ in range(5):
            obs, *_ = env.step(act)
        results.append(np.stack([obs[a] for a in AGENTS]))
    np.testing.assert_array_equal(results[0], results[1])


def test_render_rgb_array_to_png(tmp_path):
    plt = pytest.importorskip("matplotlib.pyplot")
    env = SoccerEnv(render_mode="rgb_array")
    env.reset(seed=0)
    env.step(NOOP)
    frame = env.render()
    env.close()
    assert env._renderer is None
    assert frame.dtype == np.uint8 and frame.shape == (360, 640, 3)
    assert frame.std() > 20.0
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 50
    # the blue and the red goal are both in the picture (left and right thirds)
    left, right = frame[:, :160].astype(int), frame[:, -160:].astype(int)
    assert ((left[..., 2] - left[..., 0]) > 100).sum() > 100  # blue
    assert ((right[..., 0] - right[..., 2]) > 100).sum() > 100  # red
    path = tmp_path / "soccer.png"
    plt.imsave(path, frame)
    assert path.stat().st_size > 5000
    assert plt.imread(path).shape[:2] == (360, 640)
    with pytest.warns(UserWarning, match="render_mode"):
        assert SoccerEnv().render() is None  # no render_mode: a warning, no frame
