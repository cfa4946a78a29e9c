"""Many short lockstep runs in one process (an evaluation's worker): the ``lcm`` module
segfaults when the garbage collector frees an LCM together with live subscriptions, so a
stopped runner must leave its bus without any."""

from __future__ import annotations

import subprocess
import sys
import textwrap


def test_thousands_of_stopped_runners_are_collected_without_a_crash():
    code = textwrap.dedent("""
        import gc
        import mbot_lcm_msgs as msgs
        from botlab.messages import channels, pose_msg
        from botlab.runtime.lockstep import LockstepRunner
        from botlab.runtime.node import Node

        class Echo(Node):
            name = "echo"
            def __init__(self):
                super().__init__()
                self.me = self   # a cycle, as nodes and their runner have
                for _ in range(4):
                    self.subscribe(channels.SLAM_POSE, msgs.pose_xyt_t, lambda m: None)
                self.every(0.1, lambda t: self.publish(channels.SLAM_POSE, pose_msg(t, 0.0, 0.0, 0.0)))

        for i in range(4000):
            runner = LockstepRunner([Echo()])
            runner.run_for(0.3)
            runner.stop()
            if i % 500 == 0:
                gc.collect()
        print("ok")
    """)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0 and done.stdout.strip() == "ok", (done.returncode, done.stderr[-2000:])
