"""What the report's sections share: its items (figures and tables), the run's context, figures
without pyplot, and a node that keeps what was published on a few channels.

Every figure is drawn from data made in the same ``botlab report`` run; each item names the
command that makes the same data on its own (``command``), and the report's own command line
is on the page.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure as MplFigure

from botlab.config import Config
from botlab.fileio import atomic_path
from botlab.runtime.lockstep import LockstepRunner
from botlab.runtime.node import Node


@dataclass
class Figure:
    """A PNG in the report folder (``png``: its file name there)."""

    title: str
    png: str
    caption: str
    command: str


@dataclass
class Table:
    title: str
    header: list[str]
    rows: list[list[Any]]
    caption: str
    command: str


Item = Figure | Table


@dataclass
class Context:
    """One report run: the configuration, the output folder (``data`` holds the logs and maps
    the figures come from), quick mode, and results that later steps reuse (``shared``)."""

    config: Config
    out: Path
    quick: bool
    seed: int = 0
    shared: dict[str, Any] = field(default_factory=dict)

    @property
    def data(self) -> Path:
        d = self.out / "data"
        d.mkdir(parents=True, exist_ok=True)
        return d

    def rel(self, path: Path) -> str:
        """``path`` as the page's commands name it (relative to the report folder)."""
        try:
            return str(Path(path).relative_to(self.out))
        except ValueError:
            return str(path)


def new_figure(rows: int = 1, cols: int = 1, size: tuple[float, float] = (8, 5), **kw):
    """A matplotlib figure without pyplot (no GUI backend, no global state) and its axes."""
    fig = MplFigure(figsize=size)
    return fig, fig.subplots(rows, cols, **kw)


def save(fig: MplFigure, ctx: Context, name: str) -> str:
    """Write ``fig`` to ``ctx.out/name`` (atomically) and return ``name``."""
    fig.tight_layout()
    with atomic_path(ctx.out / name) as tmp:
        fig.savefig(tmp, format="png", dpi=100)
    return name


def run_lockstep(nodes: list[Node], done: Callable[[], bool], limit_s: float) -> LockstepRunner:
    """Run ``nodes`` in simulated time until ``done()`` or ``limit_s`` simulated seconds."""
    runner = LockstepRunner(nodes)
    runner.run_for(limit_s, stop=done)
    runner.stop()
    return runner


class Collector(Node):
    """Keeps every message published on the given channels: ``messages[channel]`` is a list of
    (runtime utime at receipt, decoded message)."""

    name = "report_collector"

    def __init__(self, types: dict[str, type]) -> None:
        super().__init__()
        self.messages: dict[str, list[tuple[int, Any]]] = {c: [] for c in types}
        for channel, msg_type in types.items():
            self.subscribe(channel, msg_type, self._keeper(channel))

    def _keeper(self, channel: str) -> Callable[[Any], None]:
        return lambda m: self.messages[channel].append((self.now(), m))

    def poses(self, channel: str) -> np.ndarray:
        """Rows (utime s, x, y, theta) of a pose channel, stamped with the messages' own utime."""
        rows = [(m.utime * 1e-6, m.x, m.y, m.theta) for _, m in self.messages[channel]]
        return np.array(rows, dtype=float).reshape(-1, 4)
