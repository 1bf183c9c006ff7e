"""Every page of the built site, opened in a real browser (the system's Chromium, driven by
Playwright; no browser is downloaded): it has a title naming its heading, each of its
images loaded, and none of the files it asks for (images, style sheets, scripts, fonts)
failed or came from outside the site."""

from __future__ import annotations

import functools
import http.server
import os
import shutil
import threading
from pathlib import Path

import pytest

from tests.docs.site_build import pages

# where Debian's chromium-headless-shell (deploy/setup.sh --test installs it) or a full
# Chromium puts its binary
CHROMIUM_CANDIDATES = (
    "chromium-headless-shell",
    "/usr/lib/chromium/chromium-headless-shell",
    "/usr/lib/chromium/headless_shell",
    "chromium",
    "chromium-browser",
)
CHECKED_RESOURCES = ("image", "stylesheet", "script", "font", "media")

# waits for every image (lazy ones made eager), then lists those that did not load
BROKEN_IMAGES_JS = """async () => {
    const images = Array.from(document.images);
    images.forEach(img => { img.loading = "eager"; });
    await Promise.all(images.map(img => img.complete ? null : new Promise(done => {
        img.addEventListener("load", done); img.addEventListener("error", done);
    })));
    return images.filter(img => !(img.complete && img.naturalWidth > 0))
                 .map(img => img.getAttribute("src"));
}"""

HEADING_JS = """() => {
    const h1 = document.querySelector("article h1, .md-content h1");
    if (!h1) return "";
    const copy = h1.cloneNode(true);
    copy.querySelectorAll(".headerlink").forEach(a => a.remove());
    return copy.textContent.trim();
}"""


def find_chromium() -> str | None:
    for name in (os.environ.get("CHROMIUM", ""), *CHROMIUM_CANDIDATES):
        path = shutil.which(name) if name else None
        if path:
            return path
    return None


class _QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, format, *args):  # noqa: A002 (the base class's name)
        pass


@pytest.fixture(scope="module")
def site_url(built_site):
    """The built site over http on 127.0.0.1, on a free port, for this module's tests."""
    proc, site_dir = built_site
    if proc.returncode != 0:
        pytest.fail(f"mkdocs build --strict failed:\n{proc.stdout}\n{proc.stderr}")
    handler = functools.partial(_QuietHandler, directory=str(site_dir))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{server.server_address[1]}", site_dir
    server.shutdown()
    server.server_close()
    thread.join(timeout=10)


@pytest.fixture(scope="module")
def browser():
    chromium = find_chromium()
    if chromium is None:
        pytest.skip(
            "no Chromium binary found (looked for $CHROMIUM, "
            + ", ".join(CHROMIUM_CANDIDATES)
            + "): `bash deploy/setup.sh --test` installs chromium-headless-shell as root, "
            "or `apt-get install chromium-headless-shell`"
        )
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=chromium, headless=True)
        yield browser
        browser.close()


def open_page(browser, url: str, origin: str) -> dict:
    """Opens ``url``; returns its title, heading, broken images and failed requests."""
    page = browser.new_page()
    failed: list[str] = []
    errors: list[str] = []

    def route(r):
        if r.request.url.startswith(origin):
            r.continue_()
        else:  # the site must work offline: nothing is fetched from elsewhere
            failed.append(f"{r.request.resource_type} from outside the site: {r.request.url}")
            r.abort()

    def request_failed(request):
        if request.resource_type in CHECKED_RESOURCES and request.url.startswith(origin):
            failed.append(f"{request.resource_type} {request.url}: {request.failure}")

    def response(resp):
        if resp.request.resource_type in CHECKED_RESOURCES and resp.status >= 400:
            failed.append(f"{resp.request.resource_type} {resp.url}: HTTP {resp.status}")

    page.route("**/*", route)
    page.on("requestfailed", request_failed)
    page.on("response", response)
    page.on("pageerror", lambda err: errors.append(str(err)))
    try:
        reply = page.goto(url, wait_until="load")
        result = {
            "status": reply.status if reply else None,
            "title": page.title(),
            "heading": page.evaluate(HEADING_JS),
            "broken_images": page.evaluate(BROKEN_IMAGES_JS),
            "images": page.evaluate("() => document.images.length"),
        }
        page.wait_for_load_state("networkidle")
    finally:
        page.close()
    return {**result, "failed": failed, "errors": errors}


def test_every_page_opens_with_its_title_and_images(site_url, browser):
    base, site_dir = site_url
    problems, images = [], 0
    built = pages(site_dir)
    assert len(built) >= 15, built
    for path in built:
        rel = path.relative_to(site_dir).as_posix()
        seen = open_page(browser, f"{base}/{rel}", base)
        images += seen["images"]
        if seen["status"] != 200:
            problems.append(f"{rel}: HTTP {seen['status']}")
        if not seen["heading"]:
            problems.append(f"{rel}: no heading")
        if not seen["title"].strip():
            problems.append(f"{rel}: empty title")
        elif rel != "index.html" and " ".join(seen["heading"].split()) not in " ".join(
            seen["title"].split()
        ):
            problems.append(f"{rel}: title {seen['title']!r} lacks {seen['heading']!r}")
        problems += [f"{rel}: image {src} did not load" for src in seen["broken_images"]]
        problems += [f"{rel}: {failure}" for failure in seen["failed"]]
        problems += [f"{rel}: script error {err}" for err in seen["errors"]]
    assert problems == []
    assert images > 0  # the figures of the results pages, at least


def test_a_missing_image_is_seen(site_url, browser, tmp_path):
    """The check above can fail: a page whose image is not there is reported."""
    base, site_dir = site_url
    page = Path(site_dir) / "missing-image-check.html"
    page.write_text(
        "<html><head><title>Check</title></head><body><h1>Check</h1>"
        '<img src="no-such-image.png"></body></html>'
    )
    try:
        seen = open_page(browser, f"{base}/{page.name}", base)
    finally:
        page.unlink()
    assert seen["broken_images"] == ["no-such-image.png"]
    assert any("HTTP 404" in failure for failure in seen["failed"]), seen["failed"]
