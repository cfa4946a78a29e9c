"""Motor calibration: the loaded wheel speed as a linear function of duty, per wheel and direction.

The lab's ``mbot_calibrate`` drives each motor through a duty sweep, records the steady-state
wheel speed, and fits ``duty = intercept + slope * speed`` for each wheel and each direction.
The firmware uses that line as the wheel controller's feed-forward. Speeds here are wheel-rim
speeds in m/s, positive forward for the robot (encoder polarity applied); duties are positive
forward (motor polarity not applied). The dead band is the largest duty magnitude at which the
wheel did not turn.

File format (TOML)::

    source = "sim sweep ..."
    [left.forward]
    slope = 0.80        # duty per (m/s)
    intercept = 0.10    # duty
    dead_band = 0.11    # duty
    [left.backward]  ...  [right.forward]  ...  [right.backward] ...

The real lab tables (``calibrationMotor{1,3}.txt``: ``Duty Speed Current`` with speed in RPM,
positive duties only) are read by :func:`read_table`.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from botlab.errors import BotlabError
from botlab.fileio import atomic_open

DEFAULT_FILE = Path(__file__).with_name("default_calibration.toml")
WHEELS = ("left", "right")
DIRECTIONS = ("forward", "backward")


class CalibrationError(BotlabError):
    """A calibration file, table or sweep is unusable."""


@dataclass(frozen=True)
class MotorFit:
    """One wheel in one direction: ``|duty| = intercept + slope * |speed|`` above the dead band."""

    slope: float       # duty per (m/s)
    intercept: float   # duty
    dead_band: float   # duty

    def duty(self, speed: float) -> float:
        """Feed-forward duty magnitude for a wheel-speed magnitude (m/s)."""
        return self.intercept + self.slope * abs(speed)

    def speed(self, duty: float) -> float:
        """The speed magnitude (m/s) this fit predicts for a duty magnitude; 0 in the dead band."""
        duty = abs(duty)
        if duty <= self.dead_band or duty <= self.intercept:
            return 0.0
        return (duty - self.intercept) / self.slope


@dataclass(frozen=True)
class MotorCalibration:
    """The four fits of a robot, keyed ``(wheel, direction)``."""

    left_forward: MotorFit
    left_backward: MotorFit
    right_forward: MotorFit
    right_backward: MotorFit
    source: str = ""

    def fit(self, wheel: str, direction: str) -> MotorFit:
        return getattr(self, f"{wheel}_{direction}")

    def feedforward(self, wheel: str, speed: float) -> float:
        """Signed duty (positive forward) that drives ``wheel`` at ``speed`` m/s when loaded."""
        if speed == 0.0:
            return 0.0
        fit = self.fit(wheel, "forward" if speed > 0 else "backward")
        return math.copysign(fit.duty(speed), speed)

    @classmethod
    def from_fits(cls, fits: dict[tuple[str, str], MotorFit], source: str = "") -> MotorCalibration:
        return cls(**{f"{w}_{d}": fits[(w, d)] for w in WHEELS for d in DIRECTIONS}, source=source)

    def to_toml(self) -> str:
        lines = [
            "# botlab motor calibration: |duty| = intercept + slope * |speed| above the dead band;",
            "# speed is the loaded wheel-rim speed in m/s (positive forward), duty in [0, 1].",
            f"source = {_toml_string(self.source)}",
        ]
        for w in WHEELS:
            for d in DIRECTIONS:
                f = self.fit(w, d)
                lines += ["", f"[{w}.{d}]", f"slope = {f.slope:.6f}        # duty per (m/s)",
                          f"intercept = {f.intercept:.6f}    # duty", f"dead_band = {f.dead_band:.6f}    # duty"]
        return "\n".join(lines) + "\n"


def _toml_string(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def load_calibration(path: str | Path | None = None) -> MotorCalibration:
    """Read a calibration file (None: the packaged default)."""
    path = Path(path) if path else DEFAULT_FILE
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise CalibrationError(f"{path}: no such calibration file") from None
    except tomllib.TOMLDecodeError as exc:
        raise CalibrationError(f"{path}: not valid TOML ({exc})") from None
    fits = {}
    for w in WHEELS:
        for d in DIRECTIONS:
            table = data.get(w, {}).get(d) if isinstance(data.get(w), dict) else None
            if not isinstance(table, dict):
                raise CalibrationError(f"{path}: missing table [{w}.{d}]")
            values = {}
            for key in ("slope", "intercept", "dead_band"):
                v = table.get(key)
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                    raise CalibrationError(f"{path}: [{w}.{d}] {key} must be a finite number, got {v!r}")
                values[key] = float(v)
            if values["slope"] <= 0:
                raise CalibrationError(f"{path}: [{w}.{d}] slope must be > 0, got {values['slope']!r}")
            if not 0 <= values["intercept"] < 1 or not 0 <= values["dead_band"] < 1:
                raise CalibrationError(f"{path}: [{w}.{d}] intercept and dead_band must be in [0, 1)")
            fits[(w, d)] = MotorFit(**values)
    source = data.get("source", "")
    return MotorCalibration.from_fits(fits, source=str(source))


def save_calibration(cal: MotorCalibration, path: str | Path) -> Path:
    """Write ``cal`` to ``path`` atomically."""
    with atomic_open(path) as fh:
        fh.write(cal.to_toml())
    return Path(path)


def fit_sweep(duty, speed, moving_fraction: float = 0.03, still_fraction: float = 0.01) -> MotorFit:
    """Least-squares ``|duty| = intercept + slope * |speed|`` over the samples where the wheel turns.

    ``duty`` and ``speed`` are one direction of a sweep (m/s). The line is fitted to the samples
    faster than ``moving_fraction`` of the sweep's largest speed (just above the dead band the
    real motors are not yet linear); the dead band is the largest duty whose speed stayed under
    ``still_fraction`` of it.
    """
    duty = np.abs(np.asarray(duty, dtype=float))
    speed = np.abs(np.asarray(speed, dtype=float))
    if duty.shape != speed.shape or duty.ndim != 1:
        raise CalibrationError("sweep: duty and speed must be 1-D arrays of one length")
    if speed.size == 0 or speed.max() <= 0:
        raise CalibrationError("sweep: the wheel never turned")
    moving = speed > moving_fraction * speed.max()
    if moving.sum() < 3:
        raise CalibrationError(f"sweep: only {int(moving.sum())} samples with the wheel turning; need 3")
    slope, intercept = np.polyfit(speed[moving], duty[moving], 1)
    if slope <= 0:
        raise CalibrationError("sweep: speed does not rise with duty")
    still = duty[speed <= still_fraction * speed.max()]
    dead_band = float(still.max()) if still.size else 0.0
    return MotorFit(float(slope), float(max(intercept, 0.0)), dead_band)


def read_table(path: str | Path, wheel_diameter: float) -> tuple[np.ndarray, np.ndarray, int]:
    """A lab calibration table: (duty, signed speed in m/s, sign of speed at full duty).

    The tables give the wheel speed in RPM; ``wheel_diameter`` (m) converts it to rim speed.
    """
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except FileNotFoundError:
        raise CalibrationError(f"{path}: no such calibration table") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise CalibrationError(f"{path}: cannot read ({exc})") from None
    rows = []
    for n, line in enumerate(lines, start=1):
        parts = line.split()
        if not parts or (n == 1 and not _is_number(parts[0])):
            continue
        if len(parts) < 2 or not all(_is_number(p) for p in parts[:2]):
            raise CalibrationError(f"{path}:{n}: expected 'duty speed [current]', got {line.strip()!r}")
        rows.append((float(parts[0]), float(parts[1])))
    if len(rows) < 3:
        raise CalibrationError(f"{path}: fewer than 3 rows")
    table = np.array(rows)
    speed = table[:, 1] * math.pi * wheel_diameter / 60.0
    polarity = 1 if speed[np.argmax(np.abs(table[:, 0]))] >= 0 else -1
    return table[:, 0], speed, polarity


def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def fit_tables(paths: list[str | Path], wheel_diameter: float) -> tuple[MotorCalibration, dict]:
    """Fit the lab's tables: one file gives both wheels, two give left then right.

    The tables hold one direction only, so each wheel's fit serves both directions.
    Returns the calibration and, per wheel, the samples (for the plot) and the motor polarity.
    """
    if not 1 <= len(paths) <= 2:
        raise CalibrationError("give one table (both wheels) or two (left, then right)")
    per_wheel = {}
    fits = {}
    for wheel, path in zip(WHEELS, list(paths) * (3 - len(paths))):
        duty, speed, polarity = read_table(path, wheel_diameter)
        fit = fit_sweep(duty, speed)
        fits[(wheel, "forward")] = fits[(wheel, "backward")] = fit
        per_wheel[wheel] = {"file": str(path), "duty": duty, "speed": np.abs(speed), "polarity": polarity}
    source = "lab tables " + ", ".join(Path(p).name for p in paths)
    return MotorCalibration.from_fits(fits, source=source), per_wheel
