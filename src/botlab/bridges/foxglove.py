"""LCM logs (a recorded run: its input and output logs) as one MCAP file with Foxglove's schemas, to open in Foxglove or
Lichtblick: maps as ``foxglove.Grid``, scans as ``foxglove.LaserScan``, poses as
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

Needs the optional ``foxglove-sdk`` (``pip install 'botlab[viewers]'``).
"""

from __future__ import annotations

import heapq
import struct
from collections import Counter
from collections.abc import Callable
from pathlib import Path

import numpy as np

import mbot_lcm_msgs as msgs
from botlab import messages
from botlab.errors import BotlabError
from botlab.fileio import atomic_path
from botlab.messages import channels
from botlab.runtime.lcmlog import LogReader, log_info
from botlab.maps.grid import OccupancyGrid

MAP_FRAME, BASE_FRAME = "map", "base_link"
FRAME_SOURCES = (channels.SLAM_POSE, channels.TRUE_POSE, channels.ODOMETRY)


def _sdk():
    try:
        import foxglove
        import foxglove.channels
        import foxglove.messages
    except ImportError:
        raise BotlabError("MCAP export needs foxglove-sdk: pip install 'botlab[viewers]'") from None
    return foxglove


class McapExporter:
    """Writes Foxglove messages to one MCAP file; one channel per topic, created on first use."""

    def __init__(self, path: Path) -> None:
        fg = _sdk()
        self.fg, self.fm = fg, fg.messages
        self.ctx = fg.Context()
        self.writer = fg.open_mcap(path, allow_overwrite=True, context=self.ctx)
        self.channels: dict[str, object] = {}
        self.counts: Counter = Counter()

    def log(self, topic: str, kind: str, msg, log_ns: int) -> None:
        ch = self.channels.get(topic)
        if ch is None:
            ch = self.channels[topic] = getattr(self.fg.channels, f"{kind}Channel")(topic, context=self.ctx)
        ch.log(msg, log_time=int(log_ns))
        self.counts[topic] += 1

    def close(self) -> None:
        self.writer.close()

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
        return self.fm.PosesInFrame(timestamp=self.stamp(utime), frame_id=MAP_FRAME,
                                    poses=[self.pose(p.x, p.y, p.theta) for p in poses])

    def particle_cloud(self, m: msgs.particles_t):
        fm = self.fm
        f32 = fm.PackedElementFieldNumericType.Float32
        pts = np.array([(p.pose.x, p.pose.y, p.weight) for p in m.particles], np.float32).reshape(-1, 3)
        fields = [fm.PackedElementField(name=n, offset=4 * k, type=f32) for k, n in enumerate(("x", "y", "weight"))]
        return fm.PointCloud(timestamp=self.stamp(m.utime), frame_id=MAP_FRAME, pose=self.pose(0, 0, 0),
                             point_stride=12, fields=fields, data=pts.astype("<f4").tobytes())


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
    skipped: Counter = Counter()
    first_ns: int | None = None
    with atomic_path(out) as tmp:
        ex = McapExporter(tmp)
        try:
            for ev in heapq.merge(*streams, key=lambda e: e.timestamp):
                ns = ev.timestamp * 1000
                if first_ns is None:
                    first_ns = ns
                    if static_map is not None:
                        ex.log("/map", "Grid", ex.grid(static_map, ev.timestamp), ns)
                if progress:
                    progress(len(ev.data))
                t = messages.type_for(ev.data, ev.channel)
                topic = "/" + ev.channel
                try:
                    m = t.decode(ev.data) if t is not None else None
                except (ValueError, struct.error):
                    m = None
                if m is None:
                    skipped[ev.channel] += 1
                elif t is msgs.lidar_t:
                    ex.log(topic, "LaserScan", ex.laser_scan(m), ns)
                elif t in (msgs.pose_xyt_t, msgs.odometry_t):
                    ex.log(topic, "PoseInFrame", ex.pose_in_frame(m), ns)
                    if ev.channel == source:
                        ex.log("/tf", "FrameTransform", ex.transform(m), ns)
                elif t is msgs.occupancy_grid_t:
                    cells = np.asarray(m.cells, np.int8).reshape(m.height, m.width)
                    g = OccupancyGrid(m.origin_x, m.origin_y, m.meters_per_cell, cells)
                    ex.log(topic, "Grid", ex.grid(g, m.utime), ns)
                elif t is msgs.particles_t:
                    ex.log(topic, "PosesInFrame", ex.poses_in_frame(m.utime, [p.pose for p in m.particles]), ns)
                    ex.log(topic + "/weights", "PointCloud", ex.particle_cloud(m), ns)
                elif t is msgs.robot_path_t:
                    ex.log(topic, "PosesInFrame", ex.poses_in_frame(m.utime, m.path), ns)
                else:
                    skipped[ev.channel] += 1
        finally:
            ex.close()
        if first_ns is None:
            problems = "; ".join(r.problem() for r in readers if r.error)
            raise BotlabError(f"{', '.join(map(str, logs))}: no events" + (f" ({problems})" if problems else ""))
    return {"logs": [str(p) for p in logs], "out": str(out), "frame_source": source,
            "topics": dict(sorted(ex.counts.items())), "skipped": dict(sorted(skipped.items())),
            "warning": "; ".join(r.problem() for r in readers if r.error) or None}
