"""Bad input, each answered by one clear error naming the file, line or key, and nothing lost.

Every case of :data:`CASES` is one row of the bad-input table in ``RELIABILITY.md`` (the error
text there is the one asserted here, with the test's folder written ``DIR``). Messages a node
receives are dropped with one warning (asserted in the tests below the table), never crash it
and never reach the map.
"""

from __future__ import annotations

import logging
import math
import struct
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

import mbot_lcm_msgs as msgs
from botlab.bridges.carmen import CarmenError, read_carmen
from botlab.config import ConfigError, default_config, load_config
from botlab.errors import BotlabError
from botlab.gui.protocol import ProtocolError, parse_client_message
from botlab.messages import channels, pose_msg
from botlab.missions.evaluate import parse_seeds
from botlab.planning.astar import Planner
from botlab.runtime.lcmlog import LogError, LogWriter, read_events
from botlab.runtime.lockstep import LockstepRunner
from botlab.maps.files import load_grid
from botlab.maps.grid import OccupancyGrid
from botlab.slam.slam_node import SlamNode


@dataclass(frozen=True)
class Case:
    name: str
    error: type[Exception]
    expected: str
    run: Callable[[Path], object]


def _file(name: str, data: str | bytes) -> Callable[[Path], Path]:
    def make(d: Path) -> Path:
        p = d / name
        p.write_bytes(data if isinstance(data, bytes) else data.encode())
        return p
    return make


def _load(name: str, data: str | bytes) -> Callable[[Path], object]:
    return lambda d: load_grid(_file(name, data)(d))


def _ros(yaml: str | bytes, image: bytes | None = b"P5\n2 1\n255\n\x00\xfe") -> Callable[[Path], object]:
    def run(d: Path):
        if image is not None:
            (d / "m.pgm").write_bytes(image)
        return load_grid(_file("m.yaml", yaml)(d))
    return run


def _log(data: bytes) -> Callable[[Path], object]:
    return lambda d: list(read_events(_file("run.log", data)(d), strict=True))


def _good_log(d: Path) -> bytes:
    with LogWriter(d / "good.log") as w:
        w.write("SLAM_POSE", pose_msg(1, 0.0, 0.0, 0.0).encode(), 1)
        w.write("SLAM_POSE", pose_msg(2, 1.0, 0.0, 0.0).encode(), 2)
    return (d / "good.log").read_bytes()


def _damaged_log(cut: Callable[[bytes], bytes]) -> Callable[[Path], object]:
    return lambda d: list(read_events(_file("run.log", cut(_good_log(d)))(d), strict=True))


def _config(text: str | bytes) -> Callable[[Path], object]:
    return lambda d: load_config(_file("c.toml", text)(d))


def _override(*items: str) -> Callable[[Path], object]:
    return lambda d: load_config(None, list(items))


def _gui(text: str | bytes, limit: int = 65536) -> Callable[[Path], object]:
    return lambda d: parse_client_message(text, limit)


def _png_meta(value: str) -> Callable[[Path], object]:
    def run(d: Path):
        from PIL import Image, PngImagePlugin

        info = PngImagePlugin.PngInfo()
        info.add_text("botlab:meters_per_cell", value)
        Image.fromarray(np.full((4, 4), 255, np.uint8)).save(d / "m.png", pnginfo=info)
        return load_grid(d / "m.png")
    return run


def _fifo_image(d: Path):
    import os

    os.mkfifo(d / "m.pgm")
    return load_grid(_file("m.yaml", "image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")(d))


def _carmen(text: str | bytes) -> Callable[[Path], object]:
    return lambda d: read_carmen(_file("c.log", text)(d))


def _slam_log(events: list[tuple[int, bytes]]) -> Callable[[Path], object]:
    def run(d: Path):
        from botlab.missions.slam_log import _scan_log

        with LogWriter(d / "run.log") as w:
            for t, data in events:
                w.write("LIDAR", data, t)
        return _scan_log(d / "run.log", {})
    return run


def _slam_raw(data: bytes) -> Callable[[Path], object]:
    def run(d: Path):
        from botlab.missions.slam_log import _scan_log

        return _scan_log(_file("run.log", data)(d), {})
    return run


def _bag_metadata(text: str) -> Callable[[Path], object]:
    def run(d: Path):
        from botlab.bridges.rosbag import import_rosbag

        (d / "bag").mkdir()
        (d / "bag" / "metadata.yaml").write_text(text)
        return import_rosbag(d / "bag", d / "out.log")
    return run


LAUGHS = "a: &a [x, x, x, x, x, x, x, x, x]\nb: &b [*a, *a, *a, *a, *a, *a, *a, *a, *a]\nimage: *b\n"
DIGITS = "9" * 400


CASES = [
    # --- map files ---
    Case("map_missing_file", BotlabError, "DIR/none.map: no such file", lambda d: load_grid(d / "none.map")),
    Case("map_unknown_format", BotlabError, "DIR/m.bmp: unknown map format .bmp: use .map, .yaml, .png or .pgm",
         _load("m.bmp", "x")),
    Case("map_short_header", BotlabError, "DIR/m.map:1: bad header: expected 'origin_x origin_y width height meters_per_cell', got '0 0 3'", _load("m.map", "0 0 3\n")),
    Case("map_header_not_numbers", BotlabError, "DIR/m.map:1: bad header: not numbers: '0 0 x 2 0.05'", _load("m.map", "0 0 x 2 0.05\n1 2 3\n4 5 6\n")),
    Case("map_negative_size", BotlabError, "DIR/m.map:1: bad header: width, height and meters_per_cell must be positive and the origin finite, got '0 0 -3 2 0.05'", _load("m.map", "0 0 -3 2 0.05\n")),
    Case("map_short_row", BotlabError, 'DIR/m.map:3: short row: expected 3 values, found 2', _load("m.map", "0 0 3 2 0.05\n1 2 3\n4 5\n")),
    Case("map_missing_rows", BotlabError, 'DIR/m.map:3: wrong size: expected 2 rows of cells, found 1', _load("m.map", "0 0 3 2 0.05\n1 2 3\n")),
    Case("map_not_integer", BotlabError, "DIR/m.map:3: not an integer: 'x'", _load("m.map", "0 0 3 2 0.05\n1 2 3\n4 x 6\n")),
    Case("map_value_out_of_int8", BotlabError, 'DIR/m.map:3: value out of int8 range [-128, 127]: 200', _load("m.map", "0 0 3 2 0.05\n1 2 3\n4 200 6\n")),
    Case("map_value_beyond_int64", BotlabError, "DIR/m.map:2: value out of int8 range [-128, 127]",
         _load("m.map", "0 0 2 1 0.05\n9223372036854775808 1\n")),
    Case("map_binary", BotlabError, 'DIR/m.map:1: not a text .map file', _load("m.map", b"\x89PNG\r\n\x1a\n\x00\xff")),
    Case("map_nan_origin", BotlabError, "DIR/m.map:1: bad header: width, height and meters_per_cell must be positive and the origin finite, got 'nan 0 1 1 0.05'", _load("m.map", "nan 0 1 1 0.05\n0\n")),
    Case("png_not_an_image", BotlabError, "DIR/m.png: not a readable image (cannot identify image file 'DIR/m.png')", _load("m.png", b"not a png")),
    Case("pgm_truncated", BotlabError, 'DIR/m.pgm: not a readable image (image file is truncated (2 bytes not processed))', _load("m.pgm", b"P5\n4 4\n255\n\x00\x00")),
    Case("ros_not_yaml", BotlabError, 'DIR/m.yaml:2: not valid YAML', _ros("image: [unclosed\n")),
    Case("ros_not_a_mapping", BotlabError, 'DIR/m.yaml:1: expected a map_server YAML mapping', _ros("- 1\n- 2\n")),
    Case("ros_missing_key", BotlabError, "DIR/m.yaml: missing key 'origin'", _ros("image: m.pgm\nresolution: 0.05\n")),
    Case("ros_bad_origin", BotlabError, "DIR/m.yaml: key 'origin' must be [x, y, yaw]", _ros("image: m.pgm\nresolution: 0.05\norigin: [x, 1]\n")),
    Case("ros_rotated", BotlabError, "DIR/m.yaml: key 'origin': a rotated map (yaw 0.5) is not supported", _ros("image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0.5]\n")),
    Case("ros_negative_resolution", BotlabError, "DIR/m.yaml: key 'resolution' must be positive", _ros("image: m.pgm\nresolution: -0.05\norigin: [0, 0, 0]\n")),
    Case("ros_unknown_mode", BotlabError, "DIR/m.yaml: key 'mode': 'raw' is not supported (trinary, scale)", _ros("image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nmode: raw\n")),
    Case("ros_image_missing", BotlabError, 'DIR/gone.pgm: no such file', _ros("image: gone.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n", None)),
    Case("ros_not_utf8", BotlabError, 'DIR/m.yaml:1: not UTF-8 text (is this a map_server YAML file?)', _ros(b"image: m.pgm # caf\xe9\n")),
    # --- logs ---
    Case("log_missing", LogError, "DIR/none.log: no such log file", lambda d: list(read_events(d / "none.log"))),
    Case("log_truncated_header", LogError, 'DIR/run.log: log stops at byte 65: truncated event header (25 bytes left); the events before it are usable', _damaged_log(lambda b: b[:len(b) - 40])),
    Case("log_truncated_event", LogError, 'DIR/run.log: log stops at byte 65: truncated event: needs 65 bytes, 62 left; the events before it are usable', _damaged_log(lambda b: b[:-3])),
    Case("log_bad_sync", LogError, 'DIR/run.log: log stops at byte 65: bad sync word (corrupt log); the events before it are usable', _damaged_log(lambda b: b[:65] + b"\x00" + b[66:])),
    Case("log_not_a_log", LogError, 'DIR/run.log: log stops at byte 0: bad sync word (corrupt log); the events before it are usable', _log(b"hello, this is text and no LCM log at all")),
    # --- config ---
    Case("config_wrong_type", ConfigError, "config key slam.num_particles: expected an integer, got 'many'", _config("[slam]\nnum_particles = \"many\"\n")),
    Case("config_out_of_range", ConfigError, 'config key lidar.dropout_probability: must be <= 1.0, got 1.5', _config("[lidar]\ndropout_probability = 1.5\n")),
    Case("config_not_finite", ConfigError, 'config key robot.radius: expected a finite number, got nan', _config("[robot]\nradius = nan\n")),
    Case("config_unknown_key", ConfigError, 'DIR/c.toml: unknown config key slam.particles; did you mean slam.num_particles or slam.global_particles?', _config("[slam]\nparticles = 10\n")),
    Case("config_unknown_section", ConfigError, 'DIR/c.toml: unknown config key lidarr; did you mean lidar?', _config("[lidarr]\nmax_range = 1\n")),
    Case("config_bad_choice", ConfigError, "config key motion_controller.mode: must be one of turn-straight, smooth, got 'fast'", _config("[motion_controller]\nmode = \"fast\"\n")),
    Case("config_table_for_value", ConfigError, 'DIR/c.toml: config key slam.num_particles: expected a value, got a table', _config("[slam.num_particles]\nx = 1\n")),
    Case("config_not_toml", ConfigError, "DIR/c.toml: not valid TOML (Expected ']' at the end of a table declaration (at line 1, column 6))", _config("[slam\n")),
    Case("config_not_utf8", ConfigError, 'DIR/c.toml: not UTF-8 text (TOML files are UTF-8)', _config(b"[slam]\nseed = 1 # \xff\n")),
    Case("config_missing_file", ConfigError, "DIR/none.toml: no such config file",
         lambda d: load_config(d / "none.toml")),
    Case("override_syntax", ConfigError, "config override 'slam.num_particles': expected section.key=value", _override("slam.num_particles")),
    Case("override_deep_key", ConfigError, "config override 'slam.x.y=1': expected section.key=value", _override("slam.x.y=1")),
    Case("override_wrong_type", ConfigError, "config key gui.port: expected an integer, got 'eighty'", _override("gui.port=eighty")),
    Case("override_negative", ConfigError, 'config key slam.num_particles: must be > 0.0, got -5', _override("slam.num_particles=-5")),
    # --- GUI messages ---
    Case("gui_not_json", ProtocolError, 'not JSON (Expecting property name enclosed in double quotes: line 1 column 2 (char 1))', _gui("{drive")),
    Case("gui_oversized", ProtocolError, 'message of 70027 bytes is over the limit of 65536', _gui('{"type": "stop", "pad": "' + "x" * 70000 + '"}')),
    Case("gui_not_an_object", ProtocolError, 'a message must be a JSON object', _gui("[1, 2]")),
    Case("gui_unknown_type", ProtocolError, "unknown message type 'launch_missiles'", _gui('{"type": "launch_missiles"}')),
    Case("gui_unknown_field", ProtocolError, "stop: unknown field 'force'", _gui('{"type": "stop", "force": 1}')),
    Case("gui_missing_field", ProtocolError, "goal: missing field 'y'", _gui('{"type": "goal", "x": 1}')),
    Case("gui_wrong_type", ProtocolError, 'goal.x: expected a number', _gui('{"type": "goal", "x": "1", "y": 2}')),
    Case("gui_nan", ProtocolError, 'goal.x: must be finite', _gui('{"type": "goal", "x": NaN, "y": 2}')),
    Case("gui_out_of_range", ProtocolError, 'drive.forward: must be in [-1, 1]', _gui('{"type": "drive", "forward": 3, "turn": 0, "speed": 0.2, "trim": 0}')),
    Case("gui_not_a_bool", ProtocolError, 'layers.distance: expected true or false', _gui('{"type": "layers", "distance": 1}')),
    Case("gui_bad_id", ProtocolError, 'id must be a non-negative integer', _gui('{"type": "stop", "id": -1}')),
    Case("gui_long_string", ProtocolError, 'save_map.name: longer than 128 characters', _gui('{"type": "save_map", "name": "' + "a" * 200 + '"}')),
    Case("gui_not_utf8", ProtocolError, "not UTF-8 ('utf-8' codec can't decode byte 0xff in position 14: invalid start byte)", _gui(b'{"type": "stop\xff"}')),
    # --- CARMEN logs ---
    Case("carmen_missing", CarmenError, "DIR/none.log: no such file", lambda d: read_carmen(d / "none.log")),
    Case("carmen_no_laser", CarmenError, 'DIR/c.log: no laser lines (FLASER, ROBOTLASER1, RAWLASER1 or LASER1)', lambda d: read_carmen(_file("c.log", "ODOM 0 0 0 0 0 0 1 h 1\n")(d))),
    Case("carmen_short_line", CarmenError, 'DIR/c.log:1: FLASER: expected 5 range readings, the line has only 2 fields left', lambda d: read_carmen(_file("c.log", "FLASER 5 1 2\n")(d))),
    Case("carmen_not_a_number", CarmenError, "DIR/c.log:1: FLASER: range readings[1] (field 4) is not a number: 'x'",
         lambda d: read_carmen(_file("c.log", "FLASER 2 1 x 0 0 0 0 0 0 1 h 1\n")(d))),
    Case("carmen_binary", CarmenError, 'DIR/c.log:1: not ASCII text (is this a CARMEN log?)', lambda d: read_carmen(_file("c.log", b"\xff\xfe\x00\x01")(d))),
    # --- bounded inputs (the cases after the table's first 62 rows) ---
    Case("ros_yaml_aliases", BotlabError, "DIR/m.yaml: not valid YAML (aliases are not allowed)", _ros(LAUGHS)),
    Case("ros_yaml_too_large", BotlabError, "DIR/m.yaml: over 65536 bytes, too large for this YAML file",
         _ros("image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n" + "#" * 70000 + "\n")),
    Case("ros_origin_400_digits", BotlabError, f"DIR/m.yaml: key 'origin' must be a finite number, got {DIGITS[:40]}",
         _ros(f"image: m.pgm\nresolution: 0.05\norigin: [{DIGITS}, 0, 0]\n")),
    Case("ros_yaw_400_digits", BotlabError, f"DIR/m.yaml: key 'origin' yaw must be a finite number, got {DIGITS[:40]}",
         _ros(f"image: m.pgm\nresolution: 0.05\norigin: [0, 0, {DIGITS}]\n")),
    Case("ros_resolution_400_digits", BotlabError, "DIR/m.yaml: resolution and thresholds must be numbers",
         _ros(f"image: m.pgm\nresolution: {DIGITS}\norigin: [0, 0, 0]\n")),
    Case("ros_resolution_inf", BotlabError, "DIR/m.yaml: key 'resolution' must be finite",
         _ros("image: m.pgm\nresolution: .inf\norigin: [0, 0, 0]\n")),
    Case("ros_image_is_a_fifo", BotlabError, "DIR/m.pgm: not a regular file", _fifo_image),
    Case("png_meters_per_cell_0", BotlabError, "DIR/m.png: PNG text botlab:meters_per_cell must be a finite positive number, got 0", _png_meta("0")),
    Case("png_meters_per_cell_negative", BotlabError, "DIR/m.png: PNG text botlab:meters_per_cell must be a finite positive number, got -1", _png_meta("-1")),
    Case("png_meters_per_cell_nan", BotlabError, "DIR/m.png: PNG text botlab:meters_per_cell must be a finite positive number, got nan", _png_meta("nan")),
    Case("carmen_timestamp_1e13", CarmenError, "DIR/c.log:1: FLASER: ipc_timestamp 1e+13 is out of range [-1e+11, 1e+11] s",
         _carmen("FLASER 2 1 1 0 0 0 0 0 0 1e13 h 1\n")),
    Case("carmen_line_too_long", CarmenError, "DIR/c.log:2: a line longer than 1000000 bytes (is this a CARMEN log?)",
         _carmen("FLASER 2 1 1 0 0 0 0 0 0 1 h 1\nODOM " + "1 " * 600000 + "\n")),
    Case("carmen_non_ascii_at_line_17", CarmenError, "DIR/c.log:17: not ASCII text (is this a CARMEN log?)",
         _carmen("FLASER 2 1 1 0 0 0 0 0 0 1 h 1\n" * 16 + "ODOM 0 0 0 0 0 0 1 h\xe9 1\n")),
    Case("carmen_long_message_name", CarmenError, "DIR/c.log:1: XXXXXXXXXXXXXXXXXXXXXXXXXXXXXXXXXXXXXXXX...: not a CARMEN message name (is this a CARMEN log?)",
         _carmen("X" * 100 + " 1 2\n")),
    Case("rosbag_metadata_aliases", BotlabError,
         "DIR/bag/metadata.yaml: not a ROS 2 bag's metadata (YAMLError: aliases are not allowed)", _bag_metadata(LAUGHS)),
    Case("config_particles_1e9", ConfigError, "config key slam.num_particles: must be <= 1000000, got 1000000000", _override("slam.num_particles=1000000000")),
    Case("config_particles_1e23", ConfigError, "config key slam.num_particles: expected an integer, got 1e+23", _override("slam.num_particles=1e23")),
    Case("config_upsample_1000", ConfigError, "config key slam.likelihood_upsample: must be <= 16, got 1000", _override("slam.likelihood_upsample=1000")),
    Case("config_cell_1e-9", ConfigError, "config key slam.meters_per_cell: must be >= 0.001, got 1e-09", _override("slam.meters_per_cell=1e-9")),
    Case("config_map_width_1e6", ConfigError, "config key slam.map_width: must be <= 100000, got 1000000", _override("slam.map_width=1000000")),
    Case("config_physics_rate_1e9", ConfigError, "config key sim.physics_rate_hz: must be <= 100000, got 1000000000.0", _override("sim.physics_rate_hz=1e9")),
    Case("config_rays_1e6", ConfigError, "config key lidar.rays_per_scan: must be <= 10000, got 1000000", _override("lidar.rays_per_scan=1000000")),
    Case("config_map_publish_period_0", ConfigError, "config key slam.map_publish_period: must be > 0.0, got 0.0", _override("slam.map_publish_period=0")),
    Case("config_map_publish_period_negative", ConfigError, "config key slam.map_publish_period: must be > 0.0, got -1.0", _override("slam.map_publish_period=-1")),
    Case("config_k1_negative", ConfigError, "config key slam.k1: must be >= 0.0, got -5.0", _override("slam.k1=-5")),
    Case("config_seed_negative", ConfigError, "config key slam.seed: must be >= 0, got -1", _override("slam.seed=-1")),
    Case("config_min_range_beyond_max", ConfigError, "config key lidar.min_range: must be below lidar.max_range (12), got 20", _override("lidar.min_range=20")),
    Case("log_time_gap_1e15_us", LogError, "DIR/run.log: event 1 is 1e+09 s from the one before it (more than 86400 s): damaged timestamps?",
         _slam_log([(0, b"x"), (10**15, b"x")])),
    Case("log_huge_header_for_slam", LogError, "DIR/run.log: log stops at byte 0: bad channel-name length 4294967295 (corrupt log); the events before it are usable",
         _slam_raw(struct.pack(">IqqII", 0xEDA1DA01, 0, 0, 0xFFFFFFFF, 4) + b"LIDAR")),
    # --- command-line specs ---
    Case("seeds_spec", BotlabError, "--seeds '1-x': '1-x' is not an integer or a range A-B",
         lambda d: parse_seeds("1-x")),
]

@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_bad_input_gives_one_clear_error(case: Case, tmp_path: Path):
    before = sorted(p.name for p in tmp_path.iterdir())
    with pytest.raises(case.error) as info:
        case.run(tmp_path)
    text = str(info.value).replace(str(tmp_path), "DIR")
    assert "\n" not in text and len(text) < 300
    assert "Traceback" not in text
    assert text == case.expected
    # nothing half-written beside the input
    after = sorted(p.name for p in tmp_path.iterdir())
    assert not [n for n in after if n not in before and n.endswith(".tmp")]


# ----- messages on the bus: dropped with one warning, the map untouched ---------------------

def _scan(utime: int, ranges, thetas=None, times=None) -> msgs.lidar_t:
    n = len(ranges)
    m = msgs.lidar_t()
    m.utime, m.num_ranges = utime, n
    m.ranges = [float(r) for r in ranges]
    m.thetas = [float(t) for t in (thetas if thetas is not None else np.linspace(0, 2 * np.pi, n, endpoint=False))]
    m.times = [int(t) for t in (times if times is not None else np.linspace(utime - 150_000, utime, n))]
    m.intensities = [47.0] * n
    return m


BAD_SCANS = {
    "nan_range": (lambda t: _scan(t, [math.nan] * 50), "ranges: not finite (NaN or infinite)"),
    "inf_range": (lambda t: _scan(t, [1.0] * 49 + [math.inf]), "ranges: not finite (NaN or infinite)"),
    "negative_range": (lambda t: _scan(t, [1.0] * 49 + [-0.5]), "ranges: a range is negative (0 is no return)"),
    "nan_angle": (lambda t: _scan(t, [1.0] * 50, thetas=[math.nan] * 50), "thetas: not finite (NaN or infinite)"),
    "huge_angle": (lambda t: _scan(t, [1.0] * 50, thetas=[1e20] * 50), "thetas: an angle is beyond +-4 pi"),
    "wild_times": (lambda t: _scan(t, [1.0] * 50, times=[t] * 49 + [t + 10**15]),
                   "times: a ray time is more than 1 s from the scan's utime"),
}


def _slam_fed(bad: Callable[[int], msgs.lidar_t] | None, caplog) -> SlamNode:
    cfg = default_config().replace(slam={"num_particles": 100})
    node = SlamNode(cfg, mode="full")
    runner = LockstepRunner([node])
    good = lambda t: _scan(t, np.full(50, 1.5))
    with caplog.at_level(logging.WARNING, logger="botlab.node"):
        for k in range(10):
            t = 1_000_000 + k * 150_000
            runner.bus.publish(channels.ODOMETRY, pose_msg(t - 150_000, 0.0, 0.0, 0.0, t=msgs.odometry_t))
            runner.bus.publish(channels.ODOMETRY, pose_msg(t + 10_000, 0.0, 0.0, 0.0, t=msgs.odometry_t))
            runner.bus.publish(channels.LIDAR, (bad if bad is not None and k % 2 else good)(t))
            runner.bus.handle_pending()
            runner.run_for(0.15)
    return node


@pytest.mark.parametrize("kind", sorted(BAD_SCANS))
def test_slam_drops_a_bad_scan_with_one_warning_and_keeps_its_map(kind, caplog):
    reference = _slam_fed(None, caplog).slam.grid.cells.copy()
    caplog.clear()
    make, problem = BAD_SCANS[kind]
    node = _slam_fed(make, caplog)
    warnings = [r.getMessage() for r in caplog.records if r.name == "botlab.node"]
    assert warnings == [f"slam: dropped a message on LIDAR: field {problem}; further bad messages there "
                        "are counted silently"]
    assert node.rejected[channels.LIDAR] == 5 and node.slam.scans == 5
    # the good scans built the same map as without the bad ones between them
    assert np.array_equal(node.slam.grid.cells != 0, reference != 0)
    assert np.isfinite(node.slam.filter.estimate.pose).all()


def test_slam_drops_non_finite_odometry(caplog):
    node = SlamNode(default_config().replace(slam={"num_particles": 100}), mode="full")
    runner = LockstepRunner([node])
    with caplog.at_level(logging.WARNING, logger="botlab.node"):
        for k in range(3):
            runner.bus.publish(channels.ODOMETRY, pose_msg(k, math.nan, 0.0, math.inf, t=msgs.odometry_t))
        runner.run_for(0.01)
    assert node.rejected[channels.ODOMETRY] == 3
    assert [r.getMessage() for r in caplog.records] == [
        "slam: dropped a message on ODOMETRY: field x: not finite (NaN or infinite); further bad messages there are "
        "counted silently"]


def test_array_lengths_that_disagree_are_dropped_by_the_bus(caplog):
    m = _scan(1000, [1.0] * 10)
    wire = bytearray(m.encode())
    wire[16:20] = (500).to_bytes(4, "big")  # num_ranges says 500; the arrays hold 10
    node = SlamNode(default_config().replace(slam={"num_particles": 100}), mode="full")
    runner = LockstepRunner([node])
    with caplog.at_level(logging.WARNING, logger="botlab.bus"):
        runner.bus.publish(channels.LIDAR, bytes(wire))
        runner.bus.publish(channels.LIDAR, bytes(wire))
        runner.run_for(0.01)
    assert runner.bus.decode_errors[channels.LIDAR] == 2
    (warning,) = [r.getMessage() for r in caplog.records]
    assert warning.startswith("channel LIDAR: message could not be decoded as lidar_t")
    with pytest.raises(struct.error):  # the sender cannot even encode such a message
        bad = _scan(1000, [1.0] * 10)
        bad.num_ranges = 500
        bad.encode()


# ----- goals the planner cannot reach ------------------------------------------------------

@pytest.fixture(scope="module")
def planner() -> Planner:
    cells = np.full((40, 40), -100, np.int8)
    cells[:, 20] = 100  # a wall down the middle with a gap
    cells[18:22, 20] = -100
    cells[30:, 30:] = 0  # unknown
    p = Planner.from_config(default_config())
    p.set_map(OccupancyGrid(0.0, 0.0, 0.05, cells))
    return p


@pytest.mark.parametrize("goal, reason", [
    ((5.0, 0.5), "goal (5.000, 0.500) is outside the map [0, 2) x [0, 2)"),
    ((-0.01, 0.5), "goal (-0.010, 0.500) is outside the map [0, 2) x [0, 2)"),
    ((1.02, 0.5), "goal (1.020, 0.500) is in a wall (cell (20, 10) has log-odds 100)"),
    ((1.8, 1.8), "goal (1.800, 1.800) is in unknown space (cell (36, 36))"),
    ((1.12, 0.5), "goal (1.120, 0.500) is 0.100 m from the nearest obstacle, within the clearance 0.1 m"),
])
def test_goals_outside_the_map_or_in_walls_get_a_reason_not_a_path(planner, goal, reason):
    plan = planner.plan((0.5, 0.5, 0.0), goal)
    assert not plan.found and plan.reason == reason
    assert len(plan.poses) == 1  # the start alone: a robot told this stays where it is


def test_a_non_finite_goal_gets_a_reason(planner):
    plan = planner.plan((0.5, 0.5, 0.0), (math.nan, 0.5))
    assert not plan.found and plan.reason
