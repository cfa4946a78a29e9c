"""``botlab bench realdata``: SLAM on the classic real 2D-laser datasets, scored as the
literature scores them.

For each dataset in ``../shared/data/realdata`` (``NAME.clf.gz``, a CARMEN log, with
``NAME.ref.txt`` beside it: ``t x y theta`` per line, the reference trajectory), this imports
the log (``botlab import carmen``), then runs ``botlab slam`` on it in each mode of
:data:`MODES`, each in its own process (so that its CPU time and peak memory are its own), and
scores the run's SLAM_POSE against the reference (a graph mode: its final optimized trajectory,
as graph SLAM is published, with the online SLAM_POSE's ATE beside it):

- ATE (RMSE after the SE(2) alignment that fits best) and Kümmerle et al.'s relative error
  (:func:`botlab.bridges.metrics.relative_error`: local relations, revisits and consecutive
  keyframes), with the
  raw odometry's figures as the peer;
- the largest translational error between consecutive reference poses (a jump of the
  estimate);
- CPU and wall seconds, real-time factor (log duration over CPU seconds), peak memory, the
  output log's size against the imported log's;
- a picture of the map with the trajectory over it (``NAME_MODE.png`` in ``artifacts``).

A mode is a name in :data:`MODES` with the ``botlab slam`` arguments and ``--set`` overrides
that run it; add one there. ``quick`` cuts each log to its first :data:`QUICK_SECONDS`.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from botlab.bench.common import SHARED_DATA, figure
from botlab.bridges.carmen import import_carmen
from botlab.bridges.metrics import (Trajectory, absolute_trajectory_error, interpolate, read_reference,
                                    read_trajectory, relative_error)
from botlab.config import Config
from botlab.errors import BotlabError
from botlab.geometry import se2
from botlab.maps.files import load_grid
from botlab.messages import channels
from botlab.runtime.lcmlog import LogWriter, read_events

REALDATA = SHARED_DATA.parent / "realdata"
QUICK_SECONDS = 120.0
# Estimated poses are matched to reference poses by interpolation over gaps up to this (s):
# keyframe logs hold scans seconds apart while the robot stands.
MATCH_GAP_S = 30.0


@dataclass(frozen=True)
class Mode:
    """How ``botlab slam`` runs one SLAM mode: its arguments and ``SECTION.KEY=VALUE`` overrides."""

    slam_args: tuple[str, ...] = ()
    sets: tuple[str, ...] = ()
    optimized: bool = False  # scored on the final trajectory (``--out-trajectory``), as graph SLAM is published


MODES: dict[str, Mode] = {
    "full": Mode(("--mode", "full")),
    "graph": Mode(("--mode", "graph"), optimized=True),
}


def datasets(folder: Path = REALDATA) -> list[str]:
    """The dataset names in ``folder``: each ``NAME.clf.gz`` with a ``NAME.ref.txt`` beside it."""
    return sorted(p.name[:-len(".clf.gz")] for p in folder.glob("*.clf.gz")
                  if (folder / (p.name[:-len(".clf.gz")] + ".ref.txt")).is_file())


def cut_log(src: Path, dst: Path, seconds: float) -> None:
    """The first ``seconds`` of the LCM log ``src`` written to ``dst``."""
    end = None
    with LogWriter(dst) as w:
        for ev in read_events(src):
            end = ev.timestamp + int(seconds * 1e6) if end is None else end
            if ev.timestamp > end:
                break
            w.write(ev.channel, ev.data, ev.timestamp)


def run_slam(config_file: Path, log: Path, mode: Mode, out_map: Path, out_log: Path,
             out_trajectory: Path | None = None) -> dict:
    """``botlab slam`` in a child process: its ``--json`` summary, with the child's own CPU
    seconds and peak resident memory (MB) added."""
    argv = [sys.executable, "-m", "botlab", "--config", str(config_file),
            *(a for s in mode.sets for a in ("--set", s)), "slam", str(log), *mode.slam_args,
            "--out-map", str(out_map), "--out-log", str(out_log), "--json",
            *(("--out-trajectory", str(out_trajectory)) if out_trajectory else ())]
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        child = subprocess.Popen(argv, stdout=out, stderr=err, text=True)
        _, status, usage = os.wait4(child.pid, 0)  # this child's own CPU time and peak memory
        child.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        err.seek(0)
        text, problem = out.read(), err.read().strip().splitlines()
    if child.returncode != 0:
        raise BotlabError(f"botlab slam {log.name} {' '.join(mode.slam_args)} exited "
                          f"{child.returncode}: {problem[-1] if problem else ''}")
    res = json.loads(text)
    res["child_cpu_s"] = usage.ru_utime + usage.ru_stime
    res["peak_memory_mb"] = usage.ru_maxrss / 1024
    return res


def score(reference: Trajectory, estimate: Trajectory) -> dict:
    """ATE and relative error of ``estimate`` against ``reference``, at the reference's times."""
    est_at, ok = interpolate(estimate, reference.utime, MATCH_GAP_S)
    ref = reference.poses[ok]
    if len(ref) < 3:
        raise BotlabError("fewer than 3 reference poses fall within the estimate's time span")
    est = est_at[ok]
    ate = absolute_trajectory_error(ref, est)
    return {"matched": int(ok.sum()), "reference": len(reference), "ate": ate,
            "relative": relative_error(ref, est), "covered": ok}


def _aligned(est: np.ndarray, alignment) -> np.ndarray:
    return se2.compose(np.asarray(alignment, float), est)


def plot_run(grid, path: Path, title: str, reference: np.ndarray, estimate: np.ndarray) -> None:
    """The map (occupied black, free white, unknown grey) with the estimate (map frame) and the
    reference carried into the map frame over it, as a PNG written atomically."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    img = np.full(grid.cells.shape, 0.8)
    img[grid.cells < 0] = 1.0
    img[grid.cells > 0] = 0.0
    extent = (grid.origin_x, grid.origin_x + grid.width * grid.meters_per_cell,
              grid.origin_y, grid.origin_y + grid.height * grid.meters_per_cell)
    fig, ax = plt.subplots(figsize=(8, 8 * grid.height / max(grid.width, 1) + 0.5))
    ax.imshow(img, cmap="gray", vmin=0, vmax=1, origin="lower", extent=extent, interpolation="nearest")
    ax.plot(reference[:, 0], reference[:, 1], "-", color="tab:green", lw=0.8, label="reference")
    ax.plot(estimate[:, 0], estimate[:, 1], "-", color="tab:red", lw=0.8, label="SLAM")
    ax.set_title(title)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="upper right")
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=120, bbox_inches="tight")
    plt.close(fig)
    tmp.replace(path)


def _relative_figures(prefix: str, rel: dict, params: dict, peer: dict | None) -> list[dict]:
    out = []
    for kind in ("local", "revisit", "consecutive"):
        r = rel[kind]
        if not r["pairs"]:
            continue
        p = {**params, "pairs": r["pairs"], "std": r["trans_std"], "rot_mean_deg": np.degrees(r["rot_mean_rad"]),
             "rot_std_deg": np.degrees(r["rot_std_rad"])}
        peers = {"odometry": figure("odometry", [peer[kind]["trans_mean"]], "m")} if peer else None
        out.append(figure(f"{prefix}: relative error, {kind}, translation mean", [r["trans_mean"]], "m",
                          params=p, peers=peers))
    return out


def run_dataset(config_file: Path, name: str, modes: list[str], artifacts: Path, quick: bool,
                folder: Path = REALDATA) -> tuple[list[dict], list[dict]]:
    """Import one dataset, run each mode, score: (figures, table rows)."""
    imported = artifacts / f"{name}.log"
    info = import_carmen(folder / f"{name}.clf.gz", imported)
    if quick:
        cut = artifacts / f"{name}_cut.log"
        cut_log(imported, cut, QUICK_SECONDS)
        imported = cut
    reference = read_reference(folder / f"{name}.ref.txt")
    figures, rows = [], []
    for m in modes:
        out_map, out_log = artifacts / f"{name}_{m}.map", artifacts / f"{name}_{m}_slam.log"
        out_trajectory = artifacts / f"{name}_{m}.txt" if MODES[m].optimized else None
        res = run_slam(config_file, imported, MODES[m], out_map, out_log, out_trajectory)
        online = read_trajectory(out_log, channels.SLAM_POSE)
        estimate = read_reference(out_trajectory) if out_trajectory else online
        slam = score(reference, estimate)
        live = score(reference, online) if out_trajectory else slam
        odom = score(reference, read_trajectory(out_log, channels.ODOMETRY))
        grid = load_grid(out_map)
        png = artifacts / f"{name}_{m}.png"
        ref_in_map = _aligned(reference.poses[slam["covered"]], se2.inverse(np.asarray(slam["ate"]["alignment"])))
        plot_run(grid, png, f"{name}, {m}: ATE {slam['ate']['rmse']:.3f} m", ref_in_map, estimate.poses)
        cpu = res["child_cpu_s"]
        duration = res["log_duration_s"]
        in_size, out_size = imported.stat().st_size, out_log.stat().st_size
        rel = slam["relative"]
        params = {"dataset": name, "mode": m, "scans": res["scans"], "log_duration_s": duration,
                  "cut_s": QUICK_SECONDS if quick else None}
        prefix = f"{name} {m}"
        figures += [
            figure(f"{prefix}: ATE rmse", [slam["ate"]["rmse"]], "m", params=params,
                   peers={"odometry": figure("odometry ATE rmse", [odom["ate"]["rmse"]], "m")}),
            *_relative_figures(prefix, rel, params, odom["relative"]),
            figure(f"{prefix}: largest jump against the reference", [rel["max_step_error_m"]], "m", params=params),
            figure(f"{prefix}: CPU", [cpu], "s", params={**params, "wall_s": res["wall_s"]}),
            figure(f"{prefix}: real-time factor (CPU)", [duration / cpu if cpu > 0 else 0.0], "x", params=params),
            figure(f"{prefix}: peak memory", [res["peak_memory_mb"]], "MB", params=params),
            figure(f"{prefix}: output log / imported log", [out_size / in_size], "ratio",
                   params={**params, "out_bytes": out_size, "in_bytes": in_size}),
        ]
        rows.append({
            "dataset": name, "mode": m, "scans": res["scans"], "duration_s": duration,
            "ate_m": slam["ate"]["rmse"], "odometry_ate_m": odom["ate"]["rmse"],
            "local_trans_mean_m": rel["local"]["trans_mean"], "local_trans_std_m": rel["local"]["trans_std"],
            "local_rot_mean_deg": _deg(rel["local"]["rot_mean_rad"]),
            "local_rot_std_deg": _deg(rel["local"]["rot_std_rad"]),
            "revisit_trans_mean_m": rel["revisit"]["trans_mean"],
            "revisit_trans_std_m": rel["revisit"]["trans_std"],
            "revisit_rot_mean_deg": _deg(rel["revisit"]["rot_mean_rad"]),
            "consecutive_trans_mean_m": rel["consecutive"]["trans_mean"],
            "consecutive_rot_mean_deg": _deg(rel["consecutive"]["rot_mean_rad"]),
            "online_ate_m": live["ate"]["rmse"],
            "max_jump_m": rel["max_step_error_m"], "cpu_s": cpu, "wall_s": res["wall_s"],
            "realtime_x": duration / cpu if cpu > 0 else None,
            "peak_memory_mb": res["peak_memory_mb"], "out_log_bytes": out_size,
            "in_log_bytes": in_size, "log_ratio": out_size / in_size,
            "map_cells": [grid.width, grid.height], "map_png": str(png),
            "imported_scans": info["scans"],
        })
    return figures, rows


def _deg(v: float | None) -> float | None:
    return None if v is None else float(np.degrees(v))


TABLE_COLUMNS = [("dataset", "{}"), ("mode", "{}"), ("ate_m", "{:.3f}"), ("odometry_ate_m", "{:.2f}"),
                 ("local_trans_mean_m", "{:.3f}"), ("local_trans_std_m", "{:.3f}"),
                 ("local_rot_mean_deg", "{:.2f}"), ("revisit_trans_mean_m", "{:.3f}"),
                 ("revisit_rot_mean_deg", "{:.2f}"), ("consecutive_trans_mean_m", "{:.3f}"),
                 ("consecutive_rot_mean_deg", "{:.2f}"), ("online_ate_m", "{:.3f}"), ("max_jump_m", "{:.2f}"), ("cpu_s", "{:.0f}"),
                 ("wall_s", "{:.0f}"), ("realtime_x", "{:.1f}"), ("peak_memory_mb", "{:.0f}"),
                 ("log_ratio", "{:.2f}")]


def table(rows: list[dict]) -> str:
    """The per-dataset rows as a Markdown table."""
    head = "| " + " | ".join(c for c, _ in TABLE_COLUMNS) + " |"
    lines = [head, "|" + "---|" * len(TABLE_COLUMNS)]
    for r in rows:
        lines.append("| " + " | ".join("-" if r[c] is None else f.format(r[c]) for c, f in TABLE_COLUMNS) + " |")
    return "\n".join(lines) + "\n"


def run(config: Config, quick: bool = False, datasets_: list[str] | None = None,
        modes: list[str] | None = None, artifacts: str | Path | None = None) -> list[dict]:
    """Every dataset (or ``datasets_``) in every mode (or ``modes``); the pictures, maps, logs
    and ``realdata.md`` / ``realdata.json`` (the table) go to ``artifacts`` (default
    ``bench_realdata``)."""
    names = datasets_ or datasets()
    if not names:
        print(f"bench realdata: no datasets in {REALDATA}; nothing measured", file=sys.stderr)
        return []
    missing = [n for n in names if n not in datasets()]
    if missing:
        raise BotlabError(f"{REALDATA}: no dataset {', '.join(missing)} (have {', '.join(datasets()) or 'none'})")
    modes = modes or list(MODES)
    unknown = [m for m in modes if m not in MODES]
    if unknown:
        raise BotlabError(f"unknown mode {', '.join(unknown)}; known: {', '.join(MODES)}")
    folder = Path(artifacts or "bench_realdata")
    folder.mkdir(parents=True, exist_ok=True)
    config_file = folder / "config.toml"  # the configuration this bench was given, for every run
    config_file.write_text(config.to_toml())
    figures, rows = [], []
    for name in names:
        print(f"bench realdata: {name} ({', '.join(modes)})", file=sys.stderr)
        f, r = run_dataset(config_file, name, modes, folder, quick)
        figures += f
        rows += r
    (folder / "realdata.md").write_text(table(rows))
    (folder / "realdata.json").write_text(json.dumps(rows, indent=2))
    figures.append(figure("datasets x modes run", [len(rows)], "runs", params={"table": rows}))
    return figures
