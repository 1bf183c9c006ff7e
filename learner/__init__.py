"""The learner side of MPO, in packages that import one way (``pyproject.toml``'s
import-linter contracts, checked by the test suite):

- ``learner.contract``: what scenes and learner share: trajectory columns and types, the
  numpy actor, the policy mapping, the problem description, the run config, the scene
  runner that plays one episode, the wire codec and the gRPC client;
- ``learner.algo``: the math: networks, GAE, the PPO loss, PPO, the selector, MADDPG,
  the league (plain torch and numpy; no Ray, no gRPC);
- ``learner.service``: the learner service: core, validation at the door, gRPC server,
  Ray actor and metrics, run directory, autoscaler;
- ``learner.eval``: matchups, Wilson intervals, parallel evaluation, cross-play, plots;
- ``learner.app``: the composition root: the serial and the distributed driver and the
  ``mpo`` command line; the only package that imports ``scene_workers``.
"""

__version__ = "0.2.0"  # the one version of the package: pyproject.toml reads it
