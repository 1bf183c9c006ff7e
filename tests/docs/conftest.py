"""The docs site, built once for the tests of this folder."""

from __future__ import annotations

import pytest

from tests.docs.site_build import ROOT, build


@pytest.fixture(scope="session")
def built_site(tmp_path_factory):
    """(the completed ``mkdocs build --strict`` of the repository, its site folder)."""
    site_dir = tmp_path_factory.mktemp("site") / "site"
    return build(ROOT, site_dir), site_dir


@pytest.fixture
def site_dir(built_site):
    """The site folder; the test fails (with MkDocs' output) if the build did not pass."""
    proc, site_dir = built_site
    if proc.returncode != 0:
        pytest.fail(f"mkdocs build --strict failed:\n{proc.stdout}\n{proc.stderr}")
    return site_dir
