"""Faults injected into a simulated run, each seeded, on top of what :class:`~botlab.sim.sim.Sim`
models itself (``[sim]``: wheel slip bursts, a weak wheel, encoder glitches, random ray dropouts).

From ``[faults]`` (all off by default):

- lidar (:class:`LidarFaults`, a transform on ``LIDAR`` messages): whole scans lost, a sector of
  a scan blinded (its rays read 0, no return, as behind a smudge or a cable), range outliers (a
  ray's range replaced by one uniform in [``lidar.min_range``, ``lidar.max_range``]);
- lost and delayed messages on any channels (:class:`~botlab.runtime.message_faults.MessageFaults`);
- gyro bias steps (a Poisson process of ``gyro_bias_step_rate`` per second, each
  +-``gyro_bias_step`` rad/s, through :meth:`Sim.step_gyro_bias`);
- a node of the mission that dies at ``restart_time`` and starts again, a fresh instance,
  ``restart_downtime`` later (the lockstep runner's ``remove`` and ``add``);
- the kidnapped robot: at ``kidnap_time`` the robot is carried to a spot of its own earlier path
  at least ``kidnap_distance`` away, with a random heading (:meth:`Sim.teleport`); the injector
  then times how long SLAM takes to flag itself lost and to recover (its error below
  ``recovery_error`` for :data:`RECOVERY_HOLD_S` s, or from then until the mission ended).

:func:`install_faults` puts them into a built lockstep run; :data:`PRESETS` names a typical
setting of each fault (``botlab evaluate --faults``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

import mbot_lcm_msgs as msgs
from botlab.config import Config, ConfigError, parse_override
from botlab.errors import BotlabError
from botlab.messages import channels
from botlab.runtime.lockstep import LockstepRunner
from botlab.runtime.message_faults import MessageFaults
from botlab.runtime.node import Node
from botlab.sim.sim import Sim

# SLAM's error must stay under recovery_error this long (s) for a kidnapped robot to have recovered.
RECOVERY_HOLD_S = 2.0
# How often (s) the injector records the true pose (the spots a kidnap may carry the robot to).
PATH_SAMPLE_S = 0.5

# A typical setting of each fault: name -> ``section.key=value`` overrides.
PRESETS: dict[str, tuple[str, ...]] = {
    "none": (),
    "slip": ("sim.slip_probability=0.5", "sim.slip_fraction=0.5", "sim.slip_duration=0.2"),
    "weak_wheel": ("sim.weak_wheel=\"left\"", "sim.weak_wheel_factor=0.8", "sim.weak_wheel_traction=0.95"),
    "encoder_glitch": ("sim.encoder_glitch_probability=0.01", "sim.encoder_glitch_ticks=20"),
    "lidar_dropout": ("faults.scan_dropout_probability=0.2",),
    "lidar_sector": ("faults.sector_dropout_probability=0.5", "faults.sector_width=1.0"),
    "range_outliers": ("faults.outlier_probability=0.02",),
    "gyro_bias": ("faults.gyro_bias_step_rate=0.05", "faults.gyro_bias_step=0.02"),
    "message_loss": (("faults.lose_channels=\"LIDAR,ODOMETRY,SLAM_POSE,SLAM_MAP,CONTROLLER_PATH,"
                      "MBOT_MOTOR_COMMAND\""), "faults.lose_probability=0.1"),
    "message_delay": ("faults.delay_channels=\"LIDAR,ODOMETRY,SLAM_POSE,MBOT_MOTOR_COMMAND\"",
                      "faults.delay=0.05", "faults.delay_jitter=0.05"),
    "slam_restart": ("faults.restart_node=\"slam\"", "faults.restart_time=30.0", "faults.restart_downtime=2.0"),
    "controller_restart": ("faults.restart_node=\"motion_controller\"", "faults.restart_time=30.0",
                           "faults.restart_downtime=2.0"),
    "kidnap": ("faults.kidnap_time=30.0", "faults.kidnap_distance=1.0"),
}


def apply_preset(config: Config, spec: str) -> Config:
    """``config`` with the faults of ``spec`` (preset names joined by ``+``, e.g. ``slip+kidnap``)."""
    data: dict[str, dict] = {}
    for name in spec.split("+"):
        if name not in PRESETS:
            raise BotlabError(f"unknown fault {name!r}; known: {', '.join(PRESETS)} (join with +)")
        for item in PRESETS[name]:
            for section, values in parse_override(item).items():
                data.setdefault(section, {}).update(values)
    return config.replace(**data) if data else config


def channel_list(text: str, key: str) -> tuple[str, ...]:
    """The channels of a comma-separated list (``key`` names the config key in errors)."""
    names = tuple(c.strip() for c in text.split(",") if c.strip())
    for c in names:
        if c not in channels.ALL:
            raise ConfigError(f"config key {key}: unknown channel {c!r}")
    return names


class LidarFaults:
    """Scan dropouts, blinded sectors and range outliers on encoded ``lidar_t`` messages, as a
    :class:`MessageFaults` transform (returns None for a lost scan)."""

    def __init__(self, config: Config, rng: np.random.Generator) -> None:
        self.f = config.faults
        self.min_range, self.max_range = config.lidar.min_range, config.lidar.max_range
        self.rng = rng
        self.scans_lost = 0
        self.sectors = 0
        self.outliers = 0

    @property
    def active(self) -> bool:
        f = self.f
        return f.scan_dropout_probability > 0 or f.sector_dropout_probability > 0 or f.outlier_probability > 0

    def __call__(self, data: bytes) -> bytes | None:
        f, rng = self.f, self.rng
        if f.scan_dropout_probability > 0 and rng.random() < f.scan_dropout_probability:
            self.scans_lost += 1
            return None
        m = msgs.lidar_t.decode(data)
        ranges = np.asarray(m.ranges, dtype=np.float64)
        intensities = np.asarray(m.intensities, dtype=np.float64)
        changed = False
        # outliers first: a blinded sector stays blind
        if f.outlier_probability > 0:
            hit = rng.random(ranges.size) < f.outlier_probability
            n = int(hit.sum())
            if n:
                ranges[hit] = rng.uniform(self.min_range, self.max_range, n)
                self.outliers += n
                changed = True
        if f.sector_dropout_probability > 0 and rng.random() < f.sector_dropout_probability:
            start = rng.uniform(0.0, 2 * math.pi)
            blind = np.mod(np.asarray(m.thetas, dtype=np.float64) - start, 2 * math.pi) < f.sector_width
            ranges[blind] = 0.0
            intensities[blind] = 0.0
            self.sectors += 1
            changed = True
        if not changed:
            return data
        m.ranges, m.intensities = ranges.tolist(), intensities.tolist()
        return m.encode()


@dataclass
class Restartable:
    """A node the injector may kill and restart: the running instance, a factory for a fresh
    one, and a callback told of the new instance."""

    node: Node
    factory: Callable[[], Node]
    on_restart: Callable[[Node], None] = lambda node: None


@dataclass
class KidnapRecord:
    utime: int
    origin: tuple[float, float, float]
    destination: tuple[float, float, float]
    lost_flagged_after_s: float | None = None
    recovered_after_s: float | None = None
    held_to_end: bool = False  # recovered less than RECOVERY_HOLD_S before the mission ended
    _below_since: int | None = field(default=None, repr=False)

    def as_dict(self) -> dict:
        return {"at_s": round(self.utime / 1e6, 3),
                "origin": [round(v, 3) for v in self.origin],
                "destination": [round(v, 3) for v in self.destination],
                "lost_flagged_after_s": self.lost_flagged_after_s,
                "recovered_after_s": self.recovered_after_s, "held_to_end": self.held_to_end}


class FaultInjector(Node):
    """Gyro bias steps, a node restart and the kidnapped robot, on the schedule of ``[faults]``,
    seeded by ``seed``; ``sim`` is the simulator core of the run, ``runner`` its lockstep runner."""

    name = "fault_injector"

    def __init__(self, config: Config, sim: Sim, seed: int, runner: LockstepRunner | None = None,
                 restartable: dict[str, Restartable] | None = None) -> None:
        super().__init__()
        f = config.faults
        self.f = f
        self.sim = sim
        self.runner = runner
        self.restartable = restartable or {}
        if f.restart_node and f.restart_node not in self.restartable:
            raise ConfigError(f"config key faults.restart_node: this run has no node {f.restart_node!r} "
                              f"(restartable: {', '.join(self.restartable) or 'none'})")
        if f.restart_node and runner is None:
            raise ConfigError("config key faults.restart_node: a restart needs the lockstep runner")
        self.rng = np.random.default_rng([seed, 0xFA17])
        self.gyro_steps: list[tuple[int, float]] = []
        self.restarts: list[dict] = []
        self.kidnap: KidnapRecord | None = None
        self._path: list[tuple[float, float, float]] = []
        self._t0 = 0
        if f.kidnap_time > 0:
            self.every(PATH_SAMPLE_S, self._sample_path, "fault_path")
            self.subscribe(channels.SLAM_POSE, msgs.pose_xyt_t, self._on_slam_pose)
            self.subscribe(channels.SLAM_STATUS, msgs.slam_status_t, self._on_slam_status)

    def start(self, utime: int) -> None:
        self._t0 = utime
        f = self.f
        if f.gyro_bias_step_rate > 0:
            self._next_gyro_step(utime)
        if f.restart_node:
            self.call_at(utime + round(f.restart_time * 1e6), self._kill)
        if f.kidnap_time > 0:
            self.call_at(utime + round(f.kidnap_time * 1e6), self._kidnap)

    # ----- gyro bias steps ------------------------------------------------------------------

    def _next_gyro_step(self, utime: int) -> None:
        wait = self.rng.exponential(1.0 / self.f.gyro_bias_step_rate)
        self.call_at(utime + max(1, round(wait * 1e6)), self._gyro_step)

    def _gyro_step(self, utime: int) -> None:
        delta = self.f.gyro_bias_step * (1.0 if self.rng.random() < 0.5 else -1.0)
        self.sim.step_gyro_bias(delta)
        self.gyro_steps.append((utime, delta))
        self._next_gyro_step(utime)

    # ----- node restart ---------------------------------------------------------------------

    def _kill(self, utime: int) -> None:
        name = self.f.restart_node
        entry = self.restartable[name]
        assert self.runner is not None  # __init__ refuses a restart without the runner
        self.runner.remove(entry.node)
        self.restarts.append({"node": name, "died_s": round((utime - self._t0) / 1e6, 3)})
        self.call_at(utime + round(self.f.restart_downtime * 1e6), self._revive)

    def _revive(self, utime: int) -> None:
        entry = self.restartable[self.f.restart_node]
        assert self.runner is not None  # __init__ refuses a restart without the runner
        entry.node = self.runner.add(entry.factory())
        entry.on_restart(entry.node)
        self.restarts[-1]["restarted_s"] = round((utime - self._t0) / 1e6, 3)

    # ----- the kidnapped robot --------------------------------------------------------------

    def _sample_path(self, utime: int) -> None:
        if self.kidnap is None:
            self._path.append(self.sim.pose)

    def _kidnap(self, utime: int) -> None:
        here = self.sim.pose
        path = np.array(self._path or [here]).reshape(-1, 3)
        d = np.hypot(path[:, 0] - here[0], path[:, 1] - here[1])
        far = np.flatnonzero(d >= self.f.kidnap_distance)
        i = int(self.rng.choice(far)) if far.size else int(np.argmax(d))
        to = self.sim.teleport(path[i, 0], path[i, 1], self.rng.uniform(-math.pi, math.pi))
        self.kidnap = KidnapRecord(utime, here, to)

    def _on_slam_status(self, m: msgs.slam_status_t) -> None:
        k = self.kidnap
        if k is not None and m.lost and k.lost_flagged_after_s is None:
            k.lost_flagged_after_s = round((self.now() - k.utime) / 1e6, 3)

    def _on_slam_pose(self, m: msgs.pose_xyt_t) -> None:
        k = self.kidnap
        if k is None or k.recovered_after_s is not None:
            return
        x, y, _ = self.sim.pose
        now = self.now()
        if math.hypot(m.x - x, m.y - y) > self.f.recovery_error:
            k._below_since = None
        elif k._below_since is None:
            k._below_since = now
        elif now - k._below_since >= RECOVERY_HOLD_S * 1e6:
            k.recovered_after_s = round((k._below_since - k.utime) / 1e6, 3)

    def stop(self, utime: int) -> None:
        """A mission that ends with SLAM's error under ``recovery_error`` since some moment
        after the kidnapping (it can finish at home sooner than RECOVERY_HOLD_S after it) has
        recovered then, held to the end."""
        k = self.kidnap
        if k is not None and k.recovered_after_s is None and k._below_since is not None:
            k.recovered_after_s = round((k._below_since - k.utime) / 1e6, 3)
            k.held_to_end = True

    def report(self) -> dict:
        out: dict = {}
        if self.gyro_steps:
            out["gyro_bias_steps"] = len(self.gyro_steps)
            out["gyro_bias_total"] = round(sum(d for _, d in self.gyro_steps), 4)
        if self.restarts:
            out["restarts"] = self.restarts
        if self.f.kidnap_time > 0:
            out["kidnap"] = self.kidnap.as_dict() if self.kidnap else None
        return out


def _message_faults(runner: LockstepRunner, config: Config,
                    seed: int) -> tuple[MessageFaults | None, LidarFaults | None]:
    f = config.faults
    rng = np.random.default_rng([seed, 0xB05])
    lidar = LidarFaults(config, np.random.default_rng(rng.integers(2**63)))
    lose = channel_list(f.lose_channels, "faults.lose_channels") if f.lose_probability > 0 else ()
    late = channel_list(f.delay_channels, "faults.delay_channels") if f.delay > 0 or f.delay_jitter > 0 else ()
    if not (lidar.active or lose or late):
        return None, None
    faults = MessageFaults.install(runner, int(rng.integers(2**63)))
    if lidar.active:
        faults.transform(channels.LIDAR, lidar)
    faults.lose(lose, f.lose_probability)
    faults.delay(late, f.delay, f.delay_jitter)
    return faults, lidar if lidar.active else None


@dataclass
class InstalledFaults:
    """The faults put into one run (each None when its part of ``[faults]`` is off)."""

    messages: MessageFaults | None
    lidar: LidarFaults | None
    injector: FaultInjector | None

    def report(self) -> dict:
        """What was injected: messages lost / delayed per channel, lidar faults, gyro steps,
        restarts and the kidnapping with SLAM's reaction (empty when nothing was)."""
        out: dict = {}
        if self.messages is not None:
            out.update({k: v for k, v in self.messages.report().items() if v})
        if self.lidar is not None:
            out["lidar"] = {"scans_lost": self.lidar.scans_lost, "sectors_blinded": self.lidar.sectors,
                            "outlier_rays": self.lidar.outliers}
        if self.injector is not None:
            out.update(self.injector.report())
        return out


def install_faults(runner: LockstepRunner, config: Config, seed: int, sim: Sim,
                   restartable: dict[str, Restartable] | None = None) -> InstalledFaults:
    """Put the faults of ``config.faults`` into a built lockstep run, seeded by ``seed``: the
    message faults on the runner's bus, and a :class:`FaultInjector` node (gyro steps, a
    restart of one of ``restartable``, the kidnapping of ``sim``'s robot) when any is set."""
    f = config.faults
    messages, lidar = _message_faults(runner, config, seed)
    injector = None
    if f.gyro_bias_step_rate > 0 or f.restart_node or f.kidnap_time > 0:
        injector = runner.add(FaultInjector(config, sim, seed, runner, restartable))
    return InstalledFaults(messages, lidar, injector)
