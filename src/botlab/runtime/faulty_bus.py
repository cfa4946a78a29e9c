"""A bus that loses, delays and corrupts messages on chosen channels, seeded: the network
faults of a robot (a lossy link, a loaded process, a flaky sensor driver) injected between
every publisher and every subscriber.

Rules act on what a node publishes, before any subscriber sees it, in this order: the
channel's transforms (each may change the encoded message or drop it, e.g. the lidar faults of
:mod:`botlab.sim.faults`), then loss (each message independently with a probability), then
delay (a fixed delay plus a uniform jitter, which can reorder messages). Delays need a
scheduler: :meth:`FaultyBus.bind` it to a runner's clock and ``call_at`` (the lockstep or the
real-time runner); the delayed message is published when the runner reaches its time.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from botlab.runtime.bus import MEMQ, Bus

# A transform takes the encoded message and returns it (changed or not), or None to drop it.
Transform = Callable[[bytes], bytes | None]


@dataclass(frozen=True)
class ChannelFault:
    """Loss probability (per message) and delay (s, plus a uniform jitter in [0, jitter])."""

    lose_probability: float = 0.0
    delay: float = 0.0
    jitter: float = 0.0


class FaultyBus(Bus):
    """:class:`Bus` with per-channel loss, delay and transforms drawn from one seeded generator."""

    def __init__(self, url: str = MEMQ, seed: int | None = 0) -> None:
        super().__init__(url)
        self.rng = np.random.default_rng(seed)
        self.faults: dict[str, ChannelFault] = {}
        self.transforms: dict[str, list[Transform]] = {}
        self.lost: Counter[str] = Counter()
        self.delayed: Counter[str] = Counter()
        self.transformed: Counter[str] = Counter()
        self._clock: Callable[[], int] | None = None
        self._call_at: Callable[[int, Callable[[int], None]], None] | None = None

    def bind(self, clock: Callable[[], int], call_at: Callable[[int, Callable[[int], None]], None]) -> None:
        """Give the bus the runner's clock (us) and one-shot scheduler, which delays need."""
        self._clock, self._call_at = clock, call_at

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

    def publish(self, channel: str, msg: Any) -> None:
        data = bytes(msg if isinstance(msg, (bytes, bytearray)) else msg.encode())
        for fn in self.transforms.get(channel, ()):
            out = fn(data)
            self.transformed[channel] += 1
            if out is None:
                self.lost[channel] += 1
                return
            data = out
        fault = self.faults.get(channel)
        if fault is None:
            super().publish(channel, data)
            return
        if fault.lose_probability > 0.0 and self.rng.random() < fault.lose_probability:
            self.lost[channel] += 1
            return
        wait = fault.delay + (self.rng.uniform(0.0, fault.jitter) if fault.jitter > 0.0 else 0.0)
        if wait <= 0.0:
            super().publish(channel, data)
            return
        if self._call_at is None or self._clock is None:
            raise RuntimeError("FaultyBus: bind() it to a runner before delaying messages")
        self.delayed[channel] += 1
        self._call_at(self._clock() + max(1, round(wait * 1e6)),
                      lambda _t: Bus.publish(self, channel, data))

    def report(self) -> dict[str, dict[str, int]]:
        """Messages lost, delayed and passed through a transform, per channel."""
        return {"lost": dict(self.lost), "delayed": dict(self.delayed),
                "transformed": dict(self.transformed)}
