"""The autoscaler's rule, by hand: grow by what the free CPUs hold, never beyond what
the cluster holds, always within MIN:MAX."""

import pytest

from learner.service.autoscale import Autoscaler, parse_range, target_scenes


@pytest.mark.parametrize(
    "current, free, total, scene_cpus, lo, hi, want",
    [
        (1, 3.0, 4.0, 1.0, 1, 8, 4),  # 1 running + 3 free CPUs: 4
        (4, 0.0, 4.0, 1.0, 1, 8, 4),  # nothing free: keep what runs
        (4, 12.0, 16.0, 1.0, 1, 8, 8),  # 16 would fit: MAX caps at 8
        (2, 3.0, 8.0, 2.0, 1, 8, 3),  # 3 free CPUs hold one more 2-CPU worker
        (2, 1.9, 8.0, 2.0, 1, 8, 2),  # 1.9 free CPUs hold none
        (6, 0.0, 4.0, 1.0, 1, 8, 4),  # a node left: 4 CPUs hold 4, shrink to them
        (1, 0.0, 0.0, 1.0, 2, 8, 2),  # never under MIN, even on an empty cluster
        (9, 0.0, 16.0, 1.0, 1, 8, 8),  # over MAX (mpo scale): back to MAX
        (3, 0.3, 1.0, 0.1, 1, 8, 6),  # 0.3 free CPUs hold three 0.1-CPU workers
        (1, 0.0, 4.0, 0.0, 1, 5, 5),  # workers that take no CPU: MAX
        (1, -1.0, 4.0, 1.0, 1, 8, 1),  # a negative reading counts as nothing free
    ],
)
def test_target_scenes(current, free, total, scene_cpus, lo, hi, want):
    assert target_scenes(current, free, total, scene_cpus, lo, hi) == want


def test_decisions_wait_for_the_interval_and_the_placement():
    scaler = Autoscaler(1, 8, 1.0, interval=5.0, patience=30.0)
    assert scaler.due(0.0, placed=True)
    assert scaler.decide(0.0, 1, free_cpus=3.0, total_cpus=4.0) == 4
    assert not scaler.due(4.9, placed=True)  # the interval has not passed
    assert not scaler.due(10.0, placed=False)  # the 3 new workers are not placed yet
    assert scaler.due(10.0, placed=True)
    assert scaler.decide(10.0, 4, free_cpus=0.0, total_cpus=4.0) == 4
    # a worker that never gets a node holds the autoscaler back only `patience` seconds
    # after the last change (at t=0)
    assert scaler.due(30.0, placed=False)


@pytest.mark.parametrize("text, want", [("1:8", (1, 8)), ("3:3", (3, 3)), ("2:1_000", (2, 1000))])
def test_parse_range(text, want):
    assert parse_range(text) == want


@pytest.mark.parametrize("text", ["8:1", "0:4", "-1:4", "4", "a:b", "1:", ":3", "1:2:3", ""])
def test_parse_range_refuses(text):
    with pytest.raises(ValueError, match="MIN:MAX"):
        parse_range(text)
