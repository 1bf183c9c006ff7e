"""Builds the docs site the way CI does (``mkdocs build --strict``), of the repository or
of a copy of it whose pages a test may break."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlsplit

ROOT = Path(__file__).resolve().parents[2]
BUILD_TIMEOUT = 300  # seconds; a build takes a few seconds


def build(root: Path, site_dir: Path) -> subprocess.CompletedProcess:
    """``python -m mkdocs build --strict`` of ``root/mkdocs.yml`` into ``site_dir``."""
    return subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--clean"]
        + ["-f", str(root / "mkdocs.yml"), "-d", str(site_dir)],
        cwd=root,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},
        capture_output=True,
        text=True,
        timeout=BUILD_TIMEOUT,
    )


def repo_copy(dest: Path, blank: bool = True) -> Path:
    """A copy of the repository to break: ``docs/`` and ``mkdocs.yml`` copied, everything
    else linked (``.git`` too, so untracked files count as missing there as well). A
    ``CHANGELOG.md`` is written there when the repository has none yet. ``blank``: the
    hand-written pages of the copy hold their title only, so that what a test plants is all
    there is to check (the site of the repository itself is built as it is)."""
    dest.mkdir(parents=True)
    for entry in ROOT.iterdir():
        if entry.name in ("docs", "mkdocs.yml", "site", ".venv"):
            continue
        (dest / entry.name).symlink_to(entry)
    shutil.copytree(ROOT / "docs", dest / "docs", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy2(ROOT / "mkdocs.yml", dest / "mkdocs.yml")
    if blank:
        for page in (dest / "docs").rglob("*.md"):
            page.write_text("\n\n".join(headings(page.read_text())) + "\n")
    if not (dest / "CHANGELOG.md").exists():
        (dest / "CHANGELOG.md").write_text("# Changelog\n\n## [Unreleased]\n")
    return dest


def headings(text: str) -> list[str]:
    """A page's headings outside its code blocks: what links from the pages that are not
    blanked (those generated from README files) may point at; the title first."""
    found, fenced = [], False
    for line in text.splitlines():
        if line.startswith("```"):
            fenced = not fenced
        elif not fenced and re.match(r"^#{1,6} ", line):
            found.append(line)
    return found or ["# page"]


def pages(site_dir: Path) -> list[Path]:
    """The built pages (not the search and 404 pages of the theme)."""
    return sorted(p for p in site_dir.rglob("*.html") if p.name != "404.html")


class _Links(HTMLParser):
    def __init__(self):
        super().__init__()
        self.links: list[str] = []
        self.ids: set[str] = set()

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if attrs.get("id"):
            self.ids.add(attrs["id"])
        if tag in ("a", "link") and attrs.get("href"):
            self.links.append(attrs["href"])
        if tag in ("img", "script", "source", "video") and attrs.get("src"):
            self.links.append(attrs["src"])


def parse(page: Path) -> _Links:
    parser = _Links()
    parser.feed(page.read_text(encoding="utf-8"))
    return parser


def broken_links(site_dir: Path) -> list[str]:
    """Every relative link of every built page whose file (or anchor) the site lacks."""
    parsed = {p: parse(p) for p in pages(site_dir)}
    broken = []
    for page, found in parsed.items():
        for link in found.links:
            scheme, netloc, path, _, fragment = urlsplit(link)
            if scheme or netloc or link.startswith(("/", "mailto:")):
                continue
            target = (page.parent / unquote(path)).resolve() if path else page
            if target.is_dir():
                target = target / "index.html"
            where = f"{page.relative_to(site_dir)}: {link}"
            if not target.is_file():
                broken.append(f"{where} (no {target.name})")
            elif fragment and target.suffix == ".html":
                ids = parsed[target].ids if target in parsed else parse(target).ids
                if unquote(fragment) not in ids:
                    broken.append(f"{where} (no anchor)")
    return broken
