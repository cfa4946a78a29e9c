"""What every command shares: config from the global flags, ``--json`` output, progress bars."""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

from tqdm import tqdm

from botlab.config import Config, load_config
from botlab.errors import BotlabError
from botlab.progress import counted


def config_from_args(args: argparse.Namespace) -> Config:
    """The configuration after ``--config FILE`` and ``--set`` overrides."""
    return load_config(getattr(args, "config", None), getattr(args, "overrides", []))


def add_json(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print the result as JSON on stdout")


def emit(args: argparse.Namespace, result: Any, text: Callable[[Any], str] | str | None = None) -> None:
    """Print ``result`` as JSON with ``--json``, else as ``text`` (a string or a formatter)."""
    if getattr(args, "json", False):
        json.dump(result, sys.stdout, indent=2, default=_jsonable)
        sys.stdout.write("\n")
    elif text is not None:
        print(text(result) if callable(text) else text)


def _jsonable(obj: Any) -> Any:
    if hasattr(obj, "tolist"):
        return obj.tolist()
    if hasattr(obj, "__fspath__"):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def parse_remap(items: list[str]) -> dict[str, str]:
    """``--remap OLD=NEW`` options as a channel-renaming dict."""
    out = {}
    for item in items:
        old, sep, new = item.partition("=")
        if not sep or not old or not new:
            raise BotlabError(f"--remap {item!r}: expected OLD=NEW")
        out[old] = new
    return out


def parse_pose(text: str, option: str) -> tuple[float, float, float]:
    """``X,Y`` or ``X,Y,THETA`` (metres, radians; theta 0 when left out), finite."""
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) not in (2, 3) or not all(math.isfinite(v) for v in values):
        raise BotlabError(f"{option}: expected X,Y or X,Y,THETA in metres and radians, got {text!r}")
    return (values[0], values[1], values[2] if len(values) == 3 else 0.0)


@contextmanager
def compile_notice() -> Iterator[None]:
    """Say on stderr, one plain line per kernel module (also when piped), while Numba compiles
    botlab kernels that are not in the on-disk cache yet, and how long it took at the end."""
    from botlab.runtime.kernel_cache import CompileWatch

    modules: set[str] = set()

    def on_compile(module: str, _qualname: str) -> None:
        if module not in modules:
            modules.add(module)
            tqdm.write(f"botlab: compiling kernels (first run only): {module.removeprefix('botlab.')}",
                       file=sys.stderr)

    watch = CompileWatch(on_compile)
    try:
        with watch:
            yield
    finally:
        if watch.kernels:
            tqdm.write(f"botlab: compiled {counted(watch.kernels, 'kernel')} of {counted(len(modules), 'module')} in "
                       f"{watch.seconds:.1f} s; later runs load them from the cache", file=sys.stderr)


def add_gui_options(parser: argparse.ArgumentParser) -> None:
    """``--gui`` with ``--host``, ``--port`` and ``--speed`` (a simulation watched in the browser)."""
    parser.add_argument("--host", default=None,
                        help="with --gui: address to serve on (default [gui].host, 127.0.0.1; another "
                             "address prints a URL with a token)")
    parser.add_argument("--port", type=int, default=None,
                        help="with --gui: port (default [gui].port, 8000; 0 picks a free one)")
    parser.add_argument("--speed-up", type=float, default=1.0, metavar="X",
                        help="with --gui: simulated seconds per real second (default 1)")


def start_gui(config: Config, runner: Any, args: argparse.Namespace):
    """Serve the GUI on a lockstep ``runner`` (from a thread) and print its address (with the
    token where it is not loopback) on stderr; returns the handle."""
    if not (args.host is None and args.port is None and args.speed_up == 1.0) and not args.gui:
        raise BotlabError("--host, --port and --speed-up go with --gui")
    if args.port is not None and not 0 <= args.port <= 65535:
        raise BotlabError(f"--port {args.port}: must be in 0..65535")
    if not (math.isfinite(args.speed_up) and args.speed_up > 0):
        raise BotlabError(f"--speed-up {args.speed_up}: must be a positive number")
    from botlab.gui.server import start_in_thread  # aiohttp loads only with --gui

    handle = start_in_thread(config, runner=runner, host=args.host, port=args.port)
    print(f"botlab: GUI at {handle.url}" + (" (the token is needed from other machines)" if handle.token else ""),
          file=sys.stderr, flush=True)
    return handle


def hold_gui(handle, state: str, text: str) -> None:
    """After a simulation watched in the browser: put ``state`` ("mission completed"...) and
    ``text`` into the page's frames (``mission``) and keep serving the final map until Ctrl-C
    or SIGTERM, so that it can be looked at and saved."""
    import signal
    import threading

    handle.hub.set_extra("mission", {"state": state, "text": text})
    done = threading.Event()
    old = {sig: signal.signal(sig, lambda *_: done.set()) for sig in (signal.SIGINT, signal.SIGTERM)}
    sys.stdout.flush()
    print(f"botlab: {state}; the GUI keeps serving the final map at {handle.url} until Ctrl-C",
          file=sys.stderr, flush=True)
    try:
        done.wait()
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
