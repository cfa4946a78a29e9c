"""Step-response figures of a measured speed: rise time, overshoot, steady-state error.

For a step from 0 to ``target`` at ``t_step`` (s), held until ``t_end`` (s):

- rise time: from the first crossing of 10 % of ``target`` to the first crossing of 90 % (s);
- overshoot: ``(max y - target) / |target|`` in percent (0 when it never exceeds the target),
  taken as the peak in the direction of the step;
- steady-state error: ``target`` minus the mean of ``y`` over the last ``steady_fraction`` of the
  hold (same unit as ``y``), and its standard deviation (the ripple).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class StepResponse:
    target: float
    rise_time: float            # s (nan if it never reached 90 %)
    overshoot_percent: float
    steady_state_error: float   # target - steady mean
    steady_state_ripple: float  # standard deviation over the steady window
    steady_mean: float

    def to_dict(self) -> dict:
        return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in asdict(self).items()}


def _first_crossing(t: np.ndarray, y: np.ndarray, level: float) -> float:
    """Time (s) of the first sample at or past ``level`` (linearly interpolated), nan if none."""
    idx = np.flatnonzero(y >= level)
    if idx.size == 0:
        return math.nan
    i = int(idx[0])
    if i == 0 or y[i] == y[i - 1]:
        return float(t[i])
    return float(t[i - 1] + (level - y[i - 1]) * (t[i] - t[i - 1]) / (y[i] - y[i - 1]))


def step_response(t, y, target: float, t_step: float, t_end: float,
                  steady_fraction: float = 0.3) -> StepResponse:
    """Figures of the response ``y(t)`` (arrays) to a step to ``target`` over [t_step, t_end]."""
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if target == 0:
        raise ValueError("a step needs a non-zero target")
    window = (t >= t_step) & (t <= t_end)
    if window.sum() < 3:
        raise ValueError("fewer than 3 samples during the step")
    sign = math.copysign(1.0, target)
    tw, yw = t[window], sign * y[window]      # flip a negative step so the response rises
    mag = abs(target)
    rise = _first_crossing(tw, yw, 0.9 * mag) - _first_crossing(tw, yw, 0.1 * mag)
    overshoot = max(0.0, (float(yw.max()) - mag) / mag * 100.0)
    steady = tw >= t_end - steady_fraction * (t_end - t_step)
    mean = float(yw[steady].mean())
    return StepResponse(target=float(target), rise_time=float(rise), overshoot_percent=overshoot,
                        steady_state_error=sign * (mag - mean), steady_state_ripple=float(yw[steady].std()),
                        steady_mean=sign * mean)
