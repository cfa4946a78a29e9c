"""Nodes that record bus traffic to a log and replay a log onto the bus."""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable
from pathlib import Path

from botlab.runtime.bus import Bus
from botlab.runtime.lcmlog import Event, LogReader, LogWriter, read_events
from botlab.runtime.node import Node


class LogRecorder(Node):
    """Writes every message on the given channels (all when empty) to an LCM log, stamped with
    the runtime clock. The file appears when the node stops, or, with ``keep`` (a recording),
    when the program is interrupted (SIGINT, SIGTERM), with everything recorded until then.
    With ``select``, only the messages for which ``select(channel, data)`` is true."""

    name = "recorder"

    def __init__(self, path: str | Path, channels: Iterable[str] = (), keep: bool = True,
                 select: Callable[[str, bytes], bool] | None = None) -> None:
        super().__init__()
        self.writer = LogWriter(path, keep=keep)
        self.select = select
        chans = list(channels)
        # LCM anchors the whole pattern, so the alternatives must be grouped: "A|B" would
        # match "AX" and "XB" too.
        self._pattern = "(" + "|".join(re.escape(c) for c in chans) + ")" if chans else ".*"

    def attach(self, bus: Bus, clock, call_at=None) -> None:
        super().attach(bus, clock, call_at)
        bus.subscribe_raw(self._pattern, self._on_message)

    def _on_message(self, channel: str, data: bytes) -> None:
        if self.select is None or self.select(channel, data):
            self.writer.write(channel, data, self.now())

    def stop(self, utime: int) -> None:
        self.writer.close()


class LogReplay(Node):
    """Publishes a log's events at their logged times, shifted to start at the runner's start
    and scaled by ``speed``. Start a lockstep runner at :meth:`first_timestamp` to keep the log's
    own clock; the lockstep runner then replays as fast as possible, the real-time one at
    ``speed`` x log speed.

    ``remap`` renames channels (``{"RPLIDAR_LASER": "LIDAR"}``); ``channels`` keeps only those
    named (after remapping). After the replay, ``reader.problem()`` says whether the log was
    damaged (the events before the damage are all published).
    """

    name = "replay"

    def __init__(self, path: str | Path, remap: dict[str, str] | None = None,
                 channels: Iterable[str] = (), speed: float = 1.0) -> None:
        super().__init__()
        self.path = Path(path)
        self.remap = dict(remap or {})
        self.channels = set(channels)
        self.speed = speed
        self.reader = LogReader(self.path)
        self.events = iter(self.reader)
        self.done = False
        self.count = 0
        self.bytes = 0  # of the messages published so far
        self._first: int | None = None
        self._start_utime = 0

    def start(self, utime: int) -> None:
        self._start_utime = utime
        self._schedule(self.next_event())

    def _runtime_time(self, ev: Event) -> int:
        if self._first is None:
            self._first = ev.timestamp
        return self._start_utime + round((ev.timestamp - self._first) / self.speed)

    def _schedule(self, ev: Event | None) -> None:
        if ev is None:
            return

        def fire(_utime: int) -> None:
            self.publish_event(ev)
            self._schedule(self.next_event())

        self.call_at(self._runtime_time(ev), fire)

    def first_timestamp(self) -> int | None:
        """The first logged timestamp, for starting a lockstep runner on the log's clock."""
        for ev in read_events(self.path):
            return ev.timestamp
        return None

    def next_event(self) -> Event | None:
        """The next event to publish (after remapping and filtering), or None at the end."""
        for ev in self.events:
            ch = self.remap.get(ev.channel, ev.channel)
            if self.channels and ch not in self.channels:
                continue
            return Event(ev.eventnum, ev.timestamp, ch, ev.data)
        self.done = True
        return None

    def publish_event(self, ev: Event) -> None:
        self.publish(ev.channel, ev.data)
        self.count += 1
        self.bytes += len(ev.data)
