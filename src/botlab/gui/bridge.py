"""The GUI's node: feeds the hub from the bus and publishes what the page asks for.

It runs in whatever runtime the robot runs in: added to a lockstep runner beside a simulation,
or alone in a real-time runner on udpm. Its subscription handler only hands raw bytes to the
hub (so the bus thread never waits on a browser), and every ``period_s`` it publishes the
messages the server queued in its bounded outbox, stamped with the runtime clock.
"""

from __future__ import annotations

import queue
import re
from typing import Any

from botlab.gui.hub import SUBSCRIBED, Hub
from botlab.runtime.bus import Bus
from botlab.runtime.node import Node


class GuiBridge(Node):
    name = "gui"

    def __init__(self, hub: Hub, period_s: float = 0.02, outbox_size: int = 256) -> None:
        super().__init__()
        self.hub = hub
        self.outbox: queue.Queue[tuple[str, Any]] = queue.Queue(maxsize=outbox_size)
        self.sent = 0
        self.every(period_s, self._drain, "gui_outbox")

    def attach(self, bus: Bus, clock, call_at=None) -> None:
        super().attach(bus, clock, call_at)
        # LCM anchors the pattern; the group keeps the alternation inside the anchors.
        bus.subscribe_raw("(" + "|".join(re.escape(c) for c in SUBSCRIBED) + ")", self.hub.ingest)

    def send(self, channel: str, msg: Any) -> bool:
        """Queue ``msg`` for publication (any thread); False when the outbox is full."""
        try:
            self.outbox.put_nowait((channel, msg))
        except queue.Full:
            return False
        return True

    def _drain(self, utime: int) -> None:
        while True:
            try:
                channel, msg = self.outbox.get_nowait()
            except queue.Empty:
                return
            if hasattr(msg, "utime"):
                msg.utime = utime
            self.publish(channel, msg)
            self.sent += 1
