"""Fixtures of the GUI tests: a GUI served beside a lockstep simulation paced to real time."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from dataclasses import dataclass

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
