import pytest

from learner.algo.schedule import BudgetSchedule


def test_linear_from_one_to_zero_over_the_budget():
    s = BudgetSchedule(1000)
    assert [s.fraction(x) for x in (0, 250, 1000, 1500)] == [1.0, 0.75, 0.0, 0.0]
    assert s.progress(250) == pytest.approx(0.25)


def test_a_larger_budget_on_resume_continues_the_fraction():
    s = BudgetSchedule(4_000_000)
    at = s.fraction(3_960_000)  # 0.01 left
    r = BudgetSchedule.from_state(s.state_dict(), 3_960_000, 10_000_000)
    assert r.fraction(3_960_000) == pytest.approx(at)  # no jump back up (was 0.604)
    assert r.fraction(6_980_000) == pytest.approx(at / 2)
    assert r.fraction(10_000_000) == 0.0


def test_same_budget_on_resume_is_the_same_schedule():
    s = BudgetSchedule(1000, 200, 0.5)
    assert BudgetSchedule.from_state(s.state_dict(), 600, 1000) == s
