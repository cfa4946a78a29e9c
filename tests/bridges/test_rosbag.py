"""ROS 1 and ROS 2 bags that the test writes with rosbags' own writers, read back into LCM logs."""

from __future__ import annotations

import numpy as np
import pytest
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from scipy.spatial.transform import Rotation

import mbot_lcm_msgs as msgs
from botlab.geometry import se2
from botlab.bridges.rosbag import RosbagError, TfTree, import_rosbag
from botlab.cli import main
from botlab.messages import channels, lidar_ccw_angles
from botlab.runtime.lcmlog import read_events
from synthetic_room import loop_drive, ray_cast

N_RAYS = 120
ANGLE_MIN, ANGLE_INC = -np.pi, 2 * np.pi / N_RAYS
LASER_MOUNT = (0.1, 0.0, np.pi)  # the laser sits 10 cm ahead of the axle, facing backwards
TF_MSG = "geometry_msgs/TransformStamped[] transforms\n"


def _typestore(ros1: bool):
    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    if "tf2_msgs/msg/TFMessage" not in ts.types:
        ts.register(get_types_from_msg(TF_MSG, "tf2_msgs/msg/TFMessage"))
    return ts


class _Msgs:
    """Builds the ROS messages of one distribution's type store."""

    def __init__(self, ts, ros1: bool) -> None:
        self.ts, self.ros1 = ts, ros1
        T = ts.types
        self.Time, self.Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
        self.V3, self.Q = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]
        self.P, self.Pose = T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Pose"]

    def header(self, t_ns: int, frame: str):
        stamp = self.Time(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)
        return self.Header(seq=0, stamp=stamp, frame_id=frame) if self.ros1 else self.Header(stamp=stamp, frame_id=frame)

    def quat(self, yaw: float):
        x, y, z, w = Rotation.from_euler("z", yaw).as_quat()
        return self.Q(x=x, y=y, z=z, w=w)

    def scan(self, t_ns, ranges):
        return self.ts.types["sensor_msgs/msg/LaserScan"](
            header=self.header(t_ns, "laser"), angle_min=ANGLE_MIN, angle_max=ANGLE_MIN + ANGLE_INC * (N_RAYS - 1),
            angle_increment=ANGLE_INC, time_increment=1e-4, scan_time=0.1, range_min=0.05, range_max=8.0,
            ranges=np.asarray(ranges, np.float32), intensities=np.full(N_RAYS, 7.0, np.float32))

    def odom(self, t_ns, pose):
        T = self.ts.types
        cov = np.zeros(36)
        pwc = T["geometry_msgs/msg/PoseWithCovariance"](
            pose=self.Pose(position=self.P(x=pose[0], y=pose[1], z=0.0), orientation=self.quat(pose[2])), covariance=cov)
        zero = self.V3(x=0.0, y=0.0, z=0.0)
        twc = T["geometry_msgs/msg/TwistWithCovariance"](twist=T["geometry_msgs/msg/Twist"](linear=zero, angular=zero), covariance=cov)
        return T["nav_msgs/msg/Odometry"](header=self.header(t_ns, "odom"), child_frame_id="base_link", pose=pwc, twist=twc)

    def tf(self, t_ns, items):
        T = self.ts.types
        trs = [T["geometry_msgs/msg/TransformStamped"](
            header=self.header(t_ns, parent), child_frame_id=child,
            transform=T["geometry_msgs/msg/Transform"](translation=self.V3(x=p[0], y=p[1], z=0.0), rotation=self.quat(p[2])))
            for parent, child, p in items]
        return T["tf2_msgs/msg/TFMessage"](transforms=trs)


def _write_bag(path, ros1: bool, storage=StoragePlugin.MCAP, with_odom=True, extra_scan_topic=False):
    """A drive around the synthetic room: /scan, /odom, /tf (map->odom->base_link), /tf_static."""
    drive = loop_drive(laps=0.25, rate_hz=10.0, seed=3, t0=1_700_000_000.0)
    ts = _typestore(ros1)
    m = _Msgs(ts, ros1)
    ser = ts.serialize_ros1 if ros1 else ts.serialize_cdr
    writer = Writer1(path) if ros1 else Writer2(path, version=9, storage_plugin=storage)
    angles = ANGLE_MIN + ANGLE_INC * np.arange(N_RAYS)
    with writer:
        def conn(topic, typ):
            return writer.add_connection(topic, typ, typestore=ts)

        c_scan = conn("/scan", "sensor_msgs/msg/LaserScan")
        c_scan2 = conn("/scan_rear", "sensor_msgs/msg/LaserScan") if extra_scan_topic else None
        c_odom = conn("/odom", "nav_msgs/msg/Odometry") if with_odom else None
        c_tf, c_static = conn("/tf", "tf2_msgs/msg/TFMessage"), conn("/tf_static", "tf2_msgs/msg/TFMessage")
        t0 = int(drive.t[0] * 1e9)
        writer.write(c_static, t0, ser(m.tf(t0, [("base_link", "laser", LASER_MOUNT)]), "tf2_msgs/msg/TFMessage"))
        for t, true, odo in zip(drive.t, drive.true, drive.odom):
            t_ns = int(round(t * 1e9))
            laser = se2.compose(true, LASER_MOUNT)
            ranges = ray_cast(laser, angles)
            ranges[5] = np.inf  # a ray with no return
            writer.write(c_scan, t_ns, ser(m.scan(t_ns, ranges), "sensor_msgs/msg/LaserScan"))
            if c_scan2 is not None:
                writer.write(c_scan2, t_ns, ser(m.scan(t_ns, ranges), "sensor_msgs/msg/LaserScan"))
            if c_odom is not None:
                writer.write(c_odom, t_ns, ser(m.odom(t_ns, odo), "nav_msgs/msg/Odometry"))
            map_to_odom = se2.compose(true, se2.inverse(odo))
            writer.write(c_tf, t_ns, ser(m.tf(t_ns, [("map", "odom", map_to_odom), ("odom", "base_link", odo)]),
                                         "tf2_msgs/msg/TFMessage"))
    return drive


def _decode(path):
    types = {channels.LIDAR: msgs.lidar_t, channels.ODOMETRY: msgs.odometry_t, channels.TRUE_POSE: msgs.pose_xyt_t}
    out: dict[str, list] = {}
    for ev in read_events(path, strict=True):
        out.setdefault(ev.channel, []).append(types[ev.channel].decode(ev.data))
    return out


def _poses(ms):
    return np.array([(m.x, m.y, m.theta) for m in ms])


def _close(a, b, atol):
    assert np.abs(se2.between(b, a)).max() <= atol


@pytest.mark.parametrize("ros1, storage", [(True, None), (False, StoragePlugin.MCAP), (False, StoragePlugin.SQLITE3)],
                         ids=["ros1", "ros2-mcap", "ros2-sqlite3"])
def test_bag_imports_scans_odometry_and_tf_poses(tmp_path, ros1, storage):
    bag = tmp_path / ("drive.bag" if ros1 else "drive")
    drive = _write_bag(bag, ros1, storage)
    summary = import_rosbag(bag, tmp_path / "out.log")
    n = len(drive.t)
    assert summary["scans"] == n and summary["odometry"] == n and summary["true_pose"] == n
    assert summary["base_frame"] == "base_link" and summary["laser_frame"] == "laser"
    assert summary["odometry_source"] == "/odom" and summary["true_pose_source"] == "tf map->base_link"
    np.testing.assert_allclose(summary["laser_mount"], [0.1, 0, np.pi], atol=1e-6)
    ev = _decode(tmp_path / "out.log")
    _close(_poses(ev[channels.ODOMETRY]), drive.odom, 1e-5)
    _close(_poses(ev[channels.TRUE_POSE]), drive.true, 1e-5)
    scan = ev[channels.LIDAR][3]
    assert scan.utime == int(round(drive.t[3] * 1e9)) // 1000
    assert scan.times[1] - scan.times[0] == 100  # time_increment 0.1 ms
    assert scan.ranges[5] == 0.0 and scan.intensities[0] == 7.0
    # The laser faces backwards: a ray at laser angle a points at a + pi from the base.
    base_angles = lidar_ccw_angles(scan.thetas)
    expected = np.angle(np.exp(1j * (ANGLE_MIN + ANGLE_INC * np.arange(N_RAYS) + np.pi)))
    np.testing.assert_allclose(np.angle(np.exp(1j * (base_angles - expected))), 0, atol=1e-5)
    # Each end point, from the laser's true position along the base-frame angle, hits a wall.
    laser = se2.compose(drive.true[3], LASER_MOUNT)
    ok = np.array(scan.ranges) > 0
    np.testing.assert_allclose(np.array(scan.ranges)[ok],
                               ray_cast((laser[0], laser[1], drive.true[3][2]), base_angles[ok]), atol=1e-4)


def test_odometry_from_tf_when_no_odometry_topic(tmp_path):
    bag = tmp_path / "drive"
    drive = _write_bag(bag, ros1=False, with_odom=False)
    # One .mcap file of a ROS 2 bag reads without its metadata.yaml.
    summary = import_rosbag(bag / "drive.mcap", tmp_path / "out.log")
    assert summary["odometry_source"] == "tf odom->base_link" and summary["odometry"] == len(drive.t)
    _close(_poses(_decode(tmp_path / "out.log")[channels.ODOMETRY]), drive.odom, 1e-5)


def test_topic_choice_and_errors(tmp_path):
    bag = tmp_path / "two.bag"
    _write_bag(bag, ros1=True, extra_scan_topic=True)
    with pytest.raises(RosbagError, match=r"several sensor_msgs/msg/LaserScan topics \(/scan, /scan_rear\): choose one with --scan-topic"):
        import_rosbag(bag, tmp_path / "o.log")
    assert import_rosbag(bag, tmp_path / "o.log", scan_topic="/scan_rear")["scan_topic"] == "/scan_rear"
    with pytest.raises(RosbagError, match="--scan-topic /nope: no such topic"):
        import_rosbag(bag, tmp_path / "o.log", scan_topic="/nope")
    with pytest.raises(RosbagError, match="--odom-topic /scan: is sensor_msgs/msg/LaserScan, not nav_msgs/msg/Odometry"):
        import_rosbag(bag, tmp_path / "o.log", scan_topic="/scan", odom_topic="/scan")
    with pytest.raises(RosbagError, match="no such bag"):
        import_rosbag(tmp_path / "missing.bag", tmp_path / "o.log")
    junk = tmp_path / "junk.bag"
    junk.write_bytes(b"#ROSBAG V9.9\n" + bytes(100))
    with pytest.raises(RosbagError, match="junk.bag: not a readable ROS bag"):
        import_rosbag(junk, tmp_path / "o.log")
    with pytest.raises(RosbagError, match="no transform between the base frame 'chassis'"):
        import_rosbag(bag, tmp_path / "o.log", scan_topic="/scan", base_frame="chassis")
    assert not (tmp_path / "o2.log").exists()


def test_tf_tree_composes_and_interpolates():
    tree = TfTree()
    q0, q90 = [0, 0, 0, 1], list(Rotation.from_euler("z", np.pi / 2).as_quat())
    tree.add("map", "odom", 0, (1, 0, 0), q90, static=True)
    tree.add("odom", "base", 0, (0, 0, 0), q0, static=False)
    tree.add("odom", "base", 2_000_000_000, (2, 0, 0), q90, static=False)
    tree.add("base", "laser", 0, (0.5, 0, 0), q0, static=True)
    tree.build()
    trans, rot, ok = tree.lookup("map", "laser", [1_000_000_000])
    # Half way: base at (1, 0) turned 45 deg in odom; laser 0.5 m ahead; odom turned 90 deg in map.
    c = np.cos(np.pi / 4) * 0.5
    np.testing.assert_allclose(trans[0, :2], [1 - c, 1 + c], atol=1e-9)
    np.testing.assert_allclose(rot[0].as_euler("xyz")[2], 3 * np.pi / 4, atol=1e-9)
    assert ok[0]
    trans, _, _ = tree.lookup("laser", "map", [0])
    np.testing.assert_allclose(trans[0, :2], [-0.5, 1.0], atol=1e-9)
    assert not tree.lookup("map", "base", [5_000_000_000])[2][0]  # far past the last sample
    assert tree.lookup("map", "elsewhere", [0]) is None


def test_cli_import_rosbag(tmp_path, capsys):
    bag = tmp_path / "drive.bag"
    _write_bag(bag, ros1=True)
    assert main(["import", "rosbag", str(bag), "--json"]) == 0
    assert '"scans": ' in capsys.readouterr().out and (tmp_path / "drive.lcm.log").is_file()
    assert main(["import", "rosbag", str(bag), "--out", str(tmp_path / "b.log")]) == 0
    text = capsys.readouterr().out
    assert "true poses (tf map->base_link)" in text and "laser mount offset x 0.100 m" in text
    assert main(["import", "rosbag", str(bag), "--scan-topic", "/nope"]) == 2
    assert "botlab: error:" in capsys.readouterr().err


def _bag_with_static_tf(path, quat, items=(("base_link", "laser"),)):
    """Three scans and a tf_static whose rotations are ``quat`` (x, y, z, w)."""
    ts = _typestore(False)
    m = _Msgs(ts, False)
    with Writer2(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        c_scan = writer.add_connection("/scan", "sensor_msgs/msg/LaserScan", typestore=ts)
        c_static = writer.add_connection("/tf_static", "tf2_msgs/msg/TFMessage", typestore=ts)
        T = ts.types
        t0 = 1_700_000_000 * 10**9
        trs = [T["geometry_msgs/msg/TransformStamped"](
            header=m.header(t0, parent), child_frame_id=child,
            transform=T["geometry_msgs/msg/Transform"](translation=m.V3(x=0.1, y=0.0, z=0.0),
                                                       rotation=m.Q(x=quat[0], y=quat[1], z=quat[2], w=quat[3])))
            for parent, child in items]
        writer.write(c_static, t0, ts.serialize_cdr(T["tf2_msgs/msg/TFMessage"](transforms=trs), "tf2_msgs/msg/TFMessage"))
        for k in range(3):
            t = t0 + k * 10**8
            writer.write(c_scan, t, ts.serialize_cdr(m.scan(t, np.full(N_RAYS, 2.0)), "sensor_msgs/msg/LaserScan"))


@pytest.mark.parametrize("quat", [(0.0, 0.0, 0.0, 0.0), (np.nan, 0.0, 0.0, 1.0)], ids=["zero", "nan"])
def test_a_tf_quaternion_that_is_no_rotation_is_one_line(tmp_path, quat):
    _bag_with_static_tf(tmp_path / "bag", quat)
    with pytest.raises(RosbagError) as info:
        import_rosbag(tmp_path / "bag", tmp_path / "out.log")
    text = str(info.value)
    assert "\n" not in text and text.startswith(f"{tmp_path / 'bag'}: cannot read a message (ValueError: a quaternion that is not a rotation")


def test_a_tf_loop_names_the_bag(tmp_path):
    _bag_with_static_tf(tmp_path / "bag", (0.0, 0.0, 0.0, 1.0), (("base_link", "laser"), ("laser", "base_link")))
    with pytest.raises(RosbagError) as info:
        import_rosbag(tmp_path / "bag", tmp_path / "out.log")
    assert str(info.value).startswith(f"{tmp_path / 'bag'}: tf: ")


def test_a_broken_metadata_file_is_one_line(tmp_path):
    _bag_with_static_tf(tmp_path / "bag", (0.0, 0.0, 0.0, 1.0))
    (tmp_path / "bag" / "metadata.yaml").write_text("rosbag2_bagfile_information:\n  version: x\n  nope: [\n")
    with pytest.raises(RosbagError) as info:
        import_rosbag(tmp_path / "bag", tmp_path / "out.log")
    assert "\n" not in str(info.value) and str(info.value).startswith(str(tmp_path / "bag"))
