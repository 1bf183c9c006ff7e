"""learner.eval.plots: the self-play panels of a run's learning curve draw a rolling mean as
the line, the raw values faint behind it, the window named in the legend."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.figure import Figure

from learner.eval.plots import plot_learning_curve, rolling_mean, smoothing_window


def test_rolling_mean_is_the_mean_of_the_last_window_values():
    assert rolling_mean([1.0, 2.0, 3.0, 4.0, 5.0], 2) == [1.0, 1.5, 2.5, 3.5, 4.5]
    assert rolling_mean([3.0, 0.0, 6.0, 3.0], 3) == [3.0, 1.5, 3.0, 3.0]
    assert rolling_mean([2.0, 4.0], 1) == [2.0, 4.0]
    assert rolling_mean([2.0, 4.0], 10) == [2.0, 3.0]


def test_the_window_is_a_twentieth_of_the_points():
    assert [smoothing_window(n) for n in (1, 39, 40, 100, 732)] == [1, 1, 2, 5, 36]


@pytest.fixture
def drawn(monkeypatch):
    """The figures ``plot_learning_curve`` saves, kept for a look at their lines."""
    figures: list[Figure] = []
    save = Figure.savefig

    def keep(fig, *args, **kwargs):
        figures.append(fig)
        return save(fig, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", keep)
    return figures


def test_the_self_play_panels_draw_the_rolling_mean_over_the_raw_values(tmp_path, drawn):
    rng = np.random.default_rng(0)
    n = 200  # a window of 10
    returns = list(rng.normal(5.0, 3.0, n))
    rates = [float(r) for r in rng.uniform(0.0, 1.0, n)]
    rows = [
        {
            "charts/env_steps": 4096 * (i + 1),
            "attacker/charts/episodic_return": returns[i],
            "attacker/charts/success_rate": rates[i] if i % 4 else None,  # none every 4th
        }
        for i in range(n)
    ]
    plot_learning_curve(rows, tmp_path / "curve.png")
    ax_return, ax_success = drawn[0].axes[:2]

    raw, smooth = ax_return.lines
    assert list(raw.get_ydata()) == returns
    assert raw.get_alpha() == 0.25 and raw.get_label().startswith("_")  # faint, unnamed
    assert smooth.get_alpha() is None and smooth.get_color() == raw.get_color()
    assert smooth.get_label() == "attacker, rolling mean of 10 updates"
    assert smooth.get_ydata()[9] == pytest.approx(np.mean(returns[:10]))
    assert smooth.get_ydata()[-1] == pytest.approx(np.mean(returns[-10:]))
    assert np.std(smooth.get_ydata()[10:]) < 0.5 * np.std(returns)  # far less noise

    raw, smooth = ax_success.lines
    kept = [100 * rates[i] for i in range(n) if i % 4]  # 150 values: a window of 7
    assert list(raw.get_xdata()) == [4096 * (i + 1) for i in range(n) if i % 4]
    assert smooth.get_label() == "attacker, rolling mean of 7 updates"
    assert smooth.get_ydata()[-1] == pytest.approx(np.mean(kept[-7:]))


def test_a_short_curve_is_drawn_as_it_is(tmp_path, drawn):
    rows = [
        {"charts/env_steps": 1000 * i, "agent/charts/episodic_return": float(i * i)}
        for i in range(1, 11)
    ]
    plot_learning_curve(rows, tmp_path / "short.png")
    (line,) = drawn[0].axes[0].lines
    assert list(line.get_ydata()) == [float(i * i) for i in range(1, 11)]
    assert line.get_label() == "agent"
