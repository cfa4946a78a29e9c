"""Evaluation at scale: many seeded missions (exploration, global localization) over worlds,
seeds and faults, run in parallel, summarised with confidence intervals.

A job is one (mission, world, seed, fault) run; its result is one JSON file under
``OUT/runs/``, written atomically when the job ends, with a hash of everything that decides the
run (mission, world, seed, fault, time limit, resolved configuration). An evaluation started
again skips every job whose file is there with the same hash, so a stopped evaluation goes on
where it left off. Jobs run in local worker processes or, given an address, on a Ray cluster.
A local worker that dies (killed, out of memory) costs only its own job, which is run once more
on a fresh worker and recorded as failed if that worker dies too; the other workers go on.
Workers die with the evaluation (Linux ``PR_SET_PDEATHSIG``): killing it leaves none behind.

The table groups runs by mission and fault (and by world on request). Shares (completed,
succeeded, recovered) carry a 95 % Wilson score interval (Wilson, "Probable inference, the law
of succession, and statistical inference", JASA 1927); medians carry a 95 % percentile-bootstrap
interval (Efron and Tibshirani, 1993; 2000 resamples, fixed seed).
"""

from __future__ import annotations

import ctypes
import hashlib
import json
import math
import os
import re
import signal
import tempfile
import traceback
from collections import Counter
from typing import Any
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass
from multiprocessing import connection, get_context
from pathlib import Path

import numpy as np

from botlab.config import Config, from_dict
from botlab.errors import BotlabError
from botlab.fileio import atomic_open
from botlab.missions.faults import PRESETS, apply_preset

MISSIONS = ("explore", "localize")
Z95 = 1.959963984540054
BOOTSTRAP_RESAMPLES = 2000

_RANGE = re.compile(r"^(-?\d+)-(-?\d+)$")
_MAZE_RANGE = re.compile(r"^maze:(\d+)-(\d+)((?::\d+x\d+)?(?::near\d*\.?\d+-\d*\.?\d+)?)$")


# ----- specs -----------------------------------------------------------------------------------

def _items(text: str, what: str) -> list[str]:
    items = [t.strip() for t in text.split(",")]
    if not text.strip() or not all(items):
        raise BotlabError(f"{what} {text!r}: expected a comma-separated list with no empty item")
    return items


def parse_seeds(text: str) -> list[int]:
    """``0-4,7,10-11`` -> [0, 1, 2, 3, 4, 7, 10, 11] (inclusive ranges; order kept, no repeats)."""
    out: list[int] = []
    for item in _items(text, "--seeds"):
        m = _RANGE.match(item)
        try:
            values = range(int(m.group(1)), int(m.group(2)) + 1) if m else [int(item)]
        except ValueError:
            raise BotlabError(f"--seeds {text!r}: {item!r} is not an integer or a range A-B") from None
        if m and int(m.group(2)) < int(m.group(1)):
            raise BotlabError(f"--seeds {text!r}: range {item!r} runs backwards")
        out += [v for v in values if v not in out]
    if len(out) > 100_000:
        raise BotlabError(f"--seeds {text!r}: more than 100000 seeds")
    return out


def parse_worlds(text: str) -> list[str]:
    """World specs: built-in names, ``maze:SEED[:WxH][:nearA-B]``, map files, and
    ``maze:A-B[:WxH][:nearA-B]`` (mazes A to B). Each is checked by building it."""
    from botlab.sim.worlds import load_world

    out: list[str] = []
    for item in _items(text, "--worlds"):
        m = _MAZE_RANGE.match(item)
        if m:
            a, b = int(m.group(1)), int(m.group(2))
            if b < a or b - a >= 10_000:
                raise BotlabError(f"--worlds {text!r}: maze range {item!r} must run upwards, at most 10000 mazes")
            names = [f"maze:{k}{m.group(3)}" for k in range(a, b + 1)]
        else:
            names = [item]
        for name in names:
            if name not in out:
                load_world(name)  # a bad spec is a WorldError naming it
                out.append(name)
    return out


def parse_faults(text: str, mission: str = "explore") -> list[str]:
    """Fault presets of :data:`botlab.missions.faults.PRESETS`, each maybe a ``+`` combination."""
    out = []
    for item in _items(text, "--faults"):
        for name in item.split("+"):
            if name not in PRESETS:
                raise BotlabError(f"--faults: unknown fault {name!r}; known: {', '.join(PRESETS)} (join with +)")
            if mission == "localize" and any(o.startswith("faults.") for o in PRESETS[name]):
                raise BotlabError(f"--faults: {name!r} is not available for the localize mission "
                                  "(it takes the simulator's own faults: slip, weak_wheel, encoder_glitch)")
        if item not in out:
            out.append(item)
    return out


# ----- jobs ------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Job:
    mission: str
    world: str
    seed: int
    fault: str

    @property
    def key(self) -> str:
        """A file name for the job's result (the world spec made file-safe)."""
        world = re.sub(r"[^A-Za-z0-9.-]+", "_", self.world).strip("_")
        return f"{self.mission}__{world}__{self.fault}__s{self.seed}"


def job_settings(job: Job, config: Config, time_limit_s: float) -> dict:
    return {"job": asdict(job), "time_limit_s": time_limit_s,
            "config": apply_preset(config, job.fault).to_dict()}


def settings_hash(settings: dict) -> str:
    return hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:16]


def run_job(job_dict: dict, config_dict: dict, time_limit_s: float) -> dict:
    """Run one job (in a worker process) and return its result record; a crash of the mission
    is recorded as an ``error`` result, not raised."""
    import time

    job = Job(**job_dict)
    config = from_dict(config_dict)
    settings = job_settings(job, config, time_limit_s)
    record: dict[str, Any] = {"job": asdict(job), "settings_hash": settings_hash(settings)}
    t0 = time.perf_counter()
    try:
        config = apply_preset(config, job.fault)
        if job.mission == "explore":
            record.update(_explore(job, config, time_limit_s))
        else:
            record.update(_localize(job, config, time_limit_s))
    except Exception as exc:  # a crashed run is a result of the evaluation
        record.update(status="error", success=False,
                      error=f"{type(exc).__name__}: {exc}",
                      traceback=traceback.format_exc(limit=8),
                      wall_seconds=round(time.perf_counter() - t0, 2))
    return record


def _explore(job: Job, config: Config, time_limit_s: float) -> dict:
    from botlab.sim.worlds import load_world

    world = load_world(job.world)
    with tempfile.TemporaryDirectory(prefix="botlab-eval-") as tmp:
        if config.faults.restart_node == "slam":
            # SLAM checkpoints its map and pose, and a restarted SLAM resumes from them
            config = config.replace(slam={"checkpoint_file": str(Path(tmp) / "slam_checkpoint.map")})
        return _run_explore(job, config, world, time_limit_s)


def _run_explore(job: Job, config: Config, world, time_limit_s: float) -> dict:
    from botlab.missions.explore import build_mission, install_mission_faults, mission_succeeded, run_mission

    m = build_mission(config, world, job.seed, None, record=False)
    cfg = m.config
    faults = install_mission_faults(m, job.seed)
    summary = run_mission(m, time_limit_s)
    summary.pop("coverage_over_time", None)
    report = faults.report()
    success = mission_succeeded(summary, cfg.exploration.home_tolerance)
    out = {"status": summary["status"], "success": success, "summary": summary, "faults": report}
    if cfg.faults.kidnap_time > 0:
        kidnap = report.get("kidnap")
        out["recovered"] = bool(kidnap and kidnap["recovered_after_s"] is not None)
        out["success"] = success and out["recovered"]
    return out


def _localize(job: Job, config: Config, time_limit_s: float) -> dict:
    from botlab.missions.localize import run_localization
    from botlab.sim.worlds import load_world

    summary = run_localization(config, load_world(job.world), job.seed, time_limit_s)
    status = "converged" if summary.get("converged") else "not converged"
    return {"status": status, "success": bool(summary.get("success")), "summary": summary}


# ----- running ---------------------------------------------------------------------------------

def load_done(runs_dir: Path, jobs: Iterable[Job], config: Config, time_limit_s: float) -> dict[Job, dict]:
    """Results already on disk whose settings match (a result that does not parse is redone)."""
    done = {}
    for job in jobs:
        path = runs_dir / f"{job.key}.json"
        try:
            record = json.loads(path.read_text())
        except (OSError, ValueError):
            continue
        if isinstance(record, dict) and record.get("settings_hash") == settings_hash(
                job_settings(job, config, time_limit_s)):
            done[job] = record
    return done


def run_jobs(jobs: list[Job], config: Config, time_limit_s: float, out_dir: Path, workers: int = 1,
             ray_address: str | None = None, on_result: Callable[[Job, dict], None] | None = None) -> dict[Job, dict]:
    """Run every job not already done in ``out_dir``; return all results (done before and now)."""
    runs_dir = out_dir / "runs"
    results = load_done(runs_dir, jobs, config, time_limit_s)
    todo = [j for j in jobs if j not in results]
    cfg = config.to_dict()

    def finished(job: Job, record: dict) -> None:
        with atomic_open(runs_dir / f"{job.key}.json", "w") as fh:
            json.dump(record, fh, indent=1)
        results[job] = record
        if on_result:
            on_result(job, record)

    if ray_address is not None:
        _run_ray(todo, cfg, time_limit_s, ray_address, workers, finished)
    elif workers <= 1:
        for job in todo:
            finished(job, run_job(asdict(job), cfg, time_limit_s))
    else:
        _run_local(todo, cfg, time_limit_s, workers, finished)
    return results


def _die_with_parent(parent_pid: int) -> None:
    """Have the kernel kill this process when its parent dies (Linux; elsewhere a no-op), and
    end now if the parent died already (while this process was still starting)."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass  # not Linux: workers then end when they next read from the closed pipe
    if os.getppid() != parent_pid:
        os._exit(1)


def _worker(conn: connection.Connection, parent_pid: int) -> None:
    """A worker process: run the jobs sent on ``conn`` until it sends None or closes."""
    _die_with_parent(parent_pid)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    while True:
        try:
            task = conn.recv()
        except EOFError:
            return
        if task is None:
            return
        conn.send(run_job(*task))


def _died(job: Job, cfg: dict, time_limit_s: float, exitcode: int | None) -> dict:
    how = f"killed by signal {-exitcode}" if exitcode is not None and exitcode < 0 else f"exit code {exitcode}"
    return {"job": asdict(job), "settings_hash": settings_hash(job_settings(job, from_dict(cfg), time_limit_s)),
            "status": "error", "success": False,
            "error": f"WorkerDied: the worker process running this job died twice ({how})"}


def _run_local(todo: list[Job], cfg: dict, time_limit_s: float, workers: int,
               finished: Callable[[Job, dict], None], retries: int = 1) -> None:
    """Run ``todo`` on ``workers`` worker processes; a job whose worker dies runs again on a
    fresh one (``retries`` times), then is recorded as failed."""
    ctx = get_context("spawn")
    queue = list(todo)
    attempts: Counter[Job] = Counter()
    idle: list[tuple] = []
    busy: dict = {}  # parent end of the pipe -> (process, job)

    def start() -> tuple:
        parent, child = ctx.Pipe()
        proc = ctx.Process(target=_worker, args=(child, os.getpid()), daemon=True)
        proc.start()
        child.close()
        return proc, parent

    try:
        while queue or busy:
            while queue and len(busy) < workers:
                proc, conn = idle.pop() if idle else start()
                job = queue.pop(0)
                conn.send((asdict(job), cfg, time_limit_s))
                busy[conn] = (proc, job)
            ready = set(connection.wait([*busy, *(p.sentinel for p, _ in busy.values())]))
            for conn, (proc, job) in list(busy.items()):
                if conn not in ready and proc.sentinel not in ready:
                    continue
                try:
                    record = conn.recv() if conn.poll() else None
                except (EOFError, OSError):
                    record = None
                if record is not None:
                    del busy[conn]
                    idle.append((proc, conn))
                    finished(job, record)
                elif not proc.is_alive():
                    del busy[conn]
                    proc.join()
                    conn.close()
                    attempts[job] += 1
                    if attempts[job] <= retries:
                        queue.insert(0, job)
                    else:
                        finished(job, _died(job, cfg, time_limit_s, proc.exitcode))
        for _, conn in idle:
            conn.send(None)
    finally:
        # done: the idle workers were told to stop; interrupted: every worker is killed now
        for proc, conn in idle + [(p, c) for c, (p, _) in busy.items()]:
            proc.join(timeout=0 if busy else 5)
            if proc.is_alive():
                proc.kill()
                proc.join()
            conn.close()


def _run_ray(todo: list[Job], cfg: dict, time_limit_s: float, address: str, workers: int,
             finished: Callable[[Job, dict], None]) -> None:
    try:
        import ray
    except ImportError:
        raise BotlabError("--ray needs Ray: pip install 'botlab[ray]'") from None
    if address == "local":
        ray.init(num_cpus=max(1, workers), include_dashboard=False, log_to_driver=False,
                 ignore_reinit_error=True)
    else:
        try:
            ray.init(address=address, log_to_driver=False, ignore_reinit_error=True)
        except (ConnectionError, ValueError, RuntimeError) as exc:
            raise BotlabError(f"--ray {address}: cannot connect to the Ray cluster ({exc})") from None
    remote = ray.remote(run_job)
    pending = {remote.remote(asdict(j), cfg, time_limit_s): j for j in todo}
    while pending:
        done, _ = ray.wait(list(pending), num_returns=1)
        for ref in done:
            finished(pending.pop(ref), ray.get(ref))


# ----- statistics ------------------------------------------------------------------------------

def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a share ``k / n`` ((0, 1) when n is 0)."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return (max(0.0, centre - half), min(1.0, centre + half))


def bootstrap_median(values, resamples: int = BOOTSTRAP_RESAMPLES, seed: int = 0) -> tuple[float, float, float]:
    """Median and its 95 % percentile-bootstrap interval (NaNs when there are no values)."""
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], dtype=float)
    if v.size == 0:
        return (math.nan, math.nan, math.nan)
    rng = np.random.default_rng(seed)
    meds = np.median(v[rng.integers(0, v.size, (resamples, v.size))], axis=1)
    lo, hi = np.percentile(meds, [2.5, 97.5])
    return (float(np.median(v)), float(lo), float(hi))


def _share(records: list[dict], test: Callable[[dict], bool]) -> dict:
    k = sum(1 for r in records if test(r))
    lo, hi = wilson(k, len(records))
    return {"k": k, "n": len(records), "share": round(k / len(records), 4) if records else None,
            "ci95": [round(lo, 4), round(hi, 4)]}


def _median(records: list[dict], get: Callable[[dict], float | None]) -> dict:
    vals = []
    for r in records:
        try:
            vals.append(get(r))
        except (KeyError, TypeError):
            continue
    med, lo, hi = bootstrap_median(vals)
    n = sum(1 for v in vals if v is not None and math.isfinite(v))
    return {"median": None if math.isnan(med) else round(med, 4), "n": n,
            "ci95": None if math.isnan(med) else [round(lo, 4), round(hi, 4)]}


def summarize_group(records: list[dict]) -> dict:
    """The table row of one group of results."""
    mission = records[0]["job"]["mission"]
    s = lambda r: r["summary"]
    row = {"runs": len(records), "errors": sum(1 for r in records if r.get("status") == "error"),
           "success": _share(records, lambda r: bool(r.get("success")))}
    if mission == "explore":
        row.update({
            "completed": _share(records, lambda r: r.get("status") == "completed"),
            "collisions": sum(s(r)["collisions"] for r in records if "summary" in r),
            "runs_with_collisions": sum(1 for r in records if "summary" in r and s(r)["collisions"] > 0),
            "coverage": _median(records, lambda r: s(r)["coverage"]),
            "map_accuracy": _median(records, lambda r: s(r)["map_accuracy"]),
            "home_error_true_m": _median(records, lambda r: s(r)["home_error_true_m"]),
            "sim_seconds": _median(records, lambda r: s(r)["sim_seconds"]),
            "wall_seconds": _median(records, lambda r: s(r)["wall_seconds"]),
        })
        if any("recovered" in r for r in records):
            row["recovered"] = _share(records, lambda r: bool(r.get("recovered")))
            row["recovery_s"] = _median(records, lambda r: r["faults"]["kidnap"]["recovered_after_s"])
    else:
        row.update({
            "converged": _share(records, lambda r: bool(r.get("summary", {}).get("converged"))),
            "time_to_converge_s": _median(records, lambda r: s(r)["time_to_converge_s"]),
            "final_error_m": _median(records, lambda r: s(r)["final_error_m"]),
            "claims_while_wrong": sum(s(r)["claims_while_wrong"] for r in records if "summary" in r),
            "wall_seconds": _median(records, lambda r: s(r)["wall_seconds"]),
        })
    return row


def summarize(results: dict[Job, dict], by_world: bool = False) -> list[dict]:
    """One row per mission and fault (and world), in the order the jobs were given."""
    groups: dict[tuple, list[dict]] = {}
    for job, record in results.items():
        key = (job.mission, job.fault, job.world if by_world else None)
        groups.setdefault(key, []).append(record)
    rows = []
    for (mission, fault, world), records in groups.items():
        row = {"mission": mission, "fault": fault}
        if by_world:
            row["world"] = world
        row.update(summarize_group(records))
        rows.append(row)
    return rows


def _fmt_share(x: dict) -> str:
    return f"{x['k']}/{x['n']} [{x['ci95'][0]:.2f}, {x['ci95'][1]:.2f}]"


def _fmt_median(x: dict, scale: float = 1.0, digits: int = 3) -> str:
    if x["median"] is None:
        return "-"
    return f"{x['median'] * scale:.{digits}f} [{x['ci95'][0] * scale:.{digits}f}, {x['ci95'][1] * scale:.{digits}f}]"


def table_markdown(rows: list[dict]) -> str:
    """The rows as Markdown tables (one per mission), intervals in brackets."""
    out = []
    for mission in MISSIONS:
        mine = [r for r in rows if r["mission"] == mission]
        if not mine:
            continue
        world = "world | " if "world" in mine[0] else ""
        if mission == "explore":
            head = (f"| fault | {world}runs | completed | succeeded | collisions (runs) | median coverage | "
                    "median map accuracy | median home error (cm) | median sim s | median wall s | recovered |")
            lines = [head, "|" + "---|" * (head.count("|") - 1)]
            for r in mine:
                w = f"{r['world']} | " if world else ""
                rec = _fmt_share(r["recovered"]) if "recovered" in r else "-"
                lines.append(
                    f"| {r['fault']} | {w}{r['runs']} | {_fmt_share(r['completed'])} | {_fmt_share(r['success'])} | "
                    f"{r['collisions']} ({r['runs_with_collisions']}) | {_fmt_median(r['coverage'])} | "
                    f"{_fmt_median(r['map_accuracy'])} | {_fmt_median(r['home_error_true_m'], 100, 1)} | "
                    f"{_fmt_median(r['sim_seconds'], 1, 0)} | {_fmt_median(r['wall_seconds'], 1, 1)} | {rec} |")
        else:
            head = (f"| fault | {world}runs | converged | succeeded | median time to converge (s) | "
                    "median final error (cm) | claims while > 0.3 m off | median wall s |")
            lines = [head, "|" + "---|" * (head.count("|") - 1)]
            for r in mine:
                w = f"{r['world']} | " if world else ""
                lines.append(
                    f"| {r['fault']} | {w}{r['runs']} | {_fmt_share(r['converged'])} | {_fmt_share(r['success'])} | "
                    f"{_fmt_median(r['time_to_converge_s'], 1, 1)} | {_fmt_median(r['final_error_m'], 100, 1)} | "
                    f"{r['claims_while_wrong']} | {_fmt_median(r['wall_seconds'], 1, 1)} |")
        out.append("\n".join(lines))
    return "\n\n".join(out) + ("\n\nShares: k/n [95 % Wilson interval]; medians: [95 % percentile "
                               "bootstrap interval, 2000 resamples]." if out else "")
