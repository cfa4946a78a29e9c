"""A tool against a robot in another process over udpm (ttl=0), as against a real MBot."""

from __future__ import annotations

import json
import subprocess
import sys

import lcm

URL = "udpm://239.255.76.67:7671?ttl=0"   # a port of its own, apart from other tests' traffic


def _wait_for(channel: str, timeout_s: float) -> bool:
    lc = lcm.LCM(URL)
    seen = []
    lc.subscribe(channel, lambda ch, data: seen.append(ch))
    waited = 0.0
    while not seen and waited < timeout_s:
        lc.handle_timeout(100)
        waited += 0.1
    return bool(seen)


def test_step_test_over_udpm_against_the_sim_in_another_process(tmp_path):
    robot = subprocess.Popen([sys.executable, "-m", "botlab", "node", "sim", "--url", URL, "--duration", "40"],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        assert _wait_for("MBOT_ENCODERS", 30), "the sim node never published"
        out = subprocess.run([sys.executable, "-m", "botlab", "step-test", "--url", URL, "--forward", "0.3",
                              "--turn", "", "--hold", "1.0", "--json", "--plot-dir", str(tmp_path)],
                             capture_output=True, text=True, timeout=60, check=False)
    finally:
        robot.terminate()
        robot.wait(timeout=10)
    assert out.returncode == 0, out.stderr
    (step,) = json.loads(out.stdout)["steps"]
    assert step["rise_time"] < 0.3 and abs(step["steady_state_error"]) < 0.03
    assert step["true_pose"] is not None   # the sim's TRUE_POSE came over the bus too
