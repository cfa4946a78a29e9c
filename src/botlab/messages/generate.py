"""Regenerate the Python of the MBot wire types: ``python src/botlab/messages/generate.py [DEST]``.

Runs ``lcm-gen`` (shipped in the ``lcm`` package) on every ``lcmtypes/*.lcm`` and writes the
``mbot_lcm_msgs`` package under DEST (default: the ``src`` folder this package lives in).
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

LCM_SOURCES = Path(__file__).with_name("lcmtypes")
DEFAULT_DEST = Path(__file__).resolve().parents[2]


def lcm_gen_path() -> str:
    """The lcm-gen executable beside the running interpreter, else on PATH."""
    beside = Path(sys.executable).with_name("lcm-gen")
    found = str(beside) if beside.exists() else shutil.which("lcm-gen")
    if not found:
        raise RuntimeError("lcm-gen not found: install the 'lcm' package")
    return found


def generate(dest: Path = DEFAULT_DEST) -> Path:
    """Write ``dest/mbot_lcm_msgs`` afresh from the `.lcm` sources; return the package folder.

    lcm-gen merges into an existing ``__init__.py``, so it writes into an empty folder and the
    result replaces the old package."""
    sources = sorted(str(p) for p in LCM_SOURCES.glob("*.lcm"))
    target = Path(dest) / "mbot_lcm_msgs"
    with tempfile.TemporaryDirectory(dir=dest) as tmp:
        subprocess.run([lcm_gen_path(), "--python", "--ppath", tmp, *sources], check=True,
                       stdout=subprocess.DEVNULL)
        shutil.rmtree(target, ignore_errors=True)
        shutil.move(str(Path(tmp) / "mbot_lcm_msgs"), target)
    return target


if __name__ == "__main__":
    print(generate(Path(sys.argv[1]) if len(sys.argv) > 1 else DEFAULT_DEST))
