"""The learner's gRPC service: a thin shell around ``LearnerCore``.

Every call must carry ``authorization: Bearer <token>``: the scene token for the scene
calls and the status, the operator token for the control calls (``learner.service.access``);
the standard health service (``learner.service.health``) needs none. The server binds to
127.0.0.1 unless told otherwise and serves TLS when given a certificate. The weights
stream sends the bytes the core serialised once per version; on a stream that follows
credits, each version is those bytes and then the stream's own ``Weights { credit }``:
protobuf parses concatenated messages as one, merged (the later fields win), so the
shared bytes need no copy per stream.

A refused push ends its call with one status, and its reason is counted
(``rejected_by_reason``) and starts the status details (``"reason: ..."``):

- ``UNAUTHENTICATED``: missing or wrong token (``unauthenticated``);
- ``PERMISSION_DENIED``: the scene token on a control call, ``Scale`` or ``Checkpoint``
  (``permission_denied``);
- ``RESOURCE_EXHAUSTED``: an episode over ``max_episode_bytes`` (``too_large``); a message
  over gRPC's own cap (twice that, plus 1 MiB; a batch of episodes counts whole) is refused
  by gRPC before it reaches us, uncounted;
- ``INVALID_ARGUMENT``: bytes that are no ``Episode``, ``EpisodeBatch`` or ``EpisodeBlock``
  (``undecodable``), arrays that do not decode (``learner.contract.wire``,
  ``learner.contract.blocks``) or an episode that does not fit the run
  (``learner.service.validate``).
"""

from __future__ import annotations

import logging
from concurrent import futures

import grpc

from learner.contract.blocks import decode_block, parse_block
from learner.contract.client import LEARNER_SERVICE
from learner.contract.episode import Episode
from learner.contract.wire import WireError, decode_episode, parse_batch, parse_episode
from learner.service.access import Access
from learner.service.core import LearnerCore
from learner.service.health import LearnerHealth
from learner.service.validate import Rejected, finite
from protos import mpo_pb2 as pb

log = logging.getLogger(__name__)
SERVICE = LEARNER_SERVICE


class LearnerServicer:
    def __init__(self, core: LearnerCore, max_episode_bytes: int, on_scale=None):
        self.core = core
        self.max_episode_bytes = max_episode_bytes
        self.on_scale = on_scale

    def PushEpisodes(self, request_iterator, context):
        """Each request is the serialised bytes of an ``Episode``: parsed here, so that bytes
        that are no message are refused and counted like any other malformed episode."""
        counts = {"accepted": 0, "stale": 0, "overflow": 0}
        for data in request_iterator:
            self._push_one(data, context, counts)
        return pb.PushSummary(**counts)

    def PushEpisodeBatches(self, request_iterator, context):
        """Each request is the serialised bytes of an ``EpisodeBatch``: its episodes are
        taken in order, each exactly as ``PushEpisodes`` takes one (the same checks, counts
        and refusals); bytes that are no batch are refused as ``undecodable``."""
        counts = {"accepted": 0, "stale": 0, "overflow": 0}
        for data in request_iterator:
            try:
                batch = parse_batch(data)
            except WireError as err:
                self.core.count_reject(err.reason)
                context.abort(grpc.StatusCode.INVALID_ARGUMENT, f"{err.reason}: {err}")
            items = self._decode_all(batch.episodes)
            if items is None:  # something in it is refused: one by one, to say what and where
                for episode in batch.episodes:
                    self._push_one(episode, context, counts)
                continue
            try:
                results = self.core.ingest_batch(items, values_checked=True)
            except Rejected as err:
                context.abort(grpc.StatusCode.INVALID_ARGUMENT, f"{err.reason}: {err}")
            for result in results:
                if result in counts:
                    counts[result] += 1
        return pb.PushSummary(**counts)

    def PushEpisodeBlocks(self, request_iterator, context):
        """Each request is the serialised bytes of an ``EpisodeBlock``: its episodes are
        taken in order, each as ``PushEpisodes`` takes one (the same checks, counts and
        refusals; an episode's size is the bytes of its columns); bytes that are no block,
        or a block whose buffers do not decode, are refused whole."""
        counts = {"accepted": 0, "stale": 0, "overflow": 0}
        for data in request_iterator:
            try:
                block = decode_block(parse_block(data))
            except WireError as err:
                self.core.count_reject(err.reason)
                context.abort(grpc.StatusCode.INVALID_ARGUMENT, f"{err.reason}: {err}")
            large = [i for i, size in enumerate(block.sizes) if size > self.max_episode_bytes]
            try:
                if large:  # those before the first too large, then its refusal
                    results = self.core.ingest_batch(block.items[: large[0]])
                else:
                    results = self.core.ingest_block(block)
            except Rejected as err:
                context.abort(grpc.StatusCode.INVALID_ARGUMENT, f"{err.reason}: {err}")
            for result in results:
                if result in counts:
                    counts[result] += 1
            if large:
                self.core.count_reject("too_large")
                size = block.sizes[large[0]]
                context.abort(
                    grpc.StatusCode.RESOURCE_EXHAUSTED,
                    f"too_large: episode {large[0]} of the block holds {size} bytes, over "
                    f"{self.max_episode_bytes}",
                )
        return pb.PushSummary(**counts)

    def _decode_all(self, episodes) -> list[tuple[Episode, str, int]] | None:
        """A batch's episodes decoded, with their float columns found finite in one pass;
        ``None`` if any is too large, does not decode or holds a value that is not finite
        (``_push_one`` then takes them in turn, and refuses the first bad one)."""
        items, floats = [], []
        for data in episodes:
            if len(data) > self.max_episode_bytes:
                return None
            try:
                msg = parse_episode(data)
                items.append((decode_episode(msg, floats), msg.incarnation, msg.episode_index))
            except WireError:
                return None
        if not finite(floats):
            return None
        return items

    def _push_one(self, data: bytes, context, counts: dict[str, int]) -> None:
        """Check, decode and ingest one episode's bytes, counting its result in
        ``counts``; a refusal is counted and ends the call (``context.abort`` raises)."""
        if len(data) > self.max_episode_bytes:
            self.core.count_reject("too_large")
            context.abort(
                grpc.StatusCode.RESOURCE_EXHAUSTED,
                f"too_large: episode of {len(data)} bytes exceeds {self.max_episode_bytes}",
            )
        try:
            msg = parse_episode(data)
            ep = decode_episode(msg)
        except WireError as err:
            self.core.count_reject(err.reason)
            context.abort(grpc.StatusCode.INVALID_ARGUMENT, f"{err.reason}: {err}")
        try:
            result = self.core.ingest(ep, msg.incarnation, msg.episode_index)
        except Rejected as err:
            context.abort(grpc.StatusCode.INVALID_ARGUMENT, f"{err.reason}: {err}")
        if result in counts:
            counts[result] += 1

    def StreamWeights(self, request, context):
        """Yields serialised ``Weights`` (bytes): the current version, then each new one, and
        a ``buffer_full`` notice (no actors) once per version when the buffer fills; with
        ``credits``, instead of those notices, the stream's credit with each version and a
        credit notice (no actors) whenever it grows."""
        if request.credits and request.worker_id:
            yield from self._credit_stream(request, context)
            return
        have, full_told = request.have_version, True
        while context.is_active():
            version, data, done, full = self.core.wait_weights(have, 1.0, full_told)
            if version > have or done:
                yield data
                have, full_told = version, False
                if done:
                    return
            elif full and not full_told:
                yield pb.Weights(version=version, buffer_full=True).SerializeToString()
                full_told = True

    def _credit_stream(self, request, context):
        worker_id, have, told = request.worker_id, request.have_version, -1
        ticket = self.core.join_credits(worker_id)
        context.add_callback(lambda: self.core.leave_credits(worker_id, ticket))
        try:
            while context.is_active():
                version, data, done, until = self.core.wait_credit(worker_id, have, told, 1.0)
                credit = pb.Credit(until=until)
                if version > have or done:
                    yield data + pb.Weights(credit=credit).SerializeToString()
                    have, told = version, until
                    if done:
                        return
                elif until > told:
                    yield pb.Weights(version=version, credit=credit).SerializeToString()
                    told = until
        finally:
            self.core.leave_credits(worker_id, ticket)

    def GetStatus(self, request, context):
        return status_message(self.core.status())

    def Scale(self, request, context):
        if request.scenes < 0:
            context.abort(grpc.StatusCode.INVALID_ARGUMENT, "scenes must be >= 0")
        self.core.target_scenes = request.scenes
        if self.on_scale is not None:
            self.on_scale(request.scenes)
        return pb.ScaleReply(target_scenes=request.scenes)

    def Checkpoint(self, request, context):
        path = self.core.checkpoint()
        return pb.CheckpointReply(path=str(path), version=self.core.algo.version)


def status_message(s: dict) -> pb.Status:
    msg = pb.Status(
        version=s["version"],
        env_steps=s["env_steps"],
        trained_env_steps=s["trained_env_steps"],
        budget=s["budget"],
        episodes_received=s["episodes_received"],
        episodes_trained=s["episodes_trained"],
        episodes_stale=s["episodes_stale"],
        episodes_rejected=s["episodes_rejected"],
        episodes_buffered=s["episodes_buffered"],
        episodes_training=s["episodes_training"],
        episodes_lost=s["episodes_lost"],
        steps_per_second=s["steps_per_second"],
        done=s["done"],
        run_dir=s["run_dir"],
        mean_policy_lag=s["mean_policy_lag"],
        target_scenes=s["target_scenes"],
        episodes_abandoned=s["episodes_abandoned"],
        episodes_duplicate=s["episodes_duplicate"],
        episodes_overflow=s["episodes_overflow"],
        env_steps_stale=s["env_steps_stale"],
        env_steps_overflow=s["env_steps_overflow"],
    )
    msg.rejected_by_reason.update(s["rejected_by_reason"])
    msg.policy_return.update(s["policy_return"])
    msg.policy_success.update(s["policy_success"])
    failed = s.get("failed_workers", {})
    for worker_id, w in s["workers"].items():
        f = failed.get(worker_id, {})
        msg.workers.add(
            worker_id=worker_id,
            episodes=w["episodes"],
            next_episode_index=w["next_episode_index"],
            restarts=max(w["restarts"], f.get("restarts", 0)),
            last_seen_seconds_ago=w["last_seen_seconds_ago"],
            removed=w["removed"],
            failed=f.get("error", ""),
            credit=w.get("credit", 0),
            credit_waits=w.get("credit_waits", 0),
            credit_wait_seconds=w.get("credit_wait_seconds", 0.0),
        )
    for worker_id, f in failed.items():  # failed before it ever pushed an episode
        if worker_id not in s["workers"]:
            msg.workers.add(worker_id=worker_id, restarts=f["restarts"], failed=f["error"])
    for r in s["removed"]:
        msg.removed.add(**r)
    for name, where in s["placement"].items():
        msg.placement[name].CopyFrom(pb.Placement(**where))
    msg.ratings.update(s.get("ratings", {}))
    msg.credits.CopyFrom(pb.Credits(**s["credits"]))
    return msg


def _handlers(servicer: LearnerServicer) -> grpc.GenericRpcHandler:
    ser = pb.PushSummary.SerializeToString
    return grpc.method_handlers_generic_handler(
        SERVICE,
        {
            # no request deserializer: the servicer parses the bytes and counts a failure
            "PushEpisodes": grpc.stream_unary_rpc_method_handler(servicer.PushEpisodes, None, ser),
            "PushEpisodeBatches": grpc.stream_unary_rpc_method_handler(
                servicer.PushEpisodeBatches, None, ser
            ),
            "PushEpisodeBlocks": grpc.stream_unary_rpc_method_handler(
                servicer.PushEpisodeBlocks, None, ser
            ),
            # identity serializer: the core already holds the bytes of each version
            "StreamWeights": grpc.unary_stream_rpc_method_handler(
                servicer.StreamWeights, pb.WeightsRequest.FromString, lambda b: b
            ),
            "GetStatus": grpc.unary_unary_rpc_method_handler(
                servicer.GetStatus, pb.StatusRequest.FromString, pb.Status.SerializeToString
            ),
            "Scale": grpc.unary_unary_rpc_method_handler(
                servicer.Scale, pb.ScaleRequest.FromString, pb.ScaleReply.SerializeToString
            ),
            "Checkpoint": grpc.unary_unary_rpc_method_handler(
                servicer.Checkpoint,
                pb.CheckpointRequest.FromString,
                pb.CheckpointReply.SerializeToString,
            ),
        },
    )


class LearnerServer:
    """The started gRPC server and its health service: ``stop()`` drains it first
    (``NOT_SERVING``), then stops the server; everything else is the ``grpc.Server``'s."""

    def __init__(self, server: grpc.Server, health: LearnerHealth):
        self.server, self.health = server, health

    def drain(self) -> None:
        self.health.drain()

    def stop(self, grace: float | None = None):
        self.health.drain()
        return self.server.stop(grace)

    def __getattr__(self, name: str):
        return getattr(self.server, name)


def serve(
    core: LearnerCore,
    token: str,
    host: str = "127.0.0.1",
    port: int = 0,
    max_episode_bytes: int = 32 << 20,
    tls_cert: str = "",
    tls_key: str = "",
    max_workers: int = 1028,
    on_scale=None,
    operator_token: str = "",
) -> tuple[LearnerServer, int]:
    """Start the gRPC server; returns it and the bound port. ``token`` is the scene token,
    ``operator_token`` the one of the control calls (none: nobody may make them);
    ``max_workers`` threads (made as calls need them) serve at most ``max_workers - 4``
    calls at once (``runtime.max_calls`` + 4 in a run)."""
    access = Access(token, operator_token, core)
    servicer = LearnerServicer(core, max_episode_bytes, on_scale)
    options = [
        # grpc's own hard cap sits above ours, so that we can count the refusal
        ("grpc.max_receive_message_length", 2 * max_episode_bytes + (1 << 20)),
        ("grpc.max_send_message_length", 256 << 20),
    ]
    server = grpc.server(
        futures.ThreadPoolExecutor(max_workers=max_workers, thread_name_prefix="learner-rpc"),
        interceptors=[access],
        options=options,
        maximum_concurrent_rpcs=max_workers - 4,
    )
    server.add_generic_rpc_handlers((_handlers(servicer),))
    health = LearnerHealth(core)
    health.add_to(server)
    address = f"{host}:{port}"
    if tls_cert:
        with open(tls_cert, "rb") as c, open(tls_key, "rb") as k:
            creds = grpc.ssl_server_credentials([(k.read(), c.read())])
        bound = server.add_secure_port(address, creds)
    else:
        bound = server.add_insecure_port(address)
    if bound == 0:
        health.drain()
        raise OSError(f"learner: cannot bind {address}")
    server.start()
    return LearnerServer(server, health), bound
