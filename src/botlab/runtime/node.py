"""The node base: subscriptions, periodic ticks at a rate, and publishing.

A node never reads the wall clock: :meth:`Node.now` is the runtime's clock, simulated time in
the lockstep runner and wall time in the real-time runner. The same node code runs in both.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from botlab.runtime.bus import Bus


@dataclass
class Timer:
    """A periodic tick: ``callback(utime)`` every ``period_us`` microseconds."""

    period_us: int
    callback: Callable[[int], None]
    name: str


class Node:
    """Base of every node. Subclasses call :meth:`subscribe` and :meth:`every` in ``__init__``."""

    name = "node"

    def __init__(self) -> None:
        self._subscriptions: list[tuple[str, type, Callable[[Any], None]]] = []
        self._timers: list[Timer] = []
        self._bus: Bus | None = None
        self._clock: Callable[[], int] = lambda: 0
        self._call_at: Callable[[int, Callable[[int], None]], None] | None = None
        self._handles: list[Any] = []

    def subscribe(self, channel: str, msg_type: type, handler: Callable[[Any], None]) -> None:
        """Have ``handler(msg)`` called with each decoded message on ``channel``."""
        self._subscriptions.append((channel, msg_type, handler))
        if self._bus is not None:
            self._handles.append(self._bus.subscribe(channel, msg_type, handler))

    def every(self, period_s: float, callback: Callable[[int], None], name: str = "") -> None:
        """Have ``callback(utime)`` called every ``period_s`` seconds of runtime clock."""
        if period_s <= 0:
            raise ValueError("timer period must be positive")
        self._timers.append(Timer(max(1, round(period_s * 1e6)), callback, name or callback.__name__))

    def publish(self, channel: str, msg: Any) -> None:
        if self._bus is None:
            raise RuntimeError(f"node {self.name} is not attached to a bus")
        self._bus.publish(channel, msg)

    def call_at(self, utime: int, callback: Callable[[int], None]) -> None:
        """Have ``callback(utime)`` called once when the runtime clock reaches ``utime``."""
        if self._call_at is None:
            raise RuntimeError(f"node {self.name} is not attached to a runner")
        self._call_at(utime, callback)

    def now(self) -> int:
        """The runtime's clock in microseconds."""
        return self._clock()

    @property
    def timers(self) -> list[Timer]:
        return self._timers

    @property
    def subscribed_channels(self) -> list[str]:
        """The channels the node subscribed to with :meth:`subscribe`, in order."""
        return [channel for channel, _, _ in self._subscriptions]

    def attach(self, bus: Bus, clock: Callable[[], int],
               call_at: Callable[[int, Callable[[int], None]], None] | None = None) -> None:
        """Bind to a bus, a clock and a one-shot scheduler (called by a runner)."""
        self._bus, self._clock, self._call_at = bus, clock, call_at
        self._handles = [bus.subscribe(channel, msg_type, handler)
                         for channel, msg_type, handler in self._subscriptions]

    def detach(self) -> None:
        """Leave the bus and the runner: no more messages reach the node (a runner's ``remove``)."""
        if self._bus is not None:
            for sub in self._handles:
                self._bus.unsubscribe(sub)
        self._handles = []
        self._bus, self._call_at = None, None

    def start(self, utime: int) -> None:
        """Called once by the runner before the first tick."""

    def stop(self, utime: int) -> None:
        """Called once by the runner after the last tick."""
