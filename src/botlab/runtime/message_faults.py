"""Lost, delayed and corrupted messages on chosen channels, seeded: the network faults of a
robot (a lossy link, a loaded process, a flaky sensor driver) injected between every publisher
and every subscriber of a :class:`~botlab.runtime.bus.Bus`.

:meth:`MessageFaults.install` puts itself on a bus as its interceptor, so it can be added to a
runner that is already built, with its nodes attached. Rules act on what a node publishes,
before any subscriber sees it, in this order: the channel's transforms (each may change the
encoded message or drop it, e.g. the lidar faults of :mod:`botlab.missions.faults`), then loss (each
message independently with a probability), then delay (a fixed delay plus a uniform jitter,
which can reorder messages). Delays use the runner's clock and ``call_at`` (the lockstep or the
real-time runner); the delayed message is sent when the runner reaches its time.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

from botlab.runtime.bus import Bus

# A transform takes the encoded message and returns it (changed or not), or None to drop it.
Transform = Callable[[bytes], bytes | None]


@dataclass(frozen=True)
class ChannelFault:
    """Loss probability (per message) and delay (s, plus a uniform jitter in [0, jitter])."""

    lose_probability: float = 0.0
    delay: float = 0.0
    jitter: float = 0.0


class MessageFaults:
    """Per-channel loss, delay and transforms drawn from one seeded generator, on one bus."""

    def __init__(self, bus: Bus, seed: int | None = 0,
                 clock: Callable[[], int] | None = None,
                 call_at: Callable[[int, Callable[[int], None]], None] | None = None) -> None:
        self.bus = bus
        self.rng = np.random.default_rng(seed)
        self.clock, self.call_at = clock, call_at
        self.faults: dict[str, ChannelFault] = {}
        self.transforms: dict[str, list[Transform]] = {}
        self.lost: Counter[str] = Counter()
        self.delayed: Counter[str] = Counter()

    @classmethod
    def install(cls, runner, seed: int | None = 0) -> MessageFaults:
        """Intercept everything published on ``runner``'s bus, delaying with its clock."""
        faults = cls(runner.bus, seed, runner.clock, runner.call_at)
        runner.bus.interceptor = faults
        return faults

    def lose(self, channels: Iterable[str], probability: float) -> None:
        """Lose each message on ``channels`` with ``probability``."""
        for ch in channels:
            old = self.faults.get(ch, ChannelFault())
            self.faults[ch] = ChannelFault(float(probability), old.delay, old.jitter)

    def delay(self, channels: Iterable[str], seconds: float, jitter: float = 0.0) -> None:
        """Deliver each message on ``channels`` ``seconds`` (+ uniform [0, jitter]) late."""
        for ch in channels:
            old = self.faults.get(ch, ChannelFault())
            self.faults[ch] = ChannelFault(old.lose_probability, float(seconds), float(jitter))

    def transform(self, channel: str, fn: Transform) -> None:
        """Pass each message on ``channel`` through ``fn`` (after earlier transforms)."""
        self.transforms.setdefault(channel, []).append(fn)

    def __call__(self, channel: str, data: bytes) -> None:
        for fn in self.transforms.get(channel, ()):
            out = fn(data)
            if out is None:
                self.lost[channel] += 1
                return
            data = out
        fault = self.faults.get(channel)
        if fault is None:
            self.bus.send(channel, data)
            return
        if fault.lose_probability > 0.0 and self.rng.random() < fault.lose_probability:
            self.lost[channel] += 1
            return
        wait = fault.delay + (self.rng.uniform(0.0, fault.jitter) if fault.jitter > 0.0 else 0.0)
        if wait <= 0.0:
            self.bus.send(channel, data)
            return
        if self.call_at is None or self.clock is None:
            raise RuntimeError("MessageFaults: delaying messages needs a runner's clock and call_at")
        self.delayed[channel] += 1
        self.call_at(self.clock() + max(1, round(wait * 1e6)), lambda _t: self.bus.send(channel, data))

    def report(self) -> dict[str, dict[str, int]]:
        """Messages lost and delayed, per channel."""
        return {"lost": dict(self.lost), "delayed": dict(self.delayed)}
