"""LCM messages in Foxglove's schemas, to open in Foxglove or Lichtblick: written as one MCAP
file (:func:`export_mcap`, a recorded run: its input and output logs), or served live over the
Foxglove WebSocket protocol (:func:`start_live` and :class:`FoxgloveBridge`, a node that feeds
a bus to it). Maps as ``foxglove.Grid``, scans as ``foxglove.LaserScan``, poses as
``foxglove.PoseInFrame``, particles as ``foxglove.PosesInFrame`` plus a ``foxglove.PointCloud``
with their weights, paths as ``foxglove.PosesInFrame``, and the robot's frame on ``/tf``.

Messages are dispatched by their LCM type (so ``RPLIDAR_LASER`` in a legacy log is a scan
too); each channel ``NAME`` becomes topic ``/NAME``. Frames: ``map`` (every pose, path, grid)
and ``base_link``, placed by a ``map -> base_link`` ``foxglove.FrameTransform`` on ``/tf``
from the best pose channel in the log (SLAM_POSE, else TRUE_POSE, else ODOMETRY), which is
where scans are drawn. Scans: the robot's clockwise angles are turned counter-clockwise
(:func:`botlab.messages.lidar_ccw_angles`) and binned onto the evenly spaced angles the
LaserScan schema requires (spacing the median of the scan's; each ray moves at most half a
spacing; empty bins and no-return rays are NaN). Grids: RGBA fields (occupied black, free
white, unknown transparent) and the ``log_odds`` as int8. Log times and message times are the
LCM event time and each message's ``utime``.

Live, the server serves on 127.0.0.1 unless told otherwise, as the GUI does; every channel
seen on the bus (or in the log) becomes a topic as soon as its first message arrives.

Needs the optional ``foxglove-sdk`` (``pip install 'botlab[viewers]'``).
"""

from __future__ import annotations

import heapq
import logging
import struct
import threading
import time
from typing import Any
from collections import Counter
from collections.abc import Callable
from pathlib import Path

import numpy as np

import mbot_lcm_msgs as msgs
from botlab import messages
from botlab.errors import BotlabError
from botlab.fileio import atomic_path
from botlab.messages import channels
from botlab.runtime.bus import Bus
from botlab.runtime.lcmlog import LogReader, log_info
from botlab.maps.grid import OccupancyGrid
from botlab.runtime.node import Node

log = logging.getLogger("botlab.foxglove")

MAP_FRAME, BASE_FRAME = "map", "base_link"
FRAME_SOURCES = (channels.SLAM_POSE, channels.TRUE_POSE, channels.ODOMETRY)
# The LCM types that have a Foxglove schema here (others are counted as skipped, not decoded).
_CONVERTED = (msgs.lidar_t, msgs.pose_xyt_t, msgs.odometry_t, msgs.occupancy_grid_t, msgs.particles_t,
              msgs.robot_path_t)
DEFAULT_PORT = 8765  # Foxglove's own default


def _sdk():
    try:
        import foxglove
        import foxglove.channels
        import foxglove.messages
    except ImportError:
        raise BotlabError("Foxglove export and serving need foxglove-sdk: pip install 'botlab[viewers]'") from None
    return foxglove


class FoxgloveWriter:
    """Turns LCM messages into Foxglove messages logged to a Foxglove context (whose sinks, an
    MCAP file or a WebSocket server, take them); one channel per topic, created on first use.
    Thread-safe: a live bus may deliver from several threads."""

    def __init__(self, frame_source: str | None = None) -> None:
        fg = _sdk()
        self.fg, self.fm = fg, fg.messages
        self.ctx = fg.Context()
        # The pose channel placing base_link; without one given, the best of FRAME_SOURCES seen.
        self.frame_source = frame_source
        self._frame_given = frame_source is not None
        self.channels: dict[str, Any] = {}  # foxglove_sdk channels, one per topic
        self.counts: Counter = Counter()
        self.skipped: Counter = Counter()
        self._lock = threading.Lock()

    def log(self, topic: str, kind: str, msg, log_ns: int) -> None:
        with self._lock:
            ch = self.channels.get(topic)
            if ch is None:
                ch = self.channels[topic] = getattr(self.fg.channels, f"{kind}Channel")(topic, context=self.ctx)
            self.counts[topic] += 1
        ch.log(msg, log_time=int(log_ns))

    def event(self, channel: str, data: bytes, log_ns: int) -> bool:
        """Log one LCM message (dispatched by its type) on ``/CHANNEL``; False when skipped
        (an unknown type, or a message that does not decode)."""
        t = messages.type_for(data, channel)
        topic = "/" + channel
        try:
            m = t.decode(data) if t is not None and t in _CONVERTED else None  # type: ignore[attr-defined]  # lcm-gen types
        except (ValueError, struct.error):
            m = None
        if m is None:
            self.skipped[channel] += 1
            return False
        if t is msgs.lidar_t:
            self.log(topic, "LaserScan", self.laser_scan(m), log_ns)
        elif t in (msgs.pose_xyt_t, msgs.odometry_t):
            self.log(topic, "PoseInFrame", self.pose_in_frame(m), log_ns)
            if self._better_frame_source(channel):
                self.frame_source = channel
            if channel == self.frame_source:
                self.log("/tf", "FrameTransform", self.transform(m), log_ns)
        elif t is msgs.occupancy_grid_t:
            cells = np.asarray(m.cells, np.int8).reshape(m.height, m.width)
            g = OccupancyGrid(m.origin_x, m.origin_y, m.meters_per_cell, cells)
            self.log(topic, "Grid", self.grid(g, m.utime), log_ns)
        elif t is msgs.particles_t:
            utime, rec = messages.decode_particles(data)
            self.log(topic, "PosesInFrame", self.poses_array(utime, rec["x"], rec["y"], rec["theta"]), log_ns)
            self.log(topic + "/weights", "PointCloud", self.particle_cloud(utime, rec), log_ns)
        elif t is msgs.robot_path_t:
            self.log(topic, "PosesInFrame", self.poses_in_frame(m.utime, m.path), log_ns)
        else:
            self.skipped[channel] += 1
            return False
        return True

    def _better_frame_source(self, channel: str) -> bool:
        if self._frame_given or channel not in FRAME_SOURCES:
            return False
        return self.frame_source is None or FRAME_SOURCES.index(channel) < FRAME_SOURCES.index(self.frame_source)

    # ----- conversions ------------------------------------------------------------------------

    def stamp(self, utime: int):
        return self.fm.Timestamp(sec=int(utime) // 1_000_000, nsec=(int(utime) % 1_000_000) * 1000)

    def pose(self, x: float, y: float, theta: float):
        fm = self.fm
        return fm.Pose(position=fm.Vector3(x=float(x), y=float(y), z=0.0),
                       orientation=fm.Quaternion(x=0.0, y=0.0, z=float(np.sin(theta / 2)), w=float(np.cos(theta / 2))))

    def pose_in_frame(self, m):
        return self.fm.PoseInFrame(timestamp=self.stamp(m.utime), frame_id=MAP_FRAME, pose=self.pose(m.x, m.y, m.theta))

    def transform(self, m):
        fm = self.fm
        return fm.FrameTransform(timestamp=self.stamp(m.utime), parent_frame_id=MAP_FRAME, child_frame_id=BASE_FRAME,
                                 translation=fm.Vector3(x=float(m.x), y=float(m.y), z=0.0),
                                 rotation=fm.Quaternion(x=0.0, y=0.0, z=float(np.sin(m.theta / 2)),
                                                        w=float(np.cos(m.theta / 2))))

    def laser_scan(self, m: msgs.lidar_t):
        start, inc, ranges = even_scan(np.asarray(m.thetas, float), np.asarray(m.ranges, float))
        return self.fm.LaserScan(timestamp=self.stamp(m.utime), frame_id=BASE_FRAME, pose=self.pose(0, 0, 0),
                                 start_angle=start, end_angle=start + inc * max(len(ranges) - 1, 0),
                                 ranges=ranges.tolist())

    def grid(self, grid: OccupancyGrid, utime: int):
        fm = self.fm
        u8, i8 = fm.PackedElementFieldNumericType.Uint8, fm.PackedElementFieldNumericType.Int8
        fields = [fm.PackedElementField(name=n, offset=k, type=u8) for k, n in enumerate(("red", "green", "blue", "alpha"))]
        fields.append(fm.PackedElementField(name="log_odds", offset=4, type=i8))
        return fm.Grid(timestamp=self.stamp(utime), frame_id=MAP_FRAME, pose=self.pose(grid.origin_x, grid.origin_y, 0),
                       column_count=grid.width, cell_size=fm.Vector2(x=grid.meters_per_cell, y=grid.meters_per_cell),
                       row_stride=5 * grid.width, cell_stride=5, fields=fields, data=grid_bytes(grid))

    def poses_in_frame(self, utime: int, poses):
        return self.poses_array(utime, [p.x for p in poses], [p.y for p in poses], [p.theta for p in poses])

    def poses_array(self, utime: int, x, y, theta):
        return self.fm.PosesInFrame(timestamp=self.stamp(utime), frame_id=MAP_FRAME,
                                    poses=[self.pose(*p) for p in zip(x, y, theta)])

    def particle_cloud(self, utime: int, rec: np.ndarray):
        """Particles (a :func:`botlab.messages.decode_particles` record array) as x, y, weight points."""
        fm = self.fm
        f32 = fm.PackedElementFieldNumericType.Float32
        pts = np.column_stack([rec["x"], rec["y"], rec["weight"]]).astype(np.float32)
        fields = [fm.PackedElementField(name=n, offset=4 * k, type=f32) for k, n in enumerate(("x", "y", "weight"))]
        return fm.PointCloud(timestamp=self.stamp(utime), frame_id=MAP_FRAME, pose=self.pose(0, 0, 0),
                             point_stride=12, fields=fields, data=pts.astype("<f4").tobytes())


class McapExporter(FoxgloveWriter):
    """A :class:`FoxgloveWriter` into one MCAP file."""

    def __init__(self, path: Path, frame_source: str | None = None) -> None:
        super().__init__(frame_source)
        self.writer = self.fg.open_mcap(path, allow_overwrite=True, context=self.ctx)

    def close(self) -> None:
        self.writer.close()


def even_scan(thetas_cw: np.ndarray, ranges: np.ndarray) -> tuple[float, float, np.ndarray]:
    """A scan on evenly spaced CCW angles: ``(start, increment, ranges)``, NaN where no ray."""
    if len(ranges) == 0:
        return 0.0, 0.0, np.zeros(0)
    a = messages.lidar_ccw_angles(thetas_cw)
    order = np.argsort(a, kind="stable")
    a, r = a[order], np.where(ranges[order] > 0, ranges[order], np.nan)
    steps = np.diff(a)
    inc = float(np.median(steps[steps > 1e-9])) if np.any(steps > 1e-9) else 0.0
    if inc == 0.0:
        return float(a[0]), 0.0, r[:1]
    k = np.round((a - a[0]) / inc).astype(np.int64)
    out = np.full(int(k[-1]) + 1, np.nan)
    out[k] = r
    return float(a[0]), inc, out


def grid_bytes(grid: OccupancyGrid) -> bytes:
    """Cells as ``r, g, b, a, log_odds`` bytes, row y = 0 first (the Grid schema's layout)."""
    c = grid.cells
    rgba = np.zeros(c.shape + (5,), np.uint8)
    rgba[c < 0, :4] = 255
    rgba[c > 0, 3] = 255
    rgba[..., 4] = c.view(np.uint8)
    return rgba.tobytes()


def _channels(logs: list[Path]) -> tuple[dict[str, str], dict[str, Path]]:
    """Each channel's type, and the log it is taken from (the first that has it)."""
    types: dict[str, str] = {}
    owner: dict[str, Path] = {}
    for log in logs:
        for c in log_info(log)["channels"]:
            types.setdefault(c["channel"], c["type"])
            owner.setdefault(c["channel"], log)
    return types, owner


def _owned(reader: LogReader, owner: dict[str, Path]):
    return (ev for ev in reader if owner.get(ev.channel) == reader.path)


def _frame_source(types: dict[str, str], given: str | None) -> str | None:
    if given is not None:
        if types.get(given) not in ("pose_xyt_t", "odometry_t"):
            poses = sorted(c for c, t in types.items() if t in ("pose_xyt_t", "odometry_t"))
            raise BotlabError(f"--frame-source {given}: no poses on that channel; pose channels: "
                              f"{', '.join(poses) or 'none'}")
        return given
    return next((c for c in FRAME_SOURCES if c in types), None)


def export_mcap(logs, out: str | Path, map_file: str | Path | None = None,
                frame_source: str | None = None, progress: Callable[[int], None] | None = None) -> dict:
    """Write one or more logs of a run (say the input log and ``botlab slam``'s output log),
    merged in time, and a static map as MCAP; a channel in several logs is taken from the first
    that has it. Returns a summary of topics and counts."""
    from botlab.maps.files import load_grid

    logs = [Path(p) for p in ([logs] if isinstance(logs, (str, Path)) else logs)]
    out = Path(out)
    readers = [LogReader(p) for p in logs]
    static_map = load_grid(map_file) if map_file else None
    types, owner = _channels(logs)
    source = _frame_source(types, frame_source)
    streams = [_owned(r, owner) for r in readers]
    first_ns: int | None = None
    with atomic_path(out) as tmp:
        ex = McapExporter(tmp, source)
        try:
            for ev in heapq.merge(*streams, key=lambda e: e.timestamp):
                ns = ev.timestamp * 1000
                if first_ns is None:
                    first_ns = ns
                    if static_map is not None:
                        ex.log("/map", "Grid", ex.grid(static_map, ev.timestamp), ns)
                if progress:
                    progress(len(ev.data))
                ex.event(ev.channel, ev.data, ns)
        finally:
            ex.close()
        if first_ns is None:
            problems = "; ".join(filter(None, (r.problem() for r in readers if r.error)))
            raise BotlabError(f"{', '.join(map(str, logs))}: no events" + (f" ({problems})" if problems else ""))
    skipped = ex.skipped
    return {"logs": [str(p) for p in logs], "out": str(out), "frame_source": source,
            "topics": dict(sorted(ex.counts.items())), "skipped": dict(sorted(skipped.items())),
            "warning": "; ".join(filter(None, (r.problem() for r in readers if r.error))) or None}


# ----- live: the Foxglove WebSocket protocol -------------------------------------------------

class LiveServer:
    """A Foxglove WebSocket server (``ws://HOST:PORT``) and the writer that feeds it."""

    def __init__(self, host: str = "127.0.0.1", port: int = DEFAULT_PORT, frame_source: str | None = None) -> None:
        self.writer = FoxgloveWriter(frame_source)
        try:
            self.server = self.writer.fg.start_server(name="botlab", host=host, port=port,
                                                      context=self.writer.ctx)
        except Exception as exc:  # the SDK raises its own error types for a busy port
            raise BotlabError(f"foxglove: cannot serve on {host}:{port}: {exc}") from None
        self.host = host
        self.port = int(self.server.port)

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"ws://{host}:{self.port}"

    def stop(self) -> None:
        self.server.stop()

    def __enter__(self) -> "LiveServer":
        return self

    def __exit__(self, *_exc) -> None:
        self.stop()


class FoxgloveBridge(Node):
    """Feeds every message on the bus to a :class:`FoxgloveWriter`, stamped with the runtime's
    clock (simulated time in a lockstep run)."""

    name = "foxglove"

    def __init__(self, writer: FoxgloveWriter) -> None:
        super().__init__()
        self.writer = writer

    def attach(self, bus: Bus, clock, call_at=None) -> None:
        super().attach(bus, clock, call_at)
        bus.subscribe_raw(".*", self._on_message)

    def _on_message(self, channel: str, data: bytes) -> None:
        try:
            self.writer.event(channel, data, self.now() * 1000)
        except Exception:  # a bad message costs that message, never the bus
            log.exception("foxglove: could not convert a %s message", channel)


def play_log(writer: FoxgloveWriter, path: str | Path, speed: float = 1.0,
             remap: dict[str, str] | None = None, stop: threading.Event | None = None) -> int:
    """Feed a log to ``writer`` at ``speed`` times its own pace (log time as each message's
    log time); returns the messages sent. ``stop`` ends it early."""
    remap = remap or {}
    reader = LogReader(Path(path))
    t_log0: int | None = None
    t_wall0 = 0.0
    sent = 0
    for ev in reader:
        if t_log0 is None:
            t_log0, t_wall0 = ev.timestamp, time.monotonic()
        wait = t_wall0 + (ev.timestamp - t_log0) / 1e6 / speed - time.monotonic()
        if wait > 0:
            if stop is None:
                time.sleep(wait)
            elif stop.wait(wait):
                break
        if stop is not None and stop.is_set():
            break
        sent += writer.event(remap.get(ev.channel, ev.channel), ev.data, ev.timestamp * 1000)
    if t_log0 is None:
        raise BotlabError(f"{path}: the log holds no events" + (f" ({reader.problem()})" if reader.error else ""))
    return sent
