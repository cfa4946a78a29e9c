"""ROS 1 bags (``.bag``) and ROS 2 bags (a folder with ``metadata.yaml``, or one ``.mcap`` /
``.db3`` file) into an LCM log, read with the pure-Python ``rosbags`` package (no ROS install).

- ``sensor_msgs/LaserScan`` -> ``LIDAR``. ROS angles are counter-clockwise (REP 103), beam i at
  ``angle_min + i*angle_increment`` in the scan's frame. They are carried into the base frame
  through tf (so a laser mounted backwards or upside down comes out right) and then into the
  robot's clockwise convention with :func:`botlab.messages.lidar_cw_angles`. Readings outside
  ``[range_min, range_max]`` or not finite are "no return" (0 m). Ray i is stamped
  ``header.stamp + i*time_increment``.
- ``nav_msgs/Odometry`` -> ``ODOMETRY``: the child frame's pose in the odometry frame, yaw from
  the quaternion. Without an Odometry topic, ODOMETRY is tf's ``odom -> base`` at each scan.
- ``tf`` / ``tf_static`` (``tf2_msgs/TFMessage``) -> the laser's mount on the base and, when the
  tree has a ``map`` frame, the base's pose in it at each scan on ``TRUE_POSE`` (the pose the
  recording's own localisation or simulator gave: the reference to compare botlab against).

Message times are ``header.stamp`` (the bag's receive time where a stamp is zero).
"""

from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml
from scipy.spatial.transform import Rotation, Slerp

import mbot_lcm_msgs as msgs
from botlab.bridges.events import EventList
from botlab.errors import BotlabError
from botlab.fileio import read_yaml
from botlab.geometry import wrap_angle
from botlab.messages import channels, lidar_cw_angles, pose_msg

SCAN_TYPE = "sensor_msgs/msg/LaserScan"
ODOM_TYPE = "nav_msgs/msg/Odometry"
TF_TYPES = {"tf2_msgs/msg/TFMessage", "tf/msg/tfMessage"}
# tf lookups this far outside an edge's samples still use its nearest sample (s).
MAX_EXTRAPOLATION_S = 0.2


class RosbagError(BotlabError):
    """A bag is missing, unreadable, or lacks the topics asked for."""


def _frame(name: str) -> str:
    return name.lstrip("/")


def _stamp_ns(header, bag_ns: int) -> int:
    ns = int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)
    return ns if ns > 0 else bag_ns


def _quat(q) -> list[float]:
    """(x, y, z, w); ValueError for one that is not a rotation (zero or not finite)."""
    v = [float(q.x), float(q.y), float(q.z), float(q.w)]
    if not all(map(math.isfinite, v)) or sum(c * c for c in v) < 1e-12:
        raise ValueError(f"a quaternion that is not a rotation: {v}")
    return v


@dataclass
class _Edge:
    parent: str
    static: bool
    times: np.ndarray  # ns
    trans: np.ndarray  # (N, 3)
    rot: Rotation      # N rotations

    def at(self, t_ns: np.ndarray) -> tuple[np.ndarray, Rotation, np.ndarray]:
        """Translation, rotation and validity at each query time (interpolated; slerp)."""
        m = len(t_ns)
        if self.static or len(self.times) == 1:
            ok = np.ones(m, bool) if self.static else (
                np.abs(t_ns - self.times[0]) <= MAX_EXTRAPOLATION_S * 1e9)
            idx = np.full(m, len(self.times) - 1)
            return self.trans[idx], self.rot[idx], ok
        t0, t1 = self.times[0], self.times[-1]
        ok = (t_ns >= t0 - MAX_EXTRAPOLATION_S * 1e9) & (t_ns <= t1 + MAX_EXTRAPOLATION_S * 1e9)
        tc = np.clip(t_ns, t0, t1).astype(float)
        tf = self.times.astype(float)
        trans = np.stack([np.interp(tc, tf, self.trans[:, k]) for k in range(3)], axis=1)
        return trans, Slerp(tf, self.rot)(tc), ok


class TfTree:
    """The tf tree of a bag: each child frame's transform from its parent over time."""

    def __init__(self) -> None:
        self._samples: dict[tuple[str, str, bool], list] = defaultdict(list)
        self.edges: dict[str, _Edge] = {}

    def add(self, parent: str, child: str, t_ns: int, translation, quaternion, static: bool) -> None:
        self._samples[(_frame(parent), _frame(child), static)].append((t_ns, *translation, *quaternion))

    def build(self) -> None:
        for (parent, child, static), rows in self._samples.items():
            if child in self.edges and self.edges[child].parent != parent:
                raise RosbagError(f"tf: frame {child!r} has two parents ({self.edges[child].parent!r} "
                                  f"and {parent!r})")
            a = np.array(sorted(rows, key=lambda r: r[0]), float)
            _, keep = np.unique(a[:, 0], return_index=True)
            a = a[keep]
            self.edges[child] = _Edge(parent, static, a[:, 0].astype(np.int64), a[:, 1:4],
                                      Rotation.from_quat(a[:, 4:8]))

    def frames(self) -> set[str]:
        return set(self.edges) | {e.parent for e in self.edges.values()}

    def _chain(self, frame: str) -> list[str]:
        chain = [frame]
        while chain[-1] in self.edges:
            chain.append(self.edges[chain[-1]].parent)
            if len(chain) > 64:
                raise RosbagError(f"tf: a loop above frame {frame!r}")
        return chain

    def _to_ancestor(self, frame: str, ancestor: str, t_ns: np.ndarray):
        m = len(t_ns)
        trans, rot, ok = np.zeros((m, 3)), Rotation.identity(m), np.ones(m, bool)
        f = frame
        while f != ancestor:
            e = self.edges[f]
            et, er, eok = e.at(t_ns)
            # parent_T_frame = parent_T_f ∘ (f_T_frame so far)
            trans, rot, ok = et + er.apply(trans), er * rot, ok & eok
            f = e.parent
        return trans, rot, ok

    def lookup(self, target: str, source: str, t_ns) -> tuple[np.ndarray, Rotation, np.ndarray] | None:
        """``target_T_source`` at each time: translation (M, 3), rotations, validity; None when
        the two frames are not in one tree."""
        t_ns = np.atleast_1d(np.asarray(t_ns, np.int64))
        target, source = _frame(target), _frame(source)
        cs, ct = self._chain(source), self._chain(target)
        common = next((f for f in cs if f in ct), None)
        if common is None:
            return None
        ts, rs, oks = self._to_ancestor(source, common, t_ns)
        tt, rt, okt = self._to_ancestor(target, common, t_ns)
        inv = rt.inv()
        return inv.apply(ts - tt), inv * rs, oks & okt


def _planar(trans: np.ndarray, rot: Rotation) -> np.ndarray:
    """(x, y, yaw) of 3-D transforms: the heading of the frame's x axis in the plane."""
    m = rot.as_matrix()
    return np.column_stack([trans[:, 0], trans[:, 1], np.arctan2(m[:, 1, 0], m[:, 0, 0])])


@dataclass
class _Scan:
    t_ns: int
    frame: str
    ranges: np.ndarray
    angles: np.ndarray
    intensities: np.ndarray
    time_increment_ns: float


def _open(path: Path, typestore):
    from rosbags.highlevel import AnyReader

    if not path.exists():
        raise RosbagError(f"{path}: no such bag")
    meta = path / "metadata.yaml"
    if meta.exists():
        # checked before rosbags reads it: no aliases (unbounded growth), at most 1 MB
        try:
            read_yaml(meta, 2**20)
        except (ValueError, OSError, yaml.YAMLError) as exc:  # UnicodeDecodeError is a ValueError
            first = (str(exc).strip().splitlines() or [""])[0][:200]
            raise RosbagError(f"{meta}: not a ROS 2 bag's metadata ({type(exc).__name__}: {first})") from None
    try:
        reader = AnyReader([path], default_typestore=typestore)
        reader.open()
    except Exception as exc:  # rosbags raises several types for unreadable files
        first = (str(exc).strip().splitlines() or [""])[0][:200]
        raise RosbagError(f"{path}: not a readable ROS bag ({type(exc).__name__}: {first})") from None
    return reader


def _pick(conns, msgtype: str, topic: str | None, option: str, path: Path, required: bool):
    topics = sorted({c.topic for c in conns if c.msgtype == msgtype})
    if topic is not None:
        chosen = [c for c in conns if c.topic == topic]
        if not chosen:
            raise RosbagError(f"{path}: {option} {topic}: no such topic; {msgtype} topics: "
                              f"{', '.join(topics) or 'none'}")
        if chosen[0].msgtype != msgtype:
            raise RosbagError(f"{path}: {option} {topic}: is {chosen[0].msgtype}, not {msgtype}")
        return chosen
    if len(topics) > 1:
        raise RosbagError(f"{path}: several {msgtype} topics ({', '.join(topics)}): choose one with {option}")
    if not topics:
        if required:
            raise RosbagError(f"{path}: no {msgtype} topic")
        return []
    return [c for c in conns if c.topic == topics[0]]


def import_rosbag(path: str | Path, out: str | Path, scan_topic: str | None = None,
                  odom_topic: str | None = None, base_frame: str | None = None,
                  map_frame: str = "map", odom_frame: str = "odom") -> dict:
    """Write a bag's scans, odometry and tf poses as an LCM log; return a summary."""
    from rosbags.typesys import Stores, get_typestore

    path, out = Path(path), Path(out)
    reader = _open(path, get_typestore(Stores.LATEST))
    try:
        conns = list(reader.connections)
        scan_conns = _pick(conns, SCAN_TYPE, scan_topic, "--scan-topic", path, True)
        odom_conns = _pick(conns, ODOM_TYPE, odom_topic, "--odom-topic", path, False)
        tf_conns = [c for c in conns if c.msgtype in TF_TYPES]
        scans: list[_Scan] = []
        odom: list[tuple[int, float, float, float]] = []
        odom_child: set[str] = set()
        tree = TfTree()
        wanted = {c.id for c in scan_conns}, {c.id for c in odom_conns}
        try:
            for conn, bag_ns, raw in reader.messages(connections=scan_conns + odom_conns + tf_conns):
                msg = reader.deserialize(raw, conn.msgtype)
                if conn.id in wanted[0]:
                    n = len(msg.ranges)
                    r = np.asarray(msg.ranges, float)
                    ok = np.isfinite(r) & (r >= msg.range_min) & (r <= msg.range_max) & (r > 0)
                    inten = np.asarray(msg.intensities, float)
                    scans.append(_Scan(_stamp_ns(msg.header, bag_ns), _frame(msg.header.frame_id),
                                       np.where(ok, r, 0.0), msg.angle_min + msg.angle_increment * np.arange(n),
                                       inten if len(inten) == n else np.zeros(n), msg.time_increment * 1e9))
                elif conn.id in wanted[1]:
                    p = msg.pose.pose
                    yaw = _planar(np.zeros((1, 3)), Rotation.from_quat([_quat(p.orientation)]))[0, 2]
                    odom.append((_stamp_ns(msg.header, bag_ns), p.position.x, p.position.y, yaw))
                    odom_child.add(_frame(msg.child_frame_id))
                else:
                    static = conn.topic.rstrip("/").endswith("tf_static")
                    for tr in msg.transforms:
                        v = tr.transform.translation
                        tree.add(tr.header.frame_id, tr.child_frame_id, _stamp_ns(tr.header, bag_ns),
                                 (v.x, v.y, v.z), _quat(tr.transform.rotation), static)
        except Exception as exc:  # a corrupt record or a message its definition does not fit
            first = (str(exc).strip().splitlines() or [""])[0][:200]
            raise RosbagError(f"{path}: cannot read a message ({type(exc).__name__}: {first})") from None
    finally:
        reader.close()
    if not scans:
        raise RosbagError(f"{path}: topic {scan_conns[0].topic} has no messages")
    try:
        tree.build()
        return _write(path, out, scans, odom, odom_child, tree, base_frame, map_frame, odom_frame,
                      scan_conns[0].topic, odom_conns[0].topic if odom_conns else None)
    except RosbagError as exc:
        if str(exc).startswith(f"{path}:"):
            raise
        raise RosbagError(f"{path}: {exc}") from None  # the tf tree's errors name the bag too


def _base_frame(given: str | None, odom_child: set[str], tree: TfTree, laser: str) -> str:
    if given:
        return _frame(given)
    if len(odom_child) == 1:
        return next(iter(odom_child))
    for name in ("base_link", "base_footprint"):
        if name in tree.frames():
            return name
    return laser


def _write(path, out, scans, odom, odom_child, tree, base_frame, map_frame, odom_frame,
           scan_topic, odom_topic) -> dict:
    laser = scans[0].frame
    base = _base_frame(base_frame, odom_child, tree, laser)
    t_scan = np.array([s.t_ns for s in scans], np.int64)
    events = EventList()

    def add(t_ns: int, channel: str, msg) -> None:
        events.add(int(t_ns) // 1000, channel, msg)

    mount = tree.lookup(base, laser, t_scan) if laser != base else None
    if laser != base and mount is None:
        raise RosbagError(f"{path}: tf has no transform between the base frame {base!r} and the "
                          f"scan frame {laser!r}: name the base with --base-frame")
    dropped = 0
    for i, s in enumerate(scans):
        n = len(s.ranges)
        angles = s.angles
        if mount is not None:
            if not mount[2][i]:
                dropped += 1
                continue
            rays = np.column_stack([np.cos(angles), np.sin(angles), np.zeros(n)])
            d = mount[1][i].apply(rays) if n else rays
            angles = np.arctan2(d[:, 1], d[:, 0])
        m = msgs.lidar_t()
        m.utime = s.t_ns // 1000
        m.num_ranges = n
        m.ranges = s.ranges.astype(np.float32).tolist()
        m.thetas = lidar_cw_angles(angles).astype(np.float32).tolist()
        m.times = ((s.t_ns + s.time_increment_ns * np.arange(n)) // 1000).astype(np.int64).tolist()
        m.intensities = s.intensities.astype(np.float32).tolist()
        add(s.t_ns, channels.LIDAR, m)

    if odom:
        odom_source = f"{odom_topic}"
        for t, x, y, yaw in odom:
            add(t, channels.ODOMETRY, pose_msg(t // 1000, x, y, wrap_angle(yaw), msgs.odometry_t))
    else:
        odom_source = _tf_poses(tree, _frame(odom_frame), base, t_scan, channels.ODOMETRY, msgs.odometry_t, add)
    true_source = _tf_poses(tree, _frame(map_frame), base, t_scan, channels.TRUE_POSE, msgs.pose_xyt_t, add)

    events.write(out)
    counts = events.counts()
    mount_xyt = (_planar(mount[0][:1], mount[1][:1])[0] if mount is not None else np.zeros(3))
    return {
        "file": str(path), "out": str(out), "scan_topic": scan_topic, "scans": counts[channels.LIDAR],
        "scans_without_tf": dropped, "rays_per_scan": [min(len(s.ranges) for s in scans), max(len(s.ranges) for s in scans)],
        "odometry": counts[channels.ODOMETRY], "odometry_source": odom_source,
        "true_pose": counts[channels.TRUE_POSE], "true_pose_source": true_source,
        "base_frame": base, "laser_frame": laser, "laser_mount": [float(v) for v in mount_xyt],
        "duration_s": events.duration_s(), **events.pose_summary(),
    }


def _tf_poses(tree: TfTree, parent: str, base: str, t_ns: np.ndarray, channel: str, t, add) -> str:
    """Publish tf's ``parent -> base`` at each scan time; the source's name, or 'none'."""
    if parent not in tree.frames() or base == parent:
        return "none"
    found = tree.lookup(parent, base, t_ns)
    if found is None:
        return "none"
    xyt = _planar(found[0], found[1])
    for k in np.flatnonzero(found[2]):
        x, y, theta = xyt[k]
        add(int(t_ns[k]), channel, pose_msg(int(t_ns[k]) // 1000, x, y, theta, t))
    return f"tf {parent}->{base}"
