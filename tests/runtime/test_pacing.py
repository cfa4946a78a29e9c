"""Pacing a lockstep run to the wall clock (with a fake clock: no timed assertions)."""

from __future__ import annotations

import pytest

from botlab.runtime.lockstep import LockstepRunner
from botlab.runtime.node import Node
from botlab.runtime.pacing import PacedRunner


class Ticker(Node):
    def __init__(self) -> None:
        super().__init__()
        self.ticks: list[int] = []
        self.every(0.01, self.ticks.append)


class FakeClock:
    """Wall time that moves only when the runner sleeps, plus ``work`` s per simulated second."""

    def __init__(self, runner: LockstepRunner, work: float = 0.0) -> None:
        self.t = 100.0
        self.runner, self.work = runner, work
        self.sleeps: list[float] = []
        self._last_sim = runner.utime

    def clock(self) -> float:
        self.t += (self.runner.utime - self._last_sim) / 1e6 * self.work
        self._last_sim = self.runner.utime
        return self.t

    def sleep(self, s: float) -> None:
        self.sleeps.append(s)
        self.t += s


@pytest.mark.parametrize("speed", [0.5, 1.0, 4.0])
def test_simulated_time_keeps_to_wall_time(speed):
    node = Ticker()
    runner = LockstepRunner([node])
    fake = FakeClock(runner)
    paced = PacedRunner(runner, speed=speed, slice_s=0.01, clock=fake.clock, sleep=fake.sleep)
    stats = paced.run(duration_s=2.0)
    assert stats.sim_s == pytest.approx(2.0)
    assert stats.wall_s == pytest.approx(2.0 / speed, abs=0.02)
    assert len(node.ticks) == 200 and stats.dropped_s == 0


def test_a_slow_cpu_drops_time_instead_of_racing():
    runner = LockstepRunner([Ticker()])
    fake = FakeClock(runner, work=2.0)  # each simulated second costs two wall seconds
    stats = PacedRunner(runner, slice_s=0.01, max_lag_s=0.1, clock=fake.clock, sleep=fake.sleep).run(3.0)
    assert stats.sim_s == pytest.approx(3.0)
    assert stats.dropped_s > 0
    assert len(fake.sleeps) <= 1  # behind from the first slice on: no sleeping


def test_request_stop_from_outside_ends_the_run():
    runner = LockstepRunner([Ticker()])
    paced = PacedRunner(runner)
    runner.call_at(50_000, lambda _t: paced.request_stop())
    stats = paced.run()
    assert 0.05 <= stats.sim_s < 0.2
