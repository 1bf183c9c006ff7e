import pytest

from learner.algo.schedule import BudgetSchedule, TrainSchedule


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


def test_a_time_limit_anneals_to_zero_at_the_limit_whatever_the_step_budget():
    s = TrainSchedule.new(50_000_000, 3600.0)
    assert s.fraction(0, 0.0) == 1.0
    assert s.fraction(4_000_000, 1800.0) == pytest.approx(0.5)  # steps alone: 0.92
    assert s.fraction(8_000_000, 3600.0) == 0.0
    assert s.fraction(40_000_000, 360.0) == pytest.approx(0.2)  # the steps run out first here
    assert TrainSchedule.new(1000, 0.0).fraction(250, 1e9) == pytest.approx(0.75)  # no limit


def test_a_time_limited_run_resumes_where_it_was():
    s = TrainSchedule.new(50_000_000, 3600.0)
    at = s.fraction(4_000_000, 1800.0)
    same = TrainSchedule.from_state(s.state_dict(), 4_000_000, 1800.0, 50_000_000, 3600.0)
    assert same == s
    longer = TrainSchedule.from_state(s.state_dict(), 4_000_000, 1800.0, 50_000_000, 7200.0)
    assert longer.fraction(4_000_000, 1800.0) == pytest.approx(at)  # no jump back up
    assert longer.fraction(6_000_000, 4500.0) == pytest.approx(at / 2)
    assert longer.fraction(8_000_000, 7200.0) == 0.0


def test_a_checkpoint_from_before_the_time_budget_resumes():
    old = BudgetSchedule(1000).state_dict()  # what checkpoints held before TrainSchedule
    r = TrainSchedule.from_state(old, 500, 10.0, 1000, 0.0)
    assert r.fraction(500, 10.0) == pytest.approx(0.5) and r.seconds is None
    timed = TrainSchedule.from_state(old, 500, 10.0, 1000, 110.0)
    assert timed.fraction(500, 10.0) == pytest.approx(0.5)
    assert timed.fraction(500, 60.0) == pytest.approx(0.5)  # time: 1 at 10 s, 0.5 at 60 s
    assert timed.fraction(600, 85.0) == pytest.approx(0.25)
