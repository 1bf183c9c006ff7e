"""The benchmark scripts run as the docs invoke them, ``python benchmarks/<name>.py``: a
script that uses another one beside it imports it by name (Python puts a script's own
folder first on the path), none edits ``sys.path`` itself."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SCRIPTS = sorted((ROOT / "benchmarks").rglob("*.py"))


def _path_edits(script: Path) -> list[int]:
    """Lines that call a method of ``sys.path`` (insert, append, extend, ...)."""
    tree = ast.parse(script.read_text(), str(script))
    return [
        node.lineno
        for node in ast.walk(tree)
        if isinstance(node, ast.Call)
        and isinstance(node.func, ast.Attribute)
        and isinstance(node.func.value, ast.Attribute)
        and node.func.value.attr == "path"
        and isinstance(node.func.value.value, ast.Name)
        and node.func.value.value.id == "sys"
    ]


def test_no_benchmark_script_edits_sys_path():
    assert len(SCRIPTS) >= 16
    edits = {str(s.relative_to(ROOT)): _path_edits(s) for s in SCRIPTS}
    assert {name: lines for name, lines in edits.items() if lines} == {}


def test_ingest_saturation_runs_from_another_folder(tmp_path):
    """``python benchmarks/ingest_saturation.py --help`` from elsewhere: its imports of
    ``ingest_client`` and ``throughput`` find the scripts beside it."""
    done = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "ingest_saturation.py"), "--help"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    assert "--clients" in done.stdout and "--forms" in done.stdout
