"""Connect to a Ray cluster or start an embedded one: the one place that calls
``ray.init`` for the drivers, the parallel evaluation and the benchmarks."""

from __future__ import annotations

import os

import ray


def init_ray(address: str | None, num_cpus: int | None = None, dashboard: bool = True) -> bool:
    """Connect to ``address`` (or ``RAY_ADDRESS``) or start an embedded instance with
    ``num_cpus`` CPUs (default: all); True if we started it."""
    if ray.is_initialized():
        return False
    if address is None and os.environ.get("RAY_ADDRESS"):
        address = os.environ["RAY_ADDRESS"]
    if address:
        ray.init(address=address, log_to_driver=False)
        return False
    # workers import user env factories ("pkg.module:Env") from the driver's directory
    path = os.pathsep.join(p for p in (os.getcwd(), os.environ.get("PYTHONPATH", "")) if p)
    ray.init(
        num_cpus=num_cpus,
        include_dashboard=dashboard,
        log_to_driver=False,
        configure_logging=False,
        runtime_env={"env_vars": {"PYTHONPATH": path}},
    )
    return True
