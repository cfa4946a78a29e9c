"""Fuzzing every decoder and parser: whatever the input, only the parser's documented error may
escape (a :class:`~botlab.errors.BotlabError` subclass naming the file and line, or the GUI's
:class:`~botlab.gui.protocol.ProtocolError`); the bus drops a message it cannot decode and the
nodes behind it never raise.

Inputs are the small corpus in ``tests/fuzz_corpus/`` mutated (bytes flipped, cut, repeated or
inserted; text tokens replaced by hostile numbers), structured inputs drawn afresh, and raw
bytes. CI runs a modest number of examples per parser; ``BOTLAB_FUZZ_EXAMPLES=100000`` runs
that many (``BOTLAB_FUZZ_REPORT=FILE`` appends each parser's count of inputs tried to FILE);
``BOTLAB_FUZZ_SECONDS=S`` stops trying new inputs after S seconds of wall time (on a busy
machine), and the count reported is the inputs actually tried.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import time
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from botlab.bridges.carmen import CarmenError, read_carmen
from botlab.config import ConfigError, load_config
from botlab.control.motion_controller_node import MotionControllerNode
from botlab.gui.protocol import (
    SCHEMAS,
    ClientMessage,
    ProtocolError,
    parse_client_message,
)
from botlab.messages import CHANNEL_TYPES
from botlab.planning.exploration_node import ExplorationNode
from botlab.runtime.lcmlog import LogError, log_info, read_events
from botlab.runtime.lockstep import LockstepRunner
from botlab.maps.files import load_grid
from botlab.maps.grid import MapFileError, OccupancyGrid
from botlab.slam.slam_node import SlamNode

CORPUS = Path(__file__).resolve().parents[1] / "fuzz_corpus"
EXAMPLES = int(os.environ.get("BOTLAB_FUZZ_EXAMPLES", "120"))
REPORT = os.environ.get("BOTLAB_FUZZ_REPORT")
BUDGET_S = float(os.environ.get("BOTLAB_FUZZ_SECONDS", "0"))
# Long runs draw inputs in batches of this many per hypothesis example (its per-example
# bookkeeping costs more than most of these parsers).
BATCH = 1 if EXAMPLES <= 1000 else 50

# Numbers that break parsers: non-finite, huge, negative, off-by-one around type limits.
HOSTILE = ["nan", "NaN", "inf", "-inf", "1e309", "-1", "0", "-0", "1e-320", "2147483648", "-2147483649",
           "9223372036854775808", "128", "-129", "0x10", "1_000", "", "1.5.2", "--1", "+", "ä", "\x00"]
# YAML that grows, overflows or is not a plain value.
YAML_HOSTILE = ["&a [x, x, x]", "*a", "[*a, *a, *a]", "9" * 400, f"[{'9' * 400}, 0, 0]", f"[0, 0, -{'9' * 400}]",
                ".inf", "-.inf", ".nan", "[.nan, 0, 0]", "!!binary AAAA", "!!python/object:os.system x", "~",
                "1e400", "[1e400, 0]", "0x7fffffffffffffffff", "{image: a}", "'" + "x" * 300 + "'"]
HOSTILE_BYTES = [b"\x00", b"\xff", b"\x7f", b"\x80", b"\xff\xff\xff\xff", b"\x7f\xff\xff\xff",
                 b"\x80\x00\x00\x00", b"\x00\x00\x00\x00", b"\xed\xa1\xda\x01"]


def corpus(folder: str) -> list[bytes]:
    return [p.read_bytes() for p in sorted((CORPUS / folder).iterdir()) if p.is_file()]


def _mutate(seed: bytes, ops: list[tuple[int, int, int, bytes]]) -> bytes:
    data = bytearray(seed)
    for op, pos, n, extra in ops:
        i = pos % (len(data) + 1)
        if op == 0 and data:                               # flip bits of one byte
            data[i % len(data)] ^= (n % 255) + 1
        elif op == 1:                                      # cut a span out
            del data[i:i + n % 16 + 1]
        elif op == 2:                                      # insert bytes
            data[i:i] = extra
        elif op == 3:                                      # truncate
            del data[i:]
        elif op == 4:                                      # repeat a chunk
            data[i:i] = data[i:i + n % 32 + 1]
        elif op == 5 and data:                             # overwrite with a hostile word
            w = HOSTILE_BYTES[n % len(HOSTILE_BYTES)]
            data[i:i + len(w)] = w
        elif op == 6:                                      # replace a text token with a hostile one
            tokens = bytes(data).split(b" ")
            tokens[pos % len(tokens)] = HOSTILE[n % len(HOSTILE)].encode()
            data = bytearray(b" ".join(tokens))
    return bytes(data)


_OPS = st.lists(st.tuples(st.integers(0, 6), st.integers(0, 1 << 16), st.integers(0, 1 << 16),
                          st.binary(max_size=8)), max_size=6)


def mutated(seeds: list[bytes]) -> st.SearchStrategy[bytes]:
    return st.builds(_mutate, st.sampled_from(seeds), _OPS)


def fuzz(name: str, strategy: st.SearchStrategy, target) -> None:
    """Run ``target`` on ``EXAMPLES`` inputs drawn from ``strategy`` (in batches of ``BATCH``),
    or as many as ``BUDGET_S`` allows (long runs go in hypothesis runs of 1000 inputs, the
    budget checked between them); record how many ran."""
    count = 0
    deadline = time.monotonic() + BUDGET_S if BUDGET_S > 0 else math.inf
    t0, cpu0 = time.monotonic(), time.process_time()
    per_run = EXAMPLES // BATCH if BATCH == 1 else 1000 // BATCH

    @settings(max_examples=max(1, per_run), deadline=None, database=None,
              derandomize=EXAMPLES <= 1000, suppress_health_check=list(HealthCheck))
    @given(st.lists(strategy, min_size=BATCH, max_size=BATCH))
    def run(batch):
        nonlocal count
        for data in batch:
            count += 1
            target(data)

    run()
    while count < EXAMPLES and time.monotonic() < deadline:
        run()
    if REPORT:
        with open(REPORT, "a") as fh:
            fh.write(f"{name} {count} inputs, {time.monotonic() - t0:.0f} s wall, "
                     f"{time.process_time() - cpu0:.0f} s CPU\n")
    assert count > 0


_DIR = Path(tempfile.mkdtemp(prefix="botlab-fuzz-"))


def _in_file(suffix: str, data: bytes) -> Path:
    """``data`` as the one input file of this run (rewritten for each example)."""
    for f in _DIR.iterdir():
        f.unlink()
    p = _DIR / f"input{suffix}"
    p.write_bytes(data)
    return p


def _map_text() -> st.SearchStrategy[bytes]:
    """Fresh .map files: a header of numbers (some hostile), then rows of tokens."""
    num = st.one_of(st.integers(-3, 12).map(str), st.floats(allow_nan=True, allow_infinity=True).map(repr),
                    st.sampled_from(HOSTILE))
    row = st.lists(st.one_of(st.integers(-130, 130).map(str), st.sampled_from(HOSTILE)), max_size=8).map(" ".join)
    return st.builds(lambda h, rows: (" ".join(h) + "\n" + "\n".join(rows)).encode(),
                     st.lists(num, min_size=0, max_size=6), st.lists(row, max_size=8))


def test_fuzz_map_reader():
    def target(data: bytes) -> None:
        path = _in_file(".map", data)
        try:
            grid = OccupancyGrid.load_map(path)
            assert grid.cells.ndim == 2 and grid.cells.dtype.name == "int8"
            assert math.isfinite(grid.origin_x) and grid.meters_per_cell > 0
        except MapFileError:
            pass

    fuzz("map", st.one_of(mutated(corpus("map")), _map_text(), st.binary(max_size=200)), target)


def test_fuzz_ros_yaml_and_pgm_reader():
    yaml_seed, pgm_seed = (CORPUS / "ros" / "tiny.yaml").read_bytes(), (CORPUS / "ros" / "tiny.pgm").read_bytes()
    keys = st.sampled_from(["image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh", "mode", "x"])
    value = st.one_of(st.sampled_from(HOSTILE), st.sampled_from(["tiny.pgm", "[0, 0, 0]", "[1, x]", "scale",
                                                                 "trinary", "raw", "{a: 1}", "[]", "-0.05"]),
                      st.sampled_from(YAML_HOSTILE))
    fresh_yaml = st.lists(st.tuples(keys, value), max_size=8).map(
        lambda kv: "\n".join(f"{k}: {v}" for k, v in kv).encode())

    def target(pair: tuple[bytes, bytes]) -> None:
        yaml_text, pgm = pair
        path = _in_file(".yaml", yaml_text)
        (path.parent / "tiny.pgm").write_bytes(pgm)
        try:
            grid = load_grid(path)
            assert grid.cells.ndim == 2 and grid.meters_per_cell > 0
        except MapFileError:
            pass

    fuzz("ros_yaml_pgm", st.one_of(st.tuples(mutated([yaml_seed]), st.just(pgm_seed)),
                                   st.tuples(fresh_yaml, st.just(pgm_seed)),
                                   st.tuples(st.just(yaml_seed), mutated([pgm_seed])),
                                   st.tuples(st.just(yaml_seed), st.binary(max_size=64))), target)


def test_fuzz_lcm_log_reader():
    seeds = corpus("lcmlog")

    def target(data: bytes) -> None:
        path = _in_file(".log", data)
        info = log_info(path)  # never raises for a damaged log: it reports where it stops
        assert info["events"] >= 0 and (info["error"] is None) == (info["stop_offset"] is None)
        try:
            events = list(read_events(path, strict=True))
            assert info["error"] is None and len(events) == info["events"]
        except LogError as exc:
            assert info["error"] is not None and str(exc) == info["error"]

    fuzz("lcm_log", st.one_of(mutated(seeds), st.binary(max_size=120)), target)


def test_fuzz_config_loader_and_overrides():
    keys = st.sampled_from(["slam.num_particles", "sim.world", "sim.seed", "lidar.max_range", "gui.port",
                            "faults.lose_probability", "faults.restart_node", "slam", "x.y", "slam.x",
                            "motion_controller.mode", "robot.radius", ".", "a.b.c", ""])
    value = st.one_of(st.sampled_from(HOSTILE), st.sampled_from(["true", '"s"', "[1, 2]", "{a = 1}", "'x",
                                                                 "300", "0.5", "smooth", '"slam"']),
                      st.text(max_size=12))
    override = st.one_of(st.builds(lambda k, v: f"{k}={v}", keys, value), st.text(max_size=20))

    def target(case: tuple[bytes, list[str]]) -> None:
        toml, overrides = case
        path = _in_file(".toml", toml)
        try:
            cfg = load_config(path, overrides)
            assert cfg.slam.num_particles > 0
        except ConfigError:
            pass

    fuzz("config", st.tuples(st.one_of(mutated(corpus("config")), st.binary(max_size=80)),
                             st.lists(override, max_size=3)), target)


class _Stack:
    """The nodes that read the robot's and SLAM's channels, on one memq bus."""

    def __init__(self) -> None:
        from botlab.config import default_config

        cfg = default_config().replace(slam={"num_particles": 50})
        self.slam = SlamNode(cfg, mode="full")
        self.nodes = [self.slam, MotionControllerNode(cfg), ExplorationNode(cfg)]
        self.runner = LockstepRunner(self.nodes)
        self.seen = 0
        for ch, t in CHANNEL_TYPES.items():
            self.runner.bus.subscribe(ch, t, self._count)

    def _count(self, _msg) -> None:
        self.seen += 1


def test_fuzz_lcm_messages_through_the_bus_and_nodes():
    stack = _Stack()
    seeds = corpus("lcm")
    fingerprints = [s[:8] for s in seeds]
    channel = st.sampled_from(sorted(CHANNEL_TYPES))
    # raw bytes behind a real fingerprint reach each type's decoder past its first check
    fresh = st.builds(lambda fp, body: fp + body, st.sampled_from(fingerprints), st.binary(max_size=120))

    def target(case: tuple[str, bytes, int]) -> None:
        ch, data, step = case
        stack.runner.bus.publish(ch, data)
        stack.runner.run_for(step / 1000.0)  # deliver, and let the nodes tick on what they got

    fuzz("lcm_bus", st.tuples(channel, st.one_of(mutated(seeds), fresh, st.binary(max_size=64)),
                              st.integers(0, 60)), target)


_JSON = st.recursive(st.one_of(st.none(), st.booleans(), st.integers(-2**60, 2**60),
                               st.floats(allow_nan=False, allow_infinity=False), st.text(max_size=20)),
                     lambda kids: st.one_of(st.lists(kids, max_size=4),
                                            st.dictionaries(st.text(max_size=8), kids, max_size=4)),
                     max_leaves=12)


def test_fuzz_gui_client_messages():
    names = sorted({n for s in SCHEMAS.values() for n in s} | {"type", "id"})
    field_value = st.one_of(_JSON, st.sampled_from([float("nan"), float("inf"), -1e400, 1e308, 2**63, True]))
    shaped = st.builds(lambda kind, fields: json.dumps({"type": kind, **fields}, allow_nan=True),
                       st.one_of(st.sampled_from(sorted(SCHEMAS)), st.text(max_size=10)),
                       st.dictionaries(st.sampled_from(names), field_value, max_size=5))
    raw = st.one_of(mutated(corpus("gui")), st.binary(max_size=100), _JSON.map(json.dumps), shaped)
    limit = st.sampled_from([16, 256, 65536])

    def target(case: tuple[str | bytes, int]) -> None:
        data, max_bytes = case
        try:
            msg = parse_client_message(data, max_bytes)
        except ProtocolError:
            return
        assert isinstance(msg, ClientMessage) and msg.type in SCHEMAS
        for name, value in msg.fields.items():
            spec = SCHEMAS[msg.type][name]
            if spec.kind is bool:
                assert isinstance(value, bool)
            else:
                assert isinstance(value, str) or (math.isfinite(value) and spec.lo <= value <= spec.hi)

    fuzz("gui_protocol", st.tuples(st.one_of(raw, raw.map(lambda b: b.decode("utf-8", "replace")
                                                         if isinstance(b, bytes) else b)), limit), target)


def test_fuzz_carmen_reader():
    names = st.sampled_from(["FLASER", "ROBOTLASER1", "RAWLASER1", "LASER1", "ODOM", "TRUEPOS", "PARAM", "#", "X"])
    token = st.one_of(st.sampled_from(HOSTILE), st.integers(-3, 400).map(str),
                      st.floats(allow_nan=True, allow_infinity=True).map(repr),
                      st.sampled_from(["1e13", "9.3e12", "1e11", "-1e9", "X" * 100, "é"]))
    line = st.builds(lambda n, toks: " ".join([n, *toks]), names, st.lists(token, max_size=30))
    fresh = st.lists(line, max_size=6).map(lambda ls: "\n".join(ls).encode())

    def target(data: bytes) -> None:
        path = _in_file(".log", data)
        try:
            log = read_carmen(path)
            for scan in log.scans:
                assert scan.ranges.shape == scan.angles.shape
        except CarmenError:
            pass

    fuzz("carmen", st.one_of(mutated(corpus("carmen")), fresh, st.binary(max_size=100)), target)



def test_fuzz_png_metadata():
    """PNG maps whose ``botlab:*`` text chunks (cell size, origin) are anything."""
    from PIL import Image, PngImagePlugin

    keys = st.sampled_from(["botlab:meters_per_cell", "botlab:origin_x", "botlab:origin_y", "botlab:x", "Comment"])
    value = st.one_of(st.sampled_from(HOSTILE), st.sampled_from(YAML_HOSTILE),
                      st.floats(allow_nan=True, allow_infinity=True).map(repr), st.text(max_size=12))
    size = st.tuples(st.integers(1, 6), st.integers(1, 6))

    def png(case) -> bytes:
        (w, h), texts, mode = case
        info = PngImagePlugin.PngInfo()
        for k, v in texts:
            info.add_text(k, v.replace("\x00", ""))
        import io
        buf = io.BytesIO()
        Image.new(mode, (w, h), 200).save(buf, "PNG", pnginfo=info)
        return buf.getvalue()

    fresh = st.tuples(size, st.lists(st.tuples(keys, value), max_size=4), st.sampled_from(["L", "RGB", "1", "I;16", "RGBA", "P"])).map(png)
    seeds = [png(((3, 2), [("botlab:meters_per_cell", "0.05"), ("botlab:origin_x", "-1")], "L"))]

    def target(data: bytes) -> None:
        path = _in_file(".png", data)
        try:
            grid = load_grid(path)
            assert grid.cells.ndim == 2 and math.isfinite(grid.meters_per_cell) and grid.meters_per_cell > 0
            assert math.isfinite(grid.origin_x) and math.isfinite(grid.origin_y)
        except MapFileError:
            pass

    fuzz("png_metadata", st.one_of(fresh, mutated(seeds)), target)


_BAG: dict[str, Path] = {}


def _tiny_bag() -> Path:
    """A ROS 2 bag (MCAP) of three scans, written once per run."""
    if "bag" not in _BAG:
        import numpy as np
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore

        ts = get_typestore(Stores.ROS2_HUMBLE)
        T = ts.types
        path = Path(tempfile.mkdtemp(prefix="botlab-fuzz-bag-")) / "bag"
        with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
            c = w.add_connection("/scan", "sensor_msgs/msg/LaserScan", typestore=ts)
            for k in range(3):
                stamp = T["builtin_interfaces/msg/Time"](sec=1_700_000_000 + k, nanosec=0)
                msg = T["sensor_msgs/msg/LaserScan"](
                    header=T["std_msgs/msg/Header"](stamp=stamp, frame_id="laser"), angle_min=-1.0,
                    angle_max=1.0, angle_increment=0.5, time_increment=0.0, scan_time=0.1, range_min=0.1,
                    range_max=5.0, ranges=np.full(5, 1.0, np.float32), intensities=np.zeros(5, np.float32))
                w.write(c, (1_700_000_000 + k) * 10**9, ts.serialize_cdr(msg, "sensor_msgs/msg/LaserScan"))
        _BAG["bag"] = path
    return _BAG["bag"]


def test_fuzz_rosbag_metadata():
    """A ROS 2 bag folder whose ``metadata.yaml`` is damaged or hostile: only RosbagError."""
    from botlab.bridges.rosbag import RosbagError, import_rosbag

    bag = _tiny_bag()
    seed = (bag / "metadata.yaml").read_bytes()
    storage = next(p for p in bag.iterdir() if p.name != "metadata.yaml")
    folder = _DIR.parent / f"{_DIR.name}-bag"
    keys = st.sampled_from(["rosbag2_bagfile_information", "version", "storage_identifier", "relative_file_paths",
                            "duration", "starting_time", "message_count", "topics_with_message_count", "files"])
    fresh = st.lists(st.tuples(keys, st.sampled_from(YAML_HOSTILE + HOSTILE)), max_size=6).map(
        lambda kv: "\n".join(f"{k}: {v}" for k, v in kv).encode())

    def target(data: bytes) -> None:
        import shutil

        shutil.rmtree(folder, ignore_errors=True)
        folder.mkdir()
        (folder / "metadata.yaml").write_bytes(data)
        (folder / storage.name).write_bytes(storage.read_bytes())
        try:
            import_rosbag(folder, _DIR / "out.log")
        except RosbagError:
            pass

    fuzz("rosbag_metadata", st.one_of(mutated([seed]), fresh), target)


def _message(t: type, depth: int = 0) -> st.SearchStrategy:
    """Messages of LCM type ``t`` with every field drawn: floats of any float32 value (NaN,
    infinities, huge), integers over their whole range, arrays of a few elements, nested types."""
    import mbot_lcm_msgs as msgs

    ints = {"int8_t": 7, "int16_t": 15, "int32_t": 31, "int64_t": 63}
    fields = {}
    for name, typename, dims in zip(t.__slots__, t.__typenames__, t.__dimensions__):
        if typename in ("float", "double"):
            one = st.one_of(st.floats(width=32), st.sampled_from([0.0, 1.0, -1.0, 1e30, -1e30]))
        elif typename in ints:
            b = ints[typename]
            one = st.one_of(st.integers(-2**b, 2**b - 1), st.integers(-3, 300), st.just(2**62))
        elif typename == "boolean":
            one = st.booleans()
        else:
            one = _message(getattr(msgs, typename.split(".")[-1]), depth + 1)
        fields[name] = (one, dims)
    counts = {d[0] for _, d in fields.values() if d and isinstance(d[0], str)}

    def build(values: dict, n: int):
        m = t()
        for name, v in values.items():
            setattr(m, name, v)
        for c in counts:
            setattr(m, c, n)
        for name, (_, dims) in fields.items():
            if dims:
                k = n if isinstance(dims[0], str) else dims[0]
                v = getattr(m, name)
                setattr(m, name, (v * (k // max(1, len(v)) + 1))[:k] if v else [])
        return m

    return st.builds(build, st.fixed_dictionaries({
        name: (st.lists(one, min_size=1, max_size=4) if dims else one) for name, (one, dims) in fields.items()}),
        st.integers(0, 4 if depth else 12))


class _AllNodes:
    """Every node of the stack, the simulator included, on one memq bus."""

    def __init__(self) -> None:
        from botlab.config import default_config
        from botlab.planning.motion_planner_node import MotionPlannerNode
        from botlab.sim.sim_node import SimNode

        cfg = default_config().replace(slam={"num_particles": 50})
        self.sim = SimNode(cfg, "square")
        self.slam = SlamNode(cfg, mode="full")
        self.controller = MotionControllerNode(cfg)
        self.nodes = [self.sim, self.slam, self.controller, ExplorationNode(cfg), MotionPlannerNode(cfg)]
        self.runner = LockstepRunner(self.nodes)

    def check(self) -> None:
        assert all(map(math.isfinite, self.sim.sim.pose))
        assert all(map(math.isfinite, self.controller.last_command))
        assert all(map(math.isfinite, self.sim.firmware.velocity.command))
        if self.slam.slam.filter is not None:
            assert all(map(math.isfinite, self.slam.slam.filter.estimate.pose))


def test_fuzz_node_message_handlers():
    """Structured messages of every channel's type, fields drawn over their whole range, into
    every node's handlers through the bus: nothing raises, nothing goes non-finite."""
    stack = _AllNodes()
    channel = st.sampled_from(sorted(CHANNEL_TYPES))

    def encodable(case):
        ch, _ = case
        return ch

    def target(case) -> None:
        ch, msg, utime_now, step = case
        if utime_now and hasattr(msg, "utime"):
            msg.utime = stack.runner.utime  # stamped now: past the clock check, into the handler
        try:
            data = msg.encode()
        except (struct.error, OverflowError, ValueError):
            return  # not encodable: no sender could put it on the bus
        stack.runner.bus.publish(ch, data)
        stack.runner.run_for(step / 1000.0)
        stack.check()

    import struct

    case = channel.flatmap(lambda ch: st.tuples(st.just(ch), _message(CHANNEL_TYPES[ch]), st.booleans(),
                                                st.integers(0, 40)))
    fuzz("node_handlers", case, target)
