"""``botlab evaluate``: many seeded missions over worlds, seeds and faults, in parallel, with a
table of success rates, times and errors with confidence intervals; resumable."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from botlab.cli.common import add_json, config_from_args, emit
from botlab.progress import progress
from botlab.errors import BotlabError
from botlab.fileio import atomic_open


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "evaluate", help="run many seeded missions (with faults) in parallel and tabulate them",
        description="Run every (world, seed, fault) mission, in local worker processes or on a Ray "
                    "cluster, and write OUT/runs/*.json (one per run), OUT/summary.json and OUT/table.md: "
                    "shares with 95% Wilson intervals, medians with 95% percentile-bootstrap intervals. "
                    "Run again with the same arguments to continue a stopped evaluation: finished runs "
                    "are skipped. Exit status 0 when every run succeeded, 1 otherwise.",
        epilog="SPEC: comma lists and inclusive ranges, e.g. --worlds maze:0-19,obstacle_arena,hexagon "
               "--seeds 0-4 --faults none,slip,weak_wheel,kidnap. Faults: none, slip, weak_wheel, "
               "encoder_glitch, lidar_dropout, lidar_sector, range_outliers, gyro_bias, message_loss, "
               "message_delay, slam_restart, controller_restart, kidnap; join with + to combine.")
    p.add_argument("--worlds", required=True, metavar="SPEC",
                   help="worlds: built-in names, maze:SEED[:WxH][:nearA-B], maze:A-B[:WxH][:nearA-B] (nearA-B: the robot starts A-B m from a wall), map files")
    p.add_argument("--seeds", default="0", metavar="SPEC", help="simulator seeds, e.g. 0-49 (default 0)")
    p.add_argument("--faults", default="none", metavar="SPEC", help="fault presets (default none)")
    p.add_argument("--mission", choices=("explore", "localize"), default="explore",
                   help="exploration and return home (default), or global localization")
    p.add_argument("--time-limit", type=float, metavar="S",
                   help="simulated seconds per run (default 600 for explore, 60 for localize)")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1, metavar="N",
                   help="local worker processes (default: the number of CPUs; 1 runs in this process)")
    p.add_argument("--ray", metavar="ADDRESS",
                   help="run on a Ray cluster at ADDRESS ('auto' for the running one, 'local' to start one "
                        "here with --workers CPUs); needs the 'ray' extra")
    p.add_argument("--by-world", action="store_true", help="one table row per world as well")
    p.add_argument("--out", metavar="DIR", default="evaluate_out", help="output folder (default evaluate_out)")
    add_json(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from botlab.missions import evaluate as ev

    if args.workers < 1:
        raise BotlabError(f"--workers must be at least 1, got {args.workers}")
    time_limit = args.time_limit if args.time_limit is not None else (600.0 if args.mission == "explore" else 60.0)
    if not time_limit > 0:
        raise BotlabError(f"--time-limit must be positive, got {time_limit}")
    config = config_from_args(args)
    worlds = ev.parse_worlds(args.worlds)
    seeds = ev.parse_seeds(args.seeds)
    faults = ev.parse_faults(args.faults, args.mission)
    # seed by seed, every world and fault in each: a stopped evaluation has results for all faults
    jobs = [ev.Job(args.mission, w, s, f) for s in seeds for w in worlds for f in faults]
    out = Path(args.out)
    bar = progress(total=len(jobs), desc="evaluate", unit="run")
    done_before = len(ev.load_done(out / "runs", jobs, config, time_limit))
    bar.update(done_before)
    try:
        results = ev.run_jobs(jobs, config, time_limit, out, args.workers, args.ray,
                              on_result=lambda job, rec: bar.update(1))
    finally:
        bar.close()
    ordered = {j: results[j] for j in jobs}
    rows = ev.summarize(ordered, args.by_world)
    table = ev.table_markdown(rows)
    summary = {"mission": args.mission, "runs": len(jobs), "resumed": done_before,
               "time_limit_s": time_limit, "worlds": worlds, "seeds": seeds, "faults": faults,
               "rows": rows, "errors": [{**r["job"], "error": r["error"]} for r in ordered.values()
                                        if r.get("status") == "error"],
               "files": {"runs": str(out / "runs"), "summary": str(out / "summary.json"),
                         "table": str(out / "table.md")}}
    with atomic_open(out / "summary.json", "w") as fh:
        json.dump(summary, fh, indent=2)
    with atomic_open(out / "table.md", "w") as fh:
        fh.write(table + "\n")
    emit(args, summary, lambda s: f"{table}\n\n{len(jobs)} runs ({done_before} from before); wrote {out / 'table.md'}")
    return 0 if all(r.get("success") for r in ordered.values()) else 1
