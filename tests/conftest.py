"""Shared fixtures: one local Ray instance for the whole test session."""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")


@pytest.fixture(scope="session")
def ray_session():
    import ray

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    path = os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH", "")) if p)
    ray.init(
        num_cpus=4,
        include_dashboard=True,
        log_to_driver=False,
        configure_logging=False,
        runtime_env={"env_vars": {"PYTHONPATH": path}},
    )
    yield ray
    ray.shutdown()


def pytest_terminal_summary(terminalreporter):
    """How many documented commands tests/test_documented_commands.py ran, and why not the rest."""
    import sys

    for module in list(sys.modules.values()):
        summary = getattr(module, "documented_commands_summary", None)
        if callable(summary) and getattr(module, "TALLY", None) is not None and module.TALLY.ran:
            for line in summary():
                terminalreporter.write_line(line)
            return
