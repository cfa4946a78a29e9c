"""Fixtures of the GUI tests: a GUI served beside a lockstep simulation paced to real time."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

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


# ----- the browser: Debian's Chromium driven by Playwright (no browser download) -------------

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]
ARTIFACTS = Path(__file__).resolve().parents[2] / "artifacts" / "gui"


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


def screenshot(page, name: str) -> Path:
    """Save a screenshot of ``page`` as a test artefact (artifacts/gui/NAME.png)."""
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    path = ARTIFACTS / f"{name}.png"
    page.screenshot(path=str(path))
    return path
