"""``botlab foxglove``: the live bus (or a log played at its pace) in Foxglove or Lichtblick, over
the Foxglove WebSocket protocol; ``--foxglove`` on ``sim`` and ``explore`` does the same for
their simulation (:func:`add_foxglove_options`, :func:`start_foxglove`)."""

from __future__ import annotations

import argparse
import signal
import sys
import threading

from botlab.bridges.foxglove import DEFAULT_PORT
from botlab.cli.common import add_json, config_from_args, emit, parse_remap
from botlab.errors import BotlabError
from botlab.runtime.bus import UDPM


def _port(text: str) -> int:
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a port number") from None
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"{port}: must be in 0..65535")
    return port


def add_foxglove_options(p: argparse.ArgumentParser) -> None:
    """``--foxglove`` and ``--foxglove-port`` for a command that runs a simulation."""
    p.add_argument("--foxglove", action="store_true",
                   help="serve the run to Foxglove / Lichtblick over the Foxglove WebSocket protocol "
                        "(ws://127.0.0.1:PORT; paced to real time; adds SLAM where the run has none)")
    p.add_argument("--foxglove-port", type=_port, default=DEFAULT_PORT, metavar="P",
                   help=f"port of that server (default {DEFAULT_PORT}; 0 picks a free one)")


def start_foxglove(runner, port: int, host: str = "127.0.0.1"):
    """A Foxglove server fed by a node added to ``runner``; prints where to connect. Returns
    the server (stop it when the run ends)."""
    from botlab.bridges.foxglove import FoxgloveBridge, LiveServer

    server = LiveServer(host, port)
    runner.add(FoxgloveBridge(server.writer))
    print(f"botlab: Foxglove at {server.url} (open it in Foxglove: Open connection, "
          "Foxglove WebSocket)", file=sys.stderr, flush=True)
    return server


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "foxglove", help="serve the live bus or a log to Foxglove / Lichtblick (WebSocket)",
        description="Serve every message of the live LCM bus (or of a log, played at its own pace "
                    "times --speed) over the Foxglove WebSocket protocol on ws://HOST:PORT "
                    "(127.0.0.1:8765 by default): maps as foxglove.Grid, scans as foxglove.LaserScan, "
                    "poses as foxglove.PoseInFrame, paths and particles as foxglove.PosesInFrame, "
                    "map -> base_link on /tf. In Foxglove: Open connection, Foxglove WebSocket, "
                    "the URL printed.")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--url", default=None, help=f"LCM URL of the live bus (default {UDPM})")
    src.add_argument("--log", metavar="FILE", default=None, help="play this LCM log instead of a live bus")
    p.add_argument("--host", default="127.0.0.1", help="address to serve on (default 127.0.0.1)")
    p.add_argument("--port", type=_port, default=DEFAULT_PORT, help=f"port (default {DEFAULT_PORT}; 0 picks one)")
    p.add_argument("--remap", metavar="FROM=TO", action="append", default=[],
                   help="rename a log channel, e.g. RPLIDAR_LASER=LIDAR (repeatable; with --log)")
    p.add_argument("--speed", type=float, default=1.0, help="log playback speed (default 1; with --log)")
    p.add_argument("--duration", type=float, default=None, help="seconds to serve (default: until Ctrl-C)")
    add_json(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from botlab.bridges.foxglove import FoxgloveBridge, LiveServer, play_log
    from botlab.runtime.realtime import RealtimeRunner

    config_from_args(args)  # validates --config / --set like every command
    if args.remap and not args.log:
        raise BotlabError("--remap applies to --log only")
    if not args.speed > 0:
        raise BotlabError(f"--speed {args.speed}: must be positive")
    remap = parse_remap(args.remap)
    if args.log:
        from botlab.runtime.lcmlog import LogReader
        LogReader(args.log)  # a missing or unreadable log fails here, before serving
    done = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: done.set())
    with LiveServer(args.host, args.port) as server:
        result = {"url": server.url, "source": args.log or args.url or UDPM}
        emit(args, result, lambda r: f"botlab foxglove: serving {r['source']} at {r['url']}")
        sys.stdout.flush()  # the URL must reach a pipe before the wait
        if args.log:
            worker = threading.Thread(target=lambda: result.update(
                messages=play_log(server.writer, args.log, args.speed, remap, done)), daemon=True)
        else:
            rt = RealtimeRunner([FoxgloveBridge(server.writer)], url=args.url or UDPM)
            worker = threading.Thread(target=rt.run, kwargs={"install_signals": False}, daemon=True)
        worker.start()
        done.wait(args.duration)
        done.set()
        if not args.log:
            rt.request_stop()
        worker.join(5)
    return 0
