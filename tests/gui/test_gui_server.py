"""The GUI server without a browser: frames, requests, validation, tokens, several clients."""

from __future__ import annotations

import asyncio
import json
import logging
import time

import aiohttp
import pytest

import mbot_lcm_msgs as msgs
from botlab.config import default_config
from botlab.gui.protocol import decode_frame
from botlab.gui.server import GuiServer, start_in_thread
from botlab.gui.hub import Hub
from botlab.messages import channels
from botlab.runtime.node import Node
from gui_fake_robot import FakeRobot


class Listener(Node):
    """Keeps every message on the channels it is given."""

    def __init__(self, *chans: str) -> None:
        super().__init__()
        self.got: dict[str, list] = {ch: [] for ch in chans}
        for ch in chans:
            self.subscribe(ch, _TYPES[ch], self.got[ch].append)


_TYPES = {channels.MBOT_MOTOR_COMMAND: msgs.mbot_motor_command_t,
          channels.CONTROLLER_PATH: msgs.robot_path_t,
          channels.EXPLORATION_COMMAND: msgs.exploration_command_t,
          channels.BOTGUI_GOAL: msgs.pose_xyt_t}


def ws_url(gui, token=None):
    url = f"ws://127.0.0.1:{gui.server.port}/ws"
    return url + (f"?token={token}" if token else "")


async def next_frames(ws, n_frames, timeout=10.0):
    """The next ``n_frames`` frames (text messages in between are skipped)."""
    frames = []
    while len(frames) < n_frames:
        msg = await ws.receive(timeout=timeout)
        if msg.type == aiohttp.WSMsgType.BINARY:
            frames.append(decode_frame(msg.data))
    return frames


async def hello_and_frames(ws, n_frames, timeout=10.0):
    hello = json.loads((await ws.receive(timeout=timeout)).data)
    return hello, await next_frames(ws, n_frames, timeout)


async def request(ws, obj, timeout=10.0):
    """Send ``obj`` and return the reply to it (frames in between are skipped)."""
    await ws.send_str(json.dumps(obj))
    while True:
        msg = await ws.receive(timeout=timeout)
        if msg.type == aiohttp.WSMsgType.TEXT:
            data = json.loads(msg.data)
            if data.get("type") == "reply" and data.get("id") == obj.get("id"):
                return data
        elif msg.type in (aiohttp.WSMsgType.CLOSE, aiohttp.WSMsgType.CLOSED, aiohttp.WSMsgType.ERROR):
            return None


def run(coro):
    return asyncio.run(coro)


def test_page_and_frames(live_gui):
    lg = live_gui([FakeRobot(num_particles=1200)])

    async def go():
        async with aiohttp.ClientSession() as s:
            async with s.get(lg.gui.url) as r:
                assert r.status == 200 and "<canvas" in await r.text()
            for f in ("gui.js", "gui.css"):
                async with s.get(lg.gui.url + "static/" + f) as r:
                    assert r.status == 200
            async with s.ws_connect(ws_url(lg.gui)) as ws:
                hello, frames = await hello_and_frames(ws, 15)
                # the distance layer only once the page draws it
                reply = await request(ws, {"type": "layers", "id": 1, "distance": True})
                shown = await next_frames(ws, 3)
        return hello, frames, reply, shown

    hello, frames, reply, shown = run(go())
    assert hello["mode"] == "sim" and hello["can_drive"] is True
    layers = {name for h, _ in frames for name in h["layers"]}
    assert {"map", "lidar", "particles"} <= layers and "distance" not in layers
    assert reply["ok"] and "distance" in shown[0][0]["layers"]
    assert shown[0][1]["distance.distance"].size == shown[0][0]["layers"]["distance"]["width"] * \
        shown[0][0]["layers"]["distance"]["height"]
    last_particles = [b["particles.particles"] for h, b in frames if "particles" in h["layers"]][-1]
    assert len(last_particles) == 1200 * 4
    assert set(frames[-1][0]["poses"]) == {channels.TRUE_POSE, channels.ODOMETRY, channels.SLAM_POSE}


def test_requests_reach_the_bus(live_gui):
    listener = Listener(*_TYPES)
    lg = live_gui([FakeRobot(), listener])

    async def go():
        async with aiohttp.ClientSession() as s, s.ws_connect(ws_url(lg.gui)) as ws:
            await hello_and_frames(ws, 12)  # a map and poses have arrived
            drive = await request(ws, {"type": "drive", "id": 1, "forward": 1, "turn": 0,
                                       "speed": 0.2, "trim": 0})
            goal = await request(ws, {"type": "goal", "id": 2, "x": 1.0, "y": -1.2})
            odom = await request(ws, {"type": "odometry_goal", "id": 3, "x": 0.5, "y": -0.5})
            explore = await request(ws, {"type": "exploration", "id": 4, "command": "start"})
            stop = await request(ws, {"type": "stop", "id": 5})
            return drive, goal, odom, explore, stop

    drive, goal, odom, explore, stop = run(go())
    assert drive["ok"] and drive["trans_v"] == pytest.approx(0.2)
    assert goal["ok"] and goal["source"] == channels.SLAM_POSE, goal
    assert goal["path"][-1][:2] == pytest.approx([1.0, -1.2], abs=1e-6)
    assert odom["ok"] and len(odom["path"]) == 2
    assert explore["ok"] and stop["ok"]
    time.sleep(0.3)  # the bridge publishes every 20 ms of simulated time
    got = listener.got
    assert [m.trans_v for m in got[channels.MBOT_MOTOR_COMMAND]][:1] == pytest.approx([0.2])
    assert got[channels.MBOT_MOTOR_COMMAND][-1].trans_v == 0.0
    lengths = [m.path_length for m in got[channels.CONTROLLER_PATH]]
    assert lengths == [len(goal["path"]), 2, 0]
    assert [m.command for m in got[channels.EXPLORATION_COMMAND]] == [msgs.exploration_command_t.START]
    assert got[channels.MBOT_MOTOR_COMMAND][0].utime > 0  # stamped with the simulated clock


def test_save_map_stays_in_its_folder(live_gui, tmp_path):
    lg = live_gui([FakeRobot()], save_dir=tmp_path / "maps")

    async def go():
        async with aiohttp.ClientSession() as s, s.ws_connect(ws_url(lg.gui)) as ws:
            await hello_and_frames(ws, 12)
            ok = await request(ws, {"type": "save_map", "id": 1, "name": "room"})
            bad = await request(ws, {"type": "save_map", "id": 2, "name": "../../evil.map"})
            return ok, bad

    ok, bad = run(go())
    assert ok["ok"] and (tmp_path / "maps" / "room.map").is_file()
    assert not bad["ok"] and "letters" in bad["message"]
    assert sorted(p.name for p in tmp_path.rglob("*.map")) == ["room.map"]


def test_bad_messages_are_refused_and_logged(live_gui, caplog):
    config = default_config().replace(gui={"max_message_bytes": 1000})
    lg = live_gui([FakeRobot()], config=config)

    async def go():
        async with aiohttp.ClientSession() as s:
            async with s.ws_connect(ws_url(lg.gui)) as ws:
                await hello_and_frames(ws, 2)
                for junk in ("{", "[]", '{"type": "goal", "x": "a", "y": 0}', '{"type": "nope"}',
                             json.dumps({"type": "save_map", "name": "x" * 2000})):
                    await ws.send_str(junk)
                await ws.send_bytes(b"\x00\x01")
                refusals = []
                while len(refusals) < 6:
                    m = await ws.receive(timeout=5)
                    assert m.type in (aiohttp.WSMsgType.TEXT, aiohttp.WSMsgType.BINARY), m
                    if m.type == aiohttp.WSMsgType.TEXT:
                        refusals.append(json.loads(m.data))
                # Still served after all that: a good request is answered.
                good = await request(ws, {"type": "stop", "id": 9})
            # Far over the limit: the connection is closed, the server lives on.
            async with s.ws_connect(ws_url(lg.gui)) as ws:
                await ws.send_str("x" * 10_000)
                while True:
                    m = await ws.receive(timeout=5)
                    if m.type in (aiohttp.WSMsgType.CLOSE, aiohttp.WSMsgType.CLOSED, aiohttp.WSMsgType.ERROR):
                        break
            async with s.ws_connect(ws_url(lg.gui)) as ws:
                _, frames = await hello_and_frames(ws, 2)
        return good, refusals, frames

    with caplog.at_level(logging.WARNING, logger="botlab.gui"):
        good, refusals, frames = run(go())
    assert good["ok"] and len(frames) == 2
    assert not any(r["ok"] for r in refusals)
    refused = [r for r in caplog.records if "refused a message" in r.getMessage()]
    assert len(refused) >= 5
    assert any("over the limit" in r.getMessage() for r in refused)
    assert lg.gui.server.refused_total >= 6


def test_token_and_origin(tmp_path):
    config = default_config()
    assert GuiServer(config, Hub(config), "live", host="0.0.0.0").token  # any other address
    assert GuiServer(config, Hub(config), "live", host="127.0.0.1").token is None
    gui = start_in_thread(config, log_path=_tiny_log(tmp_path), host="0.0.0.0", port=0)
    try:
        base = f"http://127.0.0.1:{gui.server.port}/"

        async def go():
            # A jar that keeps cookies of an IP address, as browsers do.
            async with aiohttp.ClientSession(cookie_jar=aiohttp.CookieJar(unsafe=True)) as s:
                async with s.get(base) as r:
                    denied = r.status
                async with s.get(base + "?token=wrong") as r:
                    wrong = r.status
                async with s.get(base + f"?token={gui.token}") as r:
                    allowed = r.status
                async with s.get(base + "static/gui.js") as r:  # the cookie set by the page
                    static = r.status
                async with aiohttp.ClientSession() as fresh:
                    with pytest.raises(aiohttp.WSServerHandshakeError) as no_token:
                        await fresh.ws_connect(f"ws://127.0.0.1:{gui.server.port}/ws")
                    with pytest.raises(aiohttp.WSServerHandshakeError) as cross:
                        await fresh.ws_connect(f"ws://127.0.0.1:{gui.server.port}/ws?token={gui.token}",
                                               origin="http://evil.example")
                    async with fresh.ws_connect(f"ws://127.0.0.1:{gui.server.port}/ws?token={gui.token}") as ws:
                        hello = json.loads((await ws.receive(timeout=5)).data)
                return denied, wrong, allowed, static, no_token.value.status, cross.value.status, hello

        denied, wrong, allowed, static, no_token, cross, hello = run(go())
    finally:
        gui.stop()
    assert (denied, wrong, allowed, static, no_token, cross) == (403, 403, 200, 200, 403, 403)
    assert hello["mode"] == "replay" and hello["can_drive"] is False


def test_browsers_come_and_go(live_gui):
    lg = live_gui([FakeRobot()])

    async def go():
        async with aiohttp.ClientSession() as s:
            stayer = await s.ws_connect(ws_url(lg.gui))
            await hello_and_frames(stayer, 2)
            for _ in range(5):  # browsers that vanish without a goodbye
                ws = await s.ws_connect(ws_url(lg.gui))
                await hello_and_frames(ws, 1)
                ws._response.connection.transport.abort()
            for _ in range(50):
                if lg.gui.client_count() == 1:
                    break
                await asyncio.sleep(0.1)
            count = lg.gui.client_count()
            _, frames = await hello_and_frames_only(stayer, 5)
            await stayer.close()
            return count, frames

    count, frames = run(go())
    assert count == 1 and len(frames) == 5


async def hello_and_frames_only(ws, n):
    frames = []
    while len(frames) < n:
        msg = await ws.receive(timeout=10)
        if msg.type == aiohttp.WSMsgType.BINARY:
            frames.append(decode_frame(msg.data))
    return None, frames


def _tiny_log(tmp_path):
    from botlab.messages import pose_msg
    from botlab.runtime.lcmlog import LogWriter
    path = tmp_path / "tiny.log"
    with LogWriter(path) as w:
        for i in range(20):
            w.write(channels.TRUE_POSE, pose_msg(i * 100_000, i * 0.1, 0, 0).encode(), i * 100_000)
    return path


def test_dns_rebinding_host_and_foreign_origin_are_refused_on_loopback(live_gui, caplog):
    """A page on evil.example whose name is re-bound to 127.0.0.1 reaches the server with
    Host = Origin = evil.example:PORT: refused, on the page and on the WebSocket."""
    lg = live_gui([FakeRobot()])
    port = lg.gui.server.port
    base, ws = f"http://127.0.0.1:{port}/", f"ws://127.0.0.1:{port}/ws"
    evil = f"evil.example:{port}"

    async def go():
        out = {}
        async with aiohttp.ClientSession() as s:
            async with s.get(base, headers={"Host": evil}) as r:
                out["page_rebound"] = r.status
            async with s.get(base + "static/gui.js", headers={"Host": evil}) as r:
                out["static_rebound"] = r.status
            async with s.get(base) as r:
                out["page"] = r.status
                out["headers"] = dict(r.headers)
            async with s.get(base, headers={"Host": f"localhost:{port}"}) as r:
                out["localhost"] = r.status
            for name, kw in {"ws_rebound": {"headers": {"Host": evil}, "origin": f"http://{evil}"},
                             "ws_foreign_origin": {"origin": "http://evil.example"},
                             "ws_null_origin": {"origin": "null"},
                             "ws_other_port": {"origin": f"http://127.0.0.1:{port + 1}"}}.items():
                try:
                    async with s.ws_connect(ws, **kw):
                        out[name] = 101
                except aiohttp.WSServerHandshakeError as exc:
                    out[name] = exc.status
            async with s.ws_connect(ws, origin=f"http://127.0.0.1:{port}") as conn:
                out["ws_same_origin"] = json.loads((await conn.receive(timeout=5)).data)["type"]
        return out

    with caplog.at_level(logging.WARNING, logger="botlab.gui"):
        out = run(go())
    assert out["page_rebound"] == out["static_rebound"] == 403
    assert out["ws_rebound"] == out["ws_foreign_origin"] == out["ws_null_origin"] == out["ws_other_port"] == 403
    assert out["page"] == out["localhost"] == 200 and out["ws_same_origin"] == "hello"
    h = out["headers"]
    assert "frame-ancestors 'none'" in h["Content-Security-Policy"] and h["X-Frame-Options"] == "DENY"
    assert any("evil.example" in r.getMessage() for r in caplog.records)


def test_host_rules():
    from botlab.gui.server import host_allowed
    names = {"robot", "robot.local"}
    for host in ("127.0.0.1:8000", "localhost:8000", "[::1]:8000", "127.0.0.2", "LOCALHOST"):
        assert host_allowed(host, "127.0.0.1", names), host
    for host in ("evil.example:8000", "robot:8000", "192.168.1.5:8000", "", "[::1"):
        assert not host_allowed(host, "127.0.0.1", names), host
    # Served on all addresses (with a token): addresses and this machine's names, not others.
    for host in ("192.168.1.5:8000", "[fe80::1]:8000", "robot.local:8000", "localhost"):
        assert host_allowed(host, "0.0.0.0", names), host
    assert not host_allowed("evil.example:8000", "0.0.0.0", names)


def test_deeply_nested_and_oversized_messages_answer_a_protocol_error(live_gui, caplog):
    lg = live_gui([FakeRobot()])
    deep = '{"type":' + "[" * 20_000 + "]" * 20_000 + "}"  # 40 KB, under the 64 KB limit
    big = json.dumps({"type": "stop", "pad": "x" * 70_000})  # over the limit, under 4x

    async def go():
        async with aiohttp.ClientSession() as s, s.ws_connect(ws_url(lg.gui)) as ws:
            await hello_and_frames(ws, 1)
            replies = []
            for junk in (deep, big):
                await ws.send_str(junk)
                while True:
                    m = await ws.receive(timeout=10)
                    assert m.type in (aiohttp.WSMsgType.TEXT, aiohttp.WSMsgType.BINARY), m
                    if m.type == aiohttp.WSMsgType.TEXT:
                        replies.append(json.loads(m.data))
                        break
            return replies, await request(ws, {"type": "stop", "id": 3})

    with caplog.at_level(logging.DEBUG, logger="botlab.gui"):
        (nested, oversized), good = run(go())
    assert not nested["ok"] and "nested 20001 deep" in nested["message"]
    assert not oversized["ok"] and "over the limit" in oversized["message"]
    assert good["ok"]  # the connection was kept
    assert not [r for r in caplog.records if r.exc_info or r.levelno >= logging.ERROR]


def test_token_url_names_the_machine_not_the_any_address(tmp_path):
    from botlab.gui.server import public_address
    gui = start_in_thread(default_config(), log_path=_tiny_log(tmp_path), host="0.0.0.0", port=0)
    try:
        host = gui.url.split("//")[1].split(":")[0]
        assert host != "0.0.0.0" and host == public_address("0.0.0.0") and f"?token={gui.token}" in gui.url
    finally:
        gui.stop()
    assert public_address("192.168.7.7") == "192.168.7.7"
