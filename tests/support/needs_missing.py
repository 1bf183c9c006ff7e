"""A gymnasium env whose code needs a package that is not installed (the CLI's one line
for a missing optional package, ``tests/envs/test_gym_scene.py``)."""

import mpo_test_package_not_installed  # noqa: F401

Env = None
