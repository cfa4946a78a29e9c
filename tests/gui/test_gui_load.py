"""Five browsers watching a live simulation (moving robot, SLAM with 1000 particles, 10 Hz
frames) for 60 s each keep at least 9 updates a second."""

from __future__ import annotations

import os
import time

import numpy as np
import pytest

from botlab.config import default_config
from botlab.control.motion_controller_node import MotionControllerNode
from botlab.messages import channels, path_message
from botlab.runtime.node import Node
from botlab.sim.sim_node import SimNode
from botlab.sim.worlds import load_world
from botlab.slam.slam_node import SlamNode
from gui_helpers import new_page, screenshot, serve

# Five browsers and a simulation for a minute measure the machine as much as botlab: run it on
# purpose (BOTLAB_LOAD_TEST=1), not in every test run on a shared machine.
pytestmark = [pytest.mark.browser, pytest.mark.slow,
              pytest.mark.skipif(not os.environ.get("BOTLAB_LOAD_TEST"),
                                 reason="load test: set BOTLAB_LOAD_TEST=1 to run it")]
BROWSERS = 5
WATCH_S = 60.0
MIN_RATE = 9.0


class TourDriver(Node):
    """Sends the world's tour to the motion controller again and again."""

    def __init__(self, tour, period_s: float = 20.0) -> None:
        super().__init__()
        self.path = path_message(np.array([(x, y, 0.0) for x, y in tour]))
        self.every(period_s, self.send)

    def start(self, utime: int) -> None:
        self.call_at(utime + 500_000, self.send)

    def send(self, utime: int) -> None:
        self.path.utime = utime
        self.publish(channels.CONTROLLER_PATH, self.path)


def test_five_browsers_keep_nine_updates_a_second(playwright_chromium):
    config = default_config()
    world = load_world("square")
    lg = serve([SimNode(config, world=world), SlamNode(config), MotionControllerNode(config),
                TourDriver(world.tour)], config)
    try:
        pages = []
        for _ in range(BROWSERS):
            page = new_page(playwright_chromium(), {"width": 1000, "height": 700})
            page.goto(lg.gui.url)
            pages.append(page)
        for page in pages:
            page.wait_for_function("botgui.ready && botgui.frames > 10", timeout=30_000)
        assert lg.gui.client_count() == BROWSERS
        # Each page counts its own frames on its own clock (Playwright's latency stays out).
        for page in pages:
            page.evaluate("window.__load = [botgui.frames, performance.now()]")
        sent0 = sorted(c.frames for c in lg.gui.server.clients)
        time.sleep(WATCH_S)
        sent = [b - a for a, b in zip(sent0, sorted(c.frames for c in lg.gui.server.clients))]
        rates = [page.evaluate("(botgui.frames - __load[0]) / ((performance.now() - __load[1]) / 1000)")
                 for page in pages]
        particles = pages[0].evaluate("botgui.state.particles ? botgui.state.particles.length / 4 : 0")
        screenshot(pages[0], "load")
    finally:
        lg.stop()
    print(f"updates/s per browser over {WATCH_S:.0f} s: {', '.join(f'{r:.2f}' for r in rates)}; "
          f"frames sent (server side): {sent}; sim pacing {lg.paced.stats}")
    assert particles == config.slam.num_particles
    assert min(rates) >= MIN_RATE, rates
