"""The benchmark schema and timing helpers.

A result is ``{"bench", "machine", "figures": [figure...]}``; a figure is
``{"name", "unit", "median", "spread": {"min", "max", "p25", "p75"}, "n", "params", "peers"}``,
``peers`` mapping each peer's name to a figure of its own measured in the same run, so that
ratios are between numbers taken side by side. Medians, never means: machines are shared.
"""

from __future__ import annotations

import os
import platform
import time
from collections.abc import Callable
from typing import Any

import numpy as np


def machine() -> dict[str, Any]:
    """Cores, CPU model, Python and the current load average of this machine."""
    model = platform.processor() or ""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    # the load when the run began: the machine is shared, and its load moves every timing
    return {"cores": os.cpu_count(), "cpu": model, "python": platform.python_version(),
            "platform": platform.platform(), "load_average_1min": round(os.getloadavg()[0], 2)}


def timings(fn: Callable[[], Any], repeats: int, warmup: int = 1, setup: Callable[[], Any] | None = None) -> np.ndarray:
    """Seconds taken by each of ``repeats`` calls of ``fn`` (``setup`` runs untimed before each)."""
    for _ in range(warmup):
        if setup:
            setup()
        fn()
    out = np.empty(repeats)
    for i in range(repeats):
        if setup:
            setup()
        t0 = time.perf_counter()
        fn()
        out[i] = time.perf_counter() - t0
    return out


def figure(name: str, samples, unit: str, params: dict | None = None,
           peers: dict[str, dict] | None = None, scale: float = 1.0, **extra: Any) -> dict[str, Any]:
    """A figure from raw samples (multiplied by ``scale``, e.g. 1e3 for seconds -> ms)."""
    s = np.asarray(samples, dtype=float) * scale
    fig = {
        "name": name, "unit": unit, "median": float(np.median(s)),
        "spread": {"min": float(s.min()), "max": float(s.max()),
                   "p25": float(np.percentile(s, 25)), "p75": float(np.percentile(s, 75))},
        "n": int(s.size), "params": params or {}, "peers": peers or {},
    }
    fig.update(extra)
    return fig


def result(bench: str, figures: list[dict]) -> dict[str, Any]:
    return {"bench": bench, "machine": machine(), "figures": figures}
