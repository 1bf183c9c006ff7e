"""Regenerate ``<name>_pb2.py``, ``<name>_pb2.pyi`` and ``<name>_pb2_grpc.py`` from
each of ``PROTOS`` (``mpo.proto``, the learner service; ``serve.proto``, the policy
service of ``mpo serve``) with the pinned grpcio-tools: ``python -m protos.generate [OUT]``.

Run from the repository root; the generated code imports ``protos.mpo_pb2``.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PROTOS = ("mpo.proto", "serve.proto")


def generate(out: Path = ROOT) -> None:
    from grpc_tools import protoc

    args = [
        "grpc_tools.protoc",
        f"-I{ROOT}",
        f"--python_out={out}",
        f"--pyi_out={out}",
        f"--grpc_python_out={out}",
        *(str(ROOT / "protos" / name) for name in PROTOS),
    ]
    if protoc.main(args) != 0:
        raise RuntimeError("protoc failed")


if __name__ == "__main__":
    generate(Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT)
