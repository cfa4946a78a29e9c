"""Two processes on udpm with ttl=0: one publishes, the other (``botlab log record``) receives.

On a port of its own (not the robot's 7667), so that a robot stack running on this machine cannot
cross-talk with the test."""

from __future__ import annotations

import subprocess
import sys
import textwrap

from botlab.runtime.lcmlog import read_events

PUBLISHER = textwrap.dedent("""
    from botlab import messages
    from botlab.runtime.node import Node
    from botlab.runtime.realtime import RealtimeRunner

    class Pub(Node):
        def __init__(self):
            super().__init__()
            self.n = 0
            self.every(0.05, self.tick)
        def tick(self, utime):
            self.n += 1
            self.publish("BOTLAB_TEST_POSE", messages.pose_msg(utime, self.n, 0, 0))

    RealtimeRunner([Pub()], url="{url}").run(60.0)
""")
URL = "udpm://239.255.76.67:7677?ttl=0"


def test_publisher_and_recorder_in_separate_processes(tmp_path):
    out = tmp_path / "rx.log"
    recorder = subprocess.Popen(
        [sys.executable, "-m", "botlab", "log", "record", str(out), "--channels", "BOTLAB_TEST_POSE",
         "--duration", "6.0", "--url", URL], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    publisher = subprocess.Popen([sys.executable, "-c", PUBLISHER.format(url=URL)], stderr=subprocess.PIPE)
    # The publisher runs until stopped, so the recording window lies wholly inside its run
    # however long either process takes to start on a loaded machine.
    try:
        assert recorder.wait(timeout=60) == 0, recorder.stderr.read().decode()
    finally:
        publisher.terminate()
        publisher.wait(timeout=10)
        recorder.kill()
    events = list(read_events(out))
    assert len(events) >= 20
    assert {e.channel for e in events} == {"BOTLAB_TEST_POSE"}
    xs = [__import__("mbot_lcm_msgs").pose_xyt_t.decode(e.data).x for e in events]
    assert xs == sorted(xs)
