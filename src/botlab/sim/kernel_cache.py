"""Numba's on-disk cache for the simulator's kernels, invalidated by any change to the package.

Numba keys a cached kernel on its own source file only, but the per-period kernel of
:mod:`botlab.sim.sim` compiles in the kernels of :mod:`~botlab.sim.lidar`, :mod:`~botlab.sim.motors`,
:mod:`~botlab.sim.robot`, :mod:`~botlab.sim.sensors` and :mod:`~botlab.sim.world`: an edit to one
of those would leave a stale compiled copy in it. Here every kernel of this package is keyed on
a hash of all the package's sources. Imported by the package before any kernel is defined.
"""

from __future__ import annotations

import hashlib
import os
from functools import lru_cache
from pathlib import Path

from numba.core import caching

PACKAGE_DIR = Path(__file__).resolve().parent


@lru_cache(maxsize=1)
def package_stamp() -> bytes:
    """SHA-256 of every module of this package, in name order."""
    h = hashlib.sha256()
    for path in sorted(PACKAGE_DIR.glob("*.py")):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.digest()


def _package_locator(base: type) -> type:
    class Locator(base):
        def get_source_stamp(self):
            return package_stamp()

        @classmethod
        def from_function(cls, py_func, py_file):
            if Path(os.path.abspath(py_file)).parent != PACKAGE_DIR:
                return None
            return super().from_function(py_func, py_file)

    Locator.__name__ = Locator.__qualname__ = f"SimPackage{base.__name__}"
    return Locator


def install() -> None:
    """Put the package-keyed locators first in Numba's list (once)."""
    classes = caching.CacheImpl._locator_classes
    if any(c.__name__.startswith("SimPackage") for c in classes):
        return
    bases = (caching.UserProvidedCacheLocator, caching.InTreeCacheLocator, caching.UserWideCacheLocator)
    classes[:0] = [_package_locator(b) for b in bases]
