"""``botlab config``: print the configuration in force (after --config and --set)."""

from __future__ import annotations

import argparse

from botlab.cli.common import add_json, config_from_args, emit


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("config", help="print the configuration in force")
    add_json(p)
    p.set_defaults(func=show)


def _toml(d: dict) -> str:
    out = []
    for section, values in d.items():
        out.append(f"[{section}]")
        for k, v in values.items():
            val = ("true" if v else "false") if isinstance(v, bool) else (f'"{v}"' if isinstance(v, str) else repr(v))
            out.append(f"{k} = {val}")
        out.append("")
    return "\n".join(out)


def show(args: argparse.Namespace) -> int:
    emit(args, config_from_args(args).to_dict(), _toml)
    return 0
