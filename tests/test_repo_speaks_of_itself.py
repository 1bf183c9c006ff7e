"""The repository speaks of the project alone: no text names a numbered work period
("session" or "turn" followed by a number), and no result or docs file carries one in
its name. Releases and their changes belong in ``CHANGELOG.md``, measurements in the docs
pages with their command and date."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# what `git grep -nIiE` is given; the same pattern for the walk without git
PATTERN = r"\b(session|turn) [0-9]+\b"
WORK_PERIOD = re.compile(PATTERN, re.IGNORECASE)
# a work period in a file name: throughput_s12.json, notes_session3.md, ...
LABELLED_NAME = re.compile(r"(_s[0-9]+\.|(session|turn)[-_ ]?[0-9]+)", re.IGNORECASE)
NAMED_DIRS = ("benchmarks/results", "docs")
# folders a walk skips: not the project's text
SKIP_DIRS = {".git", ".venv", "__pycache__", ".pytest_cache", ".ruff_cache", ".hypothesis"}
SKIP_DIRS |= {"runs", "build", "site"}  # run outputs, build outputs, the built docs site


def _git_checkout() -> bool:
    if shutil.which("git") is None:
        return False
    done = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "--is-inside-work-tree"],
        capture_output=True,
        text=True,
    )
    return done.returncode == 0 and done.stdout.strip() == "true"


def _walk_files():
    for path in sorted(ROOT.rglob("*")):
        rel = path.relative_to(ROOT)
        if any(part in SKIP_DIRS or part.endswith(".egg-info") for part in rel.parts):
            continue
        if path.is_file():
            yield rel


def _hits_by_walking() -> list[str]:
    hits = []
    for rel in _walk_files():
        data = (ROOT / rel).read_bytes()
        if b"\0" in data[:8192]:  # binary, as git grep -I leaves it out
            continue
        text = data.decode("utf-8", errors="replace")
        for number, line in enumerate(text.splitlines(), 1):
            if WORK_PERIOD.search(line):
                hits.append(f"{rel.as_posix()}:{number}:{line}")
    return hits


def _hits() -> list[str]:
    if not _git_checkout():
        return _hits_by_walking()
    done = subprocess.run(
        ["git", "-C", str(ROOT), "grep", "-nIiE", PATTERN],
        capture_output=True,
        text=True,
    )
    assert done.returncode in (0, 1), done.stderr  # 1: no match
    return done.stdout.splitlines()


def _names() -> list[str]:
    if _git_checkout():
        done = subprocess.run(
            ["git", "-C", str(ROOT), "ls-files", "--", *NAMED_DIRS],
            capture_output=True,
            text=True,
            check=True,
        )
        return done.stdout.splitlines()
    return [
        rel.as_posix()
        for rel in _walk_files()
        if any(rel.as_posix().startswith(d + "/") for d in NAMED_DIRS)
    ]


def test_the_pattern_finds_what_it_should():
    assert WORK_PERIOD.search("measured in " + "Session" + " 12's run")
    assert WORK_PERIOD.search("turn" + " 3: the table")
    assert not WORK_PERIOD.search("a session of Ray, the sessionName label, return 0")
    assert LABELLED_NAME.search("throughput_s12.json")
    assert not LABELLED_NAME.search("throughput_usv_2026-12-18_b9862da.json")


def test_no_text_names_a_work_period():
    hits = _hits()
    assert not hits, "text that names a work period:\n" + "\n".join(hits)


def test_no_result_or_docs_file_is_named_by_a_work_period():
    names = [n for n in _names() if LABELLED_NAME.search(Path(n).name)]
    assert not names, "files named by a work period:\n" + "\n".join(names)
