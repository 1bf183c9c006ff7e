"""Where a process runs: the Ray node, host and pid that ``Status.placement`` reports
for the learner and for each scene worker."""

from __future__ import annotations

import os
import socket
from typing import Any


def where() -> dict[str, Any]:
    """The Ray node, host and process this actor runs in (``Status.placement``)."""
    import ray

    return {
        "node_id": ray.get_runtime_context().get_node_id(),
        "hostname": socket.gethostname(),
        "pid": os.getpid(),
    }
