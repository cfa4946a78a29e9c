"""The bus: typed publish/subscribe on memq; undecodable messages are counted, reported once."""

from __future__ import annotations

import logging

import mbot_lcm_msgs as msgs
from botlab import messages
from botlab.runtime.bus import MEMQ, Bus


def test_typed_publish_subscribe():
    bus = Bus(MEMQ)
    got = []
    bus.subscribe("TRUE_POSE", msgs.pose_xyt_t, got.append)
    bus.publish("TRUE_POSE", messages.pose_msg(5, 1.5, -2.0, 0.25))
    assert bus.handle_pending() == 1
    assert isinstance(got[0], msgs.pose_xyt_t) and (got[0].utime, got[0].x) == (5, 1.5)


def test_undecodable_message_is_counted_and_reported_once(caplog):
    bus = Bus(MEMQ)
    got = []
    bus.subscribe("LIDAR", msgs.lidar_t, got.append)
    with caplog.at_level(logging.WARNING, logger="botlab.bus"):
        for _ in range(3):
            bus.publish("LIDAR", b"not a lidar message")
        bus.publish("LIDAR", messages.pose_msg(1, 0, 0, 0).encode())  # wrong type
        good = msgs.lidar_t()
        bus.publish("LIDAR", good)
        bus.handle_pending()
    assert len(got) == 1
    assert bus.decode_errors["LIDAR"] == 4
    reports = [r.getMessage() for r in caplog.records]
    assert len(reports) == 1
    assert reports[0].startswith("channel LIDAR: message could not be decoded as lidar_t")
