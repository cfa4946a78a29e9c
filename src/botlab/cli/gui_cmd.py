"""``botlab gui``: the browser GUI on a live LCM bus, or replaying a log (``--log FILE``)."""

from __future__ import annotations

import argparse
import signal
import sys
import threading

from botlab.cli.common import add_json, config_from_args, emit, parse_remap
from botlab.errors import BotlabError
from botlab.runtime.bus import UDPM


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "gui", help="the browser GUI (botgui) for a live robot or simulation, or a log",
        description="Serve botgui on http://HOST:PORT/ (127.0.0.1:8000 by default). Another "
                    "host needs the token printed at start. With --log, replay the log "
                    "(play, pause, speed, jump) instead of listening to the bus.")
    p.add_argument("--url", default=UDPM, help=f"LCM URL of the live bus (default {UDPM})")
    p.add_argument("--host", default=None, help="address to serve on (default [gui].host, 127.0.0.1)")
    p.add_argument("--port", type=int, default=None, help="port (default [gui].port; 0 picks a free one)")
    p.add_argument("--log", metavar="FILE", default=None, help="replay this LCM log instead of a live bus")
    p.add_argument("--remap", metavar="FROM=TO", action="append", default=[],
                   help="rename a log channel, e.g. RPLIDAR_LASER=LIDAR (repeatable; with --log)")
    p.add_argument("--save-dir", default=None, help="folder for Save map (default [gui].save_dir)")
    p.add_argument("--duration", type=float, default=None, help="seconds to serve (default: until Ctrl-C)")
    add_json(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from botlab.gui.server import start_in_thread  # aiohttp loads only for this command

    config = config_from_args(args)
    if args.port is not None and not 0 <= args.port <= 65535:
        raise BotlabError(f"--port {args.port}: must be in 0..65535")
    source = {"log_path": args.log, "remap": parse_remap(args.remap)} if args.log else {"url": args.url}
    if args.remap and not args.log:
        raise BotlabError("--remap applies to --log only")
    handle = start_in_thread(config, host=args.host, port=args.port, save_dir=args.save_dir, **source)
    done = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: done.set())
    result = {"url": handle.url, "token": handle.token, "mode": handle.server.mode,
              "host": handle.server.host, "port": handle.server.port}
    emit(args, result, lambda r: f"botgui: open {r['url']}" + (
        f"\nbotgui: token {r['token']} (needed on {r['host']})" if r["token"] else ""))
    sys.stdout.flush()  # the URL must reach a pipe before the wait
    try:
        done.wait(args.duration)
    finally:
        handle.stop()
    return 0
