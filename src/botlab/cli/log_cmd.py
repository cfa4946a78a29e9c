"""``botlab log info`` (channels, types, counts, rates, duration) and ``botlab log record``."""

from __future__ import annotations

import argparse

from botlab.cli.common import add_json, emit
from botlab.runtime.bus import UDPM
from botlab.runtime.lcmlog import log_info
from botlab.runtime.realtime import RealtimeRunner
from botlab.runtime.recorder import LogRecorder


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("log", help="inspect and record LCM logs")
    lsub = p.add_subparsers(dest="log_command", metavar="ACTION", required=True)
    i = lsub.add_parser("info", help="each channel, its type, count and rate, and the duration")
    i.add_argument("file", metavar="FILE")
    add_json(i)
    i.set_defaults(func=info)
    r = lsub.add_parser("record", help="record channels from a live bus to a log")
    r.add_argument("output", metavar="OUT.log")
    r.add_argument("--channels", default="", help="comma-separated channels (default: all)")
    r.add_argument("--url", default=UDPM, help=f"LCM URL (default {UDPM})")
    r.add_argument("--duration", type=float, default=None, help="seconds to record (default: until Ctrl-C)")
    add_json(r)
    r.set_defaults(func=record)


def _text(r: dict) -> str:
    lines = [f"{r['file']}: {r['events']} events over {r['duration_s']:.3f} s"]
    lines.append(f"  {'channel':<24} {'type':<24} {'count':>8} {'rate Hz':>9}")
    for c in r["channels"]:
        lines.append(f"  {c['channel']:<24} {c['type']:<24} {c['count']:>8} {c['rate_hz']:>9.2f}")
    if r["error"]:
        lines.append(f"warning: {r['error']}")
    return "\n".join(lines)


def info(args: argparse.Namespace) -> int:
    result = log_info(args.file)
    emit(args, result, _text)
    return 1 if result["error"] else 0


def record(args: argparse.Namespace) -> int:
    chans = [c for c in args.channels.split(",") if c]
    rec = LogRecorder(args.output, chans)
    RealtimeRunner([rec], url=args.url).run(args.duration)
    emit(args, {"file": args.output, "events": rec.writer.count},
         lambda r: f"wrote {r['events']} events to {r['file']}")
    return 0
