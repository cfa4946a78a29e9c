"""``botlab foxglove`` on a live bus: the simulated MBot and SLAM in their own processes over
udpm (ttl=0), and a Foxglove WebSocket client speaking the protocol's own messages
(``subscribe`` after ``advertise``) over a real socket, which receives the map, a scan and poses
and decodes them from protobuf with the schemas the server advertised."""

from __future__ import annotations

import asyncio
import base64
import json
import math
import re
import struct
import subprocess
import sys
from pathlib import Path

import pytest

aiohttp = pytest.importorskip("aiohttp")
pytest.importorskip("foxglove")

# A group port of its own, so that other udpm tests on this machine do not cross.
URL = "udpm://239.255.76.67:7691?ttl=0"
WANTED = {"/SLAM_MAP": "foxglove.Grid", "/LIDAR": "foxglove.LaserScan",
          "/SLAM_POSE": "foxglove.PoseInFrame", "/tf": "foxglove.FrameTransform"}


# ----- protobuf, the wire format (enough of it to read what the server sends) -----------------

def _varint(buf: bytes, i: int) -> tuple[int, int]:
    shift = value = 0
    while True:
        b = buf[i]
        i += 1
        value |= (b & 0x7F) << shift
        if b < 0x80:
            return value, i
        shift += 7


def wire_fields(buf: bytes) -> list[tuple[int, int, object]]:
    """(field number, wire type, value) of each field of one protobuf message."""
    out, i = [], 0
    while i < len(buf):
        key, i = _varint(buf, i)
        num, wt = key >> 3, key & 7
        if wt == 0:
            val, i = _varint(buf, i)
        elif wt == 1:
            val, i = buf[i:i + 8], i + 8
        elif wt == 2:
            n, i = _varint(buf, i)
            val, i = buf[i:i + n], i + n
        elif wt == 5:
            val, i = buf[i:i + 4], i + 4
        else:
            raise ValueError(f"wire type {wt}")
        out.append((num, wt, val))
    return out


def message_schemas(fds: bytes) -> dict[str, dict[str, tuple[int, int, str]]]:
    """From a FileDescriptorSet: message name -> field name -> (number, type, type_name)."""
    schemas = {}
    for _, _, file_ in wire_fields(fds):  # FileDescriptorSet.file = 1
        package = next((v.decode() for n, _, v in wire_fields(file_) if n == 2), "")
        for n2, _, msg in wire_fields(file_):
            if n2 != 4:  # FileDescriptorProto.message_type = 4
                continue
            fields, name = {}, ""
            for n3, _, v in wire_fields(msg):
                if n3 == 1:
                    name = v.decode()
                elif n3 == 2:  # DescriptorProto.field: name 1, number 3, type 5, type_name 6
                    f = {n: v for n, _, v in wire_fields(v)}
                    fields[f[1].decode()] = (f[3], f[5], f.get(6, b"").decode().lstrip("."))
            schemas[f"{package}.{name}"] = fields
    return schemas


# FieldDescriptorProto types read from fixed-size bytes: (struct code, size).
_FIXED = {1: ("d", 8), 2: ("f", 4), 6: ("Q", 8), 7: ("I", 4)}


def decode(schemas, type_name: str, buf: bytes) -> dict:
    """A protobuf message as a dict by field name (nested messages, doubles, packed doubles)."""
    fields = schemas[type_name]
    by_num = {num: (name, typ, sub) for name, (num, typ, sub) in fields.items()}
    out: dict = {}
    for num, wt, val in wire_fields(buf):
        if num not in by_num:
            continue
        name, typ, sub = by_num[num]
        if typ == 11:  # a message
            v = decode(schemas, sub, val)
            out.setdefault(name, []).append(v)
            continue
        if typ in _FIXED:  # double, float, fixed32, fixed64: packed when repeated
            code, size = _FIXED[typ]
            v = list(struct.unpack(f"<{len(val) // size}{code}", val)) if wt == 2 else struct.unpack(f"<{code}", val)[0]
        elif typ == 9:
            v = val.decode()
        else:
            v = val
        if isinstance(v, list):
            out.setdefault(name, []).extend(v)
        else:
            out[name] = v
    return {k: (v[0] if isinstance(v, list) and fields[k][1] == 11 and len(v) == 1 and k not in ("poses",)
                else v) for k, v in out.items()}


# ----- the test ------------------------------------------------------------------------------------

def _start(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "botlab", "--set", "sim.world=square", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


async def _receive(port: int, timeout: float = 60.0) -> tuple[str, dict, dict]:
    """Connect, subscribe to WANTED as they are advertised, and return the first message of
    each, decoded."""
    async with aiohttp.ClientSession() as s, \
            s.ws_connect(f"ws://127.0.0.1:{port}", protocols=("foxglove.sdk.v1", "foxglove.websocket.v1")) as ws:
        channels: dict[int, dict] = {}
        subscribed: dict[int, dict] = {}
        got: dict[str, dict] = {}
        info = None
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout
        while len(got) < len(WANTED):
            msg = await ws.receive(timeout=max(0.1, deadline - loop.time()))
            if msg.type == aiohttp.WSMsgType.TEXT:
                op = json.loads(msg.data)
                if op["op"] == "serverInfo":
                    info = op
                elif op["op"] == "advertise":
                    new = [c for c in op["channels"] if c["topic"] in WANTED and c["id"] not in channels]
                    for c in new:
                        channels[c["id"]] = c
                    subs = [{"id": 100 + c["id"], "channelId": c["id"]} for c in new]
                    for sub in subs:
                        subscribed[sub["id"]] = channels[sub["channelId"]]
                    if subs:
                        await ws.send_str(json.dumps({"op": "subscribe", "subscriptions": subs}))
                elif op["op"] == "status" and re.search(r"unknown channel", op.get("message", ""), re.I):
                    # A channel advertised while it is being created can be refused for a
                    # moment: ask again, as a viewer does.
                    cid = int(re.search(r"(\d+)\s*$", op["message"]).group(1))
                    await asyncio.sleep(0.2)
                    await ws.send_str(json.dumps({"op": "subscribe",
                                                  "subscriptions": [{"id": 100 + cid, "channelId": cid}]}))
            elif msg.type == aiohttp.WSMsgType.BINARY:
                opcode, sub_id, log_ns = struct.unpack_from("<BIQ", msg.data)
                assert opcode == 1  # message data
                c = subscribed[sub_id]
                if c["topic"] in got:
                    continue
                assert c["encoding"] == "protobuf" and c["schemaName"] == WANTED[c["topic"]]
                schemas = message_schemas(base64.b64decode(c["schema"]))
                got[c["topic"]] = decode(schemas, c["schemaName"], msg.data[13:]) | {"log_ns": log_ns}
            else:
                raise AssertionError(f"connection ended: {msg}")
        await ws.send_str(json.dumps({"op": "unsubscribe", "subscriptionIds": list(subscribed)}))
        return ws.protocol, info, got


@pytest.mark.slow
def test_foxglove_serves_map_scan_and_poses_of_a_live_simulation():
    procs = [_start("node", "sim", "--url", URL, "--duration", "90"),
             _start("node", "slam", "--url", URL, "--duration", "90")]
    fox = _start("foxglove", "--url", URL, "--port", "0", "--duration", "90", "--json")
    procs.append(fox)
    try:
        text = ""
        while not text.rstrip().endswith("}"):  # --json: one object, maybe over several lines
            line = fox.stdout.readline()
            assert line, fox.stderr.read()
            text += line
        served = json.loads(text)
        port = int(served["url"].rsplit(":", 1)[1])
        assert served["url"].startswith("ws://127.0.0.1:")  # loopback by default
        protocol, info, got = asyncio.run(_receive(port))
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            p.wait(timeout=20)
    assert protocol in ("foxglove.sdk.v1", "foxglove.websocket.v1") and info["name"] == "botlab"
    grid = got["/SLAM_MAP"]
    assert grid["frame_id"] == "map" and grid["column_count"] > 10
    cell = grid["cell_size"]
    assert math.isclose(cell["x"], 0.05, rel_tol=1e-6) and math.isclose(cell["y"], 0.05, rel_tol=1e-6)
    rows = len(grid["data"]) // grid["row_stride"]
    assert rows * grid["row_stride"] == len(grid["data"]) and rows > 10
    scan = got["/LIDAR"]
    assert scan["frame_id"] == "base_link"
    ranges = [r for r in scan["ranges"] if math.isfinite(r)]
    # The square world: a 2.5 m room; the robot sees walls all round.
    assert len(ranges) > 100 and 0.1 < min(ranges) and max(ranges) < 4.0
    pose = got["/SLAM_POSE"]
    assert pose["frame_id"] == "map"
    p = pose["pose"]["position"]
    assert math.hypot(p.get("x", 0.0), p.get("y", 0.0)) < 0.5  # near its start, (0, 0)
    tf = got["/tf"]
    assert tf["parent_frame_id"] == "map" and tf["child_frame_id"] == "base_link"


@pytest.mark.slow
def test_sim_with_foxglove_serves_its_own_simulation():
    sim = _start("sim", "--drive", "tour", "--foxglove", "--foxglove-port", "0", "--duration", "60")
    try:
        line = ""
        while "Foxglove at" not in line:
            line = sim.stderr.readline()
            assert line, "sim ended before serving"
        url = line.split("Foxglove at ")[1].split()[0]
        assert url.startswith("ws://127.0.0.1:")
        _protocol, _info, got = asyncio.run(_receive(int(url.rsplit(":", 1)[1])))
    finally:
        sim.terminate()
        sim.wait(timeout=20)
    assert got["/SLAM_MAP"]["column_count"] > 10 and len(got["/LIDAR"]["ranges"]) > 100
    assert got["/SLAM_POSE"]["frame_id"] == "map"


def test_foxglove_plays_a_log(tmp_path):
    """``--log``: a recorded run, played at 4x its pace, reaches a client as it plays."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "gui"))
    from gui_fake_robot import FakeRobot

    from botlab.runtime.lockstep import LockstepRunner
    from botlab.runtime.recorder import LogRecorder

    log = tmp_path / "run.log"
    runner = LockstepRunner([FakeRobot(pose=(0.0, -1.0, 0.0), num_particles=100), LogRecorder(log)])
    runner.run_for(20.0)
    runner.stop()
    fox = _start("foxglove", "--log", str(log), "--speed", "4", "--port", "0", "--duration", "30", "--json")
    try:
        text = ""
        while not text.rstrip().endswith("}"):
            line = fox.stdout.readline()
            assert line, fox.stderr.read()
            text += line
        _protocol, _info, got = asyncio.run(_receive(int(json.loads(text)["url"].rsplit(":", 1)[1]), 30))
    finally:
        fox.terminate()
        fox.wait(timeout=20)
    assert got["/SLAM_MAP"]["column_count"] == 100  # the fake robot's 5 m room at 0.05 m
    assert got["/SLAM_POSE"]["pose"]["position"]["y"] == pytest.approx(-1.0, abs=0.05)
    assert got["/tf"]["child_frame_id"] == "base_link"
