"""``botlab node NAME``: run one node in this process, in real time, over LCM (as on the robot)."""

from __future__ import annotations

import argparse
import time

from botlab.cli.common import add_json, config_from_args, emit
from botlab.runtime import registry
from botlab.runtime.bus import UDPM
from botlab.runtime.realtime import RealtimeRunner


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("node", help="run one node in real time over LCM (one node per process)",
                       description="Run a node in real time until Ctrl-C (or --duration); then say what "
                                   "it published. Known nodes: " + (", ".join(sorted(registry.NODES)) or "none"))
    p.add_argument("name", metavar="NAME", help="the node to run")
    p.add_argument("--url", default=UDPM, help=f"LCM URL (default {UDPM})")
    p.add_argument("--duration", type=float, default=None, help="seconds to run (default: until Ctrl-C)")
    add_json(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    node = registry.create(args.name, config_from_args(args))
    runner = RealtimeRunner([node], url=args.url)
    t0 = time.monotonic()
    runner.run(args.duration)
    result = {"node": args.name, "url": args.url, "seconds": round(time.monotonic() - t0, 2),
              "published": dict(sorted(runner.bus.published.items())),
              "decode_errors": dict(runner.bus.decode_errors)}
    emit(args, result, lambda r: f"{r['node']}: {r['seconds']:.1f} s; published "
         + (", ".join(f"{c} {n}" for c, n in r["published"].items()) or "nothing"))
    return 0
