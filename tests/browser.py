"""The one headless-browser harness of the page tests (Debian's Chromium through Playwright):
a tab that records console errors, page errors, failed requests and any network request (a
page must work offline: only file://, data: and blob: URLs load)."""

from contextlib import contextmanager
from pathlib import Path

import pytest

CHROMIUM = Path("/usr/bin/chromium")
IMAGES_JS = (
    "() => [...document.images].map(i => [i.getAttribute('src'), i.complete, i.naturalWidth])"
)


def chromium_or_skip():
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        pytest.skip("playwright is not installed (pip install -e '.[dev]')")
    if not CHROMIUM.exists():
        pytest.skip(f"{CHROMIUM} missing: run `make system` (scripts/ensure_chromium.sh)")


@contextmanager
def offline_tab(width: int = 1300, height: int = 900):
    """(tab, problems): a fresh headless Chromium tab and the list its listeners fill."""
    chromium_or_skip()
    from playwright.sync_api import sync_playwright

    problems = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), args=["--no-sandbox"])
        try:
            tab = browser.new_page(viewport={"width": width, "height": height})
            tab.on(
                "console",
                lambda m: (
                    problems.append(f"console {m.type}: {m.text}")
                    if m.type in ("error", "assert")
                    else None
                ),
            )
            tab.on("pageerror", lambda e: problems.append(f"page error: {e}"))
            tab.on("requestfailed", lambda r: problems.append(f"request failed: {r.url}"))

            def offline(route):
                if route.request.url.startswith(("file://", "data:", "blob:")):
                    return route.continue_()
                problems.append(f"network request: {route.request.url}")
                return route.abort()

            tab.route("**/*", offline)
            yield tab, problems
        finally:
            browser.close()


def broken_images(tab) -> tuple[int, list]:
    """(images on the page, the sources of those that did not load)."""
    images = tab.evaluate(IMAGES_JS)
    return len(images), [src for src, done, w in images if not done or w == 0]
