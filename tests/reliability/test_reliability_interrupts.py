"""Every command that records keeps its recording when stopped partway by SIGINT (Ctrl-C) or
SIGTERM: the log is renamed into place with everything up to the signal (``botlab log info``
reads it to the end) and no temporary file is left. Each command runs as its own process."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

BOTLAB = [sys.executable, "-m", "botlab"]
URL = "udpm://239.255.76.67:7683?ttl=0"  # not the default port: nothing else on the machine hears it


def _temps(folder: Path) -> list[Path]:
    return sorted(folder.rglob("*.tmp"))


def _wait_for_temp(folder: Path, proc: subprocess.Popen, min_bytes: int, timeout: float = 120.0) -> None:
    """Until a temporary file of at least ``min_bytes`` is being written (the job is partway)."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if proc.poll() is not None:
            raise AssertionError(f"ended early: {proc.returncode} {proc.stderr.read()}")
        if any(p.stat().st_size >= min_bytes for p in _temps(folder) if p.exists()):
            return
        time.sleep(0.2)
    raise AssertionError("no recording started")


def _log_info(path: Path) -> dict:
    out = subprocess.run(BOTLAB + ["log", "info", str(path), "--json"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def _sim_gui_port() -> str:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return str(s.getsockname()[1])


# name -> (argv given the folder, where the log lands, bytes written before the signal)
COMMANDS = {
    "sim --log": (lambda d: ["sim", "--world", "square", "--drive", "square", "--laps", "50",
                             "--log", str(d / "sim.log")], "sim.log", 200_000),
    "explore": (lambda d: ["explore", "--world", "maze:1:4x4", "--out", str(d / "run")], "run/run.log", 200_000),
    "sim --gui --log": (lambda d: ["--set", f"gui.port={_sim_gui_port()}", "sim", "--world", "square",
                                   "--gui", "--log", str(d / "gui.log")], "gui.log", 20_000),
    "log record": (lambda d: ["log", "record", str(d / "rec.log"), "--url", URL], "rec.log", 20_000),
    "launch --log": (lambda d: ["launch", "sim", "--url", URL, "--log", str(d / "launch.log")], "launch.log", 20_000),
}


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_a_recording_survives_the_signal(name, sig, tmp_path):
    argv, log_name, min_bytes = COMMANDS[name]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    helper = None
    if name == "log record":  # something to record
        helper = subprocess.Popen(BOTLAB + ["node", "sim", "--url", URL], stdin=subprocess.DEVNULL,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    proc = subprocess.Popen(BOTLAB + argv(tmp_path), stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, env=env)
    try:
        _wait_for_temp(tmp_path, proc, min_bytes)
        proc.send_signal(sig)
        code = proc.wait(timeout=60)
        stderr = proc.stderr.read()
    finally:
        for p in (proc, helper):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait()
    assert "Traceback" not in stderr, stderr
    # a lockstep job is interrupted (130 / 143); a real-time one stops as asked (0)
    assert code in (0, 130, 143), (code, stderr)
    log = tmp_path / log_name
    assert log.is_file(), (code, stderr, sorted(p.name for p in tmp_path.rglob("*")))
    info = _log_info(log)
    assert info["error"] is None and info["events"] > 0 and log.stat().st_size >= min_bytes
    assert _temps(tmp_path) == []


def test_an_interruption_wrapped_by_an_import_is_still_an_interruption():
    # SIGTERM while a node's modules load, inside a dataclass body: Python wraps the exception
    # in "RuntimeError: Error calling __set_name__"; botlab must still stop quietly (exit 143)
    from botlab.cli import _interruption
    from botlab.fileio import Terminated

    stop = Terminated()
    try:
        try:
            raise stop
        except Terminated as e:
            raise RuntimeError("Error calling __set_name__ on 'Field' instance") from e
    except RuntimeError as wrapped:
        assert _interruption(wrapped) is stop
    assert _interruption(RuntimeError("a real bug")) is None
    assert _interruption(KeyboardInterrupt()) is not None


def test_a_signal_raised_inside_a_ctypes_callback_is_not_lost(capfd):
    """SIGTERM arriving while Numba compiles lands in a ctypes callback, where Python can only
    print the exception and drop it (a traceback on stderr, the command running on): the
    command's unraisable hook raises the signal again, and it ends the command once the
    callback has returned, with no traceback."""
    import ctypes

    from botlab import cli
    from botlab.fileio import Terminated

    callback = ctypes.CFUNCTYPE(None)(lambda: os.kill(os.getpid(), signal.SIGTERM) or time.sleep(0.01))
    previous = signal.signal(signal.SIGTERM, cli._terminate)
    previous_hook, sys.unraisablehook = sys.unraisablehook, cli._unraisable
    try:
        with pytest.raises(Terminated):
            callback()
            for _ in range(100):
                time.sleep(0.01)
    finally:
        signal.signal(signal.SIGTERM, previous)
        sys.unraisablehook = previous_hook
    assert "Traceback" not in capfd.readouterr().err


def test_a_wrapped_interrupt_still_keeps_the_recording(tmp_path, monkeypatch, capsys):
    """A signal that reaches the command wrapped in another exception (Numba wraps what a
    compilation's callback raised) still closes the recording in progress into place."""
    from botlab import cli
    from botlab.fileio import Terminated
    from botlab.runtime.lcmlog import LogWriter, read_events

    path = tmp_path / "run.log"

    def command(_argv):
        w = LogWriter(path, keep=True)
        w.write("ODOMETRY", b"\x00" * 8, 1)
        try:
            raise Terminated()
        except Terminated as exc:
            raise RuntimeError("compiling a kernel failed") from exc

    monkeypatch.setattr(cli, "_main", command)
    assert cli.main([]) == 143
    assert f"kept the recording {path}" in capsys.readouterr().err
    assert [ev.channel for ev in read_events(path)] == ["ODOMETRY"]
