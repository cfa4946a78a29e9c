"""The node base: subscriptions, periodic ticks at a rate, and publishing.

A node never reads the wall clock: :meth:`Node.now` is the runtime's clock, simulated time in
the lockstep runner and wall time in the real-time runner. The same node code runs in both.

Every message a node subscribes to is checked before its handler runs
(:mod:`botlab.runtime.validation`: finite numbers, sizes within limits, a ``utime`` within a
window of its channel's clock, an odometry position within reach of the last). A bad message never reaches the handler: it is counted in
:attr:`Node.rejected` and the first on each channel is logged, naming the node, the channel
and the field.
"""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from botlab.runtime.validation import DEFAULT_LIMITS, Limits, MessageClock, OdometryTrack, message_problem
from botlab.runtime.bus import Bus

log = logging.getLogger("botlab.node")


@dataclass
class Timer:
    """A periodic tick: ``callback(utime)`` every ``period_us`` microseconds."""

    period_us: int
    callback: Callable[[int], None]
    name: str


class Node:
    """Base of every node. Subclasses call :meth:`subscribe` and :meth:`every` in ``__init__``."""

    name = "node"
    limits: Limits = DEFAULT_LIMITS

    def __init__(self) -> None:
        self._subscriptions: list[tuple[str, type, Callable[[Any], None]]] = []
        self.rejected: Counter[str] = Counter()  # messages dropped as unusable, per channel
        self._message_clock = MessageClock(self.limits)
        self._odometry_track = OdometryTrack(self.limits)
        self._timers: list[Timer] = []
        self._bus: Bus | None = None
        self._clock: Callable[[], int] = lambda: 0
        self._call_at: Callable[[int, Callable[[int], None]], None] | None = None
        self._handles: list[Any] = []

    def subscribe(self, channel: str, msg_type: type, handler: Callable[[Any], None]) -> None:
        """Have ``handler(msg)`` called with each decoded message on ``channel`` that passes
        :meth:`usable`."""
        handler = self._checked(channel, handler)
        self._subscriptions.append((channel, msg_type, handler))
        if self._bus is not None:
            self._handles.append(self._bus.subscribe(channel, msg_type, handler))

    def _checked(self, channel: str, handler: Callable[[Any], None]) -> Callable[[Any], None]:
        def checked(msg: Any) -> None:
            if self.usable(channel, msg):
                handler(msg)
        return checked

    def usable(self, channel: str, msg: Any) -> bool:
        """Whether ``msg`` may touch the node's state; a bad one is counted in ``rejected``
        and the first on each channel logged (node, channel, field, problem)."""
        found = message_problem(msg, self.limits)
        if found is None:
            found = self._odometry_track.problem(channel, msg, self.now())
        if found is None and hasattr(msg, "utime"):
            found = self._message_clock.problem(channel, msg.utime, self.now())
        if found is None:
            self._odometry_track.accept(channel, msg, self.now())
            return True
        self.rejected[channel] += 1
        if self.rejected[channel] == 1:
            log.warning("%s: dropped a message on %s: field %s: %s; further bad messages there are "
                        "counted silently", self.name, channel, found[0], found[1])
        return False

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
