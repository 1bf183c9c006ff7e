"""The budget schedule that anneals the learning rate: the fraction of the budget left,
falling linearly to 0 at the budget, and continued (not restarted) when a resumed run is
given a larger budget.

A run of 4M env steps resumed with ``--steps 10000000`` at 4M used to jump from a fraction
near 0 back to 0.6 (``1 - 4M / 10M``); here it goes on from near 0 down to 0 at 10M.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any


@dataclass
class BudgetSchedule:
    """``fraction(steps)``: ``start_fraction`` at ``start_steps``, linear to 0 at ``budget``."""

    budget: int
    start_steps: int = 0
    start_fraction: float = 1.0

    def fraction(self, steps: int) -> float:
        span = self.budget - self.start_steps
        if span <= 0:
            return 0.0
        return self.start_fraction * min(max(1.0 - (steps - self.start_steps) / span, 0.0), 1.0)

    def progress(self, steps: int) -> float:
        """``1 - fraction``: what ``Algorithm.update`` takes (lr = lr0 * (1 - progress))."""
        return 1.0 - self.fraction(steps)

    def resumed(self, steps: int, budget: int) -> BudgetSchedule:
        """The schedule of a run resumed at ``steps`` with ``budget``: unchanged for the
        same budget, else continuing from the current fraction down to 0 at ``budget``."""
        if budget == self.budget:
            return self
        return BudgetSchedule(budget, steps, self.fraction(steps))

    def state_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_state(cls, state: dict[str, Any] | None, steps: int, budget: int) -> BudgetSchedule:
        """The schedule saved in a checkpoint, resumed; a checkpoint without one (written
        before schedules were saved) had ``steps / budget`` as its progress."""
        if state is None:
            return cls(budget)
        return cls(**state).resumed(steps, budget)
