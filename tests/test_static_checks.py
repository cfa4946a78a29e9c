"""The linter and the type checker pass on the project, with its own settings (``[tool.ruff]``
and ``[tool.mypy]`` in ``pyproject.toml``): ``ruff check src tests`` and ``mypy`` (on
``src/botlab``), each run as a user runs it, failing with its report."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _check(*command: str) -> None:
    done = subprocess.run([sys.executable, "-m", *command], cwd=ROOT, capture_output=True, text=True)
    if "No module named" in done.stderr:
        raise AssertionError(f"{command[0]} is not installed: pip install -e '.[test]'")
    assert done.returncode == 0, f"{' '.join(command)} failed:\n{done.stdout}{done.stderr}"


def test_ruff_is_clean():
    _check("ruff", "check", "src", "tests")


def test_mypy_is_clean():
    # the incremental cache (.mypy_cache, git-ignored) makes a run after a small change fast
    _check("mypy")
