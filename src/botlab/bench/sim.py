"""``botlab bench sim``: how much faster than real time the simulated MBot runs.

The main figure is the simulator alone (:class:`botlab.sim.sim.Sim`: motors, drive, collisions,
encoders, IMU and the lidar at its real rate, one ``step`` per firmware period) in simulated
seconds per wall second, driving a fixed pattern of duties round the obstacle arena and the maze.
Its peer is the whole simulated robot as the stack sees it: the ``sim`` node with the firmware
(wheel control, odometry) publishing every channel over LCM in the lockstep runner.
"""

from __future__ import annotations

import math
import time

from botlab.bench.common import figure
from botlab.config import Config
from botlab.sim.sim import Sim
from botlab.sim.worlds import load_world


def _duties(k: int) -> tuple[float, float]:
    """A fixed drive: both wheels forward (the right motor is mirrored), speeds wandering."""
    return 0.35 + 0.25 * math.sin(k / 37.0), -(0.35 + 0.25 * math.cos(k / 53.0))


def _sim_alone(config: Config, world, steps: int) -> tuple[float, float]:
    """(simulated s per wall s, rays per simulated s) over ``steps`` firmware periods."""
    sim = Sim(config, world, 0)
    sim.step(0.0, 0.0)        # compile / load the kernels outside the timing
    sim.reset(0)
    rays = 0
    t0 = time.perf_counter()
    for k in range(steps):
        r = sim.step(*_duties(k))
        if r.scan is not None:
            rays += len(r.scan.ranges)
    wall = time.perf_counter() - t0
    sim_s = steps * sim.period_us * 1e-6
    return sim_s / wall, rays / sim_s


def _node_lockstep(config: Config, world, seconds: float) -> float:
    """Simulated s per wall s of the sim node + firmware + LCM under a constant motor command."""
    import mbot_lcm_msgs as msgs
    from botlab.messages import channels
    from botlab.runtime.lockstep import LockstepRunner
    from botlab.sim.sim_node import SimNode

    node = SimNode(config, world, 0)
    runner = LockstepRunner([node])
    cmd = msgs.mbot_motor_command_t()
    cmd.trans_v, cmd.angular_v = 0.25, 0.3
    runner.bus.publish(channels.MBOT_MOTOR_COMMAND, cmd)
    runner.run_for(0.1)
    t0 = time.perf_counter()
    runner.run_for(seconds)
    wall = time.perf_counter() - t0
    runner.stop()
    return seconds / wall


def run(config: Config, quick: bool) -> list[dict]:
    repeats = 3 if quick else 7
    steps = 1500 if quick else 5000
    figures = []
    for name in ("obstacle_arena", "maze"):
        world = load_world(name)
        alone = [_sim_alone(config, world, steps) for _ in range(repeats)]
        node_s = steps / config.sim.firmware_rate_hz / 5
        node = [_node_lockstep(config, world, node_s) for _ in range(repeats)]
        params = {"world": name, "grid_resolution_m": world.resolution,
                  "firmware_rate_hz": config.sim.firmware_rate_hz,
                  "physics_rate_hz": config.sim.physics_rate_hz,
                  "lidar_rays_per_s": round(sum(r for _, r in alone) / len(alone), 1),
                  "simulated_s_per_sample": steps / config.sim.firmware_rate_hz, "target": 200}
        figures.append(figure(
            f"sim_alone_{name}", [a for a, _ in alone], "x real time", params=params,
            peers={"sim_node_firmware_lcm": figure(f"sim_node_{name}", node, "x real time")}))
    return figures
