"""The GUI's view of the bus: the latest of each message, pose traces, and the layers drawn.

Two sides, two threads. :meth:`Hub.ingest` is called from the LCM thread (the bridge node) with
each raw message; it only stores bytes under a lock and never waits on anything else, so the
bus is never slowed by browsers. Everything else runs in the server's event-loop thread:
:meth:`Hub.update`, called at the GUI's update rate, decodes what is new and turns it into *slots* (a versioned, ready-encoded piece of a
frame: the map, the distance layer, the laser rays, the particles, the path, the frontiers) and
trace points. :meth:`Hub.frame` then builds one client's frame from the slots that client has
not seen yet, so a slow client simply gets the newest state when it is ready (stale frames are
never queued).

Time series for the plots (commanded and measured speeds, pose errors) are kept for the last
:data:`SERIES_WINDOW_S` seconds and sent as traces are (only what a client has not seen), in
seconds from the hub's time origin (``clock.t0``, the first stamp since the last reset).
Alerts: a *collision* when the map puts an occupied cell inside the robot's disc at its pose,
*stuck* when the robot was commanded to move for :data:`STUCK_S` seconds and did not.

Frames: poses are map-frame metres and radians (theta CCW); the laser is drawn from the pose it
was taken at, each ray from the pose at that ray's time (interpolated in the pose history),
with the robot's clockwise lidar angles turned counter-clockwise by
:func:`botlab.messages.lidar_ccw_angles`.
"""

from __future__ import annotations

import math
import threading
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

import mbot_lcm_msgs as msgs
from botlab.config import Config
from botlab.gui.protocol import encode_frame
from botlab.messages import channels, decode_particles, lidar_ccw_angles
from botlab.geometry import wrap_angle
from botlab.planning.frontiers import find_frontiers
from botlab.planning.obstacle_distance_grid import obstacle_distances
from botlab.maps.grid import OccupancyGrid

# Pose channels drawn as traces, in the lab's colours (trace, robot body).
TRACE_CHANNELS = (channels.TRUE_POSE, channels.ODOMETRY, channels.SLAM_POSE)
# The pose the laser is drawn from: SLAM's estimate when there is one (the map is in its frame).
LASER_POSE_ORDER = (channels.SLAM_POSE, channels.TRUE_POSE, channels.ODOMETRY)
SUBSCRIBED = TRACE_CHANNELS + (
    channels.SLAM_MAP, channels.LIDAR, channels.SLAM_PARTICLES, channels.CONTROLLER_PATH,
    channels.EXPLORATION_STATUS, channels.MBOT_MOTOR_COMMAND, channels.MBOT_WHEEL_SPEEDS,
)
EXPLORATION_STATES = ("Initializing", "Exploring map", "Returning home",
                      "Completed exploration", "Failed exploration")

_POSE_DTYPE = np.dtype([("fp", "S8"), ("utime", ">i8"), ("x", ">f4"), ("y", ">f4"), ("theta", ">f4")])
_POSE_FP = msgs.pose_xyt_t._get_packed_fingerprint()
_ODOM_FP = msgs.odometry_t._get_packed_fingerprint()
HISTORY = 4096          # poses kept per channel for interpolating laser rays
TRACE_MAX = 200_000     # trace points kept per channel (oldest dropped beyond)
TRACE_MIN_STEP = 0.005  # m: a trace point is kept when the robot moved this far...
TRACE_MIN_TURN = 0.05   # rad: ... or turned this much
PENDING_MAX = 20_000    # raw pose messages buffered between updates
OPTIONAL_LAYERS = ("distance",)  # layers a client gets only once it asks to draw them
SERIES_CHANNELS = (channels.MBOT_MOTOR_COMMAND, channels.MBOT_WHEEL_SPEEDS)  # every message kept
# Plot series: (name, unit); pose errors against TRUE_POSE are taken at each estimate's time.
SERIES = (("cmd_v", "m/s"), ("cmd_w", "rad/s"), ("meas_v", "m/s"), ("meas_w", "rad/s"),
          ("err_SLAM_POSE", "m"), ("err_ODOMETRY", "m"))
SERIES_WINDOW_S = 60.0  # s of each plot series kept (and refilled after a replay jump)
SERIES_MAX = 20_000     # points kept per series
STUCK_S = 1.5           # s commanded to move without moving: "stuck"
STUCK_MOVE = 0.01       # m ... moved less than this
STUCK_TURN = 0.05       # rad ... and turned less than this
MOVING_V, MOVING_W = 0.02, 0.1  # m/s, rad/s: a command at least this large asks for motion
ALERT_POSE_ORDER = (channels.TRUE_POSE, channels.SLAM_POSE, channels.ODOMETRY)


def decode_poses(datas: list[bytes]) -> np.ndarray:
    """``pose_xyt_t`` / ``odometry_t`` messages -> float64 array (n, 4) of utime, x, y, theta."""
    return decode_poses_mask(datas)[0]


def decode_poses_mask(datas: list[bytes]) -> tuple[np.ndarray, np.ndarray]:
    """As :func:`decode_poses`, with the mask of the messages decoded: one vectorised decode
    for a burst; a message of another size or fingerprint, or not finite, is left out."""
    ok = np.array([len(d) == _POSE_DTYPE.itemsize and d[:8] in (_POSE_FP, _ODOM_FP) for d in datas],
                  dtype=bool)
    out = np.zeros((0, 4))
    if ok.any():
        rec = np.frombuffer(b"".join(d for d, good in zip(datas, ok) if good), _POSE_DTYPE)
        out = np.column_stack([rec["utime"].astype(np.float64), rec["x"], rec["y"], rec["theta"]])
        finite = np.all(np.isfinite(out), axis=1)
        ok[np.flatnonzero(ok)[~finite]] = False
        out = out[finite]
    return out, ok


def occupied_distance(grid: OccupancyGrid, x: float, y: float, reach: float) -> float:
    """Distance (m) from (x, y) to the nearest occupied cell centre within ``reach`` (inf when
    none): a window of the grid, not the whole map."""
    mpc = grid.meters_per_cell
    k = int(math.ceil(reach / mpc)) + 1
    cx, cy = grid.world_to_cell(x, y)
    x0, x1 = max(cx - k, 0), min(cx + k + 1, grid.width)
    y0, y1 = max(cy - k, 0), min(cy + k + 1, grid.height)
    if x0 >= x1 or y0 >= y1:
        return math.inf
    ys, xs = np.nonzero(grid.cells[y0:y1, x0:x1] > 0)
    if not len(xs):
        return math.inf
    wx, wy = grid.cell_to_world(xs + x0, ys + y0)
    return float(np.min(np.hypot(wx - x, wy - y)))


@dataclass
class Slot:
    """One versioned piece of a frame: JSON metadata plus named arrays."""

    version: int = 0
    meta: dict[str, Any] | None = None
    blobs: dict[str, np.ndarray] = field(default_factory=dict)

    def set(self, meta: dict[str, Any] | None, blobs: dict[str, np.ndarray] | None = None) -> None:
        self.version += 1
        self.meta, self.blobs = meta, blobs or {}


class Points:
    """A growing array of 2-d points numbered from 0 since the last clear, so that a client
    asks for "everything after point n"; beyond ``limit`` the oldest half is dropped at once."""

    def __init__(self, limit: int) -> None:
        self.points = np.zeros((1024, 2), np.float32)
        self.n = 0          # points held
        self.base = 0       # number of the first held point
        self.limit = limit

    @property
    def end(self) -> int:
        return self.base + self.n

    def append(self, new: np.ndarray) -> None:
        new = np.asarray(new, np.float32).reshape(-1, 2)
        if not len(new):
            return
        if self.n + len(new) > self.limit:
            drop = min(self.n + len(new) - self.limit // 2, self.n)
            self.points[: self.n - drop] = self.points[drop: self.n]
            self.n -= drop
            self.base += drop
            if len(new) > self.limit - self.n:
                skip = len(new) - (self.limit - self.n)
                new = new[skip:]
                self.base += skip
        while self.n + len(new) > len(self.points):
            grown = np.zeros((len(self.points) * 2, 2), np.float32)
            grown[: self.n] = self.points[: self.n]
            self.points = grown
        self.points[self.n: self.n + len(new)] = new
        self.n += len(new)

    def since(self, cursor: int) -> tuple[int, np.ndarray]:
        """(number of the first point returned, points after ``cursor``)."""
        start = max(cursor, self.base)
        return start, self.points[start - self.base: self.n]


class Trace(Points):
    """A growing, thinned polyline of one pose channel."""

    def __init__(self) -> None:
        super().__init__(TRACE_MAX)
        self._last: tuple[float, float, float, float, float] | None = None  # x, y, theta, s, a

    def add(self, poses: np.ndarray) -> None:
        """Append the poses (rows utime, x, y, theta) at which the path length travelled grew
        by another ``TRACE_MIN_STEP`` or the turning by another ``TRACE_MIN_TURN``."""
        if not len(poses):
            return
        x, y, th = poses[:, 1], poses[:, 2], poses[:, 3]
        last = self._last
        first = last is None
        px, py, pth, s0, a0 = (x[0], y[0], th[0], 0.0, 0.0) if last is None else last
        s = s0 + np.cumsum(np.hypot(np.diff(x, prepend=px), np.diff(y, prepend=py)))
        a = a0 + np.cumsum(np.abs(wrap_angle(np.diff(th, prepend=pth))))
        sb, ab = np.floor(s / TRACE_MIN_STEP), np.floor(a / TRACE_MIN_TURN)
        keep = (sb != np.concatenate([[np.floor(s0 / TRACE_MIN_STEP)], sb[:-1]])) | \
               (ab != np.concatenate([[np.floor(a0 / TRACE_MIN_TURN)], ab[:-1]]))
        keep[0] |= first
        self._last = (x[-1], y[-1], th[-1], s[-1], a[-1])
        if keep.any():
            self.append(poses[keep][:, 1:3])


@dataclass
class ClientView:
    """What one client has been sent (slot versions and trace cursors) and the optional layers
    it does not draw (not sent until it does: the distance layer is as large as the map)."""

    epoch: int = -1
    versions: dict[str, int] = field(default_factory=dict)
    cursors: dict[str, int] = field(default_factory=dict)
    series: dict[str, int] = field(default_factory=dict)
    seq_seen: int = -1
    hidden: set[str] = field(default_factory=lambda: set(OPTIONAL_LAYERS))

    def show(self, layer: str, shown: bool) -> None:
        """Draw ``layer`` or not; a layer shown again is sent afresh with the next frame."""
        if shown:
            self.hidden.discard(layer)
            self.versions.pop(layer, None)
            self.seq_seen = -1
        else:
            self.hidden.add(layer)


class Hub:
    """The GUI's state; :meth:`ingest` from the LCM thread, the rest from the server."""

    def __init__(self, config: Config) -> None:
        self.config = config
        self._lock = threading.Lock()
        self._latest: dict[str, bytes] = {}
        self._seq: dict[str, int] = {}
        self._pending: dict[str, deque[bytes]] = {ch: deque(maxlen=PENDING_MAX)
                                                  for ch in TRACE_CHANNELS + SERIES_CHANNELS}
        self._pending_status: deque[bytes] = deque(maxlen=1000)
        self._done: dict[str, int] = {}       # sequence number last processed, per channel
        self.slots = {name: Slot() for name in ("map", "distance", "frontiers", "lidar",
                                                "particles", "path")}
        self.traces = {ch: Trace() for ch in TRACE_CHANNELS}
        self.history = {ch: np.zeros((0, 4)) for ch in TRACE_CHANNELS}
        self.poses: dict[str, list[float]] = {}
        self.grid: OccupancyGrid | None = None
        self.exploration: dict[int, int] = {}   # state -> status, as the lab's list shows them
        self.exploration_last: dict[str, int] | None = None
        self.exploration_seen = False     # an exploration node is on the bus
        self.series = {name: Points(SERIES_MAX) for name, _unit in SERIES}
        self.t0: int | None = None        # the time origin of the series (utime)
        self.t_last: int | None = None    # the latest stamp seen (utime)
        self.alerts: list[dict[str, str]] = []
        self._moving_since: int | None = None  # utime since which motion has been commanded
        self.command: list[float] | None = None
        self.wheels: list[float] | None = None
        self.pose_error: dict[str, float] | None = None
        self.decode_errors: dict[str, int] = {}
        self.epoch = 0           # bumped by reset(): clients drop what they hold
        self.seq = 0             # bumped by each update that changed something
        self.extra: dict[str, Any] = {}   # mode-specific header (replay position...)

    # ----- LCM thread ----------------------------------------------------------------------

    def ingest(self, channel: str, data: bytes) -> None:
        """Store one raw message (called from the LCM thread; O(1), never blocks for long)."""
        with self._lock:
            self._latest[channel] = data
            self._seq[channel] = self._seq.get(channel, 0) + 1
            pend = self._pending.get(channel)
            if pend is not None:
                pend.append(data)
            elif channel == channels.EXPLORATION_STATUS:
                self._pending_status.append(data)

    # ----- server side ---------------------------------------------------------------------

    def reset(self) -> None:
        """Forget everything (a replay jumped): clients clear their views."""
        with self._lock:
            self._latest.clear()
            self._seq.clear()
            for pend in self._pending.values():
                pend.clear()
            self._pending_status.clear()
            self._done.clear()
            self.epoch += 1
        for slot in self.slots.values():
            slot.set(None)
        self.traces = {ch: Trace() for ch in TRACE_CHANNELS}
        self.history = {ch: np.zeros((0, 4)) for ch in TRACE_CHANNELS}
        self.poses.clear()
        self.grid = None
        self.exploration.clear()
        self.exploration_last = None
        self.exploration_seen = False
        self.series = {name: Points(SERIES_MAX) for name, _unit in SERIES}
        self.t0 = self.t_last = self._moving_since = None
        self.alerts = []
        self.command = self.wheels = self.pose_error = None
        self.seq += 1

    def clear_exploration(self) -> None:
        """The reset button: the state list goes back to grey."""
        self.exploration.clear()
        self.exploration_last = None
        self.seq += 1

    def set_extra(self, key: str, value: Any) -> None:
        """Put a mode's own state (the replay position) into every frame."""
        self.extra[key] = value
        self.seq += 1

    def set_poses(self, channel: str, poses: np.ndarray) -> None:
        """Put a whole pose history at once (a replay jumped): rows utime, x, y, theta."""
        self._add_poses(channel, poses)
        self.seq += 1

    def update(self) -> bool:
        """Decode what arrived since the last update; True if anything changed."""
        with self._lock:
            new = {ch: data for ch, data in self._latest.items()
                   if self._seq[ch] != self._done.get(ch)}
            for ch in new:
                self._done[ch] = self._seq[ch]
            pending = {ch: list(p) for ch, p in self._pending.items() if p}
            for p in self._pending.values():
                p.clear()
            statuses = list(self._pending_status)
            self._pending_status.clear()
        if not new and not pending and not statuses:
            return False
        for ch in TRACE_CHANNELS:  # TRUE_POSE first: the errors of the others need it
            if ch in pending:
                poses = decode_poses(pending[ch])
                if len(poses) < len(pending[ch]):
                    self.decode_errors[ch] = self.decode_errors.get(ch, 0) + len(pending[ch]) - len(poses)
                self._add_poses(ch, poses)
        for data in pending.get(channels.MBOT_MOTOR_COMMAND, ()):
            self._on_command(data)
        for data in pending.get(channels.MBOT_WHEEL_SPEEDS, ()):
            self._on_wheels(data)
        for data in statuses:
            st = self._decode(channels.EXPLORATION_STATUS, msgs.exploration_status_t, data)
            if st is not None and 0 <= st.state < len(EXPLORATION_STATES):
                self._on_exploration(int(st.utime), int(st.state), int(st.status))
        handlers = {
            channels.SLAM_MAP: self._on_map, channels.LIDAR: self._on_lidar,
            channels.SLAM_PARTICLES: self._on_particles, channels.CONTROLLER_PATH: self._on_path,
        }
        for ch, handler in handlers.items():
            if ch in new:
                handler(new[ch])
        self._update_pose_error()
        self._update_alerts()
        self.seq += 1
        return True

    def _on_exploration(self, utime: int, state: int, status: int) -> None:
        """The lab's state list: each state the mission passed through keeps its colour; one
        left for a later state is done (complete), unless the mission failed in it."""
        if state == 0 and any(k > 0 for k in self.exploration):
            self.exploration.clear()  # back to initializing: a new mission's list
        for k, st in self.exploration.items():
            if k != state and st == 0:
                self.exploration[k] = 2 if state == 4 and k == self._exploration_state() else 1
        self.exploration[state] = status
        self.exploration_seen = True
        self.exploration_last = {"utime": utime, "state": state, "status": status}

    def _exploration_state(self) -> int | None:
        return None if self.exploration_last is None else self.exploration_last["state"]

    def _stamp(self, utime: int) -> float:
        """Seconds from the series' time origin (set by the first stamp since the reset)."""
        if self.t0 is None:
            self.t0 = int(utime)
        self.t_last = int(utime) if self.t_last is None else max(self.t_last, int(utime))
        return (int(utime) - self.t0) / 1e6

    def _add_series(self, name: str, t: np.ndarray, v: np.ndarray) -> None:
        """Append samples (t in s from the origin); older than the window before the newest
        are dropped (a replay jump hands the whole history)."""
        keep = t >= t.max(initial=-np.inf) - SERIES_WINDOW_S
        self.series[name].append(np.column_stack([t[keep], v[keep]]))

    def _decode(self, channel: str, msg_type: type, data: bytes):
        try:
            return msg_type.decode(data)  # type: ignore[attr-defined]  # lcm-gen classes are unchecked
        except Exception:  # lcm-gen raises ValueError or struct.error on a bad message
            self.decode_errors[channel] = self.decode_errors.get(channel, 0) + 1
            return None

    def _add_poses(self, ch: str, poses: np.ndarray) -> None:
        if not len(poses):
            return
        self.traces[ch].add(poses)
        hist = np.concatenate([self.history[ch], poses])[-HISTORY:]
        # Keep the history sorted by time for interpolation (messages arrive in order on one
        # bus; a log jump restarts it via reset()).
        if len(hist) > 1 and np.any(np.diff(hist[:, 0]) < 0):
            hist = hist[np.argsort(hist[:, 0], kind="stable")]
        self.history[ch] = hist
        u, x, y, th = poses[-1]
        self.poses[ch] = [int(u), float(x), float(y), float(th)]
        self._stamp(poses[0, 0])
        self._stamp(u)
        truth = self.history[channels.TRUE_POSE]
        if ch != channels.TRUE_POSE and len(truth) and "err_" + ch in self.series:
            inside = (poses[:, 0] >= truth[0, 0]) & (poses[:, 0] <= truth[-1, 0])
            p = poses[inside]
            if len(p):
                err = np.hypot(p[:, 1] - np.interp(p[:, 0], truth[:, 0], truth[:, 1]),
                               p[:, 2] - np.interp(p[:, 0], truth[:, 0], truth[:, 2]))
                self._add_series("err_" + ch, (p[:, 0] - self.t0) / 1e6, err)

    def pose(self, channel: str) -> tuple[float, float, float] | None:
        """The latest pose on ``channel`` (x, y, theta), or None."""
        p = self.poses.get(channel)
        return None if p is None else (p[1], p[2], p[3])

    # ----- layers --------------------------------------------------------------------------

    def _on_map(self, data: bytes) -> None:
        m = self._decode(channels.SLAM_MAP, msgs.occupancy_grid_t, data)
        if m is None:
            return
        if m.width <= 0 or m.height <= 0 or m.num_cells != m.width * m.height \
                or not (m.meters_per_cell > 0 and math.isfinite(m.origin_x) and math.isfinite(m.origin_y)):
            self.decode_errors[channels.SLAM_MAP] = self.decode_errors.get(channels.SLAM_MAP, 0) + 1
            return
        cells = np.asarray(m.cells, np.int8).reshape(m.height, m.width)
        grid = self.grid = OccupancyGrid(float(m.origin_x), float(m.origin_y), float(m.meters_per_cell), cells)
        meta = {"utime": int(m.utime), "origin_x": float(m.origin_x), "origin_y": float(m.origin_y),
                "meters_per_cell": float(m.meters_per_cell), "width": int(m.width), "height": int(m.height)}
        self.slots["map"].set(meta, {"cells": cells})
        self._update_distance(grid, meta)
        self._update_frontiers(grid)

    def _update_distance(self, grid: OccupancyGrid, meta: dict[str, Any]) -> None:
        """Distance to the nearest obstacle per cell, as the planner sees the map; sent as
        whole cells (uint8, 255 and beyond clipped) with the scale in ``meters_per_cell``."""
        planner = self.config.planner
        dist = obstacle_distances(grid.cells, 1.0, planner.unknown_is_obstacle)
        self.slots["distance"].set(
            dict(meta, robot_radius=planner.robot_radius,
                 max_distance=planner.max_distance_with_cost,
                 min_distance=planner.min_distance_to_obstacle),
            {"distance": np.minimum(dist, 255).astype(np.uint8)})

    def _update_frontiers(self, grid: OccupancyGrid) -> None:
        """The frontier cells exploration would consider (centres, metres), and each
        frontier's centroid."""
        found = find_frontiers(grid, self.config.exploration.min_frontier_length)
        cells = np.concatenate([f.cells for f in found]) if found else np.zeros((0, 2), int)
        x, y = grid.cell_to_world(cells[:, 0], cells[:, 1])
        self.slots["frontiers"].set(
            {"available": True, "count": len(found),
             "centroids": [[round(f.centroid[0], 3), round(f.centroid[1], 3)] for f in found]},
            {"points": np.column_stack([x, y]).astype(np.float32)})

    def _on_lidar(self, data: bytes) -> None:
        scan = self._decode(channels.LIDAR, msgs.lidar_t, data)
        if scan is None or scan.num_ranges <= 0:
            return
        ranges = np.asarray(scan.ranges, float)
        angles = lidar_ccw_angles(np.asarray(scan.thetas, float))
        times = np.asarray(scan.times, float)
        ok = np.isfinite(ranges) & (ranges > 0) & np.isfinite(angles)
        source = next((ch for ch in LASER_POSE_ORDER if len(self.history[ch])), None)
        if source is None:
            x = y = th = np.zeros(len(ranges))
        else:
            hist = self.history[source]
            # Rays without their own time are stamped with the scan's.
            t = np.where(times > 0, times, float(scan.utime))
            x = np.interp(t, hist[:, 0], hist[:, 1])
            y = np.interp(t, hist[:, 0], hist[:, 2])
            th = np.interp(t, hist[:, 0], np.unwrap(hist[:, 3]))
        off = self.config.robot.lidar_offset_x
        x0, y0 = x + off * np.cos(th), y + off * np.sin(th)
        a = th + angles
        rays = np.column_stack([x0, y0, x0 + ranges * np.cos(a), y0 + ranges * np.sin(a)])[ok]
        self.slots["lidar"].set({"utime": int(scan.utime), "count": int(len(rays)), "pose": source},
                                {"rays": rays.astype(np.float32)})

    def _on_particles(self, data: bytes) -> None:
        """Decoded with one array view: the generated decoder builds an object per particle,
        too slow for the tens of thousands of global localization."""
        try:
            utime, rec = decode_particles(data)
        except ValueError:
            self.decode_errors[channels.SLAM_PARTICLES] = self.decode_errors.get(channels.SLAM_PARTICLES, 0) + 1
            return
        arr = np.column_stack([rec["x"], rec["y"], rec["theta"], rec["weight"]]).astype(np.float32)
        self.slots["particles"].set({"utime": int(utime), "count": len(rec)}, {"particles": arr})

    def _on_path(self, data: bytes) -> None:
        m = self._decode(channels.CONTROLLER_PATH, msgs.robot_path_t, data)
        if m is None:
            return
        arr = np.array([(p.x, p.y, p.theta) for p in m.path], np.float32).reshape(-1, 3)
        self.slots["path"].set({"utime": int(m.utime), "count": int(len(arr))}, {"path": arr})

    def _on_command(self, data: bytes) -> None:
        m = self._decode(channels.MBOT_MOTOR_COMMAND, msgs.mbot_motor_command_t, data)
        if m is None or not (math.isfinite(m.trans_v) and math.isfinite(m.angular_v)):
            return
        self.command = [int(m.utime), float(m.trans_v), float(m.angular_v)]
        t = np.array([self._stamp(m.utime)])
        self._add_series("cmd_v", t, np.array([m.trans_v]))
        self._add_series("cmd_w", t, np.array([m.angular_v]))
        moving = abs(m.trans_v) >= MOVING_V or abs(m.angular_v) >= MOVING_W
        if not moving:
            self._moving_since = None
        elif self._moving_since is None:
            self._moving_since = int(m.utime)

    def _on_wheels(self, data: bytes) -> None:
        m = self._decode(channels.MBOT_WHEEL_SPEEDS, msgs.mbot_wheel_speeds_t, data)
        if m is None or not (math.isfinite(m.left_speed) and math.isfinite(m.right_speed)):
            return
        b = self.config.robot.wheel_base
        v = (m.left_speed + m.right_speed) / 2
        w = (m.right_speed - m.left_speed) / b
        self.wheels = [int(m.utime), float(v), float(w), float(m.left_speed), float(m.right_speed)]
        t = np.array([self._stamp(m.utime)])
        self._add_series("meas_v", t, np.array([v]))
        self._add_series("meas_w", t, np.array([w]))

    def _update_alerts(self) -> None:
        """Collision: an occupied map cell's centre inside the robot's disc at its pose (the
        map's frame: SLAM_POSE first). Stuck: motion commanded for ``STUCK_S`` s and the robot
        (TRUE_POSE, else SLAM_POSE, else ODOMETRY) moved less than ``STUCK_MOVE`` meanwhile (or,
        asked only to turn, turned less than ``STUCK_TURN``)."""
        alerts = []
        radius = self.config.robot.radius
        src = next((ch for ch in LASER_POSE_ORDER if ch in self.poses), None)
        pose = self.pose(src) if src is not None else None
        if self.grid is not None and src is not None and pose is not None:
            d = occupied_distance(self.grid, pose[0], pose[1], radius)
            if d < radius:
                alerts.append({"kind": "collision", "pose": src,
                               "message": f"collision: a wall {d * 100:.0f} cm from the robot's centre "
                                          f"(radius {radius * 100:.0f} cm)"})
        src = next((ch for ch in ALERT_POSE_ORDER if len(self.history[ch])), None)
        if self._moving_since is not None and src is not None and self.command is not None:
            hist = self.history[src]
            now = hist[-1, 0]
            if now - self._moving_since >= STUCK_S * 1e6 and now - self.command[0] < 0.5e6:
                recent = hist[hist[:, 0] >= now - STUCK_S * 1e6]
                moved = float(np.hypot(*(recent[:, 1:3].max(0) - recent[:, 1:3].min(0))))
                turned = float(np.ptp(np.unwrap(recent[:, 3])))
                # Asked to drive: it did not go anywhere; asked only to turn: it did not turn.
                blocked = moved < STUCK_MOVE if abs(self.command[1]) >= MOVING_V else turned < STUCK_TURN
                if len(recent) > 1 and blocked:
                    alerts.append({"kind": "stuck", "pose": src,
                                   "message": f"robot stuck: commanded to move for {STUCK_S:g} s, "
                                              f"moved {moved * 100:.1f} cm ({src})"})
        self.alerts = alerts

    def _update_pose_error(self) -> None:
        """Distance and heading error of each estimate against TRUE_POSE at the estimate's
        time (ground truth interpolated), when the simulation publishes TRUE_POSE."""
        truth = self.history[channels.TRUE_POSE]
        if len(truth) < 1:
            return
        err: dict[str, float] = {"utime": float(truth[-1, 0])}
        for ch in (channels.SLAM_POSE, channels.ODOMETRY):
            p = self.poses.get(ch)
            if p is None:
                continue
            tx = np.interp(p[0], truth[:, 0], truth[:, 1])
            ty = np.interp(p[0], truth[:, 0], truth[:, 2])
            tth = np.interp(p[0], truth[:, 0], np.unwrap(truth[:, 3]))
            err[ch] = float(math.hypot(p[1] - tx, p[2] - ty))
            err[ch + "_theta"] = float(abs(wrap_angle(p[3] - tth)))
        self.pose_error = err

    # ----- frames --------------------------------------------------------------------------

    def frame(self, view: ClientView) -> bytes | None:
        """The next frame for a client (None when it has seen everything); updates ``view``."""
        if view.seq_seen == self.seq and view.epoch == self.epoch:
            return None
        header: dict[str, Any] = {"type": "frame", "seq": self.seq}
        if view.epoch != self.epoch:
            header["reset"] = True
            view.epoch, view.versions, view.cursors, view.series = self.epoch, {}, {}, {}
        blobs: dict[str, np.ndarray] = {}
        layers = {}
        for name, slot in self.slots.items():
            if name not in view.hidden and view.versions.get(name, 0) != slot.version:
                layers[name] = slot.meta
                for bname, arr in slot.blobs.items():
                    blobs[f"{name}.{bname}"] = arr
                view.versions[name] = slot.version
        traces = {}
        for ch, trace in self.traces.items():
            cursor = view.cursors.get(ch, 0)
            if trace.end != cursor:
                start, pts = trace.since(cursor)
                traces[ch] = {"from": start, "count": int(len(pts)), "reset": start != cursor}
                blobs[f"trace.{ch}"] = pts
                view.cursors[ch] = trace.end
        series = {}
        for name, samples in self.series.items():
            cursor = view.series.get(name, 0)
            if samples.end != cursor:
                start, arr = samples.since(cursor)
                series[name] = {"from": start, "count": int(len(arr)), "reset": start != cursor}
                blobs[f"series.{name}"] = arr
                view.series[name] = samples.end
        header.update(layers=layers, traces=traces, series=series, poses=self.poses,
                      exploration={"states": {str(k): v for k, v in self.exploration.items()},
                                   "last": self.exploration_last,
                                   "available": self.exploration_seen},
                      clock={"t0": self.t0, "utime": self.t_last}, alerts=self.alerts,
                      command=self.command, wheels=self.wheels, pose_error=self.pose_error,
                      **self.extra)
        view.seq_seen = self.seq
        return encode_frame(header, blobs)

