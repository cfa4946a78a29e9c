"""The ``sim`` node: the simulated MBot on the bus, publishing what the real robot publishes.

Every firmware period (``sim.firmware_rate_hz``) it advances :class:`~botlab.sim.sim.Sim` with
the duties the firmware chose one period earlier, runs the firmware
(:class:`botlab.control.firmware.Firmware`: wheel control and odometry) on the new readings, and
publishes ``MBOT_TIMESYNC``, ``MBOT_ENCODERS``, ``MBOT_IMU``, ``ODOMETRY``, ``MBOT_WHEEL_SPEEDS``,
``TRUE_POSE`` (ground truth, which the real robot cannot publish) and, when a lidar turn ends,
``LIDAR``. It takes ``MBOT_MOTOR_COMMAND``, ``MBOT_MOTOR_PWM`` (raw duties, for calibration) and
``RESET_ODOMETRY``, stamped with the time they arrive, as the robot's firmware does.
"""

from __future__ import annotations

import mbot_lcm_msgs as msgs
from botlab.config import Config
from botlab.control.firmware import Firmware
from botlab.messages import channels, lidar_msg, pose_msg
from botlab.runtime.node import Node
from botlab.sim.sim import Sim, SimReading
from botlab.sim.world import World
from botlab.sim.worlds import load_world

INT16 = 32767


class SimNode(Node):
    """The simulated robot: ``world`` (a :class:`World` or a spec for
    :func:`~botlab.sim.worlds.load_world`, default ``sim.world``), seeded by ``seed`` (default
    ``sim.seed``), running ``firmware`` (default a :class:`Firmware` from ``config``)."""

    name = "sim"

    def __init__(self, config: Config, world: World | str | None = None, seed: int | None = None,
                 firmware: Firmware | None = None) -> None:
        super().__init__()
        self.config = config
        self.world = world if isinstance(world, World) else load_world(world or config.sim.world)
        self.seed = config.sim.seed if seed is None else seed
        self.sim = Sim(config, self.world, self.seed)
        self.firmware = firmware or Firmware(config)
        self.reading: SimReading | None = None
        self.scans = 0
        self.start_utime = 0  # when the run started (the robot was powered on before it)
        self._duty = (0.0, 0.0)
        self._last_ticks = (0, 0)
        self.subscribe(channels.MBOT_MOTOR_COMMAND, msgs.mbot_motor_command_t, self._on_command)
        self.subscribe(channels.MBOT_MOTOR_PWM, msgs.mbot_motor_pwm_t, self._on_pwm)
        self.subscribe(channels.RESET_ODOMETRY, msgs.reset_odometry_t, self._on_reset)
        self.every(1.0 / config.sim.firmware_rate_hz, self._tick, "sim")

    def _on_command(self, m) -> None:
        self.firmware.on_motor_command(m.trans_v, m.angular_v, self.now())

    def _on_pwm(self, m) -> None:
        self.firmware.on_pwm_command(m.left_motor_pwm, m.right_motor_pwm, self.now())

    def _on_reset(self, m) -> None:
        self.firmware.on_reset_odometry(m.x, m.y, m.theta)

    def start(self, utime: int) -> None:
        """Power the robot on: it stands for the firmware's gyro calibration
        (:attr:`Firmware.calibration_steps` periods) and is ready at ``utime``, as an MBot stands
        while its firmware boots. Nothing is published before ``utime``."""
        period, self.start_utime = self.sim.period_us, int(utime)
        r = self.reading = self.sim.reset(self.seed, utime=utime - self.firmware.calibration_steps * period)
        self._duty = self.firmware.step(r.utime, r.left_ticks, r.right_ticks, r.gyro[2])
        while self.sim.utime < utime:
            r = self.reading = self.sim.step(*self._duty)
            self._duty = self.firmware.step(r.utime, r.left_ticks, r.right_ticks, r.gyro[2])
        self._last_ticks = (r.left_ticks, r.right_ticks)

    def _tick(self, utime: int) -> None:
        # A late tick (real time) catches up in whole periods, so no lidar turn is lost.
        while self.sim.utime < utime:
            step_s = min(self.sim.period_us, utime - self.sim.utime) * 1e-6
            self.reading = self.sim.step(*self._duty, dt=step_s)
            if self.reading.scan is not None:
                self.scans += 1
                scan = self.reading.scan
                self.publish(channels.LIDAR, lidar_msg(scan.utime, scan.ranges, scan.thetas, scan.times,
                                                       scan.intensities))
        r = self.reading
        assert r is not None  # start sets it before the first tick
        self._duty = self.firmware.step(utime, r.left_ticks, r.right_ticks, r.gyro[2])
        self._publish_readings(utime, r)

    def _publish_readings(self, utime: int, r: SimReading) -> None:
        sync = msgs.timestamp_t()
        sync.utime = utime
        self.publish(channels.MBOT_TIMESYNC, sync)

        enc = msgs.mbot_encoder_t()
        enc.utime, enc.leftticks, enc.rightticks = utime, r.left_ticks, r.right_ticks
        enc.left_delta = max(-INT16, min(INT16, r.left_ticks - self._last_ticks[0]))
        enc.right_delta = max(-INT16, min(INT16, r.right_ticks - self._last_ticks[1]))
        self._last_ticks = (r.left_ticks, r.right_ticks)
        self.publish(channels.MBOT_ENCODERS, enc)

        imu = msgs.mbot_imu_t()
        imu.utime = utime
        imu.gyro = list(r.gyro)
        imu.accel = list(r.accel)
        imu.mag = [0.0, 0.0, 0.0]
        imu.tb_angles = [0.0, 0.0, r.yaw]
        imu.temp = 25.0
        self.publish(channels.MBOT_IMU, imu)

        self.publish(channels.ODOMETRY, pose_msg(utime, *self.firmware.pose, t=msgs.odometry_t))

        ws = self.firmware.wheel_state
        speeds = msgs.mbot_wheel_speeds_t()
        speeds.utime = utime
        speeds.left_setpoint, speeds.right_setpoint = ws["left_setpoint"], ws["right_setpoint"]
        speeds.left_speed, speeds.right_speed = ws["left_speed"], ws["right_speed"]
        speeds.left_pwm, speeds.right_pwm = ws["left_pwm"], ws["right_pwm"]
        self.publish(channels.MBOT_WHEEL_SPEEDS, speeds)

        self.publish(channels.TRUE_POSE, pose_msg(utime, *r.pose))
