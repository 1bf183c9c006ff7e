"""One version, ``learner.__version__``: what ``mpo --version`` prints (also as
``python -m learner``) and what ``pyproject.toml`` gives the package."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

import learner
from learner.app.cli.main import main

ROOT = Path(__file__).resolve().parents[3]


def test_the_version_is_0_2_0():
    assert learner.__version__ == "0.2.0"
    assert tuple(int(n) for n in learner.__version__.split(".")) == (0, 2, 0)


def test_mpo_version_prints_it(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out == f"mpo {learner.__version__}\n"


def test_python_m_learner_version_prints_it(tmp_path):
    done = subprocess.run(
        [sys.executable, "-m", "learner", "--version"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout == "mpo 0.2.0\n"


def test_pyproject_takes_the_version_from_the_package():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "version" not in project["project"]
    assert project["project"]["dynamic"] == ["version"]
    assert project["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "learner.__version__"}
