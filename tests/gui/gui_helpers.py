"""Helpers of the GUI tests (imported by name; fixtures are in conftest.py): a GUI served beside
a lockstep simulation paced to real time, the browser's settings, and screenshots."""

from __future__ import annotations

import time

import threading
from dataclasses import dataclass
from pathlib import Path

from botlab.config import Config, default_config
from botlab.gui.server import GuiHandle, start_in_thread
from botlab.runtime.lockstep import LockstepRunner
from botlab.runtime.node import Node
from botlab.runtime.pacing import PacedRunner


@dataclass
class LiveGui:
    gui: GuiHandle
    runner: LockstepRunner
    paced: PacedRunner
    thread: threading.Thread

    def stop(self) -> None:
        self.paced.request_stop()
        self.thread.join(10)
        self.gui.stop()


def serve(nodes: list[Node], config: Config | None = None, speed: float = 1.0, **kw) -> LiveGui:
    """Start ``nodes`` in a lockstep runner paced at ``speed`` x real time, with the GUI."""
    config = config or default_config()
    runner = LockstepRunner(nodes)
    gui = start_in_thread(config, runner=runner, port=0, **kw)
    paced = PacedRunner(runner, speed=speed)
    thread = threading.Thread(target=paced.run, name="paced-sim", daemon=True)
    thread.start()
    return LiveGui(gui, runner, paced, thread)


# ----- the browser: Debian's Chromium driven by Playwright (no browser download) -------------

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]
ARTIFACTS = Path(__file__).resolve().parents[2] / "artifacts" / "gui"


def new_page(browser, viewport: dict, csp: bool = False):
    """A page in a fresh context. Playwright's ``wait_for_function`` evaluates its predicate as
    a string, which the GUI's Content-Security-Policy (no eval) forbids: tests that wait on the
    page bypass the CSP unless ``csp``; the CSP itself is tested with ``csp=True``."""
    return browser.new_context(viewport=viewport, bypass_csp=not csp).new_page()


# Canvas pixels compared in the page (a whole canvas through Playwright is megabytes of JSON).
KEEP_CANVAS = """() => { const c = document.getElementById('canvas');
    window.__kept = c.getContext('2d').getImageData(0, 0, c.width, c.height).data; }"""
# Pixels that differ from the kept ones (summed |RGB difference| over 60), and of those, the
# ones the kept canvas shows in the particles' purple (red and blue well above green).
CANVAS_CHANGES = """() => { const c = document.getElementById('canvas'), a = window.__kept;
    const b = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
    let changed = 0, purple = 0;
    for (let i = 0; i < a.length; i += 4) {
        const d = Math.abs(a[i] - b[i]) + Math.abs(a[i + 1] - b[i + 1]) + Math.abs(a[i + 2] - b[i + 2]);
        if (d <= 60) continue;
        changed++;
        if (a[i] - a[i + 1] > 40 && a[i + 2] - a[i + 1] > 40) purple++;
    }
    return {changed, purple}; }"""


def canvas_changes(page, toggle) -> dict:
    """How the map canvas changes when ``toggle()`` runs, between two renders of one state
    (the page holds its frames meanwhile): ``{changed, purple}`` pixel counts."""
    page.evaluate("botgui.hold(true)")
    try:
        page.wait_for_timeout(100)
        page.evaluate(KEEP_CANVAS)
        toggle()
        page.wait_for_timeout(200)
        return page.evaluate(CANVAS_CHANGES)
    finally:
        page.evaluate("botgui.hold(false)")


def screenshot(page, name: str) -> Path:
    """Save a screenshot of ``page`` as a test artefact (artifacts/gui/NAME.png)."""
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    path = ARTIFACTS / f"{name}.png"
    page.screenshot(path=str(path))
    return path


def wait_for(predicate, timeout: float, what: str, poll: float = 0.1):
    """``predicate()``'s first truthy value, polled until ``timeout`` s (AssertionError naming ``what``)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(poll)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")
