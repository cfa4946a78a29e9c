"""Every command line the README prints runs as printed, in a fresh clone of the repository.

The lines come from :func:`readme_commands` (the ``bash`` blocks and the inline ``botlab ...``
command lines, in README order; later lines may read what earlier ones wrote, so run the module
as a whole). Each runs with bash in one fresh ``git clone`` of HEAD, with ``../shared`` beside
it when the lab's data is there (lines that need it skip otherwise), with the ``botlab`` of the
environment running the tests. Where a flag allows, a long job is shortened (``SHORTER``); an
install line runs only its ``botlab`` part (this environment is the install); the lines that run
the test suite itself or the browser load test are skipped. A command that serves until Ctrl-C
gets SIGINT once it says it keeps serving, and must then exit 0.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from tests.docs.readme_commands import readme_commands

REPO = Path(__file__).resolve().parents[2]
SHARED = REPO.parent / "shared"
COMMANDS = readme_commands(REPO / "README.md")

# printed line -> what runs (the same command, with shorter durations or fewer runs)
SHORTER = {
    "botlab launch sim slam motion_controller motion_planner exploration --set sim.world=maze":
        "botlab launch sim slam motion_controller motion_planner exploration --set sim.world=maze --duration 6",
    "botlab launch sim slam motion_controller motion_planner exploration --duration 1800 --json":
        "botlab launch sim slam motion_controller motion_planner exploration --duration 6 --json",
    "botlab gui --url 'udpm://239.255.76.67:7667?ttl=0'": "botlab gui --url 'udpm://239.255.76.67:7667?ttl=0' --duration 1",
    "botlab gui": "botlab gui --duration 1",
    "botlab gui --log run/run.log": "botlab gui --log run/run.log --duration 1",
    "botlab localize --world maze --global --seed 3": "botlab localize --world maze --global --seed 3 --time-limit 15",
    "botlab evaluate --worlds maze:0-19 --seeds 0-4 --faults none,slip --workers 2 --out eval":
        "botlab evaluate --worlds maze:1:2x2 --seeds 0 --faults none,slip --workers 2 --out eval",
    "botlab report --out report": "botlab report --out report --quick",
    "botlab explore --gui": "botlab explore --gui --port 0 --speed-up 50",
    "botlab sim --gui": "botlab sim --gui --port 0 --speed-up 50 --duration 10",
    "botlab foxglove": "botlab foxglove --port 0 --duration 1",
    "botlab sim --foxglove": "botlab sim --foxglove --foxglove-port 0 --duration 5",
    "BOTLAB_FUZZ_EXAMPLES=100000 python -m pytest tests/reliability/test_reliability_fuzz.py":
        "BOTLAB_FUZZ_EXAMPLES=10 python -m pytest -q -p no:cacheprovider tests/reliability/test_reliability_fuzz.py",
}
SKIP = {
    "python -m pytest -q": "the test suite itself",
    "BOTLAB_LOAD_TEST=1 python -m pytest tests/gui/test_gui_load.py": "the browser load test (minutes of Chromium)",
}
# commands that serve until Ctrl-C: they print this once the job is done
SERVES = "keeps serving"


def _runnable(line: str) -> str:
    if "pip install" in line:           # the install is this environment; run what follows it
        rest = line.rsplit("&&", 1)[1].strip()
        if rest in SKIP:
            pytest.skip(SKIP[rest])
        line = rest
    if line in SKIP:
        pytest.skip(SKIP[line])
    if "../shared" in line and not SHARED.is_dir():
        pytest.skip("the lab's data (../shared) is not present")
    return SHORTER.get(line, line)


@pytest.fixture(scope="module")
def clone(tmp_path_factory) -> Path:
    """A fresh clone of HEAD, with ``../shared`` beside it (a link) when the data is there."""
    root = tmp_path_factory.mktemp("fresh")
    subprocess.run(["git", "clone", "--quiet", str(REPO), str(root / "botlab")], check=True)
    if SHARED.is_dir():
        (root / "shared").symlink_to(SHARED)
    return root / "botlab"


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    env.pop("PYTEST_ADDOPTS", None)
    return env


def _serve_then_interrupt(cmd: str, cwd: Path) -> tuple[int, str]:
    proc = subprocess.Popen(["bash", "-c", f"exec {cmd}"], cwd=cwd, env=_env(), text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    seen = []
    try:
        for line in proc.stderr:
            seen.append(line)
            if SERVES in line:
                proc.send_signal(signal.SIGINT)
                break
        return proc.wait(timeout=60), "".join(seen)
    finally:
        proc.kill()


def test_the_readme_prints_command_lines():
    assert "botlab explore --out run" in " ".join(COMMANDS) and len(COMMANDS) > 20


@pytest.mark.parametrize("line", COMMANDS)
def test_readme_command_runs_as_printed(clone, line):
    cmd = _runnable(line)
    data_before = sorted(p.name for p in (SHARED / "data" / "botlab" / "logs").iterdir()) if SHARED.is_dir() else []
    if "--gui" in cmd:
        code, err = _serve_then_interrupt(cmd, clone)
    else:
        done = subprocess.run(["bash", "-c", cmd], cwd=clone, env=_env(), text=True, capture_output=True,
                              timeout=600)
        code, err = done.returncode, done.stderr + done.stdout[-2000:]
    assert code == 0, f"{cmd}\n{err[-3000:]}"
    assert "Traceback" not in err, err
    if SHARED.is_dir():    # nothing written beside the lab's logs
        assert sorted(p.name for p in (SHARED / "data" / "botlab" / "logs").iterdir()) == data_before

