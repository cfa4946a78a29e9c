"""Run the report's sections into a folder and write its page (see the package docstring)."""

from __future__ import annotations

from typing import Any

import datetime
import time
import traceback
from collections.abc import Callable
from pathlib import Path

from botlab import __version__
from botlab.bench.common import machine
from botlab.config import Config
from botlab.report import acting, benchmarks, exploration, perception, planning
from botlab.report.common import Context, Figure, Item
from botlab.report.html import write_page

Step = tuple[str, Callable[[Context], list[Item]]]


def sections(quick: bool) -> list[tuple[str, list[Step]]]:
    return [
        ("Acting: calibration, controllers, odometry", list(acting.STEPS)),
        ("Perception: SLAM", list(perception.STEPS)),
        ("Planning: A*", list(planning.STEPS)),
        ("Beyond the lab: exploration and global localization", list(exploration.STEPS)),
        ("Benchmarks", benchmarks.steps(quick)),
    ]


def build_report(config: Config, out: Path, quick: bool = False, seed: int = 0, command: str = "botlab report",
                 on_step: Callable[[str], None] | None = None) -> dict:
    """Run every step into ``out`` and write ``out/index.html``; returns the run's summary
    (steps with their seconds, items and errors; the figure files; ``ok`` when no step failed).
    ``on_step(name)`` is called as each step starts and once more (with "") at the end."""
    out.mkdir(parents=True, exist_ok=True)
    ctx = Context(config, out, quick, seed)
    wall0 = time.perf_counter()
    started = datetime.datetime.now().astimezone()
    page: list[tuple[str, list[Item], list[str]]] = []
    steps = []
    for section, section_steps in sections(quick):
        items: list[Item] = []
        errors: list[str] = []
        for name, fn in section_steps:
            if on_step:
                on_step(name)
            t0 = time.perf_counter()
            entry: dict[str, Any] = {"section": section, "step": name}
            try:
                made = fn(ctx)
                items += made
                entry["items"] = [i.png if isinstance(i, Figure) else i.title for i in made]
            except Exception as exc:  # noqa: BLE001 - one failed step must not lose the rest of the report
                errors.append(f"step '{name}' failed: {type(exc).__name__}: {exc}")
                entry["error"] = traceback.format_exc()
            entry["wall_s"] = round(time.perf_counter() - t0, 2)
            steps.append(entry)
        page.append((section, items, errors))
    if on_step:
        on_step("")
    wall = time.perf_counter() - wall0
    m = machine()
    meta = [("command", command), ("mode", "quick (shorter drives, fewer repeats)" if quick else "full"),
            ("seed", str(seed)), ("botlab", __version__), ("made", started.strftime("%Y-%m-%d %H:%M %Z")),
            ("took", f"{wall:.0f} s"), ("machine", (f"{m['cpu']}, {m['cores']} cores, Python {m['python']}, "
                                                   f"load average {m['load_average_1min']} at the end")),
            ("data", "every figure is drawn from data made in this run; logs and maps in data/")]
    index = write_page(out / "index.html", "botlab report", meta, page)
    figures = [i.png for _, items, _ in page for i in items if isinstance(i, Figure)]
    return {"out": str(out), "index": str(index), "quick": quick, "seed": seed, "wall_s": round(wall, 1),
            "figures": figures, "tables": sum(1 for _, items, _ in page for i in items if not isinstance(i, Figure)),
            "steps": steps, "ok": not any("error" in s for s in steps), "machine": m}
