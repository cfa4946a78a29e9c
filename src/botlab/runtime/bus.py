"""A small wrapper over ``lcm.LCM`` used by every node: typed publish and subscribe.

URLs: ``memq://`` in one process, ``udpm://239.255.76.67:7667?ttl=0`` between processes on one
machine, ``file://PATH?mode=r`` for replay. A message that fails to decode is counted and
reported once per channel; it never reaches the handler and never crashes the node.
"""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Callable
from typing import Any

import lcm

MEMQ = "memq://"
UDPM = "udpm://239.255.76.67:7667?ttl=0"

log = logging.getLogger("botlab.bus")


class _ClosedLCM:
    """Stands in for the ``LCM`` instance of a closed bus."""

    def __getattr__(self, name: str) -> Any:
        raise RuntimeError("the LCM bus is closed")


class Bus:
    """Typed LCM publish / subscribe on one ``lcm.LCM`` instance."""

    def __init__(self, url: str = MEMQ) -> None:
        self.url = url
        try:
            self.lc: lcm.LCM | _ClosedLCM = lcm.LCM(url)
        except Exception as exc:  # lcm raises a bare RuntimeError / IOError
            raise RuntimeError(f"cannot open LCM at {url}: {exc}") from None
        self.decode_errors: Counter[str] = Counter()
        self.published: Counter[str] = Counter()
        self._subs: list[Any] = []
        # When set, every publication goes through interceptor(channel, data) instead, which
        # sends it (now, later, changed) with send() or not at all (botlab.runtime.message_faults).
        self.interceptor: Callable[[str, bytes], None] | None = None

    def publish(self, channel: str, msg: Any) -> None:
        """Encode and publish ``msg`` (an lcm-gen message object, or raw bytes)."""
        data = bytes(msg if isinstance(msg, (bytes, bytearray)) else msg.encode())
        if self.interceptor is not None:
            self.interceptor(channel, data)
        else:
            self.send(channel, data)

    def send(self, channel: str, data: bytes) -> None:
        """Publish encoded bytes as they are, past any interceptor."""
        self.lc.publish(channel, data)
        self.published[channel] += 1

    def subscribe(self, channel: str, msg_type: type, handler: Callable[[Any], None]) -> Any:
        """Call ``handler(msg)`` with each message on ``channel`` decoded as ``msg_type``."""

        def on_raw(ch: str, data: bytes) -> None:
            try:
                msg = msg_type.decode(data)  # type: ignore[attr-defined]  # lcm-gen classes are unchecked
            except Exception as exc:  # lcm-gen raises ValueError or struct.error
                self._decode_failed(ch, msg_type, exc)
                return
            handler(msg)

        sub = self.lc.subscribe(channel, on_raw)
        self._subs.append(sub)
        return sub

    def subscribe_raw(self, channel: str, handler: Callable[[str, bytes], None]) -> Any:
        """Call ``handler(channel, data)`` with the undecoded bytes (``channel`` is a regex)."""
        sub = self.lc.subscribe(channel, handler)
        self._subs.append(sub)
        return sub

    def unsubscribe(self, sub: Any) -> None:
        """Undo one :meth:`subscribe` / :meth:`subscribe_raw` (given what it returned)."""
        if sub in self._subs:
            self._subs.remove(sub)
            self.lc.unsubscribe(sub)

    def _decode_failed(self, channel: str, msg_type: type, exc: Exception) -> None:
        self.decode_errors[channel] += 1
        if self.decode_errors[channel] == 1:
            log.warning("channel %s: message could not be decoded as %s (%s); "
                        "further failures on this channel are counted silently",
                        channel, msg_type.__name__, exc)

    def handle_pending(self, limit: int = 1_000_000) -> int:
        """Deliver every queued message without waiting; return how many were delivered."""
        n = 0
        while n < limit and self.lc.handle_timeout(0) > 0:
            n += 1
        return n

    def handle(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` for one message; True if one was delivered."""
        return self.lc.handle_timeout(max(0, int(timeout_s * 1000))) > 0

    def close(self) -> None:
        """Undo every subscription and let the ``LCM`` instance go (its file descriptors with
        it). The instance keeps its handlers, which refer back to this bus: a cycle through a C
        object that the garbage collector cannot see, so a bus never closed leaks its LCM (two
        descriptors each; past 1024 of them LCM's ``select`` crashes the process). Publishing
        or handling on a closed bus is an error."""
        if isinstance(self.lc, _ClosedLCM):
            return
        for sub in self._subs:
            self.lc.unsubscribe(sub)
        self._subs.clear()
        self.lc = _ClosedLCM()
