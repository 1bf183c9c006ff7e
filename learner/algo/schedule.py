"""The budget schedule that anneals the learning rate: the fraction of the budget left,
falling linearly to 0 at the budget, and continued (not restarted) when a resumed run is
given a larger budget.

A run of 4M env steps resumed with ``--steps 10000000`` at 4M used to jump from a fraction
near 0 back to 0.6 (``1 - 4M / 10M``); here it goes on from near 0 down to 0 at 10M.

A run with a time limit (``--time-limit``) has two budgets, env steps and seconds of
training; ``TrainSchedule`` follows whichever runs out first, so a one-hour run with a
large step budget still anneals to 0 at the hour instead of stopping at lr0 * 0.9.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any


@dataclass
class BudgetSchedule:
    """``fraction(used)``: ``start_fraction`` at ``start_steps``, linear to 0 at ``budget``
    (env steps, or seconds for the time budget)."""

    budget: float
    start_steps: float = 0
    start_fraction: float = 1.0

    def fraction(self, steps: float) -> float:
        span = self.budget - self.start_steps
        if span <= 0:
            return 0.0
        return self.start_fraction * min(max(1.0 - (steps - self.start_steps) / span, 0.0), 1.0)

    def progress(self, steps: float) -> float:
        """``1 - fraction``: what ``Algorithm.update`` takes (lr = lr0 * (1 - progress))."""
        return 1.0 - self.fraction(steps)

    def resumed(self, steps: float, budget: float) -> BudgetSchedule:
        """The schedule of a run resumed at ``steps`` with ``budget``: unchanged for the
        same budget, else continuing from the current fraction down to 0 at ``budget``."""
        if budget == self.budget:
            return self
        return BudgetSchedule(budget, steps, self.fraction(steps))

    def state_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_state(
        cls, state: dict[str, Any] | None, steps: float, budget: float
    ) -> BudgetSchedule:
        """The schedule saved in a checkpoint, resumed; a checkpoint without one (written
        before schedules were saved) had ``steps / budget`` as its progress."""
        if state is None:
            return cls(budget)
        return cls(**state).resumed(steps, budget)


@dataclass
class TrainSchedule:
    """The env-step budget and, with a time limit, the budget of training seconds: the
    fraction left is the smaller of the two (a run stops at whichever ends first)."""

    steps: BudgetSchedule
    seconds: BudgetSchedule | None = None

    @classmethod
    def new(cls, steps: int, time_limit: float) -> TrainSchedule:
        return cls(BudgetSchedule(steps), BudgetSchedule(time_limit) if time_limit > 0 else None)

    def fraction(self, steps: float, seconds: float) -> float:
        left = self.steps.fraction(steps)
        if self.seconds is not None:
            left = min(left, self.seconds.fraction(seconds))
        return left

    def progress(self, steps: float, seconds: float) -> float:
        return 1.0 - self.fraction(steps, seconds)

    def state_dict(self) -> dict[str, Any]:
        seconds = self.seconds.state_dict() if self.seconds is not None else None
        return {"steps": self.steps.state_dict(), "seconds": seconds}

    @classmethod
    def from_state(
        cls, state: dict[str, Any] | None, steps: int, seconds: float, budget: int, limit: float
    ) -> TrainSchedule:
        """Resumed at ``steps`` env steps and ``seconds`` of training with the new budgets;
        each part continues from where it was (a checkpoint from before the time budget
        holds the step schedule alone)."""
        if state is not None and "steps" not in state:  # a BudgetSchedule's state
            state = {"steps": state, "seconds": None}
        state = state or {}
        step_part = BudgetSchedule.from_state(state.get("steps"), steps, budget)
        if limit <= 0:
            return cls(step_part)
        time_state = state.get("seconds")
        if time_state is None:  # no time limit before: the seconds so far count from 1
            return cls(step_part, BudgetSchedule(limit, seconds, 1.0))
        return cls(step_part, BudgetSchedule.from_state(time_state, seconds, limit))
