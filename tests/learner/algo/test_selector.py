"""The selector on a crafted round of three 2v1 episodes (hand-computed).

Striker returns of the round: blue 10 (won), 2, 0; red -1, 8, 3 (won).
Sorted: 10, 8, 3, 2, 0, -1; top 40 % of 6 = ceil(2.4) = 3 -> threshold 3.
So blue ep0 and red ep2 are complete, red ep1 (8) is auxiliary, the rest plain.
Goalie returns 0, 1, 2: top ceil(1.2) = 2 -> threshold 1.
"""

import math

import numpy as np
import pytest

from learner.algo.selector import (
    aux_threshold,
    can_borrow,
    label_round,
    own_effective_weights,
    select,
    weights_version,
)
from learner.contract.config import SelectorConfig
from tests.support.fixtures import episode, spread, traj

KINDS = {"blue_striker": "striker", "red_striker": "striker", "blue_goalie": "goalie"}


def _round():
    def ep(i, blue, red, goalie):
        return episode(
            traj("blue_striker", "blue_striker", spread(blue[0], blue[1]), blue[2]),
            traj("red_striker", "red_striker", spread(red[0], red[1]), red[2]),
            traj("blue_goalie", "blue_goalie", spread(goalie[0], goalie[1])),
            scene_id=i,
        )

    return [
        ep(0, (10, 4, True), (-1, 4, False), (0, 4)),
        ep(1, (2, 2, False), (8, 6, False), (1, 6)),
        ep(2, (0, 3, False), (3, 3, True), (2, 3)),
    ]


def _chosen(chosen, pid):
    return [(s.episode.scene_id, s.agent, s.label, s.borrowed) for s in chosen[pid]]


def test_threshold_is_smallest_of_the_top_fraction():
    assert aux_threshold([10, -1, 2, 8, 0, 3], 0.4) == 3
    assert aux_threshold([0, 1, 2], 0.4) == 1
    assert aux_threshold([1.0, 2.0], 0.0) == math.inf


def test_labels():
    labelled, thresholds = label_round(_round(), KINDS, 0.4)
    labels = {(ep.scene_id, agent): label for ep, agent, label in labelled}
    assert thresholds == {"striker": 3.0, "goalie": 1.0}
    assert labels[(0, "blue_striker")] == "complete"
    assert labels[(2, "red_striker")] == "complete"
    assert labels[(1, "red_striker")] == "auxiliary"
    assert labels[(2, "red_striker")] == "complete"
    assert [labels[(i, "blue_goalie")] for i in range(3)] == ["plain", "auxiliary", "auxiliary"]
    assert sum(v == "plain" for v in labels.values()) == 4


def test_sharing_between_policies_of_one_kind():
    chosen, counts = select(_round(), KINDS, SelectorConfig())
    blue = counts["blue_striker"]
    # own: 3 trajectories, 4 + 2 + 3 = 9 steps; cap 1.0 * 9: red ep2 (3 steps, complete)
    # then red ep1 (6 steps, auxiliary): 3 + 6 = 9 <= 9
    assert (blue.own_trajs, blue.own_steps, blue.own_complete) == (3, 9, 1)
    assert (blue.borrowed_trajs, blue.borrowed_steps) == (2, 9)
    assert (blue.borrowed_complete, blue.borrowed_auxiliary, blue.capped_trajs) == (1, 1, 0)
    assert _chosen(chosen, "blue_striker")[3:] == [
        (2, "red_striker", "complete", True),
        (1, "red_striker", "auxiliary", True),
    ]
    red = counts["red_striker"]
    assert (red.own_trajs, red.own_steps, red.own_complete, red.own_auxiliary) == (3, 13, 1, 1)
    assert (red.borrowed_trajs, red.borrowed_steps) == (1, 4)  # blue ep0, the only effective one
    goalie = counts["blue_goalie"]
    assert (goalie.own_trajs, goalie.borrowed_trajs) == (3, 0)  # no other goalie policy


def test_cap():
    chosen, counts = select(_round(), KINDS, SelectorConfig(share_ratio=0.5))
    blue = counts["blue_striker"]
    # cap floor(0.5 * 9) = 4: red ep2 (3) fits, red ep1 (6) does not
    assert (blue.borrowed_trajs, blue.borrowed_steps, blue.capped_trajs) == (1, 3, 1)
    red = counts["red_striker"]  # cap floor(6.5) = 6: blue ep0 (4) fits
    assert (red.borrowed_trajs, red.borrowed_steps, red.capped_trajs) == (1, 4, 0)
    _, none = select(_round(), KINDS, SelectorConfig(share_ratio=0.0))
    assert none["blue_striker"].borrowed_trajs == 0
    assert none["blue_striker"].capped_trajs == 2


def test_own_effective_only():
    chosen, counts = select(_round(), KINDS, SelectorConfig(own="effective"))
    blue = counts["blue_striker"]
    # own: only ep0 (complete), 4 steps; cap 4: red ep2 (3) fits, red ep1 (6) capped
    assert (blue.own_trajs, blue.own_steps, blue.own_skipped) == (1, 4, 2)
    assert (blue.borrowed_trajs, blue.borrowed_steps, blue.capped_trajs) == (1, 3, 1)
    red = counts["red_striker"]
    assert (red.own_trajs, red.own_steps, red.own_skipped) == (2, 9, 1)
    assert [c[0] for c in _chosen(chosen, "red_striker")] == [1, 2, 0]


def test_disabled_selector_trains_on_own_only():
    chosen, counts = select(_round(), KINDS, SelectorConfig(enabled=False))
    for pid in KINDS:
        assert all(not s.borrowed for s in chosen[pid])
        assert counts[pid].own_trajs == 3
    assert sum(len(v) for v in chosen.values()) == 9


def test_counts_add_up():
    chosen, counts = select(_round(), KINDS, SelectorConfig())
    for pid, n in counts.items():
        steps = sum(len(s.trajectory) for s in chosen[pid])
        assert steps == n.own_steps + n.borrowed_steps
        assert len(chosen[pid]) == n.own_trajs + n.borrowed_trajs


@pytest.mark.parametrize("fraction, expected", [(0.1, 10), (0.2, 8), (0.5, 3), (1.0, -1)])
def test_threshold_fraction(fraction, expected):
    assert aux_threshold([10, -1, 2, 8, 0, 3], fraction) == expected


def _aged_round():
    """Blue borrows red's won walk (acted by weights version 4) and the league snapshot
    red_striker@v1's won walk (its trajectory carries the runner's newest version, 6)."""
    return [
        episode(
            traj("blue_striker", "blue_striker", spread(0, 5), version=6),
            traj("red_striker", "red_striker", spread(5, 3), True, version=4),
        ),
        episode(
            traj("blue_striker", "blue_striker", spread(1, 5), version=6),
            traj("red_striker", "red_striker@v1", spread(4, 6), True, version=6),
            scene_id=1,
        ),
    ]


def test_donor_age_counts_versions_behind_the_learner():
    kinds = {"blue_striker": "striker", "red_striker": "striker"}
    donors = {"red_striker@v1": "striker"}
    assert weights_version(_aged_round()[1].trajectories["red_striker"]) == 1
    chosen, counts = select(_aged_round(), kinds, SelectorConfig(), donors, version=6)
    blue = counts["blue_striker"]
    assert (blue.borrowed_trajs, blue.borrowed_steps) == (2, 9)
    # ages 6 - 4 = 2 over 3 steps, 6 - 1 = 5 over 6 steps
    assert blue.donor_age_mean == pytest.approx((2 * 3 + 5 * 6) / 9)
    assert blue.donor_age_max == 5
    red = counts["red_striker"]  # borrows nothing: blue never won nor reached the threshold
    assert red.borrowed_trajs == 0 and math.isnan(red.donor_age_mean)
    _, unversioned = select(_aged_round(), kinds, SelectorConfig(), donors)
    assert math.isnan(unversioned["blue_striker"].donor_age_max)


@pytest.mark.parametrize(
    "max_age, borrowed, too_old, age_max",
    [(0, 2, 0, 5), (5, 2, 0, 5), (4, 1, 1, 2), (1, 0, 2, None)],
)
def test_max_donor_age_leaves_older_donors_out(max_age, borrowed, too_old, age_max):
    kinds = {"blue_striker": "striker", "red_striker": "striker"}
    donors = {"red_striker@v1": "striker"}
    cfg = SelectorConfig(max_donor_age=max_age)
    chosen, counts = select(_aged_round(), kinds, cfg, donors, version=6)
    blue = counts["blue_striker"]
    # red's walk is 2 versions behind, the snapshot's 5
    assert (blue.borrowed_trajs, blue.too_old_trajs) == (borrowed, too_old)
    if age_max is None:
        assert math.isnan(blue.donor_age_max)
    else:
        assert blue.donor_age_max == age_max
    assert blue.capped_trajs == 0
    with pytest.raises(ValueError, match="max_donor_age"):
        select(_aged_round(), kinds, SelectorConfig(max_donor_age=1), donors)


def test_concurrent_donors_leave_the_league_snapshots_out():
    kinds = {"blue_striker": "striker", "red_striker": "striker"}
    donors = {"red_striker@v1": "striker"}
    cfg = SelectorConfig(donors="concurrent")
    chosen, counts = select(_aged_round(), kinds, cfg, donors, version=6)
    blue = counts["blue_striker"]
    assert (blue.borrowed_trajs, blue.borrowed_steps) == (1, 3)  # red's won walk only
    assert [s.trajectory.policy_id for s in chosen["blue_striker"] if s.borrowed] == ["red_striker"]
    assert blue.threshold == 4.0  # the snapshot's return still counts towards it
    # with one policy per kind, only snapshots are donors: nothing is borrowed
    alone = {"blue_striker": "striker"}
    _, counts = select(_aged_round(), alone, cfg, {"red_striker@v1": "striker"}, version=6)
    assert counts["blue_striker"].borrowed_trajs == 0
    _, counts = select(_aged_round(), alone, SelectorConfig(), {"red_striker@v1": "striker"}, 6)
    assert counts["blue_striker"].borrowed_trajs == 1


def test_can_borrow_needs_a_second_policy_of_a_kind_or_the_leagues_snapshots():
    one_each = {"attacker": "attacker", "defender": "defender"}
    assert not can_borrow(one_each, False, SelectorConfig())
    assert can_borrow(one_each, True, SelectorConfig())
    assert not can_borrow(one_each, True, SelectorConfig(donors="concurrent"))
    assert can_borrow(KINDS, False, SelectorConfig(donors="concurrent"))  # two strikers
    assert not can_borrow(KINDS, True, SelectorConfig(enabled=False))
    # as select() has it: one policy per kind and no snapshot, nothing is borrowed
    _, counts = select(_aged_round(), {"blue_striker": "striker"}, SelectorConfig(), {}, 6)
    assert counts["blue_striker"].borrowed_trajs == 0


def test_own_weight_weighs_own_effective_steps_up_and_keeps_the_mean():
    chosen, _ = select(_round(), KINDS, SelectorConfig(own_weight=3.0))
    items = chosen["blue_striker"]  # own: ep0 complete (4 steps), ep1 and ep2 plain (2, 3)
    assert [(s.label, s.borrowed) for s in items] == [
        ("complete", False),
        ("plain", False),
        ("plain", False),
        ("complete", True),
        ("auxiliary", True),
    ]
    ones = [np.ones(len(s.trajectory), np.float32) for s in items]
    ones[3] = np.full(3, 0.5, np.float32)  # a borrowed step's own weight (V-trace's rho)
    got = own_effective_weights(items, ones, 3.0)
    # own mass 3 * 4 + 2 + 3 = 17 over 9 own steps: a plain step 9 / 17, a complete one 27 / 17
    assert got[0] == pytest.approx(np.full(4, 27 / 17))
    assert np.concatenate(got[1:3]) == pytest.approx(np.full(5, 9 / 17))
    assert np.concatenate(got[:3]).mean() == pytest.approx(1.0)
    assert got[3] == pytest.approx(np.full(3, 0.5))  # borrowed: unchanged
    assert got[4] == pytest.approx(np.ones(6))
    same = own_effective_weights(items, ones, 1.0)
    assert all(np.array_equal(a, b) for a, b in zip(same, ones, strict=True))
