"""``botlab report --out DIR [--quick] [--seed S] [--json]``: the lab report's figures and tables,
regenerated in simulation (:mod:`botlab.report`)."""

from __future__ import annotations

import argparse
import shlex
from pathlib import Path

from botlab.cli.common import add_json, config_from_args, emit
from botlab.progress import progress
from botlab.errors import BotlabError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "report", help="regenerate every figure and table of the lab report (HTML + PNG)",
        description="Run, in simulation and seeded, everything the lab report shows (motor calibration, "
                    "controller parameters, speed steps, the 1 m square, SLAM on the obstacle arena, "
                    "particle-filter timing, particles around the square, the SLAM block diagram, pose "
                    "errors, A* driven and timed, exploration, global localization, the benchmark tables) "
                    "and write DIR/index.html with the PNGs, each stating the command that made its data. "
                    "Exit 1 if a step failed (the page shows which).")
    p.add_argument("--out", required=True, metavar="DIR", help="folder to write into (made if missing)")
    p.add_argument("--quick", action="store_true",
                   help="shorter drives, fewer repeats and only the cheap benchmarks (about a minute; for CI)")
    p.add_argument("--seed", type=int, default=0, help="simulator seed of every run (default 0)")
    add_json(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from botlab.report.build import build_report, sections

    config = config_from_args(args)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise BotlabError(f"--out {out}: exists and is not a folder")
    total = sum(len(steps) for _, steps in sections(args.quick))
    flags = ([f"--config {shlex.quote(args.config)}"] if getattr(args, "config", None) else []) + [
        f"--set {shlex.quote(o)}" for o in getattr(args, "overrides", [])]
    command = " ".join(["botlab", *flags, "report", "--out", shlex.quote(str(out))]
                       + (["--quick"] if args.quick else []) + ([f"--seed {args.seed}"] if args.seed else []))
    with progress(total=total, desc="report", unit="step") as bar:
        started = [False]

        def on_step(name: str) -> None:
            if started[0]:
                bar.update(1)
            started[0] = True
            bar.set_description(f"report: {name}" if name else "report")

        summary = build_report(config, out, quick=args.quick, seed=args.seed, command=command, on_step=on_step)

    def text(r: dict) -> str:
        lines = [f"wrote {r['index']}: {len(r['figures'])} figures, {r['tables']} tables in {r['wall_s']:.0f} s"]
        lines += [f"  step {s['step']!r} FAILED: {s['error'].strip().splitlines()[-1]}" for s in r["steps"] if "error" in s]
        return "\n".join(lines)

    emit(args, summary, text)
    return 0 if summary["ok"] else 1
