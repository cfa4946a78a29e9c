"""``botlab node NAME``: run one node in this process, in real time, over LCM (as on the robot)."""

from __future__ import annotations

import argparse

from botlab.cli.common import config_from_args
from botlab.runtime import registry
from botlab.runtime.bus import UDPM
from botlab.runtime.realtime import RealtimeRunner


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("node", help="run one node in real time over LCM (one node per process)",
                       description="Run a node in real time. Known nodes: "
                                   + (", ".join(sorted(registry.NODES)) or "none"))
    p.add_argument("name", metavar="NAME", help="the node to run")
    p.add_argument("--url", default=UDPM, help=f"LCM URL (default {UDPM})")
    p.add_argument("--duration", type=float, default=None, help="seconds to run (default: until Ctrl-C)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    node = registry.create(args.name, config_from_args(args))
    RealtimeRunner([node], url=args.url).run(args.duration)
    return 0
