"""Who may make which call of the learner service: the run's two tokens.

- the scene token (``token`` in the run directory): the scene calls, ``PushEpisodes``,
  ``PushEpisodeBatches``, ``PushEpisodeBlocks`` and ``StreamWeights``, and ``GetStatus``
  (a scene reads its next episode index there);
- the operator token (``operator_token``, beside it): every call, the control calls
  (``OPERATOR_METHODS``) included; ``mpo status``, ``mpo scale`` and ``mpo checkpoint``
  send it. A server given no operator token refuses the control calls to everyone;
- no token: the standard health service (``grpc.health.v1.Health``), which says
  ``SERVING`` or ``NOT_SERVING`` and nothing else, for probes that send no header.

A missing or wrong token is ``UNAUTHENTICATED`` (reason ``unauthenticated``); the scene
token on a control call is ``PERMISSION_DENIED`` (reason ``permission_denied``). Both are
counted like any refused message (``rejected_by_reason``) and change nothing.
"""

from __future__ import annotations

import hmac

import grpc

from learner.contract.client import AUTH_HEADER

# The calls that change the run rather than feed it: the wanted number of scene workers,
# and a checkpoint now. GetStatus only reads, and scenes need it.
OPERATOR_METHODS = frozenset({"Scale", "Checkpoint"})
HEALTH_PREFIX = "/grpc.health.v1.Health/"
_STREAMING_REQUESTS = frozenset({"PushEpisodes", "PushEpisodeBatches", "PushEpisodeBlocks"})


def _deny_handler(method: str, code: grpc.StatusCode, details: str):
    def deny(request, context):
        context.abort(code, details)

    if method in _STREAMING_REQUESTS:
        return grpc.stream_unary_rpc_method_handler(deny)
    return grpc.unary_unary_rpc_method_handler(deny)


class Access(grpc.ServerInterceptor):
    """Let a call through, or refuse it with its status, by the token it carries. ``core``
    counts the refusals (``count_reject``)."""

    def __init__(self, token: str, operator_token: str, core):
        if not token:
            raise ValueError("the learner needs a scene token")
        if operator_token and hmac.compare_digest(token, operator_token):
            raise ValueError("the operator token must differ from the scene token")
        self._scene = f"Bearer {token}".encode()
        self._operator = f"Bearer {operator_token}".encode() if operator_token else None
        self._core = core

    def role(self, header: str) -> str:
        """``"operator"``, ``"scene"`` or ``""`` (no role) for an authorization header."""
        given = header.encode()
        if self._operator is not None and hmac.compare_digest(given, self._operator):
            return "operator"
        if hmac.compare_digest(given, self._scene):
            return "scene"
        return ""

    def intercept_service(self, continuation, details):
        if details.method.startswith(HEALTH_PREFIX):
            return continuation(details)
        meta = dict(details.invocation_metadata or ())
        role = self.role(str(meta.get(AUTH_HEADER, "")))
        method = details.method.rsplit("/", 1)[-1]
        if role == "operator" or (role == "scene" and method not in OPERATOR_METHODS):
            return continuation(details)
        if role == "scene":
            self._core.count_reject("permission_denied")
            return _deny_handler(
                method,
                grpc.StatusCode.PERMISSION_DENIED,
                f"permission_denied: {method} is an operator call; it needs the run's "
                "operator token, not the scene token",
            )
        self._core.count_reject("unauthenticated")
        return _deny_handler(
            method, grpc.StatusCode.UNAUTHENTICATED, "unauthenticated: missing or wrong run token"
        )
