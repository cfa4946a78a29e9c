"""The ``botlab`` command: one subcommand per job.

Exit status: 0 done, 1 the job ran but did not reach its goal (a failed test, a failed
mission), 2 bad input (a bad file, message, option or value: one line on stderr naming it).
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import signal
import sys
import threading

from botlab import __version__
from botlab.cli.common import compile_notice
from botlab.errors import BotlabError
from botlab.fileio import Terminated

# Each module defines ``register(subparsers)``, adding its commands with ``func`` set.
COMMAND_MODULES = (
    "botlab.cli.map_cmd",
    "botlab.cli.log_cmd",
    "botlab.cli.config_cmd",
    "botlab.cli.node_cmd",
    "botlab.cli.launch_cmd",
    "botlab.cli.bench_cmd",
    "botlab.cli.slam_cmd",
    "botlab.cli.plot_cmd",
    "botlab.cli.bridge_cmd",
    "botlab.cli.control_cmd",
    "botlab.cli.sim_cmd",
    "botlab.cli.gui_cmd",
    "botlab.cli.foxglove_cmd",
    "botlab.cli.plan_cmd",
    "botlab.cli.evaluate_cmd",
    "botlab.cli.explore_cmd",
    "botlab.cli.localize_cmd",
    "botlab.cli.report_cmd",
)


def _add_global_options(parser: argparse.ArgumentParser, suffix: str = "") -> None:
    """``--config``, ``--set`` and ``-v``, before the command name (``suffix`` "") or after it
    (kept apart under ``*_after`` so that a command's parser does not overwrite what was given
    before its name; :func:`_merge_global_options` joins them)."""
    parser.add_argument("--config", metavar="FILE", dest="config" + suffix,
                        default=None if not suffix else argparse.SUPPRESS, help="a TOML file of config overrides")
    parser.add_argument("--set", metavar="SECTION.KEY=VALUE", action="append",
                        default=[] if not suffix else argparse.SUPPRESS, dest="overrides" + suffix,
                        help="override one config key (repeatable)")
    parser.add_argument("-v", "--verbose", action="store_true", dest="verbose" + suffix,
                        default=False if not suffix else argparse.SUPPRESS, help="log more")


def _commands(parser: argparse.ArgumentParser):
    """Every parser that runs a command (has ``func``), nested actions included."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in dict.fromkeys(action.choices.values()):
                if sub.get_default("func") is not None:
                    yield sub
                yield from _commands(sub)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="botlab", description="The ROB 550 BotLab autonomy stack for the MBot, with a simulated MBot. "
                                   "--config, --set, -v and --json go before or after the command name.")
    parser.add_argument("--version", action="version", version=f"botlab {__version__}")
    _add_global_options(parser)
    parser.add_argument("--json", action="store_true", dest="json_before", help="print the result as JSON")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    for command in _commands(parser):
        _add_global_options(command.add_argument_group("global options (also before the command name)"),
                            "_after")
    return parser


def _first_line(record: logging.LogRecord) -> bool:
    """Keep only the warning's own text (``warnings`` adds the file, line and source)."""
    text = record.getMessage()
    head = text.split(": ", 1)[1] if ": " in text.split("\n", 1)[0] else text
    record.msg, record.args = head.split("\n", 1)[0].strip(), ()
    return True


def _terminate(*_args) -> None:
    raise Terminated()


def _unraisable(hook_args) -> None:
    """``sys.unraisablehook``: SIGINT or SIGTERM raised where Python cannot pass the exception on
    (inside a ctypes callback: Numba calls back into Python through one while it compiles) would
    be printed as a traceback and lost; the signal is sent again from another thread a moment
    later (raised here, it would land in this hook), to land once the callback has returned.
    Anything else goes to Python's own hook."""
    exc = hook_args.exc_value
    if isinstance(exc, (Terminated, KeyboardInterrupt)):
        sig = signal.SIGTERM if isinstance(exc, Terminated) else signal.SIGINT
        later = threading.Timer(0.01, os.kill, (os.getpid(), sig))
        later.daemon = True
        later.start()
    else:
        sys.__unraisablehook__(hook_args)


def _merge_global_options(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """One ``config``, ``overrides``, ``verbose`` and ``json`` from both places (after the
    command name wins for ``--config``; ``--set`` keeps the order given)."""
    after = getattr(args, "config_after", None)
    if after is not None:
        if args.config is not None and args.config != after:
            parser.error(f"--config given twice ({args.config}, {after})")
        args.config = after
    args.overrides = [*args.overrides, *getattr(args, "overrides_after", [])]
    args.verbose = args.verbose or getattr(args, "verbose_after", False)
    if args.json_before:
        if not hasattr(args, "json"):
            parser.error(f"botlab {args.command} has no --json")
        args.json = True


def main(argv: list[str] | None = None) -> int:
    """Run one command. SIGINT and SIGTERM end it cleanly: temporary files are removed and a
    recording in progress is kept with all it received (exit 130, 143)."""
    if threading.current_thread() is not threading.main_thread():
        return _main(argv)  # only the main thread may take signals
    previous = signal.signal(signal.SIGTERM, _terminate)
    previous_hook, sys.unraisablehook = sys.unraisablehook, _unraisable
    try:
        return _main(argv)
    except (KeyboardInterrupt, Terminated, Exception) as exc:
        # stopped while modules load (an import interrupted inside a class body comes wrapped:
        # RuntimeError from __set_name__) or inside a kernel's compilation (Numba wraps what its
        # callback raised), a recording perhaps already under way
        stop = _interruption(exc)
        if stop is None:
            raise
        return _interrupted(stop)
    finally:
        signal.signal(signal.SIGTERM, previous)
        sys.unraisablehook = previous_hook


def _interrupted(stop: BaseException) -> int:
    """Close the recordings in progress (kept with all they received), say so, and give the
    exit status of the signal behind ``stop`` (143 SIGTERM, 130 SIGINT)."""
    from botlab.runtime.lcmlog import close_open_writers

    kept = close_open_writers()
    print("botlab: interrupted" + "".join(f"; kept the recording {p}" for p in kept), file=sys.stderr)
    return 143 if isinstance(stop, Terminated) else 130


def _interruption(exc: BaseException | None) -> BaseException | None:
    """The SIGINT / SIGTERM behind ``exc`` (itself, or what caused it), or None."""
    seen = 0
    while exc is not None and seen < 20:
        if isinstance(exc, (KeyboardInterrupt, Terminated)):
            return exc
        exc, seen = exc.__cause__ or exc.__context__, seen + 1
    return None


def _main(argv: list[str] | None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    _merge_global_options(parser, args)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="botlab: %(message)s")
    # a library's warning (Pillow, NumPy) is one "botlab: ..." line, not its source line too
    logging.captureWarnings(True)
    logging.getLogger("py.warnings").addFilter(_first_line)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        with compile_notice():
            status = args.func(args)
    except BotlabError as exc:
        print(f"botlab: error: {exc}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, Terminated) as exc:
        return _interrupted(exc)
    except BrokenPipeError:
        # The reader of stdout went away (``| head``): stop quietly, as Unix tools do.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except OSError as exc:
        # a file the job could not read or write (the checks before the work name most of these)
        where = exc.filename if exc.filename is not None else "a file"
        print(f"botlab: error: {where}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    return int(status or 0)


if __name__ == "__main__":
    sys.exit(main())
