"""The benchmark tables of the report: ``botlab bench NAME`` run inside the report, each a table
of its figures (median, spread, peers measured in the same run).

A full report runs every benchmark: the particle filter's in full (its figures are the lab
report's, shared with the perception section), the others in their quick mode, so that the
report stays within its ten minutes (``botlab bench all`` runs them all in full: BENCHMARKS.md).
A quick report runs only the cheap ones, quick."""

from __future__ import annotations

import importlib
import json
from collections.abc import Callable

from botlab.bench import BENCHES
from botlab.bench.common import ROW_HEADER, result, rows
from botlab.fileio import atomic_open
from botlab.report.common import Context, Item, Table

QUICK_BENCHES = ("pf", "mapping")
FULL_IN_FULL_REPORT = ("pf",)


def names(quick: bool) -> list[str]:
    return [n for n in sorted(BENCHES) if not quick or n in QUICK_BENCHES]


def bench_quick(name: str, quick_report: bool) -> bool:
    """Whether the report runs benchmark ``name`` in its quick mode."""
    return quick_report or name not in FULL_IN_FULL_REPORT


def bench_step(name: str) -> Callable[[Context], list[Item]]:
    def step(ctx: Context) -> list[Item]:
        quick = bench_quick(name, ctx.quick)
        figures = ctx.shared.get(f"bench:{name}")
        if figures is None:
            figures = ctx.shared[f"bench:{name}"] = importlib.import_module(BENCHES[name]).run(ctx.config, quick)
        res = result(name, figures)
        ctx.shared.setdefault("bench_results", []).append(res)
        with atomic_open(ctx.out / "benchmarks.json", "w") as fh:
            json.dump({"bench": "all", "results": ctx.shared["bench_results"]}, fh, indent=2)
        m = res["machine"]
        return [Table(f"Benchmark: {name}", ROW_HEADER, rows(res),
                      f"{m['cpu']}, {m['cores']} cores, load average {m['load_average_1min']} when the table was "
                      "made; all results of this run in benchmarks.json.",
                      f"botlab bench {name}" + (" --quick" if quick else "") + " --json")]
    return step


def steps(quick: bool) -> list[tuple[str, Callable[[Context], list[Item]]]]:
    return [(f"bench {n}", bench_step(n)) for n in names(quick)]
