"""The committed mbot_lcm_msgs equals a fresh lcm-gen run on the .lcm sources."""

from __future__ import annotations

import filecmp
from pathlib import Path

import mbot_lcm_msgs
from botlab.messages.generate import generate


def test_committed_python_equals_fresh_generation(tmp_path: Path):
    fresh = generate(tmp_path)
    committed = Path(mbot_lcm_msgs.__file__).parent
    fresh_files = sorted(p.name for p in fresh.glob("*.py"))
    assert fresh_files == sorted(p.name for p in committed.glob("*.py"))
    for name in fresh_files:
        assert filecmp.cmp(fresh / name, committed / name, shallow=False), name
