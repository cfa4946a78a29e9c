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


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="botlab", description="The ROB 550 BotLab autonomy stack for the MBot, with a simulated MBot.")
    parser.add_argument("--version", action="version", version=f"botlab {__version__}")
    parser.add_argument("--config", metavar="FILE", help="a TOML file of config overrides")
    parser.add_argument("--set", metavar="SECTION.KEY=VALUE", action="append", default=[],
                        dest="overrides", help="override one config key (repeatable)")
    parser.add_argument("-v", "--verbose", action="store_true", help="log more")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def _first_line(record: logging.LogRecord) -> bool:
    """Keep only the warning's own text (``warnings`` adds the file, line and source)."""
    text = record.getMessage()
    head = text.split(": ", 1)[1] if ": " in text.split("\n", 1)[0] else text
    record.msg, record.args = head.split("\n", 1)[0].strip(), ()
    return True


def _terminate(*_args) -> None:
    raise Terminated()


def main(argv: list[str] | None = None) -> int:
    """Run one command. SIGINT and SIGTERM end it cleanly: temporary files are removed and a
    recording in progress is kept with all it received (exit 130, 143)."""
    if threading.current_thread() is not threading.main_thread():
        return _main(argv)  # only the main thread may take signals
    previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        return _main(argv)
    finally:
        signal.signal(signal.SIGTERM, previous)


def _main(argv: list[str] | None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="botlab: %(message)s")
    # a library's warning (Pillow, NumPy) is one "botlab: ..." line, not its source line too
    logging.captureWarnings(True)
    logging.getLogger("py.warnings").addFilter(_first_line)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        status = args.func(args)
    except BotlabError as exc:
        print(f"botlab: error: {exc}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, Terminated) as exc:
        from botlab.runtime.lcmlog import close_open_writers

        kept = close_open_writers()
        print("botlab: interrupted" + "".join(f"; kept the recording {p}" for p in kept), file=sys.stderr)
        return 143 if isinstance(exc, Terminated) else 130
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
