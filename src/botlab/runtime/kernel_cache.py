"""Numba's on-disk kernel cache keyed on a whole package's sources, not one file's.

Numba keys a cached kernel on its own source file only. A kernel that compiles in kernels of
other modules of its package (``inline="always"`` or plain calls alike) would keep a stale
compiled copy after an edit to one of those. :func:`install` makes every cached kernel of the
given package keyed on a hash of all the package's modules. Call it in the package's
``__init__`` before any of its kernels is defined.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from numba.core import caching


# The floor's packages: their compiled helpers (``geometry.wrap``, ``maps.cell_coordinate``) are
# compiled into kernels of every package above them.
FLOOR = tuple(Path(__file__).resolve().parent.parent / name for name in ("geometry", "maps"))


def package_stamp(package_dir: Path) -> bytes:
    """SHA-256 of every module of the package and of the floor's packages, in name order."""
    h = hashlib.sha256()
    for folder in (Path(package_dir), *FLOOR):
        for path in sorted(folder.glob("*.py")):
            h.update(path.name.encode())
            h.update(path.read_bytes())
    return h.digest()


def _locator(base: type, package_dir: Path, name: str) -> type:
    stamp: list[bytes] = []

    class Locator(base):
        def get_source_stamp(self):
            if not stamp:
                stamp.append(package_stamp(package_dir))
            return stamp[0]

        @classmethod
        def from_function(cls, py_func, py_file):
            if Path(os.path.abspath(py_file)).parent != package_dir:
                return None
            return super().from_function(py_func, py_file)

    Locator.__name__ = Locator.__qualname__ = f"{name}{base.__name__}"
    return Locator


def install(package_dir: str | Path, name: str) -> None:
    """Put locators keyed on ``package_dir``'s sources first in Numba's list (once per ``name``)."""
    package_dir = Path(package_dir).resolve()
    classes = caching.CacheImpl._locator_classes
    if any(c.__name__.startswith(name) for c in classes):
        return
    bases = (caching.UserProvidedCacheLocator, caching.InTreeCacheLocator, caching.UserWideCacheLocator)
    classes[:0] = [_locator(b, package_dir, name) for b in bases]
