"""A client of the learner service: the generated stub plus a run token on every
call (the scene token, or the operator token for the control calls), and the standard
health check. Used by scene workers, ``mpo status`` / ``mpo scale`` and tests."""

from __future__ import annotations

import time
from collections.abc import Callable

import grpc
from grpc_health.v1 import health_pb2, health_pb2_grpc

from protos import mpo_pb2 as pb
from protos import mpo_pb2_grpc

AUTH_HEADER = "authorization"  # metadata key of the run token: ``Bearer <token>``
LEARNER_SERVICE = "mpo.v1.Learner"  # the package and service of protos/mpo.proto
# in a run directory, mode 0600: the scene token (pushes episodes, streams weights, reads
# the status) and the operator token (every call, the control calls Scale and Checkpoint too)
TOKEN_FILE = "token"
OPERATOR_TOKEN_FILE = "operator_token"
ADDRESS_FILE = "learner_address"  # host:port of the running learner, for mpo status / scale


class LearnerUnavailable(RuntimeError):
    """The learner's health service said neither SERVING nor NOT_SERVING in time."""


def channel(address: str, tls_ca: str = "") -> grpc.Channel:
    options = [
        ("grpc.max_receive_message_length", 256 << 20),
        ("grpc.max_send_message_length", 256 << 20),
        ("grpc.keepalive_time_ms", 10_000),
        ("grpc.initial_reconnect_backoff_ms", 200),
        ("grpc.max_reconnect_backoff_ms", 2_000),
    ]
    if tls_ca:
        with open(tls_ca, "rb") as f:
            creds = grpc.ssl_channel_credentials(root_certificates=f.read())
        return grpc.secure_channel(address, creds, options=options)
    return grpc.insecure_channel(address, options=options)


class LearnerClient:
    def __init__(self, address: str, token: str, tls_ca: str = ""):
        self.address = address
        self.channel = channel(address, tls_ca)
        self.stub = mpo_pb2_grpc.LearnerStub(self.channel)
        self.health = health_pb2_grpc.HealthStub(self.channel)
        self.metadata = ((AUTH_HEADER, f"Bearer {token}"),)

    def wait_serving(self, timeout: float, stop: Callable[[], bool] | None = None) -> bool:
        """Wait for the learner's health service: True once it says SERVING; False if it
        says NOT_SERVING (it drains: its run is over, or it is stopping) or ``stop()``
        became true. Raises ``LearnerUnavailable``, naming the address and the last
        answer, when it said neither within ``timeout`` seconds."""
        deadline = time.monotonic() + timeout
        delay, last = 0.1, "no answer"
        request = health_pb2.HealthCheckRequest(service=LEARNER_SERVICE)
        while stop is None or not stop():
            left = deadline - time.monotonic()
            try:
                reply = self.health.Check(request, timeout=max(min(left, 5.0), 0.1))
                if reply.status == health_pb2.HealthCheckResponse.SERVING:
                    return True
                if reply.status == health_pb2.HealthCheckResponse.NOT_SERVING:
                    return False
                last = health_pb2.HealthCheckResponse.ServingStatus.Name(reply.status)
            except grpc.RpcError as err:
                last = f"{err.code().name}: {err.details()}"
            left = deadline - time.monotonic()
            if left <= 0:
                raise LearnerUnavailable(
                    f"the learner at {self.address} is not serving after {timeout:g} s "
                    f"(health check: {last})"
                )
            time.sleep(min(delay, left))
            delay = min(2 * delay, 0.5)
        return False

    def push(self, episodes, timeout: float | None = None) -> pb.PushSummary:
        """Stream ``episodes`` (an iterable of ``pb.Episode``) in one call."""
        return self.stub.PushEpisodes(iter(episodes), metadata=self.metadata, timeout=timeout)

    def push_future(self, episodes):
        return self.stub.PushEpisodes.future(iter(episodes), metadata=self.metadata)

    def push_batches(self, batches, timeout: float | None = None) -> pb.PushSummary:
        """Stream ``batches`` (an iterable of ``pb.EpisodeBatch``, each holding serialised
        episodes) in one call of ``PushEpisodeBatches``."""
        return self.stub.PushEpisodeBatches(iter(batches), metadata=self.metadata, timeout=timeout)

    def push_blocks(self, blocks, timeout: float | None = None) -> pb.PushSummary:
        """Stream ``blocks`` (an iterable of ``pb.EpisodeBlock``, ``blocks.encode_block``'s)
        in one call of ``PushEpisodeBlocks``."""
        return self.stub.PushEpisodeBlocks(iter(blocks), metadata=self.metadata, timeout=timeout)

    def weights(self, worker_id: str, have_version: int = -1, credits: bool = False):
        """The weights stream: an iterator of ``pb.Weights`` (cancel() to stop). With
        ``credits``, the learner promises this worker room (``Weights.credit``) and sends
        no ``buffer_full`` notices."""
        req = pb.WeightsRequest(worker_id=worker_id, have_version=have_version, credits=credits)
        return self.stub.StreamWeights(req, metadata=self.metadata)

    def status(self, timeout: float = 10.0) -> pb.Status:
        return self.stub.GetStatus(pb.StatusRequest(), metadata=self.metadata, timeout=timeout)

    def scale(self, scenes: int, timeout: float = 10.0) -> pb.ScaleReply:
        req = pb.ScaleRequest(scenes=scenes)
        return self.stub.Scale(req, metadata=self.metadata, timeout=timeout)

    def checkpoint(self, timeout: float = 60.0) -> pb.CheckpointReply:
        return self.stub.Checkpoint(pb.CheckpointRequest(), metadata=self.metadata, timeout=timeout)

    def close(self) -> None:
        self.channel.close()
