"""A client of the learner service: the generated stub plus the run token on
every call. Used by scene workers, ``mpo status`` / ``mpo scale`` and tests."""

from __future__ import annotations

import grpc

from protos import mpo_pb2 as pb
from protos import mpo_pb2_grpc

AUTH_HEADER = "authorization"  # metadata key of the run token: ``Bearer <token>``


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
        self.metadata = ((AUTH_HEADER, f"Bearer {token}"),)

    def push(self, episodes, timeout: float | None = None) -> pb.PushSummary:
        """Stream ``episodes`` (an iterable of ``pb.Episode``) in one call."""
        return self.stub.PushEpisodes(iter(episodes), metadata=self.metadata, timeout=timeout)

    def push_future(self, episodes):
        return self.stub.PushEpisodes.future(iter(episodes), metadata=self.metadata)

    def weights(self, worker_id: str, have_version: int = -1):
        """The weights stream: an iterator of ``pb.Weights`` (cancel() to stop)."""
        req = pb.WeightsRequest(worker_id=worker_id, have_version=have_version)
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
