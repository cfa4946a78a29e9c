"""The real-time runner: one or more nodes in this process, on the wall clock, over LCM
(``udpm://239.255.76.67:7667?ttl=0`` by default), as on the robot.

This is the only runtime that reads the wall clock; nodes see it through :meth:`Node.now`.
"""

from __future__ import annotations

import heapq
import signal
import time
from collections.abc import Callable, Iterable

from botlab.runtime.bus import UDPM, Bus
from botlab.runtime.node import Node


def wall_utime() -> int:
    return int(time.time() * 1e6)


class RealtimeRunner:
    """Runs nodes in real time until :meth:`request_stop`, a signal, or a deadline."""

    def __init__(self, nodes: Iterable[Node], url: str = UDPM, bus: Bus | None = None) -> None:
        self.bus = bus or Bus(url)
        self.nodes = list(nodes)
        # (due, sequence, period (0 = once), callback)
        self._queue: list[tuple[int, int, int, Callable[[int], None]]] = []
        self._stop = False
        self._seq = 0
        now = wall_utime()
        for node in self.nodes:
            node.attach(self.bus, wall_utime, self.call_at)
            for timer in node.timers:
                self._push(now + timer.period_us, timer.period_us, timer.callback)

    def _push(self, due: int, period: int, callback: Callable[[int], None]) -> None:
        heapq.heappush(self._queue, (int(due), self._seq, period, callback))
        self._seq += 1

    def call_at(self, utime: int, callback: Callable[[int], None]) -> None:
        self._push(utime, 0, callback)

    def request_stop(self, *_args) -> None:
        self._stop = True

    def run(self, duration_s: float | None = None, install_signals: bool = True,
            stop: Callable[[], bool] | None = None) -> None:
        """Run until ``duration_s`` passes, ``stop()`` is true, or SIGINT / SIGTERM."""
        if install_signals:
            signal.signal(signal.SIGTERM, self.request_stop)
            signal.signal(signal.SIGINT, self.request_stop)
        deadline = None if duration_s is None else wall_utime() + int(duration_s * 1e6)
        for node in self.nodes:
            node.start(wall_utime())
        while not self._stop and not (stop is not None and stop()):
            now = wall_utime()
            if deadline is not None and now >= deadline:
                break
            while self._queue and self._queue[0][0] <= now:
                due, _seq, period, callback = heapq.heappop(self._queue)
                callback(now)
                if period:
                    # Keep the rate: the next tick is one period after the one due, unless late.
                    self._push(due + period if due + period > now else now + period, period, callback)
            wait_us = (self._queue[0][0] - wall_utime()) if self._queue else 100_000
            if deadline is not None:
                wait_us = min(wait_us, deadline - wall_utime())
            try:
                self.bus.handle(max(0.0, min(wait_us, 100_000)) / 1e6)
            except OSError:
                # A signal interrupts LCM's wait with an error before Python runs the signal's
                # handler; give the handler its turn, then stop cleanly if that was SIGTERM / SIGINT.
                time.sleep(0.001)
                if self._stop:
                    break
                raise
            self.bus.handle_pending()
        for node in self.nodes:
            node.stop(wall_utime())
