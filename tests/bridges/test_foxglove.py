"""MCAP export with Foxglove's schemas, read back with the ``mcap`` reader and decoded against the
protobuf schemas the file itself carries."""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest

pytest.importorskip("foxglove")
mcap_reader = pytest.importorskip("mcap.reader")

import mbot_lcm_msgs as msgs  # noqa: E402
from botlab.bridges.foxglove import even_scan, export_mcap  # noqa: E402
from botlab.cli import main  # noqa: E402
from botlab.messages import channels, lidar_cw_angles, pose_msg  # noqa: E402
from botlab.runtime.lcmlog import LogWriter  # noqa: E402
from botlab.maps.grid import OccupancyGrid  # noqa: E402
from synthetic_room import loop_drive, ray_cast  # noqa: E402


# ----- a small protobuf reader: enough to check what the file says ---------------------------

def _varint(buf: bytes, i: int) -> tuple[int, int]:
    v = shift = 0
    while True:
        b = buf[i]
        i += 1
        v |= (b & 0x7F) << shift
        shift += 7
        if b < 0x80:
            return v, i


def _fields(buf: bytes) -> dict[int, list]:
    """Field number -> raw values (int for varints, bytes for length-delimited, fixed as bytes)."""
    out: dict[int, list] = {}
    i = 0
    while i < len(buf):
        key, i = _varint(buf, i)
        num, wire = key >> 3, key & 7
        if wire == 0:
            v, i = _varint(buf, i)
        elif wire == 1:
            v, i = buf[i:i + 8], i + 8
        elif wire == 2:
            n, i = _varint(buf, i)
            v, i = buf[i:i + n], i + n
        elif wire == 5:
            v, i = buf[i:i + 4], i + 4
        else:
            raise ValueError(f"wire type {wire}")
        out.setdefault(num, []).append(v)
    return out


def _field_numbers(schema_data: bytes, message: str) -> dict[str, int]:
    """Field name -> number of ``message`` (e.g. 'Grid') in a FileDescriptorSet."""
    for file_proto in _fields(schema_data).get(1, []):
        for msg in _fields(file_proto).get(4, []):
            m = _fields(msg)
            if m[1][0].decode() == message:
                return {_fields(f)[1][0].decode(): _fields(f)[3][0] for f in m.get(2, [])}
    raise KeyError(message)


def _decode(schema, data: bytes) -> dict[str, list]:
    numbers = _field_numbers(schema.data, schema.name.split(".")[-1])
    raw = _fields(data)
    return {name: raw.get(num, []) for name, num in numbers.items()}


def _double(b: bytes) -> float:
    return struct.unpack("<d", b)[0]


def _u32(values: list) -> list[int]:
    """fixed32 fields (the schemas' uint32) as ints."""
    return [struct.unpack("<I", v)[0] if isinstance(v, bytes) else v for v in values]


# ----- the test log --------------------------------------------------------------------------

def _write_run(path):
    drive = loop_drive(laps=0.2, rate_hz=10.0, seed=6)
    rng = np.random.default_rng(0)
    grid = OccupancyGrid.empty(20, 10, 0.1, -1.0, -0.5)
    grid.cells[0, :] = 100
    grid.cells[1:, :] = -60
    grid.cells[5, 3] = 0
    with LogWriter(path) as w:
        for i, (t, true) in enumerate(zip(drive.t, drive.true)):
            ut = int(t * 1e6)
            # 90 rays, clockwise from the front, one of them dropped (0).
            cw = np.arange(90) * (2 * np.pi / 90)
            scan = msgs.lidar_t()
            scan.utime, scan.num_ranges = ut, 90
            r = ray_cast(true, -cw)
            r[10] = 0.0
            scan.ranges, scan.thetas = r.tolist(), cw.tolist()
            scan.times, scan.intensities = [ut] * 90, [0.0] * 90
            w.write(channels.LIDAR, scan.encode(), ut)
            w.write(channels.TRUE_POSE, pose_msg(ut, *true).encode(), ut)
            w.write(channels.SLAM_POSE, pose_msg(ut, *(true + 0.01)).encode(), ut)
            w.write(channels.MBOT_IMU, msgs.mbot_imu_t().encode(), ut)
            if i % 5 == 0:
                m = msgs.occupancy_grid_t()
                m.utime, m.origin_x, m.origin_y, m.meters_per_cell = ut, grid.origin_x, grid.origin_y, 0.1
                m.width, m.height, m.num_cells = grid.width, grid.height, grid.cells.size
                m.cells = grid.cells.ravel().tolist()
                w.write(channels.SLAM_MAP, m.encode(), ut)
                ps = msgs.particles_t()
                ps.utime, ps.num_particles = ut, 30
                for _ in range(30):
                    p = msgs.particle_t()
                    p.pose = pose_msg(ut, *(true + rng.normal(0, 0.05, 3)))
                    p.parent_pose = p.pose
                    p.weight = 1 / 30
                    ps.particles.append(p)
                w.write(channels.SLAM_PARTICLES, ps.encode(), ut)
                path_msg = msgs.robot_path_t()
                path_msg.utime, path_msg.path_length = ut, 3
                path_msg.path = [pose_msg(ut, k, 0, 0) for k in range(3)]
                w.write(channels.CONTROLLER_PATH, path_msg.encode(), ut)
    return drive, grid


def _read(path):
    out: dict[str, list] = {}
    with open(path, "rb") as fh:
        for schema, channel, message in mcap_reader.make_reader(fh).iter_messages():
            out.setdefault(channel.topic, []).append((schema, channel, message))
    return out


def test_export_writes_foxglove_schemas(tmp_path):
    drive, grid = _write_run(tmp_path / "run.log")
    summary = export_mcap(tmp_path / "run.log", tmp_path / "run.mcap")
    n = len(drive.t)
    assert summary["frame_source"] == "SLAM_POSE" and summary["skipped"] == {"MBOT_IMU": n}
    got = _read(tmp_path / "run.mcap")
    schemas = {topic: v[0][0].name for topic, v in got.items()}
    assert schemas == {"/LIDAR": "foxglove.LaserScan", "/TRUE_POSE": "foxglove.PoseInFrame",
                       "/SLAM_POSE": "foxglove.PoseInFrame", "/tf": "foxglove.FrameTransform",
                       "/SLAM_MAP": "foxglove.Grid", "/SLAM_PARTICLES": "foxglove.PosesInFrame",
                       "/SLAM_PARTICLES/weights": "foxglove.PointCloud", "/CONTROLLER_PATH": "foxglove.PosesInFrame"}
    assert all(v[0][1].message_encoding == "protobuf" for v in got.values())
    assert len(got["/LIDAR"]) == len(got["/tf"]) == n and len(got["/SLAM_MAP"]) == (n + 4) // 5
    assert summary["topics"]["/LIDAR"] == n

    schema, _, message = got["/LIDAR"][2]
    assert message.log_time == int(drive.t[2] * 1e6) * 1000
    scan = _decode(schema, message.data)
    ranges = np.frombuffer(scan["ranges"][0], "<f8")
    start, end = _double(scan["start_angle"][0]), _double(scan["end_angle"][0])
    assert len(ranges) == 90 and scan["frame_id"][0] == b"base_link"
    # Counter-clockwise angles: the ray at CCW angle a hits the wall ray_cast finds at a.
    angles = np.linspace(start, end, 90)
    ok = np.isfinite(ranges)
    assert ok.sum() == 89  # the dropped ray is NaN
    np.testing.assert_allclose(ranges[ok], ray_cast(drive.true[2], angles[ok]), atol=1e-3)  # float32 angles

    schema, _, message = got["/SLAM_MAP"][0]
    g = _decode(schema, message.data)
    assert _u32(g["column_count"]) == [grid.width] and _u32(g["cell_stride"]) == [5]
    assert _u32(g["row_stride"]) == [5 * grid.width]
    data = np.frombuffer(g["data"][0], np.uint8).reshape(grid.height, grid.width, 5)
    assert data[0, 0].tolist() == [0, 0, 0, 255, 100]           # occupied: black
    assert data[1, 0].tolist() == [255, 255, 255, 255, 196]     # free: white (-60 as uint8)
    assert data[5, 3, 3] == 0                                   # unknown: transparent
    pose = _fields(g["pose"][0])
    assert _double(_fields(pose[1][0])[1][0]) == pytest.approx(-1.0)

    schema, _, message = got["/SLAM_PARTICLES/weights"][0]
    cloud = _decode(schema, message.data)
    assert _u32(cloud["point_stride"]) == [12] and len(cloud["data"][0]) == 30 * 12
    pts = np.frombuffer(cloud["data"][0], "<f4").reshape(30, 3)
    np.testing.assert_allclose(pts[:, 2], 1 / 30, rtol=1e-6)
    schema, _, message = got["/SLAM_PARTICLES"][0]
    assert len(_decode(schema, message.data)["poses"]) == 30

    schema, _, message = got["/tf"][-1]
    tf = _decode(schema, message.data)
    assert tf["parent_frame_id"] == [b"map"] and tf["child_frame_id"] == [b"base_link"]


def test_export_with_static_map_and_frame_source(tmp_path):
    _write_run(tmp_path / "run.log")
    ref = OccupancyGrid.empty(8, 6, 0.05)
    ref.save_map(tmp_path / "ref.map")
    summary = export_mcap(tmp_path / "run.log", tmp_path / "run.mcap", tmp_path / "ref.map", "TRUE_POSE")
    assert summary["frame_source"] == "TRUE_POSE" and summary["topics"]["/map"] == 1
    with pytest.raises(Exception, match="--frame-source LIDAR: no poses on that channel; pose channels: "
                                        "CONTROLLER_PATH|SLAM_POSE, TRUE_POSE"):
        export_mcap(tmp_path / "run.log", tmp_path / "bad.mcap", frame_source="LIDAR")
    assert not (tmp_path / "bad.mcap").exists()


def test_export_merges_the_logs_of_a_run(tmp_path):
    """The input log and a SLAM output log: merged in time, a channel in both taken once."""
    from botlab.runtime.lcmlog import read_events

    drive, _ = _write_run(tmp_path / "run.log")
    inputs = {channels.LIDAR, channels.TRUE_POSE, channels.MBOT_IMU}
    with LogWriter(tmp_path / "in.log") as a, LogWriter(tmp_path / "out.log") as b:
        for ev in read_events(tmp_path / "run.log"):
            if ev.channel in inputs:
                a.write(ev.channel, ev.data, ev.timestamp)
            if ev.channel not in inputs or ev.channel == channels.TRUE_POSE:
                b.write(ev.channel, ev.data, ev.timestamp)
    merged = export_mcap([tmp_path / "in.log", tmp_path / "out.log"], tmp_path / "m.mcap")
    single = export_mcap(tmp_path / "run.log", tmp_path / "s.mcap")
    assert merged["topics"] == single["topics"] and merged["topics"]["/TRUE_POSE"] == len(drive.t)
    times = [m.log_time for v in _read(tmp_path / "m.mcap").values() for _, _, m in v]
    assert len(times) == sum(merged["topics"].values())
    assert main(["export", "mcap", str(tmp_path / "in.log"), str(tmp_path / "out.log"),
                 "--out", str(tmp_path / "c.mcap")]) == 0


def test_even_scan_bins_irregular_angles():
    cw = lidar_cw_angles(np.array([0.0, 0.1, 0.21, 0.3, 0.5]))
    start, inc, r = even_scan(cw, np.array([1.0, 2.0, 3.0, 0.0, 5.0]))
    assert start == pytest.approx(0.0) and inc == pytest.approx(0.1, abs=0.006)
    assert len(r) == 6 and r[:3].tolist() == [1, 2, 3] and np.isnan(r[3]) and np.isnan(r[4]) and r[5] == 5


def test_cli_export_mcap(tmp_path, capsys):
    _write_run(tmp_path / "run.log")
    assert main(["export", "mcap", str(tmp_path / "run.log"), "--out", str(tmp_path / "o.mcap"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["topics"]["/LIDAR"] > 0
    assert main(["export", "mcap", str(tmp_path / "nope.log"), "--out", str(tmp_path / "x.mcap")]) == 2
    assert "nope.log: no such log file" in capsys.readouterr().err
    (tmp_path / "empty.log").write_bytes(b"")
    assert main(["export", "mcap", str(tmp_path / "empty.log"), "--out", str(tmp_path / "x.mcap")]) == 2
    assert "empty.log: no events" in capsys.readouterr().err and not (tmp_path / "x.mcap").exists()
