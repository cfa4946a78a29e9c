"""``botlab log info`` (channels, types, counts, rates, duration) and ``botlab log record``."""

from __future__ import annotations

import argparse

from botlab.cli.common import add_json, emit, parse_remap
from botlab.errors import BotlabError
from botlab.fileio import check_outputs
from botlab.runtime.bus import UDPM
from botlab.runtime.lcmlog import log_info
from botlab.runtime.realtime import RealtimeRunner
from botlab.runtime.recorder import LogRecorder, LogReplay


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
    p = lsub.add_parser("play", help="publish a log onto a live bus at log speed (like lcm-logplayer)")
    p.add_argument("file", metavar="FILE")
    p.add_argument("--speed", type=float, default=1.0, help="times log speed (default 1)")
    p.add_argument("--channels", default="", help="comma-separated channels to play (default: all)")
    p.add_argument("--remap", action="append", default=[], metavar="OLD=NEW", help="rename a channel")
    p.add_argument("--url", default=UDPM, help=f"LCM URL (default {UDPM})")
    add_json(p)
    p.set_defaults(func=play)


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


def play(args: argparse.Namespace) -> int:
    if not args.speed > 0:
        raise BotlabError(f"--speed must be positive, got {args.speed}")
    replay = LogReplay(args.file, remap=parse_remap(args.remap),
                       channels=[c for c in args.channels.split(",") if c], speed=args.speed)
    RealtimeRunner([replay], url=args.url).run(stop=lambda: replay.done)
    problem = replay.reader.problem()
    emit(args, {"file": args.file, "events": replay.count, "error": problem},
         lambda r: f"played {r['events']} events from {r['file']}" + (f"\nwarning: {problem}" if problem else ""))
    return 1 if problem else 0


def record(args: argparse.Namespace) -> int:
    chans = [c for c in args.channels.split(",") if c]
    check_outputs({"OUT.log": args.output})
    rec = LogRecorder(args.output, chans)
    RealtimeRunner([rec], url=args.url).run(args.duration)
    emit(args, {"file": args.output, "events": rec.writer.count},
         lambda r: f"wrote {r['events']} events to {r['file']}")
    return 0
