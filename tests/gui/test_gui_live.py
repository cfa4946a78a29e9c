"""``botlab gui`` on a live bus: the simulated MBot in another process over udpm (ttl=0); the
GUI shows its poses and its teleop commands drive it."""

from __future__ import annotations

import asyncio
import json
import subprocess
import sys
import time

import aiohttp

from botlab.config import default_config
from botlab.gui.protocol import decode_frame
from botlab.gui.server import start_in_thread
from botlab.messages import channels

# A group port of its own, so that other udpm tests on this machine do not cross.
URL = "udpm://239.255.76.67:7683?ttl=0"


def test_live_gui_watches_and_drives_a_robot_in_another_process():
    sim = subprocess.Popen([sys.executable, "-m", "botlab", "--set", "sim.world=square", "node", "sim",
                            "--url", URL, "--duration", "30"], stderr=subprocess.PIPE)
    gui = start_in_thread(default_config(), url=URL, port=0)
    try:
        async def go():
            async with aiohttp.ClientSession() as s, \
                    s.ws_connect(f"ws://127.0.0.1:{gui.server.port}/ws") as ws:
                hello = json.loads((await ws.receive(timeout=10)).data)

                async def pose(after_utime=0):
                    """The first TRUE_POSE the GUI shows stamped after ``after_utime``."""
                    deadline = time.monotonic() + 20
                    while time.monotonic() < deadline:
                        m = await ws.receive(timeout=20)
                        if m.type == aiohttp.WSMsgType.BINARY:
                            p = decode_frame(m.data)[0]["poses"].get(channels.TRUE_POSE)
                            if p and p[0] > after_utime:
                                return p
                    raise AssertionError("no TRUE_POSE from the simulated robot")

                before = await pose()
                for _ in range(15):  # 1.5 s forward at 0.2 m/s, repeated as a held key does
                    await ws.send_str(json.dumps({"type": "drive", "forward": 1, "turn": 0,
                                                  "speed": 0.2, "trim": 0}))
                    await asyncio.sleep(0.1)
                await ws.send_str(json.dumps({"type": "stop"}))
                return hello, before, await pose(before[0] + 2_000_000)

        hello, before, after = asyncio.run(go())
    finally:
        gui.stop()
        sim.terminate()
        sim.wait(timeout=10)
    assert hello["mode"] == "live"
    assert after[1] - before[1] > 0.1, (before, after)  # it drove forward (+x at the start)
