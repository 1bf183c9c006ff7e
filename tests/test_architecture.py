"""The import contracts of ``pyproject.toml`` (``[tool.importlinter]``) hold for the tree,
and each one breaks when an import that it forbids is planted in a copy of the tree."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("learner", "scene_workers", "envs", "protos")


def lint(root: Path) -> subprocess.CompletedProcess:
    """``lint-imports`` over the packages under ``root`` (not the installed ones)."""
    script = Path(sys.executable).with_name("lint-imports")
    return subprocess.run(
        [str(script), "--no-cache", "--config", str(root / "pyproject.toml")],
        cwd=root,
        env={**os.environ, "PYTHONPATH": str(root)},
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_the_tree_keeps_every_contract():
    result = lint(ROOT)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "7 kept, 0 broken" in result.stdout


ALGO = "the algorithm imports neither ray, grpc nor the service"
PLANTED = [
    (
        "learner/algo/gae.py",
        "import ray",
        "the algorithm imports neither ray, grpc nor the service",
    ),
    (
        "learner/algo/ppo_loss.py",
        "import grpc",
        "the algorithm imports neither ray, grpc nor the service",
    ),
    ("learner/eval/matchup.py", "import learner.eval.evaluate", "no import cycles"),
    ("learner/contract/episode.py", "import learner.service.core", "learner in layers"),
    ("learner/eval/matchup.py", "import learner.serve.export", "learner in layers"),
    ("learner/serve/graph.py", "import ray", "exported policies"),
    ("learner/serve/policies.py", "import grpc", "exported policies"),
    ("envs/usv/rewards.py", "import learner.contract.columns", "envs import nothing of ours"),
    ("learner/service/core.py", "import scene_workers.client", "only the composition root"),
    ("scene_workers/client.py", "import learner.algo.ppo", "scene workers use only the contract"),
]


@pytest.mark.parametrize(("path", "line", "contract"), PLANTED)
def test_a_planted_import_breaks_its_contract(tmp_path, path, line, contract):
    for name in PACKAGES:
        shutil.copytree(ROOT / name, tmp_path / name, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    target = tmp_path / path
    target.write_text(target.read_text() + f"\n{line}  # planted\n")
    result = lint(tmp_path)
    assert result.returncode != 0, result.stdout
    broken = [ln for ln in result.stdout.splitlines() if ln.endswith("BROKEN")]
    assert any(ln.startswith(contract) for ln in broken), result.stdout
