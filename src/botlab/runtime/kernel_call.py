"""Calls to a compiled kernel that skip numba's per-call typing while the caller holds the
argument types fixed.

Numba types every argument of every call to find the compiled code. A record (NamedTuple) it
types field by field, its class and field names included (numba's ``_typeof.c``): about 1 us a
record and 0.4 us an array in it, against 0.06 us for an array passed alone. A kernel taking
three records of a dozen arrays pays some 5 us a call, a sixth of an A* plan on a lab map. A
:class:`BoundKernel` lets its kernel's dispatcher type one call (compiling or loading the kernel
as usual) and then hands the arguments of the calls that follow straight to the compiled entry
point it found, for as long as the caller's ``key`` holds the same objects.

The caller's part: the key holds every array the arguments hold (an array's dtype, dimensions
and layout never change, so the same arrays mean the same types), and the other fields are of
the types they were (Python floats where floats were). A wrong key makes the entry point read
memory as the wrong type, so bind only arguments the caller builds itself.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any


class BoundKernel:
    """``kernel`` (a numba dispatcher) called through the entry point of the types of the first
    call made with the current key (held, so that its objects stay the same objects)."""

    def __init__(self, kernel: Any) -> None:
        self.kernel = kernel
        self._key: tuple[object, ...] = ()
        self._entry: Callable[..., Any] | None = None

    def __call__(self, key: tuple[object, ...], *args: Any) -> Any:
        """``kernel(*args)``; ``key``: the objects that fix the types of ``args`` (the same tuple
        again is the quickest check)."""
        if self._entry is not None and (key is self._key or (
                len(key) == len(self._key) and all(a is b for a, b in zip(key, self._key)))):
            return self._entry(*args)
        result = self.kernel(*args)
        signature = tuple(self.kernel.typeof_pyval(a) for a in args)
        self._entry = self.kernel.overloads[signature].entry_point
        self._key = key
        return result
