"""Many short lockstep runs in one process (an evaluation's worker). An ``LCM`` instance keeps
its handlers, which refer back to the bus: a cycle the garbage collector cannot see, so every
run leaked its LCM and two file descriptors, and past descriptor 1024 LCM's ``select`` crashed
the process (an evaluation with one worker died after about 510 runs). A stopped runner closes
its bus, which lets the LCM go."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest


@pytest.mark.skipif(not os.path.isdir("/proc/self/fd"), reason="counts descriptors in /proc")
def test_a_stopped_runner_leaves_no_lcm_behind():
    code = textwrap.dedent("""
        import os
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

        fds = len(os.listdir("/proc/self/fd"))
        for i in range(1500):
            runner = LockstepRunner([Echo()])
            runner.run_for(0.3)
            runner.stop()
        grown = len(os.listdir("/proc/self/fd")) - fds
        print("ok" if grown < 10 else f"{grown} more file descriptors open")
    """)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0 and done.stdout.strip() == "ok", (done.returncode, done.stderr[-2000:])
