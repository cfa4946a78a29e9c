"""The lockstep runner: every node in one process, in simulated time, on ``memq://``.

The scheduler keeps one queue of events ordered by (time, sequence). It pops the earliest,
sets the clock to its time, runs it, then delivers every message it caused, in publication
order, before the next event. Timers fire in registration order at equal times, so a run is
deterministic for a seed and runs as fast as the CPU allows.
"""

from __future__ import annotations

import heapq
from collections.abc import Callable, Iterable
from typing import TypeVar

from botlab.runtime.bus import MEMQ, Bus
from botlab.runtime.node import Node

N = TypeVar("N", bound=Node)


class LockstepRunner:
    """Runs nodes in simulated time."""

    def __init__(self, nodes: Iterable[Node] = (), start_utime: int = 0, bus: Bus | None = None) -> None:
        self.bus = bus or Bus(MEMQ)
        self._own_bus = bus is None
        self.utime = int(start_utime)
        self.nodes: list[Node] = []
        self._queue: list[tuple[int, int, Callable[[int], None]]] = []
        self._seq = 0
        self._started = False
        self._stopped = False
        # node -> the token its timers and one-shot calls carry; a removed node's are void
        self._tokens: dict[int, object] = {}
        for node in nodes:
            self.add(node)

    def clock(self) -> int:
        return self.utime

    def add(self, node: N) -> N:
        """Attach a node; its timers first fire one period after the current time."""
        token = self._tokens[id(node)] = object()

        def node_call_at(utime: int, callback: Callable[[int], None]) -> None:
            self.call_at(utime, lambda t: callback(t) if self._tokens.get(id(node)) is token else None)

        node.attach(self.bus, self.clock, node_call_at)
        self.nodes.append(node)
        for timer in node.timers:
            self._schedule_periodic(self.utime + timer.period_us, timer.period_us, timer.callback,
                                    node, token)
        if self._started:
            node.start(self.utime)
        return node

    def remove(self, node: Node) -> None:
        """Take a node out as if its process died: its subscriptions, timers and pending calls
        end at once, and its ``stop`` hook is not called (what it had not saved is lost)."""
        self.nodes.remove(node)
        self._tokens.pop(id(node), None)
        node.detach()

    def call_at(self, utime: int, callback: Callable[[int], None]) -> None:
        """Run ``callback(utime)`` once at simulated time ``utime``."""
        heapq.heappush(self._queue, (int(utime), self._seq, callback))
        self._seq += 1

    def _schedule_periodic(self, first: int, period: int, callback: Callable[[int], None],
                           node: Node, token: object) -> None:
        def fire(t: int) -> None:
            if self._tokens.get(id(node)) is not token:
                return  # the node was removed
            callback(t)
            self.call_at(t + period, fire)

        self.call_at(first, fire)

    def _start(self) -> None:
        if not self._started:
            self._started = True
            for node in self.nodes:
                node.start(self.utime)
            self.bus.handle_pending()

    def step(self) -> bool:
        """Run the next event and deliver what it published; False when nothing is queued."""
        self._start()
        if not self._queue:
            return False
        t, _, callback = heapq.heappop(self._queue)
        self.utime = max(self.utime, t)
        callback(self.utime)
        self.bus.handle_pending()
        return True

    def run_until(self, utime: int, stop: Callable[[], bool] | None = None) -> int:
        """Run events up to simulated time ``utime`` (inclusive) or until ``stop()`` is true."""
        self._start()
        while self._queue and self._queue[0][0] <= utime:
            self.step()
            if stop is not None and stop():
                return self.utime
        self.utime = max(self.utime, int(utime))
        return self.utime

    def run_for(self, seconds: float, stop: Callable[[], bool] | None = None) -> int:
        return self.run_until(self.utime + round(seconds * 1e6), stop)

    def stop(self) -> None:
        """Stop every node, deliver what they sent, and close the bus if the runner made it."""
        if not self._stopped:
            self._stopped = True
            for node in self.nodes:
                node.stop(self.utime)
            self.bus.handle_pending()
            if self._own_bus:
                self.bus.close()
