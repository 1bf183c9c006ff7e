"""The learner's standard gRPC health service (``grpc.health.v1.Health``, as
``grpc_health_probe`` and Kubernetes' ``grpc`` probes ask it): ``SERVING`` while the
learner takes episodes, ``NOT_SERVING`` once it drains, i.e. once its run is done (the
budget or the time limit reached, or ``LearnerCore.stop()``) or its server stops. It answers
for the whole server (service ``""``) and for ``mpo.v1.Learner``, without a token
(``learner.service.access``); a drained learner does not serve again.
"""

from __future__ import annotations

import threading
from concurrent import futures

import grpc
from grpc_health.v1 import health, health_pb2, health_pb2_grpc

from learner.contract.client import LEARNER_SERVICE

SERVING = health_pb2.HealthCheckResponse.SERVING
NOT_SERVING = health_pb2.HealthCheckResponse.NOT_SERVING


class LearnerHealth:
    """The health servicer of one learner server, and a thread that drains it when the
    core's run is done."""

    def __init__(self, core, poll: float = 0.5):
        self.servicer = health.HealthServicer(
            experimental_non_blocking=True,
            experimental_thread_pool=futures.ThreadPoolExecutor(1, thread_name_prefix="health"),
        )
        for service in ("", LEARNER_SERVICE):
            self.servicer.set(service, SERVING)
        self._drained = threading.Event()
        self._watch = threading.Thread(
            target=self._drain_when_done, args=(core, poll), daemon=True, name="health"
        )
        self._watch.start()

    def add_to(self, server: grpc.Server) -> None:
        health_pb2_grpc.add_HealthServicer_to_server(self.servicer, server)

    @property
    def serving(self) -> bool:
        return not self._drained.is_set()

    def drain(self) -> None:
        """``NOT_SERVING`` from now on, for every service of the server."""
        self._drained.set()
        self.servicer.enter_graceful_shutdown()

    def _drain_when_done(self, core, poll: float) -> None:
        have = -1
        while not self._drained.is_set():
            # returns at once when a version is published, the last one (done) included
            version, _, done, _ = core.wait_weights(have, poll)
            if done or core.done:
                self.drain()
                return
            have = version
