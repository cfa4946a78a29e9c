"""``botlab bench [NAME|all] [--quick] [--json]``: speed measurements, one JSON schema."""

from __future__ import annotations

import argparse
import importlib
import inspect
import sys

from botlab.bench import BENCHES
from botlab.bench.common import machine, result, to_markdown
from botlab.cli.common import add_json, config_from_args, emit
from botlab.errors import BotlabError
from botlab.fileio import atomic_open


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="benchmarks (JSON out)",
                       description="Run a benchmark: " + ", ".join(sorted(BENCHES)) + ", or all.")
    p.add_argument("name", nargs="?", default="all", metavar="NAME")
    p.add_argument("--quick", action="store_true", help="fewer repeats (a smoke run)")
    p.add_argument("--out", metavar="FILE", help="also write the JSON result to FILE")
    p.add_argument("--markdown", metavar="FILE", help="also write the result as Markdown tables to FILE")
    p.add_argument("--datasets", metavar="A,B", help="realdata: the datasets to run (default: all)")
    p.add_argument("--modes", metavar="A,B", help="realdata: the SLAM modes to run (default: all)")
    p.add_argument("--artifacts", metavar="DIR", help="realdata: where maps, logs and pictures go "
                                                      "(default: bench_realdata)")
    add_json(p)
    p.set_defaults(func=run)


def _options(args: argparse.Namespace) -> dict:
    """The benchmark-specific options given, as ``run`` keyword arguments."""
    split = lambda v: [x.strip() for x in v.split(",") if x.strip()]  # noqa: E731
    given = {"datasets_": args.datasets and split(args.datasets), "modes": args.modes and split(args.modes),
             "artifacts": args.artifacts}
    return {k: v for k, v in given.items() if v}


def _text(res: dict) -> str:
    lines = []
    for bench in res["results"]:
        lines.append(f"{bench['bench']} ({bench['machine']['cpu']}, {bench['machine']['cores']} cores)")
        for f in bench["figures"]:
            peers = "".join(f"; {k} {v['median']:.4g}" for k, v in f["peers"].items())
            lines.append(f"  {f['name']:<48} median {f['median']:.4g} {f['unit']}{peers}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    import json

    names = sorted(BENCHES) if args.name == "all" else [args.name]
    for n in names:
        if n not in BENCHES:
            raise BotlabError(f"unknown benchmark {n!r}; known: {', '.join(sorted(BENCHES))}, all")
    options = _options(args)
    config = config_from_args(args)
    results = []
    for n in names:
        module = importlib.import_module(BENCHES[n])
        accepted = inspect.signature(module.run).parameters
        extra = [k for k in options if k not in accepted]
        if extra:
            raise BotlabError(f"bench {n} takes no --{extra[0].rstrip('_')}")
        started = machine()
        results.append(result(n, module.run(config, quick=args.quick, **options), started))
        for line in results[-1]["missing_peers"]:
            print(f"botlab: bench {n}: {line}", file=sys.stderr)
    out = results[0] if len(results) == 1 else {"bench": "all", "results": results}
    if args.out:
        with atomic_open(args.out, "w") as fh:
            json.dump(out, fh, indent=2)
    if args.markdown:
        with atomic_open(args.markdown, "w") as fh:
            fh.write(to_markdown(out))
    emit(args, out, lambda r: _text(r if "results" in r else {"results": [r]}))
    return 0
