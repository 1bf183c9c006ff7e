"""One network per kind on the soccer pitch (``policy_mapping: kind``), both teams sharing
it, as ML-Agents trains SoccerTwos.

The pitch is its own mirror image under a half-turn about its centre (``tests/envs/
test_soccer_mirror.py``), and the players' observations are egocentric and name the goals
and players by team (own goal, teammate) rather than by colour, the discrete actions by the
player's own heading (forward, rotate): so a blue player and its red counterpart in mirrored
states see the same observation, and the mirrored action is the same action index. A
shared network therefore needs no mirroring of its own. Checked here with the learner's
own actors (random weights, seeded) and the central critic's inputs: from a start state and
its mirror, counterparts get the same critic input, the same action distribution and, played
deterministically, the same action; the two games stay on each other's mirror image, step
for step, for 100 steps (20 seeds).
"""

from __future__ import annotations

import numpy as np

from envs.soccer import AGENTS, SoccerEnv
from learner.algo.factory import make_algorithm
from learner.contract.config import TrainConfig
from learner.contract.episode import critic_order
from learner.contract.inference import NumpyActor
from learner.contract.problem import build_problem
from tests.envs.test_soccer_mirror import COUNTERPART, mirror, state_of, step_mirrored

STEPS, SEEDS = 100, range(20)


def shared_actors(seed: int = 0) -> tuple[dict[str, NumpyActor], dict[str, str]]:
    cfg = TrainConfig.from_dict({"env": "soccer", "policy_mapping": "kind", "seed": seed})
    problem = build_problem(cfg)
    algo = make_algorithm(cfg, problem.specs, problem.mapping)
    actors = {pid: NumpyActor(w) for pid, w in algo.actor_weights().items()}
    return actors, {a: problem.mapping.policy_for(a) for a in AGENTS}


def logits(actor: NumpyActor, obs: np.ndarray) -> np.ndarray:
    return actor.forward(obs[None])[0]


def central(obs: dict[str, np.ndarray], agent: str) -> np.ndarray:
    """The central critic's input row of ``agent`` (its own observation, then the others'
    in ``critic_order``), as ``episode.critic_obs`` builds it."""
    return np.concatenate([obs[a] for a in critic_order(list(AGENTS), agent)])


def test_both_teams_play_one_network_per_kind():
    actors, policy_of = shared_actors()
    assert sorted(actors) == ["goalie", "striker"]
    assert policy_of == {
        "blue_goalie": "goalie",
        "blue_striker": "striker",
        "red_goalie": "goalie",
        "red_striker": "striker",
    }


def test_a_mirrored_state_gets_the_mirrored_action_from_the_shared_network():
    actors, policy_of = shared_actors(seed=3)
    moved = 0
    for seed in SEEDS:
        env, turned = SoccerEnv(), SoccerEnv()
        obs, _ = env.reset(seed=seed)
        turned.reset(seed=seed + 1)
        tobs = mirror(turned, state_of(env))
        start = state_of(env)
        for step in range(STEPS):
            where = f"seed {seed}, step {step}"
            actions, tactions = {}, {}
            for agent in AGENTS:
                twin = COUNTERPART[agent]
                actor = actors[policy_of[agent]]
                assert actor is actors[policy_of[twin]]  # one network for both
                np.testing.assert_allclose(central(obs, agent), central(tobs, twin), atol=1e-6)
                mine, theirs = logits(actor, obs[agent]), logits(actor, tobs[twin])
                np.testing.assert_allclose(mine, theirs, atol=1e-5, err_msg=where)
                actions[agent], tactions[twin] = int(mine.argmax()), int(theirs.argmax())
            obs, tobs = step_mirrored(env, turned, actions, tactions, where)
            if not env.agents:
                break
        end = state_of(env)
        walked = [np.hypot(end[a][0] - start[a][0], end[a][1] - start[a][1]) for a in AGENTS]
        moved += max(walked) > 0.3
    assert moved >= 15  # the players walk: the check is not of a standing game
