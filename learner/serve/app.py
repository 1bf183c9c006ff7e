"""The Ray Serve application of ``mpo serve``: two deployments.

    Front     one replica, on the head node: the gRPC front (``learner.serve.front``),
              the token check, the health service, the observation checks; it
              forwards each checked batch through a deployment handle
    Policies  N replicas (``--replicas``) or Serve's autoscaling: the ONNX sessions
              (``learner.serve.policies.PolicySet``)

Why a front of our own and not Serve's built-in gRPC proxy (``gRPCOptions``): the
built-in proxy answers its own ``ray.serve.RayServeAPIService`` health calls, not
``grpc.health.v1``, cannot report NOT_SERVING while we drain, and hands a token
check to every replica; the front does these once, in one place, and the replicas
only run the models. The models travel as bytes in the application's arguments, so
the cluster's nodes need no copy of the export folder.

``build(args)`` is the application builder a Serve config file names
(``import_path: learner.serve.app:build``, the RayService example in
``deploy/kuberay/``).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
from ray import serve
from ray.serve.handle import DeploymentHandle

from learner.serve.front import ActFront
from learner.serve.policies import Bundle, Catalog, PolicySet, read_bundle
from learner.serve.tls import TlsPair, read_pair

APP_NAME = "mpo-policies"
DEFAULT_PORT = 50061


@serve.deployment(ray_actor_options={"num_cpus": 0.5}, max_ongoing_requests=32)
class Policies:
    """The exported actors, one onnxruntime session each."""

    def __init__(self, bundle: Bundle, threads: int = 1):
        self.policies = PolicySet(bundle, threads)

    def act(self, pid: str, batch: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.policies.run(pid, batch)


@serve.deployment(
    num_replicas=1,
    ray_actor_options={"num_cpus": 0, "resources": {"node:__internal_head__": 0.001}},
    graceful_shutdown_timeout_s=30,
)
class Front:
    """The gRPC server, started when the replica is; drained when Serve stops it."""

    def __init__(
        self,
        policies: DeploymentHandle,
        metadata: dict[str, dict[str, Any]],
        token: str,
        host: str,
        port: int,
        linger: float,
        tls: TlsPair | None = None,
    ):
        self._policies = policies
        self._linger = linger
        self.front = ActFront(Catalog(metadata), self._act, token, host, port, tls=tls).start()

    def _act(self, pid: str, batch: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self._policies.act.remote(pid, batch).result()

    def port(self) -> int:
        return self.front.port

    def check_health(self) -> None:
        if self.front.wait(0):
            raise RuntimeError("the gRPC front has stopped")

    def __del__(self):  # Serve's graceful shutdown of the replica
        self.front.drain(linger=self._linger)


def application(
    bundle: Bundle,
    token: str,
    host: str = "127.0.0.1",
    port: int = DEFAULT_PORT,
    replicas: int = 1,
    autoscaling: dict[str, Any] | None = None,
    threads: int = 1,
    linger: float = 2.0,
    tls: TlsPair | None = None,
):
    """The bound application; ``autoscaling`` (Serve's ``autoscaling_config``) wins
    over ``replicas``; ``tls``: the front serves TLS with this pair."""
    scale = {"autoscaling_config": autoscaling} if autoscaling else {"num_replicas": replicas}
    policies = Policies.options(**scale).bind(bundle, threads)
    return Front.bind(policies, bundle.metadata, token, host, port, linger, tls)


def build(args: dict[str, Any]):
    """Serve's application builder: ``export_dir``, ``token_file`` (or the env var
    ``MPO_SERVE_TOKEN``), ``host``, ``port``, ``replicas``, ``autoscaling_config``, and
    ``tls_cert_file`` with ``tls_key_file`` for a TLS front."""
    folder = Path(args["export_dir"])
    if bool(args.get("tls_cert_file")) != bool(args.get("tls_key_file")):
        raise ValueError("mpo serve: TLS needs both tls_cert_file and tls_key_file")
    tls = (
        read_pair(Path(args["tls_cert_file"]), Path(args["tls_key_file"]))
        if args.get("tls_cert_file")
        else None
    )
    if "token_file" in args:
        token = Path(args["token_file"]).read_text().strip()
    else:
        token = os.environ["MPO_SERVE_TOKEN"]
    return application(
        read_bundle(folder),
        token,
        host=args.get("host", "0.0.0.0"),
        port=int(args.get("port", DEFAULT_PORT)),
        replicas=int(args.get("replicas", 1)),
        autoscaling=args.get("autoscaling_config"),
        threads=int(args.get("threads", 1)),
        tls=tls,
    )


def deploy(app, blocking: bool = False) -> int:
    """Run ``app`` on the connected Ray (no HTTP proxy: the front is the way in);
    returns the port the gRPC front bound."""
    serve.start(proxy_location="Disabled")
    handle = serve.run(app, name=APP_NAME, route_prefix=None, blocking=blocking)
    return int(handle.port.remote().result())


def undeploy() -> None:
    """Delete the application: Serve stops the front (it drains) and the replicas."""
    serve.delete(APP_NAME)
