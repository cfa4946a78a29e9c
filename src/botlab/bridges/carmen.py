"""CARMEN log files (``.clf``, ``.log``, optionally gzipped): the format of the classic 2D SLAM
datasets (Intel Research Lab, ACES, MIT CSAIL, Freiburg), read into an LCM log and written.

One message per line, ``NAME fields... ipc_timestamp ipc_hostname logger_timestamp``
(Carnegie Mellon Robot Navigation Toolkit, ``logger`` and ``readlog.c``). Read here:

- ``FLASER n r_1..r_n x y theta odom_x odom_y odom_theta`` (the old front-laser format). Its
  angles are not in the line; as CARMEN's ``readlog.c`` does, the scan starts at -pi/2 with
  1 deg steps for 180/181 beams, 0.5 deg for 360/361, 0.25 deg for 400/401, else 180 deg
  spread evenly; maximum range 80 m.
- ``ROBOTLASER1 type start_angle fov resolution max_range accuracy remission_mode n r_1..r_n
  m e_1..e_m laser_x laser_y laser_theta robot_x robot_y robot_theta tv rv fwd_safety
  side_safety turn_axis``.
- ``RAWLASER1`` (as ROBOTLASER1 up to the remissions, no poses) and the old ``LASER1 n
  r_1..r_n``: scans without a pose, used only when the file has no FLASER / ROBOTLASER1 lines
  (CARMEN's logger writes both for the same scans).
- ``ODOM x y theta tv rv accel``: the odometry; ``TRUEPOS true_x true_y true_theta odom_x
  odom_y odom_theta``: the simulator's ground truth; ``PARAM name value``.
  Other messages (the rear laser ``RLASER`` / ``ROBOTLASER2``, GPS, sonar...) are counted and
  skipped.

Poses. A laser line carries two poses: the laser's (``x y theta`` / ``laser_*``) and the
robot's odometry (``odom_*`` / ``robot_*``). In a raw log both come from odometry, so the
laser pose is the odometry pose composed with a fixed mount offset. The corrected logs of the
standard datasets (the output of a scan matcher or SLAM, e.g. the ``.clf`` files distributed
with the Freiburg benchmark) replace the *laser pose* with the corrected pose and keep the raw
odometry in the odometry fields. botlab tells them apart by whether ``odom^-1 ⊕ laser`` is
constant over the file, and publishes the corrected laser pose, carried back to the robot's
origin by the mount offset, on ``TRUE_POSE`` (TRUEPOS lines win when present).

Conversions: CARMEN angles are counter-clockwise (ROS-like); ``LIDAR`` carries the robot's
clockwise convention, so the one conversion :func:`botlab.messages.lidar_cw_angles` is applied.
Readings at or beyond the maximum range, non-positive or non-finite are "no return" (0 m).
Times: ``ipc_timestamp`` (s since the epoch) -> ``utime`` (us); events are written in time order.
A line whose time lies below 0 or more than ``GLITCH_S`` before the last line of its kind (a
clock glitch: Intel and fr079 end with ODOM lines at 0-21 s among those at 1055-2500 s) is
skipped and counted; lines a little out of order are kept.
"""

from __future__ import annotations

import builtins

import gzip
import io
import math
from collections import Counter
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

import numpy as np

import mbot_lcm_msgs as msgs
from botlab.geometry import se2
from botlab.bridges.events import EventList
from botlab.errors import BotlabError
from botlab.fileio import atomic_path
from botlab.messages import channels, lidar_cw_angles, pose_msg
from botlab.geometry import wrap_angle

FLASER_MAX_RANGE = 80.0  # m, CARMEN's guess for lines that do not say
# A laser pose that stays this close to odometry ⊕ (one fixed offset) is raw odometry.
RAW_POSE_TOLERANCE = (1e-3, 1e-3)  # m, rad
TRUE_POSE_SOURCES = ("auto", "truepos", "laser", "none")

_FRONT_LASERS = {"FLASER", "ROBOTLASER1"}
_POSELESS_LASERS = {"RAWLASER1", "LASER1"}


class CarmenError(BotlabError):
    """A CARMEN log is missing or malformed; the message names the file and the line."""


@dataclass
class CarmenScan:
    """One laser reading. ``angles`` are CCW radians in the laser's frame; ``ranges`` in metres
    with 0 for no return; poses ``(x, y, theta)`` in the file's world frame, or None."""

    utime: int
    kind: str
    ranges: np.ndarray
    angles: np.ndarray
    max_range: float
    remissions: np.ndarray | None
    laser_pose: tuple[float, float, float] | None
    robot_pose: tuple[float, float, float] | None
    line: int


@dataclass
class CarmenLog:
    """Everything botlab takes from a CARMEN file. ``odometry`` and ``truepos`` are arrays of
    shape (N, 4): ``utime, x, y, theta``."""

    path: Path
    scans: list[CarmenScan]
    odometry: np.ndarray
    truepos: np.ndarray
    params: dict[str, str]
    skipped: Counter = field(default_factory=Counter)


# Longest line read (a laser line of 10,000 readings is about 100 KB); a longer one is damage.
MAX_LINE = 1_000_000
# Timestamps (s) beyond this are damage (and would not fit a utime in int64 us).
MAX_TIMESTAMP = 1e11
# A line this many seconds before the last of its kind is a clock glitch (skipped).
GLITCH_S = 10.0


def _open_lines(path: Path) -> Iterator[tuple[int, str]]:
    """``(line number, text)`` of each line, each decoded as ASCII on its own (so that an error
    names its own line) and at most :data:`MAX_LINE` characters long."""
    with _open_binary(path) as fh:
        lineno = 0
        while True:
            raw = fh.readline(MAX_LINE + 1)
            if not raw:
                return
            lineno += 1
            if len(raw) > MAX_LINE:
                raise CarmenError(f"{path}:{lineno}: a line longer than {MAX_LINE} bytes (is this a CARMEN log?)")
            try:
                yield lineno, raw.decode("ascii")
            except UnicodeDecodeError:
                raise CarmenError(f"{path}:{lineno}: not ASCII text (is this a CARMEN log?)") from None


def _open_binary(path: Path) -> IO[bytes]:
    try:
        raw = path.open("rb")
    except FileNotFoundError:
        raise CarmenError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise CarmenError(f"{path}: is a directory, not a CARMEN log") from None
    magic = raw.peek(2)[:2] if hasattr(raw, "peek") else b""
    return gzip.GzipFile(fileobj=raw) if magic == b"\x1f\x8b" else raw  # type: ignore[return-value]  # both are binary files


class _Fields:
    """The tokens of one line, read left to right; errors name the file, line and field."""

    def __init__(self, tokens: list[str], where: str) -> None:
        self.tokens, self.i, self.where = tokens, 1, where

    def fail(self, problem: str) -> CarmenError:
        name = self.tokens[0] if len(self.tokens[0]) <= 40 else self.tokens[0][:40] + "..."
        return CarmenError(f"{self.where}: {name}: {problem}")

    def _next(self, name: str) -> str:
        if self.i >= len(self.tokens):
            raise self.fail(f"line ends before {name} (field {self.i + 1})")
        tok = self.tokens[self.i]
        self.i += 1
        return tok

    def float(self, name: str, finite: bool = True) -> float:
        tok = self._next(name)
        try:
            v = float(tok)
        except ValueError:
            raise self.fail(f"{name} (field {self.i}) is not a number: {tok[:20]!r}") from None
        if finite and not math.isfinite(v):
            raise self.fail(f"{name} (field {self.i}) is not finite: {tok[:20]!r}")
        return v

    def int(self, name: str, low: int = 0, high: int = 100_000) -> int:
        tok = self._next(name)
        try:
            v = int(tok)
        except ValueError:
            raise self.fail(f"{name} (field {self.i}) is not an integer: {tok[:20]!r}") from None
        if not low <= v <= high:
            raise self.fail(f"{name} (field {self.i}) = {v} is outside [{low}, {high}]")
        return v

    def floats(self, n: builtins.int, name: str) -> np.ndarray:
        if self.i + n > len(self.tokens):
            raise self.fail(f"expected {n} {name}, the line has only {len(self.tokens) - self.i} fields left")
        toks = self.tokens[self.i:self.i + n]
        try:
            vals = np.array(toks, dtype=float)
        except ValueError:
            k = next(j for j, t in enumerate(toks) if not _is_float(t))
            raise self.fail(f"{name}[{k}] (field {self.i + k + 1}) is not a number: {toks[k][:20]!r}") from None
        self.i += n
        return vals

    def pose(self, name: str) -> tuple[builtins.float, builtins.float, builtins.float]:
        return (self.float(f"{name} x"), self.float(f"{name} y"), self.float(f"{name} theta"))

    def timestamp(self) -> builtins.int:
        """``ipc_timestamp`` in us; then at most ``ipc_hostname logger_timestamp`` may follow."""
        t = self.float("ipc_timestamp")
        if not -MAX_TIMESTAMP <= t <= MAX_TIMESTAMP:
            raise self.fail(f"ipc_timestamp {t:g} is out of range [-{MAX_TIMESTAMP:g}, {MAX_TIMESTAMP:g}] s")
        left = len(self.tokens) - self.i
        if left > 2:
            raise self.fail(f"{left} fields after the timestamp where at most 2 (hostname, logger "
                            "timestamp) belong: does the reading count match the readings?")
        return round(t * 1e6)


def _is_float(tok: str) -> bool:
    try:
        float(tok)
    except ValueError:
        return False
    return True


def flaser_angles(n: int) -> np.ndarray:
    """The beam angles CARMEN assumes for an n-beam front laser line (readlog.c's guesses)."""
    increments = {180: 1.0, 181: 1.0, 360: 0.5, 361: 0.5, 400: 0.25, 401: 0.25}
    if n in increments:
        res = math.radians(increments[n])
    else:
        res = math.pi / max(n - 1, 1)
    return -math.pi / 2 + res * np.arange(n)


def _valid_ranges(ranges: np.ndarray, max_range: float) -> np.ndarray:
    ok = np.isfinite(ranges) & (ranges > 0) & (ranges < max_range)
    return np.where(ok, ranges, 0.0)


def _parse_laser(kind: str, f: _Fields, lineno: int) -> CarmenScan:
    remissions = laser_pose = robot_pose = None
    if kind in ("FLASER", "LASER1"):
        n = f.int("num_readings")
        ranges = f.floats(n, "range readings")
        angles, max_range = flaser_angles(n), FLASER_MAX_RANGE
        if kind == "FLASER":
            laser_pose, robot_pose = f.pose("laser pose"), f.pose("odometry pose")
    else:  # ROBOTLASER1, RAWLASER1
        f.int("laser_type", -1, 1000)
        start = f.float("start_angle")
        f.float("field_of_view")
        res = f.float("angular_resolution")
        max_range = f.float("maximum_range")
        f.float("accuracy")
        f.int("remission_mode", 0, 1000)
        n = f.int("num_readings")
        ranges = f.floats(n, "range readings")
        m = f.int("num_remissions")
        rem = f.floats(m, "remissions")
        remissions = rem if m == n else None
        angles = start + res * np.arange(n)
        if not max_range > 0:
            max_range = FLASER_MAX_RANGE
        if kind == "ROBOTLASER1":
            laser_pose, robot_pose = f.pose("laser pose"), f.pose("robot pose")
            for name in ("tv", "rv", "forward_safety_dist", "side_safety_dist", "turn_axis"):
                f.float(name)
    utime = f.timestamp()
    return CarmenScan(utime, kind, _valid_ranges(ranges, max_range), angles, max_range,
                      remissions, laser_pose, robot_pose, lineno)


def read_carmen(path: str | Path) -> CarmenLog:
    """Parse a CARMEN log (gzip or plain text). Raises :class:`CarmenError` naming the line."""
    path = Path(path)
    scans: list[CarmenScan] = []
    poseless: list[CarmenScan] = []
    odom: list[tuple[int, float, float, float]] = []
    truepos: list[tuple[int, float, float, float]] = []
    params: dict[str, str] = {}
    skipped: Counter = Counter()
    last: dict[str, int] = {}  # the time of the last line of each kind

    def in_order(kind: str, utime: int) -> bool:
        """Whether a line's time is not a clock glitch: below 0, or more than :data:`GLITCH_S`
        before the last line of its kind (Intel and fr079 end with ODOM lines at 0-21 s among
        those at 1055-2500 s); a glitch is skipped and counted. Smaller steps back (lines
        interleaved out of order, up to a second in Intel) are kept: events are sorted."""
        if utime < 0 or utime < last.get(kind, 0) - GLITCH_S * 1e6:
            skipped[f"{kind} (time going back)"] += 1
            return False
        last[kind] = max(utime, last.get(kind, 0))
        return True

    lineno = 0
    try:
        for lineno, line in _open_lines(path):
            tokens = line.split()
            if not tokens or tokens[0].startswith("#"):
                continue
            kind = tokens[0]
            f = _Fields(tokens, f"{path}:{lineno}")
            if kind in _FRONT_LASERS or kind in _POSELESS_LASERS:
                scan = _parse_laser(kind, f, lineno)
                if in_order(kind, scan.utime):
                    (scans if kind in _FRONT_LASERS else poseless).append(scan)
            elif kind == "ODOM":
                x, y, th = f.pose("odometry")
                for name in ("tv", "rv", "accel"):
                    f.float(name)
                t = f.timestamp()
                if in_order(kind, t):
                    odom.append((t, x, y, th))
            elif kind == "TRUEPOS":
                x, y, th = f.pose("true pose")
                f.pose("odometry pose")
                t = f.timestamp()
                if in_order(kind, t):
                    truepos.append((t, x, y, th))
            elif kind == "PARAM":
                if len(tokens) < 3:
                    raise f.fail("expected 'PARAM name value'")
                params[tokens[1]] = tokens[2]
            elif kind[:1].isupper() and len(kind) <= 64:
                skipped[kind] += 1
            else:
                raise f.fail("not a CARMEN message name (is this a CARMEN log?)")
    except (EOFError, OSError) as exc:
        raise CarmenError(f"{path}:{lineno + 1}: cannot read: {exc}") from None
    if not scans:
        scans = poseless
    elif poseless:
        skipped.update(s.kind for s in poseless)
    if not scans:
        raise CarmenError(f"{path}: no laser lines (FLASER, ROBOTLASER1, RAWLASER1 or LASER1)")
    return CarmenLog(path, scans, np.array(odom, float).reshape(-1, 4),
                     np.array(truepos, float).reshape(-1, 4), params, skipped)


# ----- poses ---------------------------------------------------------------------------------

def _param_mount(params: dict[str, str]) -> np.ndarray | None:
    keys = ("robot_frontlaser_offset", "robot_frontlaser_side_offset", "robot_frontlaser_angular_offset")
    if not any(k in params for k in keys):
        return None
    try:
        return np.array([float(params.get(k, 0.0)) for k in keys])
    except ValueError:
        raise CarmenError(f"PARAM {', '.join(keys)}: not numbers") from None


@dataclass(frozen=True)
class PoseAnalysis:
    """What the scan lines' two poses say: whether the laser pose is corrected, and the laser's
    mount offset ``(x, y, theta)`` on the robot (from PARAM lines, or measured in a raw log)."""

    corrected: bool
    mount: np.ndarray
    mount_source: str


def analyse_poses(log: CarmenLog) -> PoseAnalysis:
    """Is ``robot^-1 ⊕ laser`` constant (raw odometry) or not (corrected laser poses)?"""
    both = [(s.robot_pose, s.laser_pose) for s in log.scans if s.laser_pose is not None]
    param = _param_mount(log.params)
    if not both:
        return PoseAnalysis(False, param if param is not None else np.zeros(3),
                            "PARAM" if param is not None else "none")
    rel = se2.between(np.array([b[0] for b in both]), np.array([b[1] for b in both]))
    med = np.median(rel, axis=0)
    dev = np.abs(rel - med)
    dev[:, 2] = np.abs(wrap_angle(rel[:, 2] - med[2]))
    constant = bool((dev[:, :2].max() <= RAW_POSE_TOLERANCE[0]) and (dev[:, 2].max() <= RAW_POSE_TOLERANCE[1]))
    if param is not None:
        return PoseAnalysis(not constant, param, "PARAM")
    if constant:
        return PoseAnalysis(False, med, "measured")
    return PoseAnalysis(True, np.zeros(3), "none")


# ----- CARMEN -> LCM -------------------------------------------------------------------------

def _lidar(scan: CarmenScan, mount_theta: float) -> msgs.lidar_t:
    m = msgs.lidar_t()
    n = len(scan.ranges)
    m.utime = scan.utime
    m.num_ranges = n
    m.ranges = scan.ranges.astype(np.float32).tolist()
    # Beam angles relative to the robot's heading, in the robot's clockwise convention.
    m.thetas = lidar_cw_angles(scan.angles + mount_theta).astype(np.float32).tolist()
    m.times = [scan.utime] * n
    m.intensities = (scan.remissions if scan.remissions is not None else np.zeros(n)).astype(np.float32).tolist()
    return m


def carmen_to_lcm(log: CarmenLog, out: str | Path, true_pose: str = "auto") -> dict:
    """Write ``log`` as an LCM log: LIDAR, ODOMETRY (ODOM lines, or the laser lines' odometry
    when the file has none) and TRUE_POSE (see ``true_pose``: ``auto`` takes TRUEPOS lines, else
    corrected laser poses, else nothing). Returns a summary."""
    if true_pose not in TRUE_POSE_SOURCES:
        raise CarmenError(f"true pose source {true_pose!r}: choose one of {', '.join(TRUE_POSE_SOURCES)}")
    out = Path(out)
    if out.resolve() == log.path.resolve():
        raise CarmenError(f"{out}: the output would overwrite the input")
    poses = analyse_poses(log)
    events = EventList()
    add = events.add
    for s in log.scans:
        add(s.utime, channels.LIDAR, _lidar(s, float(poses.mount[2])))
    if len(log.odometry):
        odom_source = "ODOM lines"
        for t, x, y, th in log.odometry:
            add(t, channels.ODOMETRY, pose_msg(t, x, y, wrap_angle(th), msgs.odometry_t))
    elif any(s.robot_pose is not None for s in log.scans):
        odom_source = "laser lines"
        for s in log.scans:
            if s.robot_pose is not None:
                add(s.utime, channels.ODOMETRY, pose_msg(s.utime, *s.robot_pose[:2],
                                                         wrap_angle(s.robot_pose[2]), msgs.odometry_t))
    else:
        odom_source = "none"

    has_laser_poses = any(s.laser_pose is not None for s in log.scans)
    source = true_pose
    if true_pose == "auto":
        source = "truepos" if len(log.truepos) else ("laser" if poses.corrected else "none")
    if source == "truepos":
        if not len(log.truepos):
            raise CarmenError(f"{log.path}: --true-pose truepos: the file has no TRUEPOS lines")
        for t, x, y, th in log.truepos:
            add(t, channels.TRUE_POSE, pose_msg(t, x, y, wrap_angle(th)))
    elif source == "laser":
        if not has_laser_poses:
            raise CarmenError(f"{log.path}: --true-pose laser: the file has no laser poses (FLASER / ROBOTLASER1)")
        mount_inv = se2.inverse(poses.mount)
        for s in log.scans:
            if s.laser_pose is not None:
                x, y, th = se2.compose(s.laser_pose, mount_inv)
                add(s.utime, channels.TRUE_POSE, pose_msg(s.utime, x, y, th))

    events.write(out)
    counts = events.counts()
    rays = [len(s.ranges) for s in log.scans]
    return {
        "file": str(log.path), "out": str(out),
        "scans": len(log.scans), "scan_kind": sorted({s.kind for s in log.scans}),
        "rays_per_scan": [min(rays), max(rays)],
        "odometry": counts[channels.ODOMETRY], "odometry_source": odom_source,
        "true_pose": counts[channels.TRUE_POSE],
        "true_pose_source": {"truepos": "TRUEPOS lines", "laser": "laser poses", "none": "none"}[source],
        "laser_poses_corrected": poses.corrected,
        "laser_mount": [float(v) for v in poses.mount], "laser_mount_source": poses.mount_source,
        "duration_s": events.duration_s(), **events.pose_summary(),
        "skipped": dict(sorted(log.skipped.items())),
    }


def import_carmen(path: str | Path, out: str | Path, true_pose: str = "auto") -> dict:
    """Read a CARMEN file and write it as an LCM log (see :func:`carmen_to_lcm`)."""
    return carmen_to_lcm(read_carmen(path), out, true_pose)


# ----- writing -------------------------------------------------------------------------------

HEADER = """\
# CARMEN Logfile
# file format is one message per line
# message_name [message contents] ipc_timestamp ipc_hostname logger_timestamp
# message formats defined: PARAM SYNC ODOM RAWLASER1 ROBOTLASER1 TRUEPOS
# old message formats defined: FLASER
# PARAM param_name param_value
# ODOM x y theta tv rv accel
# TRUEPOS true_x true_y true_theta odom_x odom_y odom_theta
# ROBOTLASER1 laser_type start_angle field_of_view angular_resolution maximum_range accuracy
#   remission_mode num_readings [range_readings] num_remissions [remission values]
#   laser_pose_x laser_pose_y laser_pose_theta robot_pose_x robot_pose_y robot_pose_theta
#   laser_tv laser_rv forward_safety_dist side_safty_dist turn_axis
# FLASER num_readings [range_readings] x y theta odom_x odom_y odom_theta
"""


def _num(v: float) -> str:
    return f"{v:.6f}"


class CarmenWriter:
    """Writes a CARMEN log line by line (gzipped when the name ends in ``.gz``); the file
    appears at ``path`` only when the writer is closed without error."""

    def __init__(self, path: str | Path, hostname: str = "botlab") -> None:
        self.path = Path(path)
        self.hostname = hostname
        self._atomic = atomic_path(self.path)
        tmp = self._atomic.__enter__()
        raw = tmp.open("wb")
        stream = gzip.GzipFile(fileobj=raw, mode="wb", mtime=0) if self.path.suffix == ".gz" else raw
        self._raw = raw
        self._fh = io.TextIOWrapper(stream, encoding="ascii", newline="\n")
        self._t0: float | None = None
        self._fh.write(HEADER)

    def _line(self, name: str, fields: Iterable[str], t: float) -> None:
        if self._t0 is None:
            self._t0 = t
        self._fh.write(f"{name} {' '.join(fields)} {_num(t)} {self.hostname} {_num(t - self._t0)}\n")

    def param(self, name: str, value) -> None:
        self._fh.write(f"PARAM {name} {value} 0 {self.hostname} 0\n")

    def odom(self, t: float, pose, tv: float = 0.0, rv: float = 0.0) -> None:
        """An ODOM line at ``t`` seconds."""
        self._line("ODOM", map(_num, (*pose, tv, rv, 0.0)), t)

    def truepos(self, t: float, true_pose, odom_pose) -> None:
        self._line("TRUEPOS", map(_num, (*true_pose, *odom_pose)), t)

    def flaser(self, t: float, ranges, laser_pose, odom_pose) -> None:
        """An old-format front-laser line (angles implied by the beam count, see :func:`flaser_angles`)."""
        r = np.asarray(ranges, float)
        self._line("FLASER", [str(len(r)), *map(_num, r), *map(_num, (*laser_pose, *odom_pose))], t)

    def robotlaser(self, t: float, ranges, start_angle: float, resolution: float, max_range: float,
                   laser_pose, robot_pose, remissions=None) -> None:
        r = np.asarray(ranges, float)
        rem = np.asarray(remissions if remissions is not None else [], float)
        fov = resolution * max(len(r) - 1, 0)
        fields = ["0", *map(_num, (start_angle, fov, resolution, max_range, 0.01)), "0",
                  str(len(r)), *map(_num, r), str(len(rem)), *map(_num, rem),
                  *map(_num, (*laser_pose, *robot_pose, 0.0, 0.0, 0.0, 0.0, 0.0))]
        self._line("ROBOTLASER1", fields, t)

    def close(self) -> None:
        self._fh.close()
        self._raw.close()
        self._atomic.__exit__(None, None, None)

    def abort(self, exc: BaseException) -> None:
        self._fh.close()
        self._raw.close()
        self._atomic.__exit__(type(exc), exc, exc.__traceback__)

    def __enter__(self) -> "CarmenWriter":
        return self

    def __exit__(self, exc_type, exc, _tb) -> None:
        if exc is None:
            self.close()
        else:
            self.abort(exc)

