"""The benchmark schema and timing helpers.

A result is ``{"bench", "machine", "figures": [figure...]}``; a figure is
``{"name", "unit", "median", "spread": {"min", "max", "p25", "p75"}, "n", "params", "peers"}``,
``peers`` mapping each peer's name to a figure of its own measured in the same run, so that
ratios are between numbers taken side by side. Medians, never means: machines are shared.
"""

from __future__ import annotations

import importlib

import os
import platform
import time
from pathlib import Path
from collections.abc import Callable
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


def result(bench: str, figures: list[dict]) -> dict[str, Any]:
    missing = [_MISSING_PEERS.pop(k) for k in sorted(_MISSING_PEERS)]
    return {"bench": bench, "machine": machine(), "figures": figures, "missing_peers": missing}


def _fmt(v: float) -> str:
    return f"{v:,.0f}" if abs(v) >= 1e4 else f"{v:.4g}"


def rows(res: dict[str, Any]) -> list[list[str]]:
    """One row per figure of a result: name, median, unit, p25-p75, n, and each peer's median
    with ours as a fraction of it (for times: how many times faster we are)."""
    out = []
    for f in res["figures"]:
        peers = []
        for name, p in f["peers"].items():
            text = f"{name}: {_fmt(p['median'])} {p['unit']}"
            if p["unit"] == f["unit"] and f["unit"] in ("ms", "s", "us") and f["median"] > 0:
                text += f" ({p['median'] / f['median']:.3g}x ours)"
            peers.append(text)
        s = f["spread"]
        out.append([f["name"], _fmt(f["median"]), f["unit"], f"{_fmt(s['p25'])}-{_fmt(s['p75'])}", str(f["n"]),
                    "; ".join(peers)])
    return out


ROW_HEADER = ["figure", "median", "unit", "p25-p75", "n", "peers (same run)"]


def to_markdown(res: dict[str, Any]) -> str:
    """A result (one bench, or ``{"bench": "all", "results": [...]}``) as Markdown tables."""
    out = []
    for r in res.get("results", [res]):
        m = r["machine"]
        out += [f"### {r['bench']}", "",
                f"{m['cpu']}, {m['cores']} cores, Python {m['python']}, load average {m.get('load_average_1min', '?')} "
                "at the start", "",
                "| " + " | ".join(ROW_HEADER) + " |", "|" + "---|" * len(ROW_HEADER)]
        out += ["| " + " | ".join(c.replace("|", "/") for c in row) + " |" for row in rows(r)]
        out.append("")
    return "\n".join(out)
