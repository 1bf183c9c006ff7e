"""Regenerate ``mpo_pb2.py``, ``mpo_pb2.pyi`` and ``mpo_pb2_grpc.py`` from
``mpo.proto`` with the pinned grpcio-tools: ``python -m protos.generate [OUT]``.

Run from the repository root; the generated code imports ``protos.mpo_pb2``.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def generate(out: Path = ROOT) -> None:
    from grpc_tools import protoc

    args = [
        "grpc_tools.protoc",
        f"-I{ROOT}",
        f"--python_out={out}",
        f"--pyi_out={out}",
        f"--grpc_python_out={out}",
        str(ROOT / "protos" / "mpo.proto"),
    ]
    if protoc.main(args) != 0:
        raise RuntimeError("protoc failed")


if __name__ == "__main__":
    generate(Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT)
