"""``botlab launch``: the stack as separate processes in real time over udpm, as on the robot.

Each node runs as ``botlab node NAME`` in its own process; this command starts them, samples
each one's resident memory once a second, restarts a node that dies (``--restart``), and at the
end stops them all and reports, per node, whether it stayed up and how its memory grew. With
``--log FILE`` a ``botlab log record`` process records the bus; on Ctrl-C or SIGTERM every
child is stopped with SIGTERM, so the recording is closed with all it received.
"""

from __future__ import annotations

import argparse
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field

from botlab.cli.common import add_json, emit
from botlab.progress import progress
from botlab.errors import BotlabError
from botlab.runtime import registry
from botlab.runtime.bus import UDPM


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("launch", help="run nodes as separate real-time processes over LCM",
                       description="Start each node as its own process (botlab node NAME), watch "
                                   "them, and report uptime and memory. Known nodes: "
                                   + (", ".join(sorted(registry.NODES)) or "none"))
    p.add_argument("nodes", nargs="+", metavar="NODE")
    p.add_argument("--url", default=UDPM, help=f"LCM URL (default {UDPM})")
    p.add_argument("--duration", type=float, default=None, help="seconds to run (default: until Ctrl-C)")
    p.add_argument("--restart", action="store_true", help="restart a node that exits")
    p.add_argument("--log", metavar="OUT.log", help="record every channel of the bus to this log")
    add_json(p)
    p.set_defaults(func=run)


def rss_kib(pid: int) -> int | None:
    """Resident memory of a process in KiB (Linux /proc), None if it is gone."""
    try:
        with open(f"/proc/{pid}/status") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


@dataclass
class Child:
    name: str
    argv: list[str]
    proc: subprocess.Popen | None = None
    restarts: int = 0
    exits: list[int] = field(default_factory=list)
    rss: list[int] = field(default_factory=list)

    def start(self) -> None:
        # a node's own summary goes to stderr: stdout is the launch's (its --json)
        self.proc = subprocess.Popen(self.argv, stdin=subprocess.DEVNULL, stdout=sys.stderr)

    def report(self, warmup: int) -> dict:
        settled = self.rss[warmup:] or self.rss
        first, last = (settled[0], settled[-1]) if settled else (None, None)
        return {
            "node": self.name, "restarts": self.restarts, "exit_codes": self.exits,
            "stayed_up": not self.exits, "rss_kib_start": first, "rss_kib_end": last,
            "rss_kib_max": max(settled) if settled else None,
            "rss_growth": (last - first) / first if first and last is not None else None,
        }


def run(args: argparse.Namespace) -> int:
    for name in args.nodes:
        if name not in registry.NODES:
            raise BotlabError(f"unknown node {name!r}; known: {', '.join(sorted(registry.NODES))}")
    base = [sys.executable, "-m", "botlab"]
    if args.config:
        base += ["--config", args.config]
    for item in args.overrides:
        base += ["--set", item]
    children = [Child(n, base + ["node", n, "--url", args.url]) for n in args.nodes]
    if args.log:
        children.append(Child("log record", base + ["log", "record", args.log, "--url", args.url]))
    stop = False

    def on_signal(*_a) -> None:
        nonlocal stop
        stop = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    for c in children:
        c.start()
    t0 = time.monotonic()
    bar = progress(total=args.duration, desc="launch", unit="s")
    try:
        while not stop and (args.duration is None or time.monotonic() - t0 < args.duration):
            time.sleep(1.0)
            bar.update(1)
            for c in children:
                if c.proc is None:
                    continue
                code = c.proc.poll()
                if code is None:
                    kib = rss_kib(c.proc.pid)
                    if kib:
                        c.rss.append(kib)
                    continue
                c.exits.append(code)
                if args.restart:
                    c.restarts += 1
                    c.start()
                else:
                    c.proc = None
    finally:
        bar.close()
        for c in children:
            if c.proc and c.proc.poll() is None:
                c.proc.terminate()
        for c in children:
            if c.proc:
                try:
                    c.proc.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    c.proc.kill()
    # Start-up (imports, compilation, the map filling in) is not growth: growth is counted from
    # the fifth minute, or from the first sixth of a shorter run.
    reports = [c.report(warmup=min(300, len(c.rss) // 6)) for c in children]
    result = {"seconds": round(time.monotonic() - t0, 1), "nodes": reports}
    emit(args, result, lambda r: "\n".join(
        f"{n['node']:<20} {'up' if n['stayed_up'] else 'exited ' + str(n['exit_codes'])}"
        f"  rss {n['rss_kib_start']} -> {n['rss_kib_end']} KiB" for n in r["nodes"]))
    return 0 if all(n["stayed_up"] for n in reports) else 1
