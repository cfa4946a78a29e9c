"""What a message must be before a node lets it touch its state.

:func:`message_problem` checks one decoded message: every float finite (recursively, arrays and
nested types included), lengths that agree with their count fields, sizes within
:class:`Limits`, coordinates within reach, and the few per-type rules (a scan's angles and ray
times, a map's cell count, a command's code). It returns ``(field, problem)`` or None.

:class:`MessageClock` checks a message's ``utime`` against the node's clock. Each channel has
its sender's clock, which may differ from the node's (a log recorded on a robot replays with the
robot's clock beside the log's timestamps), so it keeps, per channel, the offset of the last
accepted ``utime`` from the node's clock and accepts a message within ``[-max_past,
+max_future]`` of that offset. A far-future or far-past message is dropped without moving the
offset; when nothing was accepted on the channel for :data:`RESYNC_QUIET` s and the last
:data:`RESYNC_COUNT` rejected messages agree with each other, the sender's clock really changed
(a log restarted, a robot rebooted) and the offset moves to theirs. (A flood of far-off
messages beside a live sender never moves it: the sender's own messages keep being accepted.) The
first message on a channel is judged against the node's clock itself (offset 0), so one hostile
message cannot set the reference.

:class:`OdometryTrack` checks an ``odometry_t``'s position against the channel's last accepted
one: odometry integrates the wheels, so it cannot move farther than ``max_odometry_jump`` plus
``max_odometry_speed`` times the node time since then; a pose beyond that (kilometres off within
the coordinate bound, which would grow SLAM's map toward it) is dropped, and the channel follows a
new track (odometry reset, firmware restarted) by the same rule as the clock: quiet for
:data:`RESYNC_QUIET` s and the last :data:`RESYNC_COUNT` rejected poses continuous among themselves.

:class:`botlab.runtime.node.Node` applies all three to every message it subscribes to.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

import mbot_lcm_msgs as msgs

# Rejected messages in a row whose clocks agree (within the window) before a channel's clock
# offset is moved to theirs.
RESYNC_COUNT = 5
RESYNC_QUIET = 1.0


@dataclass(frozen=True)
class Limits:
    """Bounds on what one message may carry (sizes in elements, coordinates in metres, times in
    seconds)."""

    max_coordinate: float = 1e6       # |x|, |y| of any pose or origin: 1000 km
    max_angle: float = 1e4            # |theta| (rad): unwrapped headings pass, 1e30 does not
    max_speed: float = 1e3            # |v| (m/s), |w| (rad/s) in a command (clamped after)
    max_ranges: int = 100_000         # rays in one lidar_t
    max_path_length: int = 100_000    # poses in one robot_path_t
    max_map_cells: int = 100_000_000  # cells in one occupancy_grid_t (100 MB)
    max_particles: int = 1_000_000
    max_ray_time_offset: float = 1.0  # a ray's time from its scan's utime
    max_future: float = 10.0          # a utime ahead of its channel's clock
    max_past: float = 5.0             # a utime behind its channel's clock
    max_odometry_speed: float = 10.0  # m/s an odometry position may move from its last ...
    max_odometry_jump: float = 0.5    # ... plus this (m)


DEFAULT_LIMITS = Limits()


def _float_problem(name: str, value, limit: float | None) -> tuple[str, str] | None:
    arr = np.asarray(value, dtype=np.float64)
    if not np.isfinite(arr).all():
        return name, "not finite (NaN or infinite)"
    if limit is not None and arr.size and np.abs(arr).max() > limit:
        return name, f"beyond +-{limit:g}"
    return None


def _limit_for(name: str, limits: Limits) -> float | None:
    if name in ("x", "y", "origin_x", "origin_y"):
        return limits.max_coordinate
    if name == "theta":
        return limits.max_angle
    if name in ("trans_v", "angular_v"):
        return limits.max_speed
    return None


def finite_problem(msg, limits: Limits = DEFAULT_LIMITS, prefix: str = "") -> tuple[str, str] | None:
    """The first float field (of ``msg`` or of a nested message) that is not finite or is beyond
    its bound, as ``(field, problem)``; the field named as ``path[3].x``."""
    for name, typename in zip(msg.__slots__, msg.__typenames__):
        value = getattr(msg, name)
        if typename in ("float", "double"):
            found = _float_problem(prefix + name, value, _limit_for(name, limits))
            if found:
                return found
        elif typename.startswith("mbot_lcm_msgs."):
            items = value if isinstance(value, (list, tuple)) else [value]
            for i, item in enumerate(items):
                label = f"{prefix}{name}[{i}]." if isinstance(value, (list, tuple)) else f"{prefix}{name}."
                found = finite_problem(item, limits, label)
                if found:
                    return found
    return None


def _lengths_problem(msg) -> tuple[str, str] | None:
    """An array whose length disagrees with its count field (only a message built in this
    process can have one: the decoder reads exactly the count)."""
    for name, dims in zip(msg.__slots__, msg.__dimensions__):
        if not dims:
            continue
        count = dims[0]
        expected = getattr(msg, count) if isinstance(count, str) else count
        got = len(getattr(msg, name))
        if expected < 0 or got != expected:
            return count if isinstance(count, str) else name, f"{expected} but {name} holds {got}"
    return None


def _lidar_problem(m: msgs.lidar_t, limits: Limits) -> tuple[str, str] | None:
    if m.num_ranges > limits.max_ranges:
        return "num_ranges", f"{m.num_ranges} is over the limit of {limits.max_ranges}"
    if m.num_ranges and (np.asarray(m.ranges, dtype=np.float64) < 0).any():
        return "ranges", "a range is negative (0 is no return)"
    if m.num_ranges and (np.abs(np.asarray(m.thetas, dtype=np.float64)) > 4 * math.pi).any():
        return "thetas", "an angle is beyond +-4 pi"
    t = np.asarray(m.times, dtype=np.int64)
    if m.num_ranges and t.min() != t.max() and \
            (np.abs(t - np.int64(m.utime)) > limits.max_ray_time_offset * 1e6).any():
        return "times", f"a ray time is more than {limits.max_ray_time_offset:g} s from the scan's utime"
    return None


def _grid_problem(m: msgs.occupancy_grid_t, limits: Limits) -> tuple[str, str] | None:
    if m.num_cells > limits.max_map_cells:
        return "num_cells", f"{m.num_cells} is over the limit of {limits.max_map_cells}"
    if m.width <= 0 or m.height <= 0 or m.width * m.height != m.num_cells:
        return "num_cells", f"{m.num_cells} cells for {m.width} x {m.height}"
    if not m.meters_per_cell > 0:
        return "meters_per_cell", "must be positive"
    return None


def message_problem(msg, limits: Limits = DEFAULT_LIMITS) -> tuple[str, str] | None:
    """Why ``msg`` (a decoded ``mbot_lcm_msgs`` message) cannot be used, as ``(field, problem)``,
    or None when it can (its ``utime`` aside: :class:`MessageClock`)."""
    found = _lengths_problem(msg)
    if found:
        return found
    if isinstance(msg, msgs.robot_path_t) and msg.path_length > limits.max_path_length:
        return "path_length", f"{msg.path_length} is over the limit of {limits.max_path_length}"
    if isinstance(msg, msgs.particles_t) and msg.num_particles > limits.max_particles:
        return "num_particles", f"{msg.num_particles} is over the limit of {limits.max_particles}"
    found = finite_problem(msg, limits)
    if found:
        return found
    if isinstance(msg, msgs.lidar_t):
        return _lidar_problem(msg, limits)
    if isinstance(msg, msgs.occupancy_grid_t):
        return _grid_problem(msg, limits)
    if isinstance(msg, msgs.exploration_command_t) and msg.command not in (1, 2, 3, 4):
        return "command", f"{msg.command} is not START, STOP, RESET or SAVE_MAP"
    return None


class MessageClock:
    """Per channel, the offset of its sender's clock from the node's (see the module's text)."""

    def __init__(self, limits: Limits = DEFAULT_LIMITS) -> None:
        self.limits = limits
        self._offset: dict[str, int] = {}
        self._accepted_at: dict[str, int] = {}  # node time of the last accepted message
        self._rejected: dict[str, list[int]] = {}

    def problem(self, channel: str, utime: int, now: int) -> tuple[str, str] | None:
        """None when ``utime`` fits the channel's clock at node time ``now`` (both us), and then
        the channel's offset follows it; else ``("utime", why)``."""
        offset = self._offset.get(channel, 0)
        off = int(utime) - int(now)
        d = off - offset
        lim = self.limits
        if -lim.max_past * 1e6 <= d <= lim.max_future * 1e6:
            self._offset[channel] = off
            self._accepted_at[channel] = int(now)
            self._rejected.pop(channel, None)
            return None
        recent = self._rejected.setdefault(channel, [])
        recent.append(off)
        del recent[:-RESYNC_COUNT]
        quiet = now - self._accepted_at.get(channel, now - RESYNC_QUIET * 1e6) >= RESYNC_QUIET * 1e6
        if quiet and len(recent) == RESYNC_COUNT and \
                max(recent) - min(recent) <= (lim.max_past + lim.max_future) * 1e6:
            # the sender's clock moved for good: follow it from the next message
            self._offset[channel] = recent[-1]
            self._rejected.pop(channel)
        ahead = "ahead of" if d > 0 else "behind"
        return "utime", f"{abs(d) / 1e6:.3g} s {ahead} the channel's clock"


class OdometryTrack:
    """Per channel, the last accepted ``odometry_t`` position (see the module's text); other
    messages pass untouched."""

    def __init__(self, limits: Limits = DEFAULT_LIMITS) -> None:
        self.limits = limits
        self._last: dict[str, tuple[float, float, int]] = {}  # x, y, node time
        self._rejected: dict[str, list[tuple[float, float, int]]] = {}

    def _reach(self, dt_us: int) -> float:
        return self.limits.max_odometry_jump + self.limits.max_odometry_speed * max(dt_us, 0) / 1e6

    def problem(self, channel: str, msg, now: int) -> tuple[str, str] | None:
        """None when ``msg`` is no odometry or its position is within reach of the channel's
        last accepted one at node time ``now`` (us), else ``("x", why)``; changes nothing but
        the record of rejections."""
        last = self._last.get(channel)
        if last is None or not isinstance(msg, msgs.odometry_t):
            return None
        x, y = msg.x, msg.y
        d = math.hypot(x - last[0], y - last[1])
        if d <= self._reach(now - last[2]):
            return None
        recent = self._rejected.setdefault(channel, [])
        recent.append((x, y, now))
        del recent[:-RESYNC_COUNT]
        if len(recent) == RESYNC_COUNT and now - last[2] >= RESYNC_QUIET * 1e6 and all(
                math.hypot(b[0] - a[0], b[1] - a[1]) <= self._reach(b[2] - a[2])
                for a, b in zip(recent, recent[1:])):
            # a new track (odometry reset): follow it from the next message
            self._last[channel] = recent[-1]
            self._rejected.pop(channel)
        return "x", (f"{d:.4g} m from the channel's last pose {(now - last[2]) / 1e6:.3g} s before "
                     f"(odometry moves at most {self.limits.max_odometry_speed:g} m/s)")

    def accept(self, channel: str, msg, now: int) -> None:
        """Record an accepted message's position (if it is odometry)."""
        if isinstance(msg, msgs.odometry_t):
            self._last[channel] = (float(msg.x), float(msg.y), int(now))
            self._rejected.pop(channel, None)
