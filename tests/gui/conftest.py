"""Fixtures of the GUI tests (helpers: gui_helpers.py)."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from gui_helpers import CHROMIUM, CHROMIUM_ARGS, LiveGui, serve


@pytest.fixture
def live_gui() -> Iterator:
    started: list[LiveGui] = []

    def start(nodes, config=None, **kw) -> LiveGui:
        lg = serve(nodes, config, **kw)
        started.append(lg)
        return lg

    yield start
    for lg in started:
        lg.stop()


@pytest.fixture(scope="module")
def playwright_chromium():
    """A function launching a headless Chromium; the test skips without Chromium or Playwright."""
    if not CHROMIUM.exists():
        pytest.skip("Chromium is not installed (apt-get install chromium)")
    sync_api = pytest.importorskip("playwright.sync_api")
    with sync_api.sync_playwright() as pw:
        browsers = []

        def launch():
            b = pw.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
            browsers.append(b)
            return b

        yield launch
        for b in browsers:
            b.close()
