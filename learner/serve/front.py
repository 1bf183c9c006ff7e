"""The gRPC front of ``mpo serve``: the ``mpo.v1.Policy`` service of
``protos/serve.proto`` and the standard ``grpc.health.v1`` health service.

A thin shell: the token check (``authorization: Bearer <token>``, as the learner's
service asks), decoding and checking the observation (``Catalog``), then one call to
``backend(policy_id, batch) -> (action, dist)``: a Ray Serve deployment handle in
``mpo serve``, a ``PolicySet`` in the tests. Health is SERVING while the front
answers and NOT_SERVING from the moment it starts draining; the health service needs
no token (Kubernetes probes carry none). Given a ``TlsPair`` (``learner.serve.tls``), the
front serves TLS only: a plain-TCP client gets no answer.

Status codes: UNAUTHENTICATED (missing or wrong token), INVALID_ARGUMENT (an
observation that is not float32, of the wrong shape, with a NaN or infinity, or
bytes that do not fit its dtype and shape), NOT_FOUND (no such policy), INTERNAL (the
backend failed). A draining front still answers ``Act`` during its linger; after
that gRPC itself answers UNAVAILABLE.
"""

from __future__ import annotations

import hmac
import json
import logging
import threading
from collections.abc import Callable
from concurrent import futures

import grpc
import numpy as np
from grpc_health.v1 import health, health_pb2, health_pb2_grpc

from learner.contract.client import AUTH_HEADER
from learner.contract.wire import WireError, from_tensor, to_tensor
from learner.serve.policies import BadRequest, Catalog
from learner.serve.tls import TlsPair
from protos import serve_pb2 as spb
from protos import serve_pb2_grpc

log = logging.getLogger(__name__)
SERVICE = "mpo.v1.Policy"
HEALTH_PREFIX = "/grpc.health.v1.Health/"

Backend = Callable[[str, np.ndarray], tuple[np.ndarray, np.ndarray]]


class _Auth(grpc.ServerInterceptor):
    """Refuse any call but the health service's without the token (UNAUTHENTICATED)."""

    def __init__(self, token: str):
        self._expected = f"Bearer {token}".encode()

        def deny(request, context):
            context.abort(grpc.StatusCode.UNAUTHENTICATED, "missing or wrong run token")

        self._deny = grpc.unary_unary_rpc_method_handler(deny)

    def intercept_service(self, continuation, details):
        if details.method.startswith(HEALTH_PREFIX):
            return continuation(details)
        meta = dict(details.invocation_metadata or ())
        given = str(meta.get(AUTH_HEADER, "")).encode()
        if hmac.compare_digest(given, self._expected):
            return continuation(details)
        return self._deny


class PolicyServicer(serve_pb2_grpc.PolicyServicer):
    def __init__(self, catalog: Catalog, backend: Backend):
        self.catalog = catalog
        self.backend = backend
        self.draining = False  # set by ActFront.drain; Act still answers meanwhile

    def Act(self, request: spb.ActRequest, context) -> spb.ActReply:
        try:
            obs = from_tensor(request.obs, "obs")
            pid = self.catalog.resolve(request.policy)
            batch = self.catalog.check(pid, obs)
        except WireError as err:
            context.abort(grpc.StatusCode.INVALID_ARGUMENT, f"{err.reason}: {err}")
        except BadRequest as err:
            context.abort(getattr(grpc.StatusCode, err.code), str(err))
        try:
            action, dist = self.backend(pid, batch)
        except Exception as err:  # the backend's failure is the server's, not the caller's
            log.exception("act: backend failed for %s", pid)
            context.abort(grpc.StatusCode.INTERNAL, f"backend: {type(err).__name__}: {err}")
        if obs.ndim == 1:
            action, dist = action[0], dist[0]
        return spb.ActReply(
            policy_id=pid,
            weights_version=self.catalog.version(pid),
            action=to_tensor(action),
            dist=to_tensor(dist),
        )

    def ListPolicies(self, request, context) -> spb.PolicyList:
        return spb.PolicyList(
            policies=[
                spb.PolicyInfo(policy_id=pid, kind=m["kind"], metadata_json=json.dumps(m))
                for pid, m in self.catalog.metadata.items()
            ]
        )


class ActFront:
    """The running front: a gRPC server with the policy and health services."""

    def __init__(
        self,
        catalog: Catalog,
        backend: Backend,
        token: str,
        host: str = "127.0.0.1",
        port: int = 0,
        max_workers: int = 16,
        tls: TlsPair | None = None,
    ):
        self.servicer = PolicyServicer(catalog, backend)
        self.health = health.HealthServicer()
        self.server = grpc.server(
            futures.ThreadPoolExecutor(max_workers=max_workers, thread_name_prefix="act-rpc"),
            interceptors=[_Auth(token)],
            options=[("grpc.max_receive_message_length", 64 << 20)],
        )
        serve_pb2_grpc.add_PolicyServicer_to_server(self.servicer, self.server)
        health_pb2_grpc.add_HealthServicer_to_server(self.health, self.server)
        if tls is None:
            self.port = self.server.add_insecure_port(f"{host}:{port}")
        else:
            creds = grpc.ssl_server_credentials([(tls.key, tls.cert)])
            self.port = self.server.add_secure_port(f"{host}:{port}", creds)
        self.tls = tls is not None
        if self.port == 0:
            raise OSError(f"mpo serve: cannot bind {host}:{port}")
        self._stopped = threading.Event()

    def start(self) -> ActFront:
        self.server.start()
        self._set(health_pb2.HealthCheckResponse.SERVING)
        return self

    def _set(self, status) -> None:
        for name in ("", SERVICE):
            self.health.set(name, status)

    def drain(self, linger: float = 2.0, grace: float = 5.0) -> None:
        """Health NOT_SERVING at once (probes take the server out of rotation) while
        ``Act`` keeps answering for ``linger`` seconds; then no new calls, and the
        calls in flight get ``grace`` seconds before the server stops."""
        if self._stopped.is_set():
            return
        self.servicer.draining = True
        self.health.enter_graceful_shutdown()  # every service NOT_SERVING, for good
        self._stopped.wait(linger)
        self.server.stop(grace).wait()
        self._stopped.set()

    def wait(self, timeout: float | None = None) -> bool:
        return self._stopped.wait(timeout)
