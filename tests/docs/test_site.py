"""The docs site builds with warnings as errors, every link of the built pages lands, and
the checks fail on a broken link (so that they cannot pass by checking nothing)."""

from __future__ import annotations

from tests.docs.site_build import broken_links, build, pages, parse, repo_copy

GENERATED = [
    "reference/config.html",
    "reference/cli.html",
    "reference/wire.html",
    "guides/cluster.html",
    "changelog.html",
]


def test_site_builds_strict(site_dir):
    built = {p.relative_to(site_dir).as_posix() for p in pages(site_dir)}
    assert {"index.html", "reference/api.html", *GENERATED} <= built


def test_every_link_of_the_built_site_lands(site_dir):
    assert broken_links(site_dir) == []


def test_api_reference_shows_the_public_surface(site_dir):
    html = (site_dir / "reference/api.html").read_text()
    for name in (
        "envs.make",
        "TrainConfig",
        "from_dict",
        "LearnerClient",
        "SceneRunner",
        "run_episode",
        "collect",
        "export_run",
        "read_bundle",
    ):
        assert name in html, name


def test_repo_links_go_to_generated_pages_and_copies(tmp_path):
    """Links written relative to the repository (as GitHub renders them) land on the site:
    a README beside the code on its generated page, a file outside docs/ copied, a folder
    on a page listing its files; anchors carried along."""
    root = repo_copy(tmp_path / "repo")
    (root / "docs/index.md").write_text(
        "# Home\n\n"
        "[wire](../protos/README.md#the-service) [cluster](../deploy/README.md)\n"
        "[proto](../protos/mpo.proto) [changes](../CHANGELOG.md)\n"
        "[config](reference/config.md#ppo.lr) [train](reference/cli.md#mpo-train)\n"
        "[folder](../benchmarks/paper/results/usv_methods/)\n\n"
        "![curves](../benchmarks/paper/results/usv_methods/curves.png)\n\n"
        '<img src="../benchmarks/paper/results/usv_scenes/curves.png" alt="scenes">\n'
    )
    site = tmp_path / "site"
    proc = build(root, site)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    found = parse(site / "index.html")
    for link in (
        "reference/wire.html#the-service",
        "guides/cluster.html",
        "protos/mpo.proto",
        "changelog.html",
        "reference/config.html#ppo.lr",
        "reference/cli.html#mpo-train",
        "benchmarks/paper/results/usv_methods/index.html",
        "benchmarks/paper/results/usv_methods/curves.png",
        "benchmarks/paper/results/usv_scenes/curves.png",
    ):
        assert link in found.links, (link, found.links)
    assert (site / "protos/mpo.proto").read_bytes() == (root / "protos/mpo.proto").read_bytes()
    listing = parse(site / "benchmarks/paper/results/usv_methods/index.html").links
    assert "eval.json" in listing and "curves.png" in listing
    assert broken_links(site) == []


def test_broken_links_fail_the_build(tmp_path):
    root = repo_copy(tmp_path / "repo")
    index = root / "docs/index.md"
    index.write_text(
        index.read_text() + "\n\n"
        "[a](no-such-page.md) [b](../benchmarks/no-such-file.png)\n"
        "[c](results.md#no-such-anchor) [d](../protos/README.md#no-such-heading)\n"
        "[e](../untracked-file.txt)\n\n"
        '<img src="no-such-image.png">\n'
    )
    (root / "untracked-file.txt").write_text("not in git\n")
    (root / "docs/orphan.md").write_text("# A page the nav does not list\n")
    (root / "docs/reference/config.md").write_text("# A stale copy of a generated page\n")
    proc = build(root, tmp_path / "site")
    out = proc.stdout + proc.stderr
    assert proc.returncode != 0, out
    for expected in (
        "contains a link 'no-such-page.md', but the target is not found",
        "the repository file 'benchmarks/no-such-file.png' is not there",
        "does not contain an anchor '#no-such-anchor'",
        "does not contain an anchor '#no-such-heading'",
        "shows 'no-such-image.png', which is not found",
        'are not included in the "nav" configuration:\n  - orphan.md',
        "docs/reference/config.md is generated at build time",
    ):
        assert expected in out, (expected, out)
    if (root / ".git").exists():  # a git checkout: an untracked file is what a clone lacks
        assert "the repository file 'untracked-file.txt' is not tracked by git" in out, out


def test_a_missing_changelog_is_a_clear_build_error(tmp_path):
    root = repo_copy(tmp_path / "repo")
    (root / "CHANGELOG.md").unlink()
    proc = build(root, tmp_path / "site")
    out = proc.stdout + proc.stderr
    assert proc.returncode != 0
    assert "CHANGELOG.md is missing from the repository root" in out, out
