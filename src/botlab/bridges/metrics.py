"""Map and trajectory quality where no ground-truth world exists: against a reference map and a
reference trajectory, as the SLAM benchmark literature measures them.

Trajectories (poses ``(x, y, theta)`` in metres and radians, times in microseconds):

- the reference is interpolated at each estimated pose's time (linear in x, y; shortest arc in
  theta), estimates outside the reference's time span or in a gap longer than ``max_gap_s``
  left out;
- **ATE**, the absolute trajectory error (Sturm et al., "A Benchmark for the Evaluation of
  RGB-D SLAM Systems", IROS 2012): the RMSE of position after the rigid 2-D motion that best
  maps the estimate onto the reference in least squares (Umeyama 1991 / Horn 1987, no scale);
- **RPE**, the relative pose error over fixed travelled distances (Kümmerle et al., "On
  measuring the accuracy of SLAM algorithms", Autonomous Robots 2009; Sturm et al. 2012): for
  each pose i and the first pose j at least ``delta`` metres further along the reference,
  ``E = (Q_i^-1 Q_j)^-1 (P_i^-1 P_j)``; translation error ``|E_xy|`` and rotation error
  ``|E_theta|``. Needs no alignment.
- **relative error** (Kümmerle et al. 2009, sec. 3): the same ``E`` over a set of relations
  (pairs of reference poses): every pair at most ``local_m`` metres of travel apart (the map's
  local consistency), and every pair where the robot comes back within ``revisit_radius_m`` of
  a place after at least ``revisit_travel_m`` of travel (loop closure); mean and standard
  deviation of the absolute translational and rotational errors of each set; and the pairs of
  consecutive reference poses (the datasets' keyframes, 0.1-1 m apart: the kind of relation
  the Freiburg relation files hold, on which published figures such as Hess et al. 2016 are).

Maps (:class:`~botlab.maps.grid.OccupancyGrid`, same resolution): the two grids are
laid on one frame by their origins (to the nearest cell), then over the cells both know a cell
*agrees* when both say the same, or when one says occupied and the other has an occupied cell
within ``tolerance`` cells (a wall drawn one cell off still agrees). Occupied precision and
recall use the same tolerance. Wall thickness: for each occupied cell, the shorter of its
horizontal and vertical run of occupied cells (1 for a clean wall of any direction; a corner
where two walls meet counts as thicker).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

import mbot_lcm_msgs as msgs
from botlab.errors import BotlabError
from botlab.geometry import se2, umeyama_2d, wrap_angle
from botlab.maps.grid import OccupancyGrid
from botlab.messages import fingerprint
from botlab.runtime.lcmlog import read_events


class MetricsError(BotlabError):
    """Inputs that cannot be compared (too few matched poses, grids of different resolution)."""


# ----- trajectories --------------------------------------------------------------------------

@dataclass(frozen=True)
class Trajectory:
    """Times (us, increasing) and poses (N, 3)."""

    utime: np.ndarray
    poses: np.ndarray

    def __post_init__(self) -> None:
        t = np.asarray(self.utime, np.int64)
        p = np.asarray(self.poses, float).reshape(-1, 3)
        order = np.argsort(t, kind="stable")
        object.__setattr__(self, "utime", t[order])
        object.__setattr__(self, "poses", p[order])

    def __len__(self) -> int:
        return len(self.utime)


def interpolate(ref: Trajectory, utime: np.ndarray, max_gap_s: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """The reference's poses at ``utime`` and a mask of the times it covers."""
    t = np.asarray(utime, np.int64)
    if len(ref) < 2:
        raise MetricsError("the reference trajectory has fewer than 2 poses")
    i = np.clip(np.searchsorted(ref.utime, t, side="right"), 1, len(ref) - 1)
    t0, t1 = ref.utime[i - 1], ref.utime[i]
    ok = (t >= ref.utime[0]) & (t <= ref.utime[-1]) & ((t1 - t0) <= max_gap_s * 1e6)
    span = np.maximum(t1 - t0, 1)
    a = ((t - t0) / span)[:, None]
    p0, p1 = ref.poses[i - 1], ref.poses[i]
    xy = p0[:, :2] + a * (p1[:, :2] - p0[:, :2])
    th = wrap_angle(p0[:, 2] + a[:, 0] * wrap_angle(p1[:, 2] - p0[:, 2]))
    return np.column_stack([xy, th]), ok


def _stats(e: np.ndarray) -> dict:
    return {"rmse": float(np.sqrt(np.mean(e ** 2))), "mean": float(np.mean(e)),
            "median": float(np.median(e)), "max": float(np.max(e))}


def absolute_trajectory_error(ref: np.ndarray, est: np.ndarray) -> dict:
    """ATE of matched poses (N, 3): position error statistics (m) after rigid alignment of the
    estimate onto the reference, the alignment ``(x, y, theta)``, and the heading error (rad)."""
    r, t = umeyama_2d(est[:, :2], ref[:, :2])
    aligned = est[:, :2] @ r.T + t
    yaw = float(np.arctan2(r[1, 0], r[0, 0]))
    err = np.hypot(*(aligned - ref[:, :2]).T)
    heading = np.abs(wrap_angle(est[:, 2] + yaw - ref[:, 2]))
    return {**_stats(err), "heading_rmse_rad": float(np.sqrt(np.mean(heading ** 2))),
            "alignment": [float(t[0]), float(t[1]), yaw]}


def relative_pose_error(ref: np.ndarray, est: np.ndarray, delta: float) -> dict | None:
    """RPE over ``delta`` metres travelled along the reference (None when it never travels that far)."""
    travelled = _travelled(ref)
    # (less a hair, so that 10 steps of 0.1 m count as 1 m despite rounding)
    j = np.searchsorted(travelled, travelled + delta - 1e-9 * max(delta, 1.0), side="left")
    i = np.flatnonzero(j < len(ref))
    if len(i) == 0:
        return None
    j = j[i]
    e = se2.between(se2.between(ref[i], ref[j]), se2.between(est[i], est[j]))
    trans, rot = np.hypot(e[:, 0], e[:, 1]), np.abs(e[:, 2])
    return {"delta_m": delta, "pairs": int(len(i)),
            "trans_rmse": float(np.sqrt(np.mean(trans ** 2))), "trans_mean": float(trans.mean()),
            "trans_max": float(trans.max()), "trans_percent": float(100 * trans.mean() / delta),
            "rot_rmse_rad": float(np.sqrt(np.mean(rot ** 2))), "rot_mean_rad": float(rot.mean()),
            "rot_deg_per_m": float(np.degrees(rot.mean()) / delta)}


def _travelled(poses: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(poses[:, :2], axis=0).T))])


def _relation_errors(ref: np.ndarray, est: np.ndarray, i: np.ndarray, j: np.ndarray) -> dict:
    if len(i) == 0:
        return {"pairs": 0, "trans_mean": None, "trans_std": None, "trans_max": None,
                "rot_mean_rad": None, "rot_std_rad": None}
    e = se2.between(se2.between(ref[i], ref[j]), se2.between(est[i], est[j]))
    trans, rot = np.hypot(e[:, 0], e[:, 1]), np.abs(e[:, 2])
    return {"pairs": int(len(i)), "trans_mean": float(trans.mean()), "trans_std": float(trans.std()),
            "trans_max": float(trans.max()), "rot_mean_rad": float(rot.mean()),
            "rot_std_rad": float(rot.std())}


def relation_pairs(ref: np.ndarray, local_m: float = 5.0, revisit_radius_m: float = 1.0,
                   revisit_travel_m: float = 10.0) -> tuple[tuple[np.ndarray, np.ndarray],
                                                           tuple[np.ndarray, np.ndarray]]:
    """The relations of :func:`relative_error` as index arrays ``(i, j)``, ``i < j``: the local
    pairs (travel between them at most ``local_m``) and the revisits."""
    travelled = _travelled(ref)
    n = len(ref)
    # local: for each i, every j > i up to local_m further along (travel is non-decreasing)
    end = np.searchsorted(travelled, travelled + local_m, side="right")
    counts = np.maximum(end - np.arange(n) - 1, 0)
    li = np.repeat(np.arange(n), counts)
    lj = li + 1 + (np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts))
    pairs = cKDTree(ref[:, :2]).query_pairs(revisit_radius_m, output_type="ndarray")
    if len(pairs):
        pairs = np.sort(pairs, axis=1)
        pairs = pairs[travelled[pairs[:, 1]] - travelled[pairs[:, 0]] >= revisit_travel_m]
    pairs = pairs.reshape(-1, 2).astype(np.int64)
    return (li, lj), (pairs[:, 0], pairs[:, 1])


def relative_error(ref: np.ndarray, est: np.ndarray, local_m: float = 5.0,
                   revisit_radius_m: float = 1.0, revisit_travel_m: float = 10.0) -> dict:
    """Kümmerle et al.'s relative error of matched poses ``est`` against ``ref`` (N, 3), over
    the local relations and the revisits (see the module's docstring), and the largest
    translational error between consecutive poses (a jump of the estimate). Needs no alignment."""
    ref, est = np.asarray(ref, float), np.asarray(est, float)
    if ref.shape != est.shape or len(ref) < 2:
        raise MetricsError(f"relative error needs matched poses (N >= 2), got {ref.shape} and {est.shape}")
    (li, lj), (ri, rj) = relation_pairs(ref, local_m, revisit_radius_m, revisit_travel_m)
    step = np.arange(len(ref) - 1)
    consecutive = _relation_errors(ref, est, step, step + 1)
    return {"local_m": local_m, "revisit_radius_m": revisit_radius_m,
            "revisit_travel_m": revisit_travel_m,
            "local": _relation_errors(ref, est, li, lj),
            "revisit": _relation_errors(ref, est, ri, rj),
            "all": _relation_errors(ref, est, np.concatenate([li, ri]), np.concatenate([lj, rj])),
            "consecutive": consecutive,
            "max_step_error_m": consecutive["trans_max"]}


def compare_trajectories(reference: Trajectory, estimate: Trajectory, deltas=(0.5, 1.0, 2.0),
                         max_gap_s: float = 0.5) -> dict:
    """ATE and RPE of ``estimate`` against ``reference`` (see the module's docstring)."""
    if len(estimate) == 0:
        raise MetricsError("the estimated trajectory is empty")
    ref_at, ok = interpolate(reference, estimate.utime, max_gap_s)
    if ok.sum() < 3:
        raise MetricsError(f"only {int(ok.sum())} estimated poses fall within the reference's time "
                           f"span (need 3): do the two trajectories share a clock?")
    ref_m, est_m = ref_at[ok], estimate.poses[ok]
    travelled = float(np.sum(np.hypot(*np.diff(ref_m[:, :2], axis=0).T)))
    rpe = [r for r in (relative_pose_error(ref_m, est_m, d) for d in deltas) if r is not None]
    return {"matched": int(ok.sum()), "estimated": len(estimate), "reference": len(reference),
            "duration_s": float((estimate.utime[ok][-1] - estimate.utime[ok][0]) / 1e6),
            "travelled_m": travelled, "ate": absolute_trajectory_error(ref_m, est_m), "rpe": rpe}


def read_trajectory(path: str | Path, channel: str) -> Trajectory:
    """The poses on ``channel`` of an LCM log (pose_xyt_t or odometry_t), by their ``utime``."""
    known = {fingerprint(msgs.pose_xyt_t), fingerprint(msgs.odometry_t)}
    rows, seen = [], set()
    for ev in read_events(path):
        seen.add(ev.channel)
        if ev.channel != channel:
            continue
        if bytes(ev.data[:8]) not in known:
            raise BotlabError(f"{path}: channel {channel} does not carry poses (pose_xyt_t / odometry_t)")
        m = msgs.pose_xyt_t.decode(ev.data)
        rows.append((m.utime, m.x, m.y, m.theta))
    if not rows:
        raise BotlabError(f"{path}: no messages on {channel}; channels: {', '.join(sorted(seen)) or 'none'}")
    a = np.array(rows, float)
    return Trajectory(a[:, 0].astype(np.int64), a[:, 1:])


def read_reference(path: str | Path) -> Trajectory:
    """A reference trajectory file: one ``t x y theta`` line per pose (t in s), ``#`` comments."""
    try:
        a = np.loadtxt(path, comments="#", ndmin=2)
    except (OSError, ValueError) as e:
        raise MetricsError(f"{path}: not a 't x y theta' trajectory file ({e})") from None
    if a.shape[1] != 4 or len(a) < 2:
        raise MetricsError(f"{path}: expected lines of 't x y theta', got {a.shape[1]} columns")
    return Trajectory(np.round(a[:, 0] * 1e6).astype(np.int64), a[:, 1:])


# ----- maps ----------------------------------------------------------------------------------

def wall_thickness(grid: OccupancyGrid) -> dict:
    """Per occupied cell the shorter of its horizontal and vertical run of occupied cells:
    the median, mean, and the share of cells where it is one cell."""
    occ = grid.occupied()
    if not occ.any():
        return {"occupied_cells": 0, "median_cells": 0.0, "mean_cells": 0.0, "one_cell_fraction": 0.0}
    t = np.minimum(_run_lengths(occ), _run_lengths(occ.T).T)[occ]
    return {"occupied_cells": int(occ.sum()), "median_cells": float(np.median(t)),
            "mean_cells": float(t.mean()), "one_cell_fraction": float(np.mean(t == 1))}


def _run_lengths(mask: np.ndarray) -> np.ndarray:
    """For each True cell, the length of the run of True cells along its row containing it."""
    h, w = mask.shape
    padded = np.zeros((h, w + 1), bool)
    padded[:, :w] = mask
    flat = padded.ravel()
    starts = flat & ~np.concatenate([[False], flat[:-1]])
    run_id = np.cumsum(starts) * flat
    lengths = np.bincount(run_id)
    lengths[0] = 0
    return lengths[run_id].reshape(h, w + 1)[:, :w]


def _labels_on(grid: OccupancyGrid, ox: int, oy: int, shape: tuple[int, int]) -> np.ndarray:
    lab = np.zeros(shape, np.int8)
    lab[oy:oy + grid.height, ox:ox + grid.width] = np.sign(grid.cells)
    return lab


def align_grids(a: OccupancyGrid, b: OccupancyGrid) -> tuple[np.ndarray, np.ndarray, dict]:
    """Both grids' labels (+1 occupied, 0 unknown, -1 free) on the cells of one frame spanning
    both, registered by their origins to the nearest cell."""
    mpc = a.meters_per_cell
    if abs(b.meters_per_cell - mpc) > 1e-9 * max(mpc, 1.0):
        raise MetricsError(f"the maps' resolutions differ ({a.meters_per_cell:g} and "
                           f"{b.meters_per_cell:g} m per cell): convert one first")
    sx, sy = (b.origin_x - a.origin_x) / mpc, (b.origin_y - a.origin_y) / mpc
    dx, dy = int(round(sx)), int(round(sy))
    x0, y0 = min(0, dx), min(0, dy)
    w = max(a.width, dx + b.width) - x0
    h = max(a.height, dy + b.height) - y0
    la = _labels_on(a, -x0, -y0, (h, w))
    lb = _labels_on(b, dx - x0, dy - y0, (h, w))
    frame = {"origin": [a.origin_x + x0 * mpc, a.origin_y + y0 * mpc], "width": w, "height": h,
             "offset_cells": [dx, dy], "residual_shift_m": float(np.hypot(sx - dx, sy - dy) * mpc)}
    return la, lb, frame


def compare_maps(estimate: OccupancyGrid, reference: OccupancyGrid, tolerance: int = 1) -> dict:
    """Cell agreement, occupied precision / recall and wall thickness of ``estimate`` against
    ``reference`` (see the module's docstring); ``tolerance`` in cells (Chebyshev)."""
    le, lr, frame = align_grids(estimate, reference)
    box = np.ones((2 * tolerance + 1,) * 2, bool)
    occ_e, occ_r = le > 0, lr > 0
    near_e = ndimage.binary_dilation(occ_e, box) if tolerance else occ_e
    near_r = ndimage.binary_dilation(occ_r, box) if tolerance else occ_r
    both = (le != 0) & (lr != 0)
    agree = (le == lr) | (occ_e & near_r) | (occ_r & near_e)
    n_both = int(both.sum())
    n_ref_known = int((lr != 0).sum())
    prec = float((occ_e & near_r).sum() / occ_e.sum()) if occ_e.any() else 0.0
    rec = float((occ_r & near_e).sum() / occ_r.sum()) if occ_r.any() else 0.0
    return {
        "tolerance_cells": tolerance, "frame": frame,
        "known_in_both": n_both,
        "agreement": float(agree[both].mean()) if n_both else 0.0,
        "coverage_of_reference": float(n_both / n_ref_known) if n_ref_known else 0.0,
        "occupied_precision": prec, "occupied_recall": rec,
        "occupied_f1": float(2 * prec * rec / (prec + rec)) if prec + rec else 0.0,
        "estimate_walls": wall_thickness(estimate), "reference_walls": wall_thickness(reference),
    }
