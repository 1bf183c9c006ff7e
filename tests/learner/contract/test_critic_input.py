import numpy as np

from learner.contract.episode import critic_obs, critic_order, local_obs
from tests.support.fixtures import episode, traj


def test_order_is_relative_to_the_agent():
    agents = ["blue_goalie", "blue_striker", "red_goalie", "red_striker"]
    assert critic_order(agents, "blue_goalie") == agents
    assert critic_order(agents, "red_goalie") == [
        "red_goalie",
        "red_striker",
        "blue_goalie",
        "blue_striker",
    ]


def test_two_agents_of_different_sizes_and_lengths():
    # a: obs dim 2, 3 steps; b: obs dim 3, 2 steps (left the episode after step 1)
    a = traj("a", "pa", [0.0, 0.0, 1.0], obs_dim=2)  # obs rows [0,1], [2,3], [4,5]
    b = traj("b", "pb", [0.0, 1.0], obs_dim=3)  # obs rows [0,1,2], [3,4,5]
    ep = episode(a, b)
    x = critic_obs(ep, "a")
    assert x.shape == (4, 5)  # T_a + 1 rows, 2 + 3 columns
    np.testing.assert_array_equal(x[:, :2], [[0, 1], [2, 3], [4, 5], [-1, -1]])  # own, last_obs
    np.testing.assert_array_equal(x[:, 2:], [[0, 1, 2], [3, 4, 5], [-1, -1, -1], [0, 0, 0]])
    y = critic_obs(ep, "b")
    assert y.shape == (3, 5)  # b first, then a
    np.testing.assert_array_equal(y[:, :3], [[0, 1, 2], [3, 4, 5], [-1, -1, -1]])
    np.testing.assert_array_equal(y[:, 3:], [[0, 1], [2, 3], [4, 5]])
    np.testing.assert_array_equal(local_obs(ep, "b"), y[:, :3])


def test_four_agents():
    names = ["g0", "s0", "g1", "s1"]
    trajs = [
        traj(n, n, [0.0, 0.0], obs=np.full((2, 1), 10 * i + np.arange(2)[:, None]))
        for i, n in enumerate(names)
    ]
    ep = episode(*trajs)
    x = critic_obs(ep, "g1")
    # columns: g1, s1, g0, s0; rows: steps 0, 1, then last_obs (-1)
    np.testing.assert_array_equal(x, [[20, 30, 0, 10], [21, 31, 1, 11], [-1, -1, -1, -1]])
