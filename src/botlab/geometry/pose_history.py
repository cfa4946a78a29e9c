"""A pose history: time-stamped poses to interpolate at any moment within a horizon (the rays of
a moving laser scan, each placed from the pose at its own time)."""

from __future__ import annotations

import numpy as np

from botlab.geometry.se2 import interpolate_poses


class PoseHistory:
    """Time-stamped poses (us; x, y, theta) kept for ``horizon_us``, to interpolate rays at.
    Stored in growing NumPy buffers, so that a scan's interpolation reads views, not copies."""

    def __init__(self, horizon_us: int = 10_000_000) -> None:
        self.horizon_us = int(horizon_us)
        self._t = np.empty(256, dtype=np.int64)
        self._p = np.empty((256, 3))
        self._start = 0
        self._end = 0

    def __len__(self) -> int:
        return self._end - self._start

    def add(self, utime: int, pose) -> None:
        """Append a pose; one older than the newest is ignored (out of order), one at the
        newest's time replaces it."""
        utime = int(utime)
        if self._end > self._start and utime <= self._t[self._end - 1]:
            if utime == self._t[self._end - 1]:
                self._p[self._end - 1] = pose[:3]
            return
        if self._end == self._t.size:
            self._make_room()
        self._t[self._end] = utime
        self._p[self._end] = pose[:3]
        self._end += 1
        cut = utime - self.horizon_us
        while self._t[self._start] < cut:
            self._start += 1

    def _make_room(self) -> None:
        n = self._end - self._start
        if n > self._t.size // 2:  # mostly live: grow
            t, p = np.empty(self._t.size * 2, dtype=np.int64), np.empty((self._t.size * 2, 3))
        else:
            t, p = self._t, self._p
        t[:n] = self._t[self._start:self._end]
        p[:n] = self._p[self._start:self._end]
        self._t, self._p, self._start, self._end = t, p, 0, n

    def covers(self, utime: int) -> bool:
        """Whether a pose at or after ``utime`` is known (so interpolation there is not a guess)."""
        return self._end > self._start and self._t[self._end - 1] >= utime

    @property
    def latest_time(self) -> int | None:
        return int(self._t[self._end - 1]) if self._end > self._start else None

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """Views of the times (n,) and poses (n, 3), valid until the next :meth:`add`."""
        return self._t[self._start:self._end], self._p[self._start:self._end]

    def at(self, utime) -> np.ndarray:
        """The pose (3,) interpolated at ``utime``."""
        t, p = self.arrays()
        return interpolate_poses([utime], t, p)[0]
