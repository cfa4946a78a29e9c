"""botgui in Chromium against the simulated MBot: map, robot and laser on the page; a click
drives the robot there, keys drive it, the exploration buttons change EXPLORATION_STATUS, and a
replayed log's slider moves the robot. Screenshots go to artifacts/gui/."""

from __future__ import annotations

import math

import numpy as np
import pytest

from botlab.config import default_config
from botlab.control.motion_controller_node import MotionControllerNode
from botlab.gui.server import start_in_thread
from botlab.messages import channels, path_message
from botlab.planning.astar import Planner
from botlab.planning.exploration_node import ExplorationNode
from botlab.runtime.lockstep import LockstepRunner
from botlab.runtime.recorder import LogRecorder
from botlab.sim.sim_node import SimNode
from botlab.sim.worlds import load_world
from botlab.slam.slam_node import SlamNode
from gui_helpers import canvas_changes, new_page, screenshot, wait_for, serve

pytestmark = pytest.mark.browser
WORLD = "square"  # a 2.5 m room round a central block, the robot at (0, 0) facing +x
VIEWPORT = {"width": 1280, "height": 860}


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    """The simulated MBot, full SLAM, the motion controller and exploration (waiting for the
    Start button), with the GUI, paced to real time. The motion controller's lidar stop is off,
    so that a path into a wall presses the robot on it, as one the lidar cannot see would (the
    stop has its own tests)."""
    config = default_config().replace(motion_controller={"stop_half_width": 0.0})
    nodes = [SimNode(config, world=WORLD), SlamNode(config), MotionControllerNode(config),
             ExplorationNode(config, autostart=False)]
    lg = serve(nodes, config, save_dir=tmp_path_factory.mktemp("maps"))
    yield lg
    lg.stop()


@pytest.fixture(scope="module")
def page(stack, playwright_chromium):
    browser = playwright_chromium()
    pg = new_page(browser, VIEWPORT)
    errors = []
    pg.on("pageerror", lambda e: errors.append(str(e)))
    pg.goto(stack.gui.url)
    pg.wait_for_function("window.botgui && botgui.ready && botgui.frames > 5", timeout=20_000)
    yield pg
    assert not errors, errors


def true_pose(stack):
    return stack.gui.hub.pose(channels.TRUE_POSE)


def test_page_shows_map_robot_and_laser(stack, page):
    page.wait_for_function("botgui.state.map && botgui.state.rays && botgui.state.rays.length > 400 "
                           "&& botgui.state.poses.TRUE_POSE", timeout=20_000)
    # Pixels, not just data: laser green, the map's walls dark, the robot's body at its pose.
    counts = page.evaluate("""() => {
        const c = document.getElementById('canvas'), g = c.getContext('2d');
        const d = g.getImageData(0, 0, c.width, c.height).data;
        let green = 0, dark = 0;
        for (let i = 0; i < d.length; i += 4) {
            if (d[i + 1] > 150 && d[i] < 120 && d[i + 2] < 120) green++;
            if (d[i] < 40 && d[i + 1] < 40 && d[i + 2] < 40) dark++;
        }
        const p = botgui.state.poses.SLAM_POSE || botgui.state.poses.TRUE_POSE;
        const r = c.getBoundingClientRect();
        const [x, y] = botgui.worldToClient(p[1], p[2]);
        const k = c.width / r.width;
        const px = g.getImageData(Math.round((x - r.left) * k), Math.round((y - r.top) * k), 1, 1).data;
        return {green, dark, robot: Array.from(px.slice(0, 3))};
    }""")
    assert counts["green"] > 500 and counts["dark"] > 200, counts
    assert counts["robot"] != [128, 128, 128] and max(counts["robot"]) - min(counts["robot"]) > 60, counts
    screenshot(page, "live")
    # The obstacle-distance layer: red where the robot's centre cannot go.
    page.check("#show-distances")
    page.wait_for_timeout(300)
    red = page.evaluate("""() => {
        const c = document.getElementById('canvas'), d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
        let n = 0;
        for (let i = 0; i < d.length; i += 4) if (d[i] > 150 && d[i + 1] < 110 && d[i + 2] < 110) n++;
        return n; }""")
    screenshot(page, "distances")
    page.uncheck("#show-distances")
    assert red > 500, red


def test_click_on_the_map_drives_the_robot_there(stack, page):
    goal = (1.0, 0.0)
    start = true_pose(stack)
    x, y = page.evaluate(f"botgui.worldToClient({goal[0]}, {goal[1]})")
    page.mouse.click(x, y)
    reply = wait_for(lambda: next((r for r in page.evaluate("botgui.replies") if r.get("path")), None),
                     20, "the planner's reply")
    assert reply["ok"], reply
    wait_for(lambda: math.dist(true_pose(stack)[:2], goal) < 0.12, 40, "TRUE_POSE to reach the click")
    assert math.dist(start[:2], goal) > 0.5
    # SLAM updated its particles as the robot moved: all 1000 are drawn.
    assert page.evaluate("botgui.state.particles.length / 4") == default_config().slam.num_particles
    page.wait_for_timeout(300)
    screenshot(page, "click_to_drive")


def test_particles_visible_with_every_trace_on(stack, page):
    """SLAM's particles cluster under the robot glyphs: with all three traces (and their
    glyphs) drawn, switching the particle layer off must still change many pixels, in the
    particles' own colour, and the legend counts them."""
    for ch in (channels.TRUE_POSE, channels.ODOMETRY, channels.SLAM_POSE):
        assert page.is_checked(f"#trace-{ch}")
    # Zoomed in on the robot, as one looks at a particle cloud.
    p = page.evaluate("botgui.state.poses.SLAM_POSE")
    page.evaluate(f"() => {{ botgui.view.touched = true; botgui.view.scale = 1500; botgui.view.cx = {p[1]}; "
                  f"botgui.view.cy = {p[2]}; }}")
    color = page.evaluate("botgui.colors.particle")
    assert color.lower() not in ("#e02020", "#ff9900", "#3050e0")  # not ODOMETRY's red, nor a trace's
    page.wait_for_timeout(300)
    # Purple where the particles were (red and blue well above green), gone without them.
    seen = canvas_changes(page, lambda: page.uncheck("#show-particles"))
    page.check("#show-particles")
    screenshot(page, "particles_zoomed")
    page.click("#fit")
    assert seen["purple"] > 100, seen
    assert page.evaluate("botgui.state.particles.length / 4") == default_config().slam.num_particles


def test_plots_show_axes_units_and_legends(stack, page):
    axes = page.evaluate("botgui.plotAxes")
    for pid, unit in (("plot-v", "m/s"), ("plot-w", "rad/s"), ("plot-error", "m")):
        a = axes[pid]
        assert a["unit"] == unit and not a.get("empty"), a
        assert a["xticks"] == [0, -5, -10, -15, -20] and len(a["yticks"]) >= 3 and a["lines"] >= 1, a
    assert axes["plot-error"]["legend"] == ["SLAM", "odometry"]


def test_keys_drive_the_robot(stack, page):
    page.locator("#canvas").focus()
    page.keyboard.press("Space")  # stop: the motion controller drops what is left of its path
    page.wait_for_timeout(400)
    before = true_pose(stack)
    page.keyboard.down("ArrowLeft")  # turn left in place (at up to 2.5 rad/s)
    page.wait_for_timeout(600)
    page.keyboard.up("ArrowLeft")
    page.wait_for_timeout(500)
    turned = true_pose(stack)
    assert 0.3 < math.remainder(turned[2] - before[2], 2 * math.pi) < 3.0, (before, turned)
    assert math.dist(turned[:2], before[:2]) < 0.05
    page.keyboard.down("KeyW")
    page.wait_for_timeout(700)
    page.keyboard.up("KeyW")
    page.keyboard.press("Space")  # the stop key
    page.wait_for_timeout(500)
    moved = true_pose(stack)
    assert math.dist(moved[:2], turned[:2]) > 0.05, (turned, moved)
    screenshot(page, "keyboard")
    # Clear traces empties them on the page (they grow again from here).
    page.click("#clear-traces")
    assert page.evaluate("Object.values(botgui.state.traces).every(t => t.n < 5)")
    # Shift-click: a two-pose path in the odometry frame, no planning.
    x, y = page.evaluate(f"botgui.worldToClient({moved[0] - 0.2}, {moved[1]})")
    page.keyboard.down("Shift")
    page.mouse.click(x, y)
    page.keyboard.up("Shift")
    reply = wait_for(lambda: next((r for r in page.evaluate("botgui.replies")
                                   if r["message"].startswith("odometry-frame")), None), 10, "the reply")
    assert reply["ok"] and len(reply["path"]) == 2
    page.keyboard.press("Space")


def test_exploration_buttons_change_exploration_status(stack, page):
    hub = stack.gui.hub
    page.click("#explore-start")
    wait_for(lambda: hub.exploration_last and hub.exploration_last["state"] >= 1, 10,
             "EXPLORATION_STATUS to leave initializing")
    page.wait_for_function("document.querySelector('#state-1').className !== ''", timeout=5000)
    screenshot(page, "exploring")
    page.click("#explore-stop")
    page.click("#explore-reset")
    wait_for(lambda: hub.exploration_last and hub.exploration_last["state"] == 0, 10,
             "EXPLORATION_STATUS back to initializing")
    page.wait_for_function("document.querySelector('#state-0').className === 's0' && "
                           "document.querySelector('#state-1').className === ''", timeout=5000)


def test_save_map_button(stack, page):
    page.fill("#map-name", "square_room.map")
    page.click("#save-map")
    page.wait_for_function("botgui.replies.some(r => r.message.startsWith('saved'))", timeout=10_000)
    saved = stack.gui.server.save_dir / "square_room.map"
    assert saved.is_file() and saved.read_text().split()[2:4] == [str(stack.gui.hub.grid.width),
                                                                 str(stack.gui.hub.grid.height)]


@pytest.fixture(scope="module")
def tour_log(tmp_path_factory):
    """A log of the simulated MBot driving part of its world's tour with SLAM (recorded in
    simulated time)."""
    config = default_config()
    world = load_world(WORLD)
    path = tmp_path_factory.mktemp("gui") / "tour.log"
    recorder = LogRecorder(path)
    runner = LockstepRunner([SimNode(config, world=world), SlamNode(config), MotionControllerNode(config),
                             recorder])
    runner.run_for(0.5)
    tour = np.array([(x, y, 0.0) for x, y in world.tour[:3]])
    runner.bus.publish(channels.CONTROLLER_PATH, path_message(tour))
    runner.run_for(12.0)
    runner.stop()
    return path


def test_replay_slider_moves_the_robot(tour_log, playwright_chromium):
    gui = start_in_thread(default_config(), log_path=tour_log, port=0)
    try:
        page = new_page(playwright_chromium(), VIEWPORT)
        page.goto(gui.url)
        page.wait_for_function("botgui.ready && botgui.state.replay && botgui.state.poses.TRUE_POSE",
                               timeout=20_000)
        assert page.is_visible("#replay")
        start = page.evaluate("botgui.state.poses.TRUE_POSE")

        def jump(t):
            page.evaluate(f"""() => {{ const s = document.getElementById('replay-time');
                s.value = {t}; s.dispatchEvent(new Event('input')); s.dispatchEvent(new Event('change')); }}""")
            page.wait_for_function(f"Math.abs(botgui.state.replay.t - {t}) < 0.05", timeout=10_000)
            page.wait_for_timeout(200)
            return page.evaluate("botgui.state.poses.TRUE_POSE")

        later = jump(8.0)
        assert math.dist(start[1:3], later[1:3]) > 0.5, (start, later)
        screenshot(page, "replay")
        back = jump(0.0)
        assert math.dist(start[1:3], back[1:3]) < 0.05
        page.click("#replay-play")
        page.wait_for_function("botgui.state.replay.playing && botgui.state.replay.t > 0.5", timeout=10_000)
    finally:
        gui.stop()


def test_a_path_into_a_wall_shows_the_robot_stuck(stack, page):
    """A shift-click path (odometry frame, no planning) through the wall: the robot presses on
    it, and the page says so (a banner and a ring round the robot) until it is driven off."""
    page.keyboard.press("Space")
    page.wait_for_timeout(300)
    x, y = page.evaluate("botgui.worldToClient(1.0, 0.0)")  # first to (1, 0), clear of the block
    page.mouse.click(x, y)
    wait_for(lambda: math.dist(true_pose(stack)[:2], (1.0, 0.0)) < 0.12, 40, "the robot at (1, 0)")
    page.keyboard.press("Space")
    page.wait_for_timeout(300)
    here = true_pose(stack)
    # Straight at the room's east wall (x = 1.75), to 0.6 m beyond it (in view).
    page.evaluate(f"() => {{ Object.assign(botgui.view, {{touched: true, scale: 150, cx: 1.2, cy: {here[1]}}}); }}")
    x, y = page.evaluate(f"botgui.worldToClient(2.35, {here[1]})")
    page.keyboard.down("Shift")
    page.mouse.click(x, y)
    page.keyboard.up("Shift")
    # at the wall with the alert up (on a loaded machine the robot may be flagged while it is still
    # getting under way, so the test waits for both)
    reach = default_config().robot.radius + 0.03
    wait_for(lambda: 1.75 - true_pose(stack)[0] < reach
             and page.evaluate("!document.getElementById('alerts').hidden"), 40, "the robot at the wall, alerted")
    text = page.inner_text("#alerts")
    assert "stuck" in text or "collision" in text, text
    screenshot(page, "stuck_at_wall")
    page.keyboard.press("Space")
    page.wait_for_function("!document.getElementById('alerts').textContent.includes('stuck')", timeout=10_000)
    # Pressed on the wall, inside the planner's clearance: a click still drives it off.
    hub = stack.gui.hub
    planner = Planner.from_config(default_config())
    planner.set_map(hub.grid)
    inside = planner.check(*hub.pose(channels.SLAM_POSE)[:2], "start")[1]
    x, y = page.evaluate("botgui.worldToClient(1.0, 0.0)")
    page.mouse.click(x, y)
    wait_for(lambda: math.dist(true_pose(stack)[:2], (1.0, 0.0)) < 0.12, 40, "the robot back at (1, 0)")
    page.wait_for_function("document.getElementById('alerts').hidden", timeout=10_000)
    print(f"started {inside or 'outside the clearance'}")
