"""``botlab config``: print the configuration in force (after --config and --set)."""

from __future__ import annotations

import argparse

from botlab.config import config_toml
from botlab.cli.common import add_json, config_from_args, emit


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("config", help="print the configuration in force")
    add_json(p)
    p.set_defaults(func=show)


def show(args: argparse.Namespace) -> int:
    emit(args, config_from_args(args).to_dict(), config_toml)
    return 0
