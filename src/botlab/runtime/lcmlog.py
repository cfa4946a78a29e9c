"""LCM log files (the format ``lcm-logger``, ``lcm-logplayer`` and ``lcm-spy`` read).

Each event is: sync word 0xEDA1DA01, int64 event number, int64 timestamp (us), int32 channel
length, int32 data length, channel bytes, data bytes (all big-endian). Reading is done here, so
that a truncated or corrupt log reports the byte offset where it stops while every event
before it stays usable; writing goes through ``lcm.EventLog`` into a temporary file that is
renamed over the target when the log is closed.

A writer made with ``keep=True`` (a recording) is closed, not discarded, when the program is
interrupted: :func:`close_open_writers` (called by the ``botlab`` command on SIGINT and
SIGTERM) renames it into place with every event written so far; other writers' temporary
files are removed.
"""

from __future__ import annotations

import mmap
import os
import struct
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import lcm

from botlab import messages
from botlab.errors import BotlabError
from botlab.fileio import OutputError, output_problem, remove_stale_temps, temp_prefix

SYNC = 0xEDA1DA01
_HEADER = struct.Struct(">IqqII")
MAX_CHANNEL = 256


class LogError(BotlabError):
    """A log file is missing, truncated or corrupt; the message names the byte offset."""


@dataclass(frozen=True)
class Event:
    """One logged message."""

    eventnum: int
    timestamp: int
    channel: str
    data: bytes


@dataclass
class LogReader:
    """Iterate a log's events; after iteration ``error`` holds the problem that stopped it
    (None for a clean end) and ``stop_offset`` the byte offset of that problem."""

    path: Path
    error: str | None = field(default=None, init=False)
    stop_offset: int | None = field(default=None, init=False)

    def __post_init__(self) -> None:
        self.path = Path(self.path)
        if not self.path.is_file():
            raise LogError(f"{self.path}: no such log file")

    def __iter__(self) -> Iterator[Event]:
        self.error, self.stop_offset = None, None
        size = os.path.getsize(self.path)
        if size == 0:
            return
        with open(self.path, "rb") as fh, mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as mm:
            off = 0
            while off < size:
                problem = None
                if size - off < _HEADER.size:
                    problem = f"truncated event header ({size - off} bytes left)"
                else:
                    sync, num, ts, clen, dlen = _HEADER.unpack_from(mm, off)
                    if sync != SYNC:
                        problem = "bad sync word (corrupt log)"
                    elif clen == 0 or clen > MAX_CHANNEL:
                        problem = f"bad channel-name length {clen} (corrupt log)"
                    elif off + _HEADER.size + clen + dlen > size:
                        problem = (f"truncated event: needs {_HEADER.size + clen + dlen} bytes, "
                                   f"{size - off} left")
                if problem:
                    self.error, self.stop_offset = problem, off
                    return
                start = off + _HEADER.size
                try:
                    channel = bytes(mm[start:start + clen]).decode("utf-8")
                except UnicodeDecodeError:
                    self.error, self.stop_offset = "channel name is not UTF-8 (corrupt log)", off
                    return
                data = bytes(mm[start + clen:start + clen + dlen])
                yield Event(num, ts, channel, data)
                off = start + clen + dlen

    def problem(self) -> str | None:
        """One line naming the file, the byte offset and the problem, or None."""
        if self.error is None:
            return None
        return f"{self.path}: log stops at byte {self.stop_offset}: {self.error}; the events before it are usable"


def read_events(path: str | Path, strict: bool = False) -> Iterator[Event]:
    """Yield a log's events; with ``strict`` a truncated or corrupt log raises :class:`LogError`
    after yielding every event before the damage."""
    reader = LogReader(Path(path))
    yield from reader
    if strict and reader.error:
        raise LogError(reader.problem())


_OPEN: list["LogWriter"] = []  # writers not yet closed, for close_open_writers


class LogWriter:
    """Write events to an LCM log; the file appears at ``path`` only when :meth:`close` is called.
    ``keep``: on an interrupt, keep what was written (a recording) rather than discard it."""

    def __init__(self, path: str | Path, keep: bool = False) -> None:
        self.path = Path(path)
        problem = output_problem(self.path)
        if problem:
            raise OutputError(f"{self.path}: {problem}")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        remove_stale_temps(self.path)
        self._tmp = self.path.with_name(f"{temp_prefix(self.path)}tmp")
        self._log: lcm.EventLog | None = lcm.EventLog(str(self._tmp), "w", overwrite=True)
        self.keep = keep
        self.count = 0
        _OPEN.append(self)

    def write(self, channel: str, data: bytes, utime: int) -> None:
        assert self._log is not None, f"{self.path}: written after close"
        self._log.write_event(int(utime), channel, bytes(data))
        self.count += 1

    def close(self) -> None:
        if self._log is not None:
            self._log.close()
            self._log = None
            _OPEN.remove(self)
            try:
                os.replace(self._tmp, self.path)
            except OSError as exc:
                self._tmp.unlink(missing_ok=True)
                raise OutputError(f"{self.path}: cannot be written ({exc.strerror})") from None

    def abort(self) -> None:
        """Close and discard (nothing is left at ``path``)."""
        if self._log is not None:
            self._log.close()
            self._log = None
            _OPEN.remove(self)
            self._tmp.unlink(missing_ok=True)

    def __enter__(self) -> "LogWriter":
        return self

    def __exit__(self, exc_type, *_exc) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def close_open_writers() -> list[Path]:
    """On an interrupt: close every open recording into place and discard every other open
    writer; return the recordings kept."""
    kept = []
    for w in list(_OPEN):
        if w.keep:
            w.close()
            kept.append(w.path)
        else:
            w.abort()
    return kept


@dataclass
class ChannelInfo:
    channel: str
    type: str
    count: int
    first_utime: int
    last_utime: int
    bytes: int

    @property
    def rate_hz(self) -> float:
        span = (self.last_utime - self.first_utime) / 1e6
        return (self.count - 1) / span if self.count > 1 and span > 0 else 0.0


def log_info(path: str | Path) -> dict:
    """Per-channel type (by fingerprint), message count and rate, the log's duration, and the
    problem that stopped reading if the log is damaged."""
    reader = LogReader(Path(path))
    chans: dict[str, ChannelInfo] = {}
    types: dict[str, Counter] = {}
    first: int | None = None
    last: int | None = None
    total = 0
    for ev in reader:
        total += 1
        first = ev.timestamp if first is None else first
        last = ev.timestamp
        info = chans.get(ev.channel)
        if info is None:
            info = chans[ev.channel] = ChannelInfo(ev.channel, "", 0, ev.timestamp, ev.timestamp, 0)
            types[ev.channel] = Counter()
        info.count += 1
        info.last_utime = ev.timestamp
        info.bytes += len(ev.data)
        t = messages.type_for(ev.data, ev.channel)
        types[ev.channel][t.__name__ if t else "unknown"] += 1
    for name, info in chans.items():
        info.type = types[name].most_common(1)[0][0]
    return {
        "file": str(path),
        "events": total,
        "duration_s": ((last - first) / 1e6) if first is not None and last is not None else 0.0,
        "start_utime": first,
        "channels": [
            {"channel": c.channel, "type": c.type, "count": c.count,
             "rate_hz": round(c.rate_hz, 3), "bytes": c.bytes}
            for c in sorted(chans.values(), key=lambda c: c.channel)
        ],
        "error": reader.problem(),
        "stop_offset": reader.stop_offset,
    }
