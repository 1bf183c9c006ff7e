"""The committed generated code is exactly what the pinned grpcio-tools makes."""

from pathlib import Path

from protos.generate import ROOT, generate

GENERATED = tuple(
    f"{stem}{suffix}"
    for stem in ("mpo", "serve")
    for suffix in ("_pb2.py", "_pb2.pyi", "_pb2_grpc.py")
)


def test_generated_code_is_up_to_date(tmp_path: Path):
    generate(tmp_path)
    for name in GENERATED:
        fresh = (tmp_path / "protos" / name).read_bytes()
        committed = (ROOT / "protos" / name).read_bytes()
        assert fresh == committed, f"protos/{name} is stale: run python -m protos.generate"
