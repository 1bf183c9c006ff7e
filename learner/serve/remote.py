"""A client of ``mpo serve``: the generated stubs plus the run token, and an actor
that acts through ``Act`` where the evaluation would use a ``NumpyActor``."""

from __future__ import annotations

import numpy as np
from grpc_health.v1 import health_pb2, health_pb2_grpc

from learner.contract.client import AUTH_HEADER, channel
from learner.contract.wire import from_tensor, to_tensor
from protos import serve_pb2 as spb
from protos import serve_pb2_grpc


class PolicyClient:
    """``tls_ca``: the PEM file of the certificate (or CA) to trust, for a front that serves
    TLS (``mpo serve --tls-cert``, or the ``tls/cert.pem`` of ``--tls-self-signed``)."""

    def __init__(self, address: str, token: str, tls_ca: str = ""):
        self.channel = channel(address, str(tls_ca) if tls_ca else "")
        self.stub = serve_pb2_grpc.PolicyStub(self.channel)
        self.health = health_pb2_grpc.HealthStub(self.channel)
        self.metadata = ((AUTH_HEADER, f"Bearer {token}"),)

    def act(
        self, policy: str, obs: np.ndarray, timeout: float = 10.0
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(action, dist)`` for one observation or a batch (float32)."""
        req = spb.ActRequest(policy=policy, obs=to_tensor(np.asarray(obs, np.float32)))
        reply = self.stub.Act(req, metadata=self.metadata, timeout=timeout)
        return from_tensor(reply.action, "action"), from_tensor(reply.dist, "dist")

    def status(self, service: str = "", timeout: float = 5.0) -> str:
        """The health status name: ``SERVING``, ``NOT_SERVING``, ..."""
        reply = self.health.Check(health_pb2.HealthCheckRequest(service=service), timeout=timeout)
        return health_pb2.HealthCheckResponse.ServingStatus.Name(reply.status)

    def close(self) -> None:
        self.channel.close()


class RemoteActor:
    """``NumpyActor.act`` answered by the server: deterministic actions only."""

    def __init__(self, client: PolicyClient, policy: str):
        self.client = client
        self.policy = policy

    def act(self, obs: np.ndarray, rng, deterministic: bool = True):
        if not deterministic:
            raise ValueError("a served policy gives its deterministic action only")
        action, _ = self.client.act(self.policy, obs)
        logp_dim = 1 if action.ndim == 1 else action.shape[1]
        return action, np.zeros((action.shape[0], logp_dim), np.float32)
