"""Pacing a lockstep simulation to the wall clock, for a person watching it (the GUI).

The lockstep runner advances simulated time as fast as the CPU allows. :func:`run_paced` runs
it in short slices of simulated time and sleeps so that simulated time keeps step with wall
time (times ``speed``). Nodes still see only simulated time; only this runner reads the wall
clock. When the CPU cannot keep up, the simulation falls behind at most ``max_lag_s`` and then
drops the difference, so that it never races to catch up after a stall.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from botlab.runtime.lockstep import LockstepRunner


@dataclass
class PacingStats:
    """What a paced run did: simulated and wall seconds, and simulated seconds dropped."""

    sim_s: float = 0.0
    wall_s: float = 0.0
    dropped_s: float = 0.0

    @property
    def real_time_factor(self) -> float:
        return self.sim_s / self.wall_s if self.wall_s > 0 else 0.0


class PacedRunner:
    """Drive a :class:`LockstepRunner` at ``speed`` x real time until a deadline, ``stop()``
    or :meth:`request_stop` (which another thread may call)."""

    def __init__(self, runner: LockstepRunner, speed: float = 1.0, slice_s: float = 0.01,
                 max_lag_s: float = 0.25, clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] | None = None) -> None:
        if speed <= 0 or slice_s <= 0 or max_lag_s <= 0:
            raise ValueError("speed, slice_s and max_lag_s must be positive")
        self.runner = runner
        self.speed = speed
        self.slice_us = max(1, round(slice_s * 1e6))
        self.max_lag_us = max(self.slice_us, round(max_lag_s * 1e6))
        self._stop = threading.Event()
        self.clock = clock
        # Sleeping waits on the stop event, so that request_stop ends a sleep at once.
        self.sleep = sleep or self._stop.wait
        self.stats = PacingStats()

    def request_stop(self) -> None:
        self._stop.set()

    def run(self, duration_s: float | None = None, stop: Callable[[], bool] | None = None) -> PacingStats:
        """Run ``duration_s`` simulated seconds (None: until stopped); return the stats."""
        r = self.runner
        sim0 = r.utime
        end = None if duration_s is None else sim0 + round(duration_s * 1e6)
        wall0 = self.clock()
        offset = 0  # simulated microseconds dropped so far
        while not self._stop.is_set() and (end is None or r.utime < end):
            due = sim0 + round((self.clock() - wall0) * 1e6 * self.speed) - offset
            if due - r.utime > self.max_lag_us:
                # Too far behind: let the lag go rather than run flat out to catch up.
                offset += due - r.utime - self.max_lag_us
                due = r.utime + self.max_lag_us
            target = r.utime + self.slice_us if end is None else min(r.utime + self.slice_us, end)
            if due < target:
                self.sleep(min((target - due) / 1e6 / self.speed, 0.05))
                continue
            r.run_until(due if end is None else min(due, end), stop)
            if stop is not None and stop():
                break
        self.stats = PacingStats((r.utime - sim0) / 1e6, self.clock() - wall0, offset / 1e6)
        return self.stats


def run_paced(runner: LockstepRunner, duration_s: float | None = None, speed: float = 1.0,
              stop: Callable[[], bool] | None = None) -> PacingStats:
    """Run ``runner`` for ``duration_s`` simulated seconds at ``speed`` x real time."""
    return PacedRunner(runner, speed).run(duration_s, stop)
