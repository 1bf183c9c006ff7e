"""MkDocs hooks of the docs site (``mkdocs.yml``: ``hooks:``).

- The generated pages: the config and CLI references (``docs/gen_reference.py``), and the
  pages whose source lives beside what they describe (``GENERATED_FROM``): the wire format
  from ``protos/README.md``, the cluster guide from ``deploy/README.md``, the changelog from
  ``CHANGELOG.md``.
- Links into the repository. The Markdown sources link the way GitHub renders them,
  relative to the file in the repository (``../benchmarks/paper/results/x/curves.png``,
  ``../protos/README.md#arrays-tensor``). On the site such a link goes to the generated
  page of that file, or to a copy of the file (an image, a table, a manifest), or, for a
  folder, to a page listing its files. A link to a file that is not in the repository (or, in a git
  checkout, not tracked: a clean clone lacks it) is a warning, and ``mkdocs build
  --strict`` fails on it; links within ``docs/`` and their anchors are checked by MkDocs
  itself (``validation:`` in ``mkdocs.yml``).
"""

from __future__ import annotations

import posixpath
import re
import subprocess
import xml.etree.ElementTree as etree
from html import escape, unescape
from pathlib import Path
from urllib.parse import quote, unquote, urlsplit, urlunsplit

import gen_reference  # docs/gen_reference.py: MkDocs puts a hook's folder on sys.path
import markdown
from mkdocs.config.defaults import MkDocsConfig
from mkdocs.exceptions import PluginError
from mkdocs.plugins import get_plugin_logger
from mkdocs.structure.files import File, Files, InclusionLevel
from mkdocs.structure.pages import Page

log = get_plugin_logger("mpo-docs")

# repository file -> the site page generated from it
GENERATED_FROM = {
    "protos/README.md": "reference/wire.md",
    "deploy/README.md": "guides/cluster.md",
    "CHANGELOG.md": "changelog.md",
}
CONFIG_PAGE = "reference/config.md"
CLI_PAGE = "reference/cli.md"
IMAGE_SUFFIXES = (".png", ".gif", ".jpg", ".jpeg", ".svg", ".webp")

# a Markdown link or image target, a reference definition, or a raw HTML src attribute
_MD_TARGET = re.compile(
    r"\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)|^\s{0,3}\[[^\]]+\]:\s*(\S+)", re.M
)
_H1 = re.compile(r"<h1\b[^>]*>(.*?)</h1>", re.S)
_HEADERLINK = re.compile(r"<a\b[^>]*class=\"headerlink\"[^>]*>.*?</a>", re.S)
_TITLE = re.compile(r"<title>.*?</title>", re.S)
_FENCE = re.compile(r"^[ \t]*(`{3,}|~{3,})[^\n]*\n.*?^[ \t]*\1[ \t]*$", re.M | re.S)
_HTML_SRC = re.compile(r"(<(?:img|video|source|audio)\b[^>]*?\bsrc=)([\"'])([^\"']+)\2", re.I)


class RepoFile(File):
    """A file of the repository outside ``docs/``, copied into the site as it is (a ``.md``
    result table too: it is served as text, not rendered)."""

    def is_documentation_page(self) -> bool:
        return False


class _Site:
    """What the hooks share during one build."""

    def __init__(self, config: MkDocsConfig):
        self.config = config
        self.root = Path(config.config_file_path).resolve().parent
        self.docs = Path(config.docs_dir).resolve().relative_to(self.root).as_posix()
        self.origin: dict[str, str] = {}  # page src_uri -> its source, repo-relative
        self.page_of = dict(GENERATED_FROM)  # repo path -> page src_uri
        self.copied: set[str] = set()
        self.heading: dict[str, str] = {}  # page src_uri -> the text of its h1
        self.tracked = _tracked_files(self.root)
        self.files: Files | None = None
        self.page: File | None = None

    def origin_of(self, file: File) -> str:
        return self.origin.get(file.src_uri, f"{self.docs}/{file.src_uri}")

    def exists(self, repo_path: str) -> bool:
        path = self.root / repo_path
        if not path.exists():
            return False
        if self.tracked is None or path.is_dir():
            return True
        return repo_path in self.tracked

    def site_uri(self, repo_path: str, link: str) -> str | None:
        """The src_uri on the site of the repository file ``repo_path``, copied into the
        site if needed; None (after a warning) if there is no such file."""
        assert self.files is not None and self.page is not None
        if repo_path in self.page_of:
            return self.page_of[repo_path]
        if repo_path == self.docs or repo_path.startswith(self.docs + "/"):
            return repo_path[len(self.docs) + 1 :]  # MkDocs checks links within docs/
        where = f"Doc file '{self.page.src_uri}'"
        if self.origin_of(self.page) != f"{self.docs}/{self.page.src_uri}":
            where += f" (generated from {self.origin_of(self.page)})"
        if not self.exists(repo_path):
            why = "not tracked by git" if (self.root / repo_path).exists() else "not there"
            log.warning(
                f"{where} links to '{link}', but the repository file '{repo_path}' is {why}."
            )
            return None
        if (self.root / repo_path).is_dir():
            log.warning(f"{where} links to the folder '{link}', which has no listing page.")
            return None
        known = self.files.get_file_from_path(repo_path)
        if known is None:
            abs_src = str(self.root / repo_path)
            self.files.append(RepoFile.generated(self.config, repo_path, abs_src_path=abs_src))
            self.copied.add(repo_path)
        elif repo_path not in self.copied:
            raise PluginError(
                f"{where} links to the repository file '{repo_path}', whose place on the "
                f"site is taken by docs/{repo_path}; rename one of them."
            )
        return repo_path

    def rewrite(self, url: str) -> str:
        """``url`` from the current page's source, as a link relative to its site page."""
        assert self.page is not None
        scheme, netloc, path, query, fragment = urlsplit(url)
        if scheme or netloc or not path or url.startswith(("/", "\\")):
            return url
        origin = self.origin_of(self.page)
        target = posixpath.normpath(posixpath.join(posixpath.dirname(origin), unquote(path)))
        if target == ".." or target.startswith("../"):
            log.warning(f"Doc file '{self.page.src_uri}' links to '{url}', outside the repository.")
            return url
        if origin == f"{self.docs}/{self.page.src_uri}" and target.startswith(self.docs + "/"):
            return url  # within docs/ as written: MkDocs resolves and checks it
        uri = self.site_uri(target, url)
        if uri is None:
            return url
        relative = posixpath.relpath(uri, posixpath.dirname(self.page.src_uri) or ".")
        return urlunsplit(("", "", quote(relative), query, fragment))


_site: _Site | None = None


def _tracked_files(root: Path) -> set[str] | None:
    """The files git tracks (or has staged) in ``root``; None outside a git checkout."""
    if not (root / ".git").exists():
        return None
    try:
        out = subprocess.run(
            ["git", "ls-files", "-z", "--cached"],
            cwd=root,
            capture_output=True,
            check=True,
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    return {p for p in out.decode().split("\0") if p}


class _RepoLinks(markdown.treeprocessors.Treeprocessor):
    """Rewrites the ``href`` of links and the ``src`` of images before MkDocs' own
    ``relpath`` step (priority 0) turns them into URLs and checks them."""

    def run(self, root: etree.Element) -> None:
        if _site is None or _site.page is None:
            return
        for element in root.iter():
            key = {"a": "href", "img": "src"}.get(element.tag)
            if key and element.get(key):
                element.set(key, _site.rewrite(element.get(key)))


class _RepoLinksExtension(markdown.Extension):
    def extendMarkdown(self, md: markdown.Markdown) -> None:  # noqa: N802 (Markdown's name)
        md.treeprocessors.register(_RepoLinks(md), "mpo_repo_links", 1)


# -- MkDocs events -------------------------------------------------------------------------


def on_config(config: MkDocsConfig) -> MkDocsConfig:
    global _site
    _site = _Site(config)
    config.markdown_extensions.append(_RepoLinksExtension())
    return config


def on_files(files: Files, config: MkDocsConfig) -> Files:
    assert _site is not None
    _site.files = files
    pages = {}
    for source, uri in GENERATED_FROM.items():
        path = _site.root / source
        if not path.is_file():
            where = "the repository root" if "/" not in source else "the repository"
            raise PluginError(
                f"{source} is missing from {where}: the site's page {uri} is generated "
                f"from it. Write {source} (or take {uri} out of GENERATED_FROM in "
                f"docs/hooks.py and out of the nav in mkdocs.yml)."
            )
        pages[uri] = (source, path.read_text(encoding="utf-8"))
    from learner.app.cli.main import build_parser
    from learner.contract.config import TrainConfig

    config_page = gen_reference.config_reference(TrainConfig)
    pages[CONFIG_PAGE] = (f"{_site.docs}/{CONFIG_PAGE}", config_page)
    pages[CLI_PAGE] = (f"{_site.docs}/{CLI_PAGE}", gen_reference.cli_reference(build_parser()))
    for uri, (origin, content) in pages.items():
        existing = files.get_file_from_path(uri)
        if existing is not None:
            log.warning(f"docs/{uri} is generated at build time from {origin}; delete the file.")
            files.remove(existing)
        files.append(File.generated(config, uri, content=content))
        _site.origin[uri] = origin
    _add_folder_listings(files, config)
    return files


def _add_folder_listings(files: Files, config: MkDocsConfig) -> None:
    """A page for each repository folder a page links to: its files, images shown."""
    assert _site is not None
    folders = set()
    for file in files.documentation_pages():
        origin = _site.origin_of(file)
        for m in _MD_TARGET.finditer(file.content_string):
            link = m.group(1) or m.group(2)
            scheme, netloc, path, _, _ = urlsplit(link)
            if scheme or netloc or not path or path.startswith("/"):
                continue
            target = posixpath.normpath(posixpath.join(posixpath.dirname(origin), unquote(path)))
            inside_docs = target == _site.docs or target.startswith(_site.docs + "/")
            if not target.startswith("..") and not inside_docs and (_site.root / target).is_dir():
                folders.add(target)
    for folder in sorted(folders):
        uri = f"{folder}/index.md"
        if files.get_file_from_path(uri) is not None:
            continue
        names = sorted(
            p.name
            for p in (_site.root / folder).iterdir()
            if p.is_file() and _site.exists(f"{folder}/{p.name}")
        )
        lines = [f"# `{folder}/`", "", "The files of this folder of the repository.", ""]
        for name in names:
            lines.append(f"- [{name}]({quote(name)})")
        lines.append("")
        for name in names:
            if name.lower().endswith(IMAGE_SUFFIXES):
                lines += [f"## {name}", "", f"![{name}]({quote(name)})", ""]
        page = File.generated(
            config, uri, content="\n".join(lines), inclusion=InclusionLevel.NOT_IN_NAV
        )
        files.append(page)
        _site.origin[uri] = uri
        _site.page_of[folder] = uri


def on_page_markdown(markdown: str, page: Page, config: MkDocsConfig, files: Files) -> str:
    """Remembers the page for the link rewriting; rewrites raw HTML ``src`` attributes
    (``<img src=...>``, ``<video src=...>``), which MkDocs leaves alone."""
    assert _site is not None
    _site.files, _site.page = files, page.file

    def html_src(m: re.Match) -> str:
        url = m.group(3)
        new = _site.rewrite(url)
        scheme, netloc, path, _, _ = urlsplit(url)
        if new == url and path and not (scheme or netloc or path.startswith("/")):
            # within docs/ (or already warned about): MkDocs does not check raw HTML
            base = posixpath.dirname(page.file.src_uri)
            target = posixpath.normpath(posixpath.join(base, unquote(path)))
            if not target.startswith("..") and files.get_file_from_path(target) is None:
                log.warning(f"Doc file '{page.file.src_uri}' shows '{url}', which is not found.")
        return f"{m.group(1)}{m.group(2)}{new}{m.group(2)}"

    out, pos = [], 0
    for fence in _FENCE.finditer(markdown):  # fenced code blocks are left as they are
        out += [_HTML_SRC.sub(html_src, markdown[pos : fence.start()]), fence.group(0)]
        pos = fence.end()
    out.append(_HTML_SRC.sub(html_src, markdown[pos:]))
    return "".join(out)


def on_page_content(html: str, page: Page, config: MkDocsConfig, files: Files) -> str:
    """Remembers the page's own heading, for its HTML title."""
    assert _site is not None
    m = _H1.search(html)
    if m:
        text = re.sub(r"<[^>]+>", "", _HEADERLINK.sub("", m.group(1)))
        _site.heading[page.file.src_uri] = " ".join(unescape(text).split())
    return html


def on_post_page(output: str, page: Page, config: MkDocsConfig) -> str:
    """The HTML title names the page's own heading (``The GPU machine check: ...``), not
    only its short name in the nav (``GPU check``)."""
    assert _site is not None
    heading = _site.heading.get(page.file.src_uri)
    if not heading:
        return output
    title = heading if heading == config.site_name else f"{heading} - {config.site_name}"
    return _TITLE.sub(lambda _: f"<title>{escape(title, quote=False)}</title>", output, count=1)


def on_post_build(config: MkDocsConfig) -> None:
    if _site is not None:
        _site.page = None
