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
