"""The benchmark schema and timing helpers.

A result is ``{"bench", "machine", "figures": [figure...]}``; a figure is
``{"name", "unit", "median", "spread": {"min", "max", "p25", "p75"}, "n", "params", "peers"}``,
``peers`` mapping each peer's name to a figure of its own measured in the same run, so that
ratios are between numbers taken side by side. Medians, never means: machines are shared.

Timed figures are made from :class:`Timings`: each call's wall time and the process's CPU time
over it. The figure's ``median`` and ``spread`` are then the CPU time (``"clock": "process
cpu"``) and ``wall`` holds the same statistics of the wall time: on a loaded machine a call's
wall time includes whatever the scheduler gave other processes meanwhile, and a long call is
pre-empted far more often than a short one, so ratios between a fast and a slow program are
taken on CPU time. Latency (what a 10 Hz loop waits for, or threads against one thread) is a
wall-time question, and the wall figures stay beside the CPU ones.
"""

from __future__ import annotations

import importlib

import os
import platform
import time
from pathlib import Path
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

# The lab's reference data beside a checkout (``../shared/data/botlab``), when it is there.
SHARED_DATA = Path(__file__).resolve().parents[4] / "shared" / "data" / "botlab"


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


@dataclass(frozen=True)
class Timings:
    """Seconds of wall time and of this process's CPU time (all its threads) per call."""

    wall: np.ndarray
    cpu: np.ndarray

    def __len__(self) -> int:
        return int(self.wall.size)

    @property
    def median_cpu(self) -> float:
        return float(np.median(self.cpu))

    @property
    def median_wall(self) -> float:
        return float(np.median(self.wall))

    def __add__(self, other: "Timings") -> "Timings":
        return Timings(np.concatenate([self.wall, other.wall]), np.concatenate([self.cpu, other.cpu]))


def timings(fn: Callable[[], Any], repeats: int, warmup: int = 1, setup: Callable[[], Any] | None = None) -> Timings:
    """Wall and CPU seconds of each of ``repeats`` calls of ``fn`` (``setup`` runs untimed
    before each)."""
    for _ in range(warmup):
        if setup:
            setup()
        fn()
    wall, cpu = np.empty(repeats), np.empty(repeats)
    for i in range(repeats):
        if setup:
            setup()
        c0 = time.process_time_ns()
        t0 = time.perf_counter_ns()
        fn()
        t1 = time.perf_counter_ns()
        c1 = time.process_time_ns()
        wall[i], cpu[i] = (t1 - t0) * 1e-9, (c1 - c0) * 1e-9
    return Timings(wall, cpu)


def _stats(s: np.ndarray) -> dict[str, float]:
    return {"median": float(np.median(s)), "min": float(s.min()), "max": float(s.max()),
            "p25": float(np.percentile(s, 25)), "p75": float(np.percentile(s, 75))}


def figure(name: str, samples, unit: str, params: dict | None = None,
           peers: dict[str, dict] | None = None, scale: float = 1.0, **extra: Any) -> dict[str, Any]:
    """A figure from raw samples (multiplied by ``scale``, e.g. 1e3 for seconds -> ms); from
    :class:`Timings` its median is the CPU time and ``wall`` the wall time's statistics."""
    wall = None
    if isinstance(samples, Timings):
        wall = _stats(samples.wall * scale)
        samples = samples.cpu
    s = np.asarray(samples, dtype=float) * scale
    st = _stats(s)
    fig = {
        "name": name, "unit": unit, "median": st.pop("median"), "spread": st,
        "n": int(s.size), "params": params or {}, "peers": peers or {},
    }
    if wall is not None:
        fig["clock"] = "process cpu"
        fig["wall"] = wall
    fig.update(extra)
    return fig


# Peers a benchmark wanted but could not import in this process: module -> one line saying how to
# install it. :func:`result` reports them (and forgets them).
_MISSING_PEERS: dict[str, str] = {}
PEER_PACKAGES = {"networkx": "networkx>=3", "pyastar2d": "pyastar2d", "amcl": "amcl>=0.1.2"}


def peer(module: str):
    """The peer's module, or None when it is not installed (noted for :func:`result`)."""
    try:
        return importlib.import_module(module)
    except ImportError:
        _MISSING_PEERS[module] = (f"peer {module} is not installed, so it is not measured: "
                                  f"pip install '{PEER_PACKAGES.get(module, module)}' (or pip install -e '.[bench]')")
        return None


def result(bench: str, figures: list[dict], started: dict[str, Any] | None = None) -> dict[str, Any]:
    """A bench's result; ``started``: :func:`machine` taken when it began (the load then and now)."""
    missing = [_MISSING_PEERS.pop(k) for k in sorted(_MISSING_PEERS)]
    m = dict(started) if started else machine()
    if started:
        m["load_average_1min_end"] = round(os.getloadavg()[0], 2)
    return {"bench": bench, "machine": m, "figures": figures, "missing_peers": missing}


def _fmt(v: float) -> str:
    return f"{v:,.0f}" if abs(v) >= 1e4 else f"{v:.4g}"


def rows(res: dict[str, Any]) -> list[list[str]]:
    """One row per figure of a result: name, median, unit, p25-p75, n, the wall-time median
    (timed figures), and each peer's median with ours as a fraction of it (for times: how many
    times faster we are, on the clock both figures share: CPU time where both have it)."""
    out = []
    for f in res["figures"]:
        peers = []
        for name, p in f["peers"].items():
            text = f"{name}: {_fmt(p['median'])} {p['unit']}"
            if p["unit"] == f["unit"] and f["unit"] in ("ms", "s", "us") and f["median"] > 0:
                same_clock = p.get("clock") == f.get("clock")
                text += f" ({p['median'] / f['median']:.3g}x ours{'' if same_clock else ', mixed clocks'})"
            peers.append(text)
        s = f["spread"]
        wall = f"{_fmt(f['wall']['median'])}" if "wall" in f else ""
        out.append([f["name"], _fmt(f["median"]), f["unit"], f"{_fmt(s['p25'])}-{_fmt(s['p75'])}", str(f["n"]),
                    wall, "; ".join(peers)])
    return out


ROW_HEADER = ["figure", "median (CPU where timed)", "unit", "p25-p75", "n", "wall median", "peers (same run)"]


def to_markdown(res: dict[str, Any]) -> str:
    """A result (one bench, or ``{"bench": "all", "results": [...]}``) as Markdown tables."""
    out = []
    for r in res.get("results", [res]):
        m = r["machine"]
        load = f"load average {m.get('load_average_1min', '?')} at the start"
        if "load_average_1min_end" in m:
            load += f", {m['load_average_1min_end']} at the end"
        out += [f"### {r['bench']}", "",
                f"{m['cpu']}, {m['cores']} cores, Python {m['python']}, {load}", "",
                "| " + " | ".join(ROW_HEADER) + " |", "|" + "---|" * len(ROW_HEADER)]
        out += ["| " + " | ".join(c.replace("|", "/") for c in row) + " |" for row in rows(r)]
        out.append("")
    return "\n".join(out)
