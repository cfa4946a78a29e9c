"""The messages an importer makes, gathered, then written as one LCM log in time order."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np

import mbot_lcm_msgs as msgs
from botlab.messages import channels
from botlab.runtime.lcmlog import LogWriter


class EventList:
    """Encoded messages with their times (us); :meth:`write` sorts them stably by time."""

    def __init__(self) -> None:
        self._events: list[tuple[int, int, str, bytes]] = []

    def add(self, utime: int, channel: str, msg) -> None:
        self._events.append((int(utime), len(self._events), channel, msg.encode()))

    def counts(self) -> Counter:
        return Counter(ch for _, _, ch, _ in self._events)

    def duration_s(self) -> float:
        if not self._events:
            return 0.0
        times = [e[0] for e in self._events]
        return (max(times) - min(times)) / 1e6

    def write(self, out: str | Path) -> None:
        """Write the log at ``out`` atomically (nothing is left there on error)."""
        with LogWriter(out) as w:
            for utime, _, ch, data in sorted(self._events):
                w.write(ch, data, utime)

    def pose_summary(self) -> dict:
        """The first pose and the extent ``[xmin, ymin, xmax, ymax]`` of TRUE_POSE and ODOMETRY
        (for ``slam.start_*`` and the SLAM map's size and origin)."""
        out: dict = {}
        for ch in (channels.TRUE_POSE, channels.ODOMETRY):
            rows = []
            for _, _, c, d in sorted(self._events):
                if c == ch:
                    m = msgs.pose_xyt_t.decode(d)  # odometry_t has the same layout
                    rows.append((m.x, m.y, m.theta))
            if rows:
                p = np.array(rows)
                out[f"{ch.lower()}_first"] = [round(float(v), 4) for v in p[0]]
                out[f"{ch.lower()}_extent"] = [round(float(v), 3) for v in (*p[:, :2].min(axis=0), *p[:, :2].max(axis=0))]
        return out
