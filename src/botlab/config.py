"""One typed configuration for botlab, loaded from the packaged ``default.toml``.

Layers, each validated once at start: the defaults, then a user TOML file, then ``--set
section.key=value`` overrides from the command line. An unknown key or a value of the wrong
type is a :class:`ConfigError` that names the key.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import os
import tomllib
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from botlab.errors import BotlabError

DEFAULT_FILE = Path(__file__).with_name("default.toml")


class ConfigError(BotlabError):
    """A configuration key is unknown or its value is invalid."""


@dataclass(frozen=True)
class RobotConfig:
    """MBot-Mini geometry and limits (metres, radians, seconds)."""

    wheel_diameter: float
    wheel_base: float
    gear_ratio: float
    encoder_resolution: int
    radius: float
    max_forward_speed: float
    max_turn_speed: float
    lidar_offset_x: float
    left_encoder_polarity: int
    right_encoder_polarity: int
    left_motor_polarity: int
    right_motor_polarity: int

    @property
    def ticks_per_wheel_rev(self) -> float:
        return self.gear_ratio * self.encoder_resolution

    @property
    def meters_per_tick(self) -> float:
        return math.pi * self.wheel_diameter / self.ticks_per_wheel_rev


@dataclass(frozen=True)
class WheelControllerConfig:
    """Firmware wheel-speed controller: feed-forward + PID per wheel (lab's mbot_firmware)."""

    rate_hz: float
    kp: float
    ki: float
    kd: float
    d_filter_hz: float
    speed_filter_hz: float
    pwm_filter_hz: float
    integrator_limit: float
    integrator_band: float
    pid_output_limit: float
    pwm_limit: float
    use_feedforward: bool
    use_pid: bool
    calibration_file: str


@dataclass(frozen=True)
class VelocityControllerConfig:
    """Robot-frame velocity controller (MBOT_MOTOR_COMMAND -> wheel set-points)."""

    moving_average_length: int
    command_timeout: float
    use_body_pid: bool
    forward_kp: float
    forward_ki: float
    forward_kd: float
    turn_kp: float
    turn_ki: float
    turn_kd: float
    body_integrator_limit: float
    max_forward_speed: float
    max_turn_speed: float


@dataclass(frozen=True)
class OdometryConfig:
    """Odometry and gyrodometry."""

    use_gyrodometry: bool
    gyro_threshold: float
    gyro_bias_samples: int
    gyro_bias_min_samples: int
    standstill_speed: float
    standstill_steps: int


@dataclass(frozen=True)
class MotionControllerConfig:
    """Path follower: turn-then-straight state machine, or the smooth mode."""

    rate_hz: float
    mode: str
    pose_source: str
    turn_tolerance: float
    goal_tolerance: float
    final_heading: bool
    heading_kp: float
    turn_kp: float
    straight_kp: float
    min_forward_speed: float
    max_forward_speed: float
    min_turn_speed: float
    max_turn_speed: float
    smooth_heading_limit: float
    pose_timeout: float
    pose_jump_distance: float
    pose_jump_angle: float
    lookahead: float
    slip_threshold: float
    slip_window: float
    slip_hold: float
    slip_speed_scale: float
    stop_half_width: float
    stop_gap: float
    stop_time: float


@dataclass(frozen=True)
class SlamConfig:
    """Occupancy-grid mapping, action model, sensor model and particle filter."""

    num_particles: int
    hit_odds: int
    miss_odds: int
    hit_gap: int
    outlier_tolerance: float
    wall_odds: int
    max_laser_distance: float
    min_laser_distance: float
    map_width: int
    map_height: int
    meters_per_cell: float
    map_origin_x: float
    map_origin_y: float
    map_grow: bool
    start_x: float
    start_y: float
    start_theta: float
    k1: float
    k2: float
    alpha1: float
    alpha2: float
    alpha3: float
    alpha4: float
    action_model: str
    min_dist: float
    min_theta: float
    sensor_model: str
    sigma_hit: float
    z_hit: float
    z_rand: float
    ray_stride: int
    max_likelihood_distance: float
    likelihood_upsample: int
    alpha_slow: float
    alpha_fast: float
    map_publish_period: float
    lost_threshold: float
    jump_distance: float
    jump_angle: float
    lost_hold: float
    lost_undo: float
    see_through: float
    checkpoint_file: str
    checkpoint_period: float
    resample_threshold: float
    cluster_radius: float
    random_injection: bool
    start_anchor_radius: float
    start_anchor_min_score: float
    parallel_min_particles: int
    seed: int
    mapping_pose_channel: str
    global_particles: int
    converged_xy: float
    converged_theta: float
    converged_weight: float
    converged_updates: int
    search_margin: float
    recover_margin: float
    doubt_threshold: float
    search_patience: float
    search_every: float
    search_stride: float
    search_heading_step: float
    search_sigma: float
    search_points: int
    search_peaks: int
    search_voxel: float
    search_window: float
    mode: str
    map_file: str
    global_localization: bool


@dataclass(frozen=True)
class GraphSlamConfig:
    """Graph SLAM (``slam.mode = "graph"``): scan matching, submaps, loop closure, pose graph."""

    max_range: float
    resolution: float
    sigma: float
    refine_resolution: float
    refine_sigma: float
    match_voxel: float
    match_points: int
    submap_voxel: float
    submap_scans: int
    node_distance: float
    node_angle: float
    local_window: float
    local_angle: float
    local_turn_share: float
    local_min_score: float
    translation_weight: float
    rotation_weight: float
    odometry_translation_weight: float
    odometry_rotation_weight: float
    odometry_margin: float
    loop_every: int
    loop_distance: float
    loop_min_gap: int
    loop_recent: int
    loop_candidates: int
    loop_points: int
    loop_window: float
    loop_angle: float
    loop_min_score: float
    loop_ambiguity: float
    loop_exclusion: float
    odometry_sigma_xy: float
    odometry_sigma_theta: float
    loop_sigma_xy: float
    loop_sigma_theta: float
    huber: float
    max_residual_xy: float
    max_residual_theta: float
    final_rounds: int
    final_weight: float
    final_sigma_xy: float
    final_sigma_theta: float
    final_tolerance: float


@dataclass(frozen=True)
class PlannerConfig:
    """Obstacle distance grid and A*."""

    robot_radius: float
    min_distance_to_obstacle: float
    max_distance_with_cost: float
    cost_exponent: float
    unknown_is_obstacle: bool
    replan_period: float
    landmarks: int


@dataclass(frozen=True)
class ExplorationConfig:
    """Frontier exploration that returns home."""

    min_frontier_length: float
    planning_clearance: float
    home_tolerance: float
    home_arrival_distance: float
    rate_hz: float
    replan_period: float
    goal_reached_distance: float
    target_search_radius: float
    blacklist_radius: float
    progress_distance: float
    stuck_timeout: float
    settle_time: float
    start_escape_radius: float
    plan_patience: float
    frontier_patience: float
    home_clearance: float
    home_backoff: float
    ban_retries: int
    retry_growth: float


@dataclass(frozen=True)
class LidarConfig:
    """Simulated RPLidar A1."""

    scan_period: float
    rays_per_scan: int
    angle_jitter: float
    period_jitter: float
    min_range: float
    max_range: float
    range_noise_sigma: float
    range_noise_fraction: float
    range_noise_clip: float
    dropout_probability: float
    grazing_dropout_angle: float


@dataclass(frozen=True)
class SimConfig:
    """Simulated MBot: world, firmware loop, motors, traction, IMU and faults."""

    world: str
    seed: int
    firmware_rate_hz: float
    physics_rate_hz: float
    left_dead_band_forward: float
    left_dead_band_backward: float
    right_dead_band_forward: float
    right_dead_band_backward: float
    left_slope_forward: float
    left_slope_backward: float
    right_slope_forward: float
    right_slope_backward: float
    motor_load: float
    motor_time_constant: float
    motor_noise: float
    motor_noise_time: float
    traction_noise: float
    traction_noise_time: float
    wheel_diameter_scale_left: float
    wheel_diameter_scale_right: float
    wheel_base_true: float
    gyro_bias: float
    gyro_noise: float
    gyro_drift: float
    accel_noise: float
    slip_probability: float
    slip_fraction: float
    slip_duration: float
    weak_wheel: str
    weak_wheel_factor: float
    weak_wheel_traction: float
    encoder_glitch_probability: float
    encoder_glitch_ticks: int


@dataclass(frozen=True)
class GuiConfig:
    """Browser GUI server."""

    host: str
    port: int
    update_hz: float
    max_message_bytes: int
    max_clients: int
    save_dir: str


@dataclass(frozen=True)
class FaultsConfig:
    """Injected faults (:mod:`botlab.missions.faults`, :mod:`botlab.runtime.message_faults`); all off by default."""

    scan_dropout_probability: float
    sector_dropout_probability: float
    sector_width: float
    outlier_probability: float
    gyro_bias_step_rate: float
    gyro_bias_step: float
    lose_channels: str
    lose_probability: float
    delay_channels: str
    delay: float
    delay_jitter: float
    restart_node: str
    restart_time: float
    restart_downtime: float
    kidnap_time: float
    kidnap_distance: float
    recovery_error: float


@dataclass(frozen=True)
class Config:
    robot: RobotConfig
    wheel_controller: WheelControllerConfig
    velocity_controller: VelocityControllerConfig
    odometry: OdometryConfig
    motion_controller: MotionControllerConfig
    slam: SlamConfig
    graph_slam: GraphSlamConfig
    planner: PlannerConfig
    exploration: ExplorationConfig
    lidar: LidarConfig
    sim: SimConfig
    gui: GuiConfig
    faults: FaultsConfig

    def replace(self, **sections: Any) -> "Config":
        """A copy with whole sections or ``section={key: value}`` changes applied (validated)."""
        data = self.to_dict()
        for name, changes in sections.items():
            if dataclasses.is_dataclass(changes) and not isinstance(changes, type):
                changes = dataclasses.asdict(changes)
            _merge(data, {name: changes}, "")
        return from_dict(data)

    def to_dict(self) -> dict[str, dict[str, Any]]:
        return dataclasses.asdict(self)

    def to_toml(self) -> str:
        """The whole configuration as TOML that :func:`load_config` reads back."""
        return config_toml(self.to_dict())


def config_toml(d: dict[str, dict[str, Any]]) -> str:
    """A ``{section: {key: value}}`` table as TOML (booleans, strings, numbers)."""
    out = []
    for section, values in d.items():
        out.append(f"[{section}]")
        for k, v in values.items():
            val = ("true" if v else "false") if isinstance(v, bool) else (f'"{v}"' if isinstance(v, str) else repr(v))
            out.append(f"{k} = {val}")
        out.append("")
    return "\n".join(out)


def _check_value(key: str, kind: type, value: Any) -> Any:
    if kind is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"config key {key}: expected true or false, got {value!r}")
        return value
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"config key {key}: expected an integer, got {value!r}")
        return value
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"config key {key}: expected a number, got {value!r}")
        value = float(value)
        if value != value or value in (float("inf"), float("-inf")):
            raise ConfigError(f"config key {key}: expected a finite number, got {value!r}")
        return value
    if kind is str:
        if not isinstance(value, str):
            raise ConfigError(f"config key {key}: expected a string, got {value!r}")
        return value
    raise ConfigError(f"config key {key}: unsupported type {kind}")


def _unknown_key(key: str, known: typing.Iterable[str]) -> ConfigError:
    """The error for an unknown key, with the closest known names at its level ("did you mean")."""
    name = key.rpartition(".")[2]
    close = difflib.get_close_matches(name, list(known), n=3, cutoff=0.6)
    if not close:   # a word of the name (slam.particles -> slam.num_particles)
        close = [k for k in known if name and (name in k.split("_") or k in name.split("_"))][:3]
    prefix = key[: len(key) - len(name)]
    return ConfigError(f"unknown config key {key}"
                       + (f"; did you mean {' or '.join(prefix + c for c in close)}?" if close else ""))


def _merge(base: dict, extra: dict, prefix: str) -> None:
    for k, v in extra.items():
        key = f"{prefix}{k}"
        if k not in base:
            raise _unknown_key(key, base)
        if isinstance(base[k], dict):
            if not isinstance(v, dict):
                raise ConfigError(f"config key {key}: expected a table of keys, got {v!r}")
            _merge(base[k], v, key + ".")
        else:
            if isinstance(v, dict):
                raise ConfigError(f"config key {key}: expected a value, got a table")
            base[k] = v


# (lower bound, upper bound, lower bound excluded) per key; keys absent here are unbounded.
_RULES: dict[str, tuple[float | None, float | None, bool]] = {
    k: (0.0, None, True) for k in (
        "robot.wheel_diameter", "robot.wheel_base", "robot.gear_ratio", "robot.encoder_resolution",
        "robot.radius", "robot.max_forward_speed", "robot.max_turn_speed",
        "wheel_controller.rate_hz", "motion_controller.rate_hz", "slam.num_particles",
        "slam.map_width", "slam.map_height", "slam.meters_per_cell", "slam.max_laser_distance",
        "slam.sigma_hit", "slam.ray_stride", "slam.likelihood_upsample", "lidar.scan_period", "lidar.rays_per_scan",
        "lidar.max_range", "sim.firmware_rate_hz", "sim.physics_rate_hz", "exploration.rate_hz",
        "gui.max_message_bytes", "gui.max_clients", "gui.update_hz",
        "velocity_controller.moving_average_length",
    )
}
_RULES.update({
    "slam.hit_odds": (0, 127, False), "slam.miss_odds": (0, 127, False), "slam.hit_gap": (0, None, False),
    "slam.outlier_tolerance": (0.0, None, False), "slam.wall_odds": (0, 127, False),
    "slam.parallel_min_particles": (0, None, False),
    "slam.z_hit": (0.0, 1.0, False), "slam.z_rand": (0.0, 1.0, False),
    "slam.resample_threshold": (0.0, 1.0, False), "slam.cluster_radius": (0.0, None, True),
    "slam.global_particles": (0, None, True), "slam.converged_weight": (0.0, 1.0, False),
    "slam.search_margin": (0.0, None, False), "slam.recover_margin": (0.0, None, False),
    "slam.start_anchor_radius": (0.0, None, False), "slam.start_anchor_min_score": (0.0, 1.0, False),
    "slam.doubt_threshold": (0.0, 1.0, False), "slam.search_patience": (0.0, None, False), "slam.search_every": (0.0, None, False),
    **{f"slam.search_{k}": (0, None, True) for k in ("stride", "heading_step", "sigma", "points", "peaks", "voxel", "window")},
    "lidar.dropout_probability": (0.0, 1.0, False), "sim.slip_probability": (0.0, 1.0, False),
    "sim.encoder_glitch_probability": (0.0, 1.0, False), "gui.port": (0, 65535, False),
})
_RULES.update({
    **{f"sim.{k}": (0.0, None, True) for k in (
        "left_slope_forward", "left_slope_backward", "right_slope_forward", "right_slope_backward",
        "motor_noise_time", "traction_noise_time", "slip_duration", "wheel_base_true",
        "wheel_diameter_scale_left", "wheel_diameter_scale_right", "weak_wheel_factor",
        "weak_wheel_traction", "encoder_glitch_ticks")},
    **{f"sim.{k}": (0.0, None, False) for k in (
        "motor_time_constant", "motor_noise", "traction_noise", "gyro_noise", "gyro_drift",
        "accel_noise")},
    **{f"sim.{k}": (0.0, 0.99, False) for k in (
        "left_dead_band_forward", "left_dead_band_backward", "right_dead_band_forward",
        "right_dead_band_backward", "motor_load")},
    "sim.slip_fraction": (0.0, 1.0, False),
    "lidar.range_noise_clip": (0.0, None, True), "lidar.min_range": (0.0, None, False),
    "lidar.range_noise_sigma": (0.0, None, False), "lidar.range_noise_fraction": (0.0, None, False),
    "lidar.angle_jitter": (0.0, None, False), "lidar.period_jitter": (0.0, None, False),
})
_RULES.update({
    **{f"faults.{k}": (0.0, 1.0, False) for k in (
        "scan_dropout_probability", "sector_dropout_probability", "outlier_probability",
        "lose_probability")},
    **{f"faults.{k}": (0.0, None, False) for k in (
        "gyro_bias_step_rate", "delay", "delay_jitter", "restart_time", "kidnap_time",
        "kidnap_distance")},
    "faults.sector_width": (0.0, 6.283185307179586, True),
    "slam.jump_distance": (0.0, None, True), "slam.jump_angle": (0.0, None, True),
    "slam.lost_hold": (0.0, None, False), "slam.lost_undo": (0.0, None, False),
    "slam.see_through": (0.0, 1.0, False), "slam.checkpoint_period": (0.0, None, True),
    "motion_controller.pose_jump_distance": (0.0, None, True),
    "motion_controller.pose_jump_angle": (0.0, None, True),
    "faults.restart_downtime": (0.0, None, True), "faults.recovery_error": (0.0, None, True),
    "motion_controller.slip_threshold": (0.0, None, True), "motion_controller.slip_window": (0.0, None, True),
    "motion_controller.slip_hold": (0.0, None, False), "motion_controller.slip_speed_scale": (0.0, 1.0, True),
    "motion_controller.stop_half_width": (0.0, None, False), "motion_controller.stop_gap": (0.0, None, False),
    "motion_controller.stop_time": (0.0, None, True),
    "exploration.plan_patience": (0.0, None, True), "exploration.frontier_patience": (0.0, None, True), "exploration.home_clearance": (0.0, None, True), "exploration.home_backoff": (0.0, None, False),
    "exploration.ban_retries": (0, None, False), "exploration.retry_growth": (0.0, None, True),
})
# Keys that size memory or work: upper bounds far above any sane use, below what hangs or
# exhausts the machine (the memory they need together is checked in _check_work).
_RULES.update({
    "slam.num_particles": (0.0, 1_000_000, True), "slam.global_particles": (0.0, 5_000_000, True),
    "slam.map_width": (0.0, 100_000, True), "slam.map_height": (0.0, 100_000, True),
    "slam.meters_per_cell": (0.001, 10.0, False), "slam.likelihood_upsample": (0.0, 16, True),
    "slam.ray_stride": (0.0, 100_000, True), "slam.search_points": (0, 1_000_000, True),
    "slam.search_peaks": (0, 10_000, True),
    "slam.map_publish_period": (0.0, None, True), "slam.seed": (0, 2**63 - 1, False),
    "slam.k1": (0.0, None, False), "slam.k2": (0.0, None, False),
    **{f"slam.alpha{i}": (0.0, None, False) for i in range(1, 5)},
    "slam.converged_updates": (0, None, False),
    "lidar.rays_per_scan": (0.0, 10_000, True), "lidar.scan_period": (0.001, 10.0, False),
    "sim.physics_rate_hz": (0.0, 100_000, True), "sim.firmware_rate_hz": (0.0, 10_000, True),
    "sim.seed": (0, 2**63 - 1, False),
    "wheel_controller.rate_hz": (0.0, 10_000, True), "motion_controller.rate_hz": (0.0, 1_000, True),
    "exploration.rate_hz": (0.0, 1_000, True), "gui.update_hz": (0.0, 1_000, True),
    "gui.max_message_bytes": (0.0, 16 * 2**20, True), "gui.max_clients": (0.0, 1_000, True),
    "velocity_controller.moving_average_length": (0.0, 100_000, True),
    "exploration.max_home_attempts": (0, 1_000_000, False),
    **{f"graph_slam.{k}": (0.0, None, True) for k in (
        "max_range", "resolution", "sigma", "match_points", "submap_scans", "local_window",
        "local_angle", "loop_every", "loop_distance", "loop_candidates", "loop_points", "loop_window", "loop_angle",
        "loop_exclusion", "odometry_sigma_xy", "odometry_sigma_theta", "loop_sigma_xy",
        "loop_sigma_theta", "huber", "max_residual_xy", "max_residual_theta", "final_sigma_xy",
        "final_sigma_theta")},
    **{f"graph_slam.{k}": (0.0, None, False) for k in (
        "match_voxel", "submap_voxel", "refine_resolution", "refine_sigma", "node_distance", "node_angle", "local_turn_share", "translation_weight",
        "rotation_weight", "odometry_translation_weight", "odometry_rotation_weight", "loop_min_gap", "loop_recent",
        "final_rounds", "final_weight", "final_tolerance")},
    **{f"graph_slam.{k}": (0.0, 1.0, False) for k in ("local_min_score", "loop_min_score", "loop_ambiguity", "odometry_margin")},
})
_CHOICES: dict[str, tuple[str, ...]] = {
    "motion_controller.mode": ("turn-straight", "smooth"),
    "motion_controller.pose_source": ("auto", "SLAM_POSE", "ODOMETRY", "TRUE_POSE"),
    "slam.action_model": ("k1k2", "alpha"),
    "slam.sensor_model": ("likelihood-field", "endpoint"),
    "slam.mapping_pose_channel": ("TRUE_POSE", "SLAM_POSE"),
    "slam.mode": ("full", "mapping-only", "localization-only", "action-only", "graph"),
    "sim.weak_wheel": ("none", "left", "right"),
    "faults.restart_node": ("", "slam", "motion_controller", "exploration"),
}


def _check_range(key: str, v: Any) -> None:
    lo, hi, exclusive = _RULES.get(key, (None, None, False))
    if lo is not None and (v <= lo if exclusive else v < lo):
        raise ConfigError(f"config key {key}: must be {'>' if exclusive else '>='} {lo}, got {v!r}")
    if hi is not None and v > hi:
        raise ConfigError(f"config key {key}: must be <= {hi}, got {v!r}")
    if key in _CHOICES and v not in _CHOICES[key]:
        raise ConfigError(f"config key {key}: must be one of {', '.join(_CHOICES[key])}, got {v!r}")


def from_dict(data: dict[str, Any]) -> Config:
    """Validate a full nested dict and build the :class:`Config`."""
    sections = {}
    for sec_name, cls in typing.get_type_hints(Config).items():
        raw = data.get(sec_name)
        if not isinstance(raw, dict):
            raise ConfigError(f"config section {sec_name} is missing")
        hints = typing.get_type_hints(cls)
        unknown = set(raw) - set(hints)
        if unknown:
            raise _unknown_key(f"{sec_name}.{sorted(unknown)[0]}", hints)
        values = {}
        for name, kind in hints.items():
            key = f"{sec_name}.{name}"
            if name not in raw:
                raise ConfigError(f"config key {key} is missing")
            values[name] = _check_value(key, kind, raw[name])
            _check_range(key, values[name])
        sections[sec_name] = cls(**values)
    unknown = set(data) - set(sections)
    if unknown:
        raise ConfigError(f"unknown config key {sorted(unknown)[0]}")
    config = Config(**sections)
    _check_work(config)
    return config


def _memory_bytes() -> int:
    """This machine's physical memory."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return 8 * 2**30


def _check_work(c: Config) -> None:
    """Keys that together size memory: the map (int8 cells, a float32 likelihood table
    ``likelihood_upsample`` squared times finer, a distance grid) and the particles (about 100
    bytes each, and a ray per particle per scan in float64). Refused beyond half of memory."""
    if c.lidar.min_range >= c.lidar.max_range:
        raise ConfigError(f"config key lidar.min_range: must be below lidar.max_range ({c.lidar.max_range:g}), "
                          f"got {c.lidar.min_range:g}")
    s = c.slam
    cells = s.map_width * s.map_height
    need = cells * (1 + 8 + 4 * s.likelihood_upsample ** 2) \
        + max(s.num_particles, s.global_particles) * (100 + 8 * c.lidar.rays_per_scan // max(1, s.ray_stride))
    have = _memory_bytes()
    if need > have / 2:
        raise ConfigError(
            f"config keys slam.map_width x slam.map_height ({s.map_width} x {s.map_height}), "
            f"slam.likelihood_upsample ({s.likelihood_upsample}) and slam.num_particles / "
            f"global_particles ({s.num_particles} / {s.global_particles}) need about "
            f"{need / 2**30:.1f} GiB, more than half of this machine's {have / 2**30:.1f} GiB")


def _parse_value(text: str) -> Any:
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def parse_override(item: str) -> dict[str, Any]:
    """``section.key=value`` (value in TOML syntax; bare words are strings) as a nested dict."""
    if "=" not in item:
        raise ConfigError(f"config override {item!r}: expected section.key=value")
    path, text = item.split("=", 1)
    parts = path.strip().split(".")
    if len(parts) != 2 or not all(parts):
        raise ConfigError(f"config override {item!r}: expected section.key=value")
    return {parts[0]: {parts[1]: _parse_value(text.strip())}}


def _read_toml(path: Path) -> dict[str, Any]:
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such config file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not UTF-8 text (TOML files are UTF-8)") from None
    except IsADirectoryError:
        raise ConfigError(f"{path}: is a folder, not a config file") from None


def load_config(path: str | Path | None = None, overrides: list[str] | tuple[str, ...] = ()) -> Config:
    """Defaults, then the user file ``path``, then ``section.key=value`` overrides."""
    data = _read_toml(DEFAULT_FILE)
    if path is not None:
        user = _read_toml(Path(path))
        try:
            _merge(data, user, "")
        except ConfigError as exc:
            raise ConfigError(f"{path}: {exc}") from None
    for item in overrides:
        _merge(data, parse_override(item), "")
    return from_dict(data)


def default_config() -> Config:
    """The packaged defaults."""
    return _DEFAULT


_DEFAULT = load_config()
