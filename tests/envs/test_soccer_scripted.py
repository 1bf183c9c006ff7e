"""Scripted soccer players: the API, and scoring rates over seeded episodes."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

import envs
from envs.soccer import AGENTS, SoccerEnv, make_scripted
from envs.soccer.scripted import ScriptedGoalie, ScriptedStriker


def play(scripted: tuple[str, ...], episodes: int, seed: int = 0) -> Counter:
    """Outcomes (from blue's side: scored / conceded / timeout); others stand still."""
    env = SoccerEnv()
    players = {a: make_scripted(a) for a in scripted}
    outcomes: Counter = Counter()
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        for p in players.values():
            p.reset(seed=seed + k)
        while env.agents:
            obs, _, _, _, infos = env.step(
                {a: players[a](obs[a]) if a in players else 0 for a in AGENTS}
            )
        outcomes[infos["blue_striker"]["outcome"]] += 1
    return outcomes


def test_make_scripted_api():
    env = SoccerEnv()
    obs, _ = env.reset(seed=0)
    for a in AGENTS:
        policy = make_scripted(a)
        assert isinstance(policy, ScriptedGoalie if "goalie" in a else ScriptedStriker)
        policy.reset(seed=1)
        action = policy(obs[a])
        assert type(action) is int and env.action_space(a).contains(action)
    assert isinstance(envs.scripted("soccer", "red_goalie"), ScriptedGoalie)
    with pytest.raises(ValueError, match="green_striker"):
        make_scripted("green_striker")
    with pytest.raises(ValueError, match="speed"):
        make_scripted("blue_striker", speed=3)
    with pytest.raises(ValueError, match="112"):
        make_scripted("blue_striker")(np.zeros(100))


def test_epsilon_actions_are_seeded():
    obs = SoccerEnv().reset(seed=0)[0]["blue_striker"]
    runs = []
    for _ in range(2):
        policy = make_scripted("blue_striker", epsilon=0.5)
        policy.reset(seed=42)
        runs.append([policy(obs) for _ in range(50)])
    assert runs[0] == runs[1] and len(set(runs[0])) > 2


def test_scripted_goalie_tracks_the_ball_sideways():
    env = SoccerEnv()
    env.reset(seed=0)
    env.place("blue_goalie", -14.0, 0.0, 0.0)
    env.place("blue_striker", -12.0, -9.0, 0.0)  # out of the goalie's side rays' way
    env.place("ball", -8.0, 6.0)  # on the goalie's 45-degree ray to the left (it faces +x)
    goalie = make_scripted("blue_goalie")
    obs = env.observations()
    for _ in range(40):
        obs, *_ = env.step({**dict.fromkeys(AGENTS, 0), "blue_goalie": goalie(obs["blue_goalie"])})
    y = env.data.qpos[env._qpos_y[AGENTS.index("blue_goalie")]]
    # on the line from the goal centre (-16, 0) to the ball, 2 m out: y = 6 * 2 / 8
    assert y == pytest.approx(1.5, abs=0.4)


@pytest.mark.slow
def test_scripted_striker_scores_in_some_but_not_all_episodes():
    alone = play(("blue_striker",), episodes=20)
    vs_goalie = play(("blue_striker", "red_goalie"), episodes=60)
    both = play(AGENTS, episodes=60, seed=1000)
    rate_alone = alone["scored"] / 20
    rate = vs_goalie["scored"] / 60
    print(f"\nblue scripted striker, empty pitch: {rate_alone:.0%} of 20 episodes")
    print(f"blue scripted striker vs red scripted goalie: {rate:.0%} of 60 episodes {vs_goalie}")
    print(f"all four scripted (60 episodes): {dict(both)}")
    assert rate_alone >= 0.8  # the striker can score...
    assert 0.1 <= rate <= 0.9  # ...and the goalie saves some
    assert rate < rate_alone
    assert 0 < both["scored"] < 60 and 0 < both["conceded"] < 60
    assert both["timeout"] > 0
