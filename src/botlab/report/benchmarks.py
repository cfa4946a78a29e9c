"""The benchmark tables of the report: ``botlab bench NAME`` run inside the report, each a table
of its figures (median, spread, peers measured in the same run). All benchmarks in a full
report; in a quick one the cheap ones (the particle filter's is shared with its figure)."""

from __future__ import annotations

import importlib
import json
from collections.abc import Callable

from botlab.bench import BENCHES
from botlab.bench.common import ROW_HEADER, result, rows
from botlab.fileio import atomic_open
from botlab.report.common import Context, Item, Table

QUICK_BENCHES = ("pf", "mapping")


def names(quick: bool) -> list[str]:
    return [n for n in sorted(BENCHES) if not quick or n in QUICK_BENCHES]


def bench_step(name: str) -> Callable[[Context], list[Item]]:
    def step(ctx: Context) -> list[Item]:
        figures = ctx.shared.get(f"bench:{name}")
        if figures is None:
            figures = ctx.shared[f"bench:{name}"] = importlib.import_module(BENCHES[name]).run(ctx.config, ctx.quick)
        res = result(name, figures)
        ctx.shared.setdefault("bench_results", []).append(res)
        with atomic_open(ctx.out / "benchmarks.json", "w") as fh:
            json.dump({"bench": "all", "results": ctx.shared["bench_results"]}, fh, indent=2)
        m = res["machine"]
        return [Table(f"Benchmark: {name}", ROW_HEADER, rows(res),
                      f"{m['cpu']}, {m['cores']} cores, load average {m['load_average_1min']} when the table was "
                      "made; all results of this run in benchmarks.json.",
                      f"botlab bench {name}" + (" --quick" if ctx.quick else "") + " --json")]
    return step


def steps(quick: bool) -> list[tuple[str, Callable[[Context], list[Item]]]]:
    return [(f"bench {n}", bench_step(n)) for n in names(quick)]
