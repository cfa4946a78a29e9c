"""Replay of a log in the GUI: play, pause, speed, and a time slider that jumps.

:class:`LogIndex` reads the log once into per-channel arrays indexed by time (the pose channels
decoded into arrays at once), so that a jump costs a binary search per channel: the hub is
reset, given the whole pose history up to the new time (ground truth first, so that the pose
errors can be taken), the plots' messages of the window before it (so that the plots are full
again), and the last message of every other channel before it (all exploration statuses
before it, since the state list accumulates them).
Playing feeds the hub the events between the old and the new time as the wall clock advances.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from botlab.gui.hub import SERIES_CHANNELS, SERIES_WINDOW_S, SUBSCRIBED, TRACE_CHANNELS, Hub, decode_poses_mask
from botlab.messages import channels
from botlab.runtime.lcmlog import LogError, LogReader


class LogIndex:
    """A log's events on the channels the GUI shows, by channel and time."""

    def __init__(self, path: str | Path, remap: dict[str, str] | None = None) -> None:
        remap = remap or {}
        reader = LogReader(Path(path))
        times: dict[str, list[int]] = {}
        datas: dict[str, list[bytes]] = {}
        first: int | None = None
        last: int | None = None
        for ev in reader:
            # A log is in reception order; its span is from its earliest to its latest stamp.
            first = ev.timestamp if first is None else min(first, ev.timestamp)
            last = ev.timestamp if last is None else max(last, ev.timestamp)
            ch = remap.get(ev.channel, ev.channel)
            if ch in SUBSCRIBED:
                times.setdefault(ch, []).append(ev.timestamp)
                datas.setdefault(ch, []).append(ev.data)
        if first is None or last is None:  # both set by the first event
            raise LogError(f"{path}: the log holds no events" + (f" ({reader.problem()})" if reader.error else ""))
        self.path = Path(path)
        self.problem = reader.problem()
        self.start, self.end = int(first), int(last)
        self.times: dict[str, np.ndarray] = {}
        self.datas: dict[str, list[bytes]] = {}
        for ch, t in times.items():
            # Searched by time: put each channel in time order (a log is almost always already).
            order = np.argsort(np.asarray(t, np.int64), kind="stable")
            self.times[ch] = np.asarray(t, np.int64)[order]
            self.datas[ch] = [datas[ch][i] for i in order]
        self.poses: dict[str, np.ndarray] = {}
        self.pose_times: dict[str, np.ndarray] = {}
        for ch in TRACE_CHANNELS:
            if ch in self.datas:
                self.poses[ch], ok = decode_poses_mask(self.datas[ch])
                self.pose_times[ch] = self.times[ch][ok]

    @property
    def duration_s(self) -> float:
        return (self.end - self.start) / 1e6

    def channels(self) -> list[str]:
        return sorted(self.times)


class ReplayPlayer:
    """Plays a :class:`LogIndex` into a :class:`Hub` (all calls from the server's loop)."""

    def __init__(self, index: LogIndex, hub: Hub) -> None:
        self.index = index
        self.hub = hub
        self.t = index.start
        self.playing = False
        self.speed = 1.0
        self._next: dict[str, int] = {}
        self.seek(0.0)

    def state(self) -> dict:
        return {"t": (self.t - self.index.start) / 1e6, "duration": self.index.duration_s,
                "playing": self.playing, "speed": self.speed, "file": self.index.path.name}

    def seek(self, t_s: float) -> None:
        """Jump to ``t_s`` seconds from the log's start: the GUI shows the state at that time."""
        idx = self.index
        self.t = int(min(max(idx.start + t_s * 1e6, idx.start), idx.end))
        hub = self.hub
        hub.reset()
        order = sorted(idx.times, key=lambda ch: TRACE_CHANNELS.index(ch) if ch in TRACE_CHANNELS else 99)
        for ch in order:
            times = idx.times[ch]
            n = int(np.searchsorted(times, self.t, side="right"))
            self._next[ch] = n
            if ch in idx.poses:
                k = int(np.searchsorted(idx.pose_times[ch], self.t, side="right"))
                hub.set_poses(ch, idx.poses[ch][:k])
            elif ch == channels.EXPLORATION_STATUS:
                for data in idx.datas[ch][:n]:
                    hub.ingest(ch, data)
            elif ch in SERIES_CHANNELS:
                m = int(np.searchsorted(times, self.t - SERIES_WINDOW_S * 1e6, side="left"))
                for data in idx.datas[ch][m:n]:
                    hub.ingest(ch, data)
            elif n:
                hub.ingest(ch, idx.datas[ch][n - 1])
        self._publish_state()

    def play(self) -> None:
        if self.t >= self.index.end:
            self.seek(0.0)
        self.playing = True
        self._publish_state()

    def pause(self) -> None:
        self.playing = False
        self._publish_state()

    def set_speed(self, speed: float) -> None:
        self.speed = float(speed)
        self._publish_state()

    def advance(self, wall_dt: float) -> None:
        """Move the replay on by ``wall_dt`` wall seconds times the speed, feeding the hub."""
        if not self.playing:
            return
        idx = self.index
        new_t = min(idx.end, self.t + int(wall_dt * self.speed * 1e6))
        events: list[tuple[int, str, bytes]] = []
        for ch, times in idx.times.items():
            i = self._next[ch]
            j = int(np.searchsorted(times, new_t, side="right"))
            events.extend((int(times[k]), ch, idx.datas[ch][k]) for k in range(i, j))
            self._next[ch] = j
        events.sort(key=lambda e: e[0])
        for _t, ch, data in events:
            self.hub.ingest(ch, data)
        self.t = new_t
        if self.t >= idx.end:
            self.playing = False
        self._publish_state()

    def _publish_state(self) -> None:
        self.hub.set_extra("replay", self.state())
