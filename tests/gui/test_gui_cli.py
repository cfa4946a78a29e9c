"""``botlab gui``: serves, prints its URL (and a token off loopback), refuses bad options."""

from __future__ import annotations

import json
import subprocess
import sys

from botlab.cli import main
from botlab.messages import channels, pose_msg
from botlab.runtime.lcmlog import LogWriter


def test_gui_serves_a_log_and_prints_json(tmp_path):
    log = tmp_path / "a.log"
    with LogWriter(log) as w:
        for i in range(5):
            w.write(channels.TRUE_POSE, pose_msg(i * 100_000, i * 0.1, 0, 0).encode(), i * 100_000)
    out = subprocess.run([sys.executable, "-m", "botlab", "gui", "--log", str(log), "--port", "0",
                          "--duration", "0.5", "--json"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    assert result["mode"] == "replay" and result["host"] == "127.0.0.1" and result["token"] is None
    assert result["url"].startswith("http://127.0.0.1:")


def test_gui_off_loopback_prints_a_token(tmp_path):
    out = subprocess.run([sys.executable, "-m", "botlab", "gui", "--host", "0.0.0.0", "--port", "0",
                          "--duration", "0.3", "--url", "memq://"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "token" in out.stdout and "?token=" in out.stdout


def test_gui_bad_input(tmp_path, capsys):
    assert main(["gui", "--log", str(tmp_path / "missing.log"), "--port", "0"]) == 2
    assert "no such log file" in capsys.readouterr().err
    assert main(["gui", "--remap", "A=B", "--port", "0", "--url", "memq://"]) == 2
    assert "--remap applies to --log only" in capsys.readouterr().err
    assert main(["gui", "--log", str(tmp_path / "x.log"), "--remap", "nonsense"]) == 2
    assert main(["gui", "--port", "70000"]) == 2
