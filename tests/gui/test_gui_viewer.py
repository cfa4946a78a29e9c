"""botgui as a viewer, in Chromium: replay state shared by every page, plots with axes refilled
after a jump, fit-to-data on the lab's real log (no map on its bus), the exploration list and
buttons, click-to-drive from inside the clearance, the small-window layout, and the page under
its own Content-Security-Policy. Screenshots go to artifacts/gui/."""

from __future__ import annotations

import math
import re
import time
from pathlib import Path

import pytest

import mbot_lcm_msgs as msgs
from botlab.config import default_config
from botlab.control.motion_controller_node import MotionControllerNode
from botlab.gui.server import start_in_thread
from botlab.messages import channels
from botlab.planning.astar import Planner
from botlab.runtime.lockstep import LockstepRunner
from botlab.runtime.node import Node
from botlab.runtime.recorder import LogRecorder
from gui_fake_robot import FakeRobot, room_grid
from gui_helpers import canvas_changes, new_page, screenshot, wait_for

pytestmark = pytest.mark.browser
VIEWPORT = {"width": 1280, "height": 860}
SMALL = {"width": 900, "height": 650}
LAB_LOG = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "botlab" / "logs" / "maebot_convex.log"


def open_page(browser, url, viewport=VIEWPORT, csp=False):
    page = new_page(browser, viewport, csp)
    errors = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.goto(url)
    wait_for(lambda: page.evaluate("!!(window.botgui && botgui.ready && botgui.frames >= 1)"), 20, "a frame")
    return page, errors


class Circler(Node):
    """Drives in a circle with a pause every 10 s (a gap in the commands)."""

    def __init__(self) -> None:
        super().__init__()
        self.every(0.05, self.tick)

    def tick(self, utime: int) -> None:
        if (utime // 1_000_000) % 10 >= 8:
            return
        m = msgs.mbot_motor_command_t()
        m.utime, m.trans_v, m.angular_v = utime, 0.2, 0.4
        self.publish(channels.MBOT_MOTOR_COMMAND, m)


@pytest.fixture(scope="module")
def circle_log(tmp_path_factory):
    """30 s of the fake robot circling, with commands, wheel speeds and particles."""
    path = tmp_path_factory.mktemp("viewer") / "circle.log"
    runner = LockstepRunner([FakeRobot(pose=(0.0, -1.0, 0.0), num_particles=200), Circler(), LogRecorder(path)])
    runner.run_for(30.0)
    runner.stop()
    return path


def test_a_page_opened_during_a_4x_replay_shows_4x(circle_log, playwright_chromium):
    browser = playwright_chromium()
    gui = start_in_thread(default_config(), log_path=circle_log, port=0)
    try:
        first, errors = open_page(browser, gui.url)
        first.select_option("#replay-speed", "4")
        first.click("#replay-play")
        wait_for(lambda: gui.server.replay.playing and gui.server.replay.speed == 4.0, 5, "4x playing")
        second, errors2 = open_page(browser, gui.url)  # opened while it plays at 4x
        state = second.evaluate("botgui.state.replay")
        assert state["speed"] == 4.0 and state["playing"]
        assert second.eval_on_selector("#replay-speed", "e => e.value") == "4"
        assert "4.0x" in second.inner_text("#status-time") or "4x" in second.inner_text("#status-time")
        assert second.inner_text("#replay-play") == "Pause"
        t0, w0 = second.evaluate("botgui.state.replay.t"), time.monotonic()
        time.sleep(1.0)
        t1, w1 = second.evaluate("botgui.state.replay.t"), time.monotonic()
        rate = (t1 - t0) / (w1 - w0)
        assert 2.5 < rate < 5.5, rate  # log seconds per wall second, as the page sees it
        # The second page changes the speed: the first shows it.
        second.select_option("#replay-speed", "0.5")
        wait_for(lambda: first.eval_on_selector("#replay-speed", "e => e.value") == "0.5", 5, "the first page's 0.5x")
        assert not errors and not errors2, errors + errors2
    finally:
        gui.stop()


def test_plots_have_axes_units_legends_and_refill_after_a_jump(circle_log, playwright_chromium):
    gui = start_in_thread(default_config(), log_path=circle_log, port=0)
    try:
        page, errors = open_page(playwright_chromium(), gui.url)
        page.evaluate("""() => { const s = document.getElementById('replay-time');
            s.value = 19; s.dispatchEvent(new Event('input')); s.dispatchEvent(new Event('change')); }""")
        wait_for(lambda: page.evaluate("Math.abs(botgui.state.replay.t - 19) < 0.05"), 10, "the jump")
        page.wait_for_timeout(400)
        axes = page.evaluate("botgui.plotAxes")
        # Paused, just after the jump: the plots show the 20 s before it, not nothing.
        v, w = axes["plot-v"], axes["plot-w"]
        assert v["unit"] == "m/s" and w["unit"] == "rad/s" and axes["plot-error"]["unit"] == "m"
        for a in (v, w):
            assert not a.get("empty") and a["lines"] == 2, a
            assert a["xticks"] == [0, -5, -10, -15, -20] and len(a["yticks"]) >= 3
            assert a["legend"] == ["cmd", "measured"]
        # The commands pause 2 s in every 10: that gap is kept (one more line segment).
        assert v["segments"] >= 3, v
        assert 0.2 in v["yticks"] or max(v["yticks"]) >= 0.2
        screenshot(page, "plots_after_jump")
        assert not errors, errors
    finally:
        gui.stop()


@pytest.mark.skipif(not LAB_LOG.exists(), reason="the lab's real log is not in ../shared")
def test_the_lab_log_without_a_map_is_fitted_to_its_data(playwright_chromium):
    gui = start_in_thread(default_config(), log_path=LAB_LOG, remap={"RPLIDAR_LASER": channels.LIDAR}, port=0)
    try:
        page, errors = open_page(playwright_chromium(), gui.url)
        page.evaluate("""() => { const s = document.getElementById('replay-time');
            s.value = 40; s.dispatchEvent(new Event('input')); s.dispatchEvent(new Event('change')); }""")
        wait_for(lambda: page.evaluate("Math.abs(botgui.state.replay.t - 40) < 0.05 && !!botgui.state.rays"), 10, "the jump")
        page.wait_for_timeout(500)
        assert page.evaluate("botgui.state.map") is None  # no map on this log's bus

        def extent():
            """The on-screen size of the data: laser returns and the pose trace, px."""
            return page.evaluate("""() => {
                const S = botgui.state, xs = [], ys = [];
                for (let i = 0; i < S.rays.length; i += 4) { const [x, y] = botgui.worldToClient(S.rays[i + 2], S.rays[i + 3]); xs.push(x); ys.push(y); }
                const t = S.traces.SLAM_POSE;
                for (let i = 0; i < t.n; i++) { const [x, y] = botgui.worldToClient(t.pts[2 * i], t.pts[2 * i + 1]); xs.push(x); ys.push(y); }
                const r = document.getElementById('canvas').getBoundingClientRect();
                return {w: Math.max(...xs) - Math.min(...xs), h: Math.max(...ys) - Math.min(...ys),
                        inside: xs.every(x => x >= r.left - 1 && x <= r.right + 1) && ys.every(y => y >= r.top - 1 && y <= r.bottom + 1),
                        cw: r.width, ch: r.height, scale: botgui.view.scale}; }""")

        fitted = extent()
        assert fitted["inside"], fitted
        assert fitted["w"] > 0.6 * fitted["cw"] or fitted["h"] > 0.6 * fitted["ch"], fitted
        # Laser returns are points, in their own colour.
        assert page.evaluate("botgui.state.rays.length / 4") > 100
        screenshot(page, "replay_lab_log")
        # Zoomed far out by hand, "Fit view" brings the data back to the window.
        page.mouse.move(400, 400)
        for _ in range(5):
            page.mouse.wheel(0, 600)
        page.wait_for_timeout(200)
        assert extent()["w"] < 0.3 * fitted["w"]
        page.click("#fit")
        page.wait_for_timeout(200)
        again = extent()
        assert again["w"] > 0.6 * again["cw"] or again["h"] > 0.6 * again["ch"], again
        assert not errors, errors
    finally:
        gui.stop()


class StatusScript(Node):
    """An exploration node's statuses: initializing, exploring, returning home, completed
    (one state every 0.5 s, then completed on)."""

    STEPS = ((0, 0), (1, 0), (2, 0), (3, 1))

    def __init__(self) -> None:
        super().__init__()
        self.every(0.1, self.tick)

    def tick(self, utime: int) -> None:
        i = min(int(utime // 500_000), len(self.STEPS) - 1)
        s = msgs.exploration_status_t()
        s.utime, (s.state, s.status) = utime, self.STEPS[i]
        self.publish(channels.EXPLORATION_STATUS, s)


def test_state_list_after_completion_and_buttons_only_with_an_exploration_node(live_gui, playwright_chromium):
    browser = playwright_chromium()
    alone = live_gui([FakeRobot()])  # no exploration node
    page, errors = open_page(browser, alone.gui.url)
    page.wait_for_timeout(500)
    assert page.is_disabled("#explore-start") and page.is_disabled("#explore-reset")
    assert page.is_visible("#explore-note") and "no exploration node" in page.inner_text("#explore-note")
    explored = live_gui([FakeRobot(), StatusScript()])
    page2, errors2 = open_page(browser, explored.gui.url)
    page2.wait_for_function("document.querySelector('#state-3').className === 's1'", timeout=10_000)
    classes = page2.evaluate("[...document.querySelectorAll('#exploration li')].map(li => li.className)")
    # Completed: every state it passed through complete (green), none left in progress (gold).
    assert classes == ["s1", "s1", "s1", "s1", ""], classes
    assert page2.is_enabled("#explore-start") and not page2.is_visible("#explore-note")
    screenshot(page2, "exploration_completed")
    assert not errors and not errors2, errors + errors2


def test_click_to_drive_from_inside_the_clearance_arrives(live_gui, playwright_chromium):
    """The robot parked diagonally off the pillar's corner: the planner measures 0.071 m to the
    nearest obstacle, inside its clearance, where a plain plan is refused; the click plans from
    the nearest cell out of the clearance and the robot gets there."""
    config = default_config()
    grid = room_grid()
    start = (0.775, 0.275, 0.0)
    planner = Planner.from_config(config)
    planner.set_map(grid)
    refused = planner.plan(start, (-1.0, -1.0))
    assert not refused.found and "0.071 m from the nearest obstacle" in refused.reason, refused.reason
    robot = FakeRobot(grid, pose=start)
    lg = live_gui([robot, MotionControllerNode(config)], config=config)
    page, errors = open_page(playwright_chromium(), lg.gui.url)
    page.wait_for_function("botgui.state.map !== null", timeout=10_000)
    goal = (-1.0, -1.0)
    x, y = page.evaluate(f"botgui.worldToClient({goal[0]}, {goal[1]})")
    page.mouse.click(x, y)
    reply = wait_for(lambda: next((r for r in page.evaluate("botgui.replies") if r.get("path")), None), 20,
                     "the planner's reply")
    assert reply["ok"], reply
    first, second = reply["path"][0], reply["path"][1]
    assert math.dist(first[:2], start[:2]) < 0.01  # from the robot (its SLAM pose), out to the escape cell first
    assert math.dist(second[:2], start[:2]) < config.exploration.start_escape_radius
    wait_for(lambda: math.dist((robot.x, robot.y), goal) < config.motion_controller.goal_tolerance + 0.05,
             60, "the robot at the click")
    screenshot(page, "click_from_clearance")
    assert not errors, errors


def test_small_window_keeps_plots_and_status_bar_in_view(live_gui, playwright_chromium):
    lg = live_gui([FakeRobot()])
    page, errors = open_page(playwright_chromium(), lg.gui.url, SMALL)
    page.locator("#canvas").focus()
    page.keyboard.down("ArrowUp")
    page.wait_for_timeout(1200)
    page.keyboard.up("ArrowUp")
    page.wait_for_timeout(500)
    boxes = page.evaluate("""() => Object.fromEntries(['plot-v', 'plot-w', 'plot-error', 'status', 'canvas', 'hint']
        .map(id => { const r = document.getElementById(id).getBoundingClientRect();
                     return [id, {l: r.left, t: r.top, r: r.right, b: r.bottom}]; }))""")
    for name in ("plot-v", "plot-w", "plot-error", "status"):
        b = boxes[name]
        assert b["t"] >= 0 and b["b"] <= SMALL["height"] + 0.5 and b["r"] <= SMALL["width"] + 0.5, (name, b)
        assert b["b"] - b["t"] > 15, (name, b)
    # The status bar shows all it holds (wrapped, not cut).
    assert page.evaluate("(() => { const s = document.getElementById('status'); "
                         "return s.scrollWidth <= s.clientWidth + 1 && s.scrollHeight <= s.clientHeight + 1; })()")
    assert page.evaluate("document.scrollingElement.scrollHeight") <= SMALL["height"]
    # The hint is light text on a dark box, readable over any map.
    bg = page.evaluate("getComputedStyle(document.getElementById('hint')).backgroundColor")
    rgba = [float(v) for v in bg[bg.index("(") + 1:-1].split(",")]
    assert max(rgba[:3]) < 60 and rgba[3] > 0.5, bg
    assert page.evaluate("botgui.plotAxes['plot-v'].lines") >= 1
    # Live, the status bar shows the bus time since the first message.
    assert re.fullmatch(r"t \d+\.\d s", page.inner_text("#status-time")), page.inner_text("#status-time")
    screenshot(page, "small_window")
    assert not errors, errors


def test_page_works_under_its_own_content_security_policy(live_gui, playwright_chromium):
    lg = live_gui([FakeRobot()])
    page, errors = open_page(playwright_chromium(), lg.gui.url, csp=True)
    wait_for(lambda: page.evaluate("botgui.frames > 10 && !!botgui.state.map && !!botgui.state.particles"), 20,
             "frames under the CSP")
    assert not errors, errors  # no CSP violation, no error
    # The page refuses to be framed.
    framed = new_page(playwright_chromium(), VIEWPORT, csp=True)
    framed.set_content(f'<iframe id="f" src="{lg.gui.url}"></iframe>')
    framed.wait_for_timeout(1500)
    assert len(framed.frames) == 2 and not framed.frames[1].evaluate("!!window.botgui")


def test_grid_axes_rays_and_legend_are_drawn_on_request(live_gui, playwright_chromium):
    lg = live_gui([FakeRobot()])
    page, errors = open_page(playwright_chromium(), lg.gui.url)
    page.wait_for_function("botgui.state.map && botgui.state.rays", timeout=10_000)
    page.evaluate("() => { Object.assign(botgui.view, {touched: true}); }")

    def pixels_changed_by(box):
        n = canvas_changes(page, lambda: page.click(box))["changed"]
        page.click(box)
        return n

    for box, least in (("#show-grid", 2000), ("#show-axes", 100), ("#show-rays", 2000), ("#show-legend", 3000)):
        n = pixels_changed_by(box)
        assert n > least, (box, n)
    assert not errors, errors
