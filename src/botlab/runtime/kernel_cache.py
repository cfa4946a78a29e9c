"""Numba's on-disk kernel cache keyed on the sources a kernel can depend on, and a watch on
compilations (for the first run's "compiling kernels" line).

Numba keys a cached kernel on its own file's time stamp and size only. A kernel that compiles in
kernels of other modules (``inline="always"`` or plain calls alike), or freezes their constants,
would keep a stale compiled copy after an edit to one of those. :func:`install` keys every
cached kernel of the files under a folder on a hash of its own module and of every botlab module
that module imports at module level, transitively (a kernel sees only its module's globals, and
those come from its module-level imports), so an edit rebuilds exactly the kernels that can see
it. Call it in the package's ``__init__`` before any of its kernels is defined.
"""

from __future__ import annotations

import ast
import hashlib
import os
import time
from collections.abc import Callable
from functools import cache
from pathlib import Path

from numba.core import caching, event

ROOT = Path(__file__).resolve().parents[1]      # src/botlab
PACKAGE = ROOT.name


def _module_file(dotted: str) -> Path | None:
    """The file of botlab module ``dotted`` (a package's ``__init__.py``), or None."""
    parts = dotted.split(".")
    if parts[0] != PACKAGE:
        return None
    base = ROOT.joinpath(*parts[1:])
    for path in (base.with_suffix(".py"), base / "__init__.py"):
        if path.is_file():
            return path.resolve()
    return None


def _top_level_imports(tree: ast.Module):
    """Import statements run when the module is imported (not those inside functions or classes)."""
    stack = list(tree.body)
    while stack:
        node = stack.pop()
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        elif isinstance(node, (ast.If, ast.Try, ast.With)):
            stack += [n for f in ("body", "orelse", "finalbody", "handlers") for n in getattr(node, f, [])]
        elif isinstance(node, ast.ExceptHandler):
            stack += node.body


@cache
def imported_modules(path: Path) -> frozenset[Path]:
    """The botlab modules that the module at ``path`` imports at module level."""
    path = Path(path).resolve()
    rel = path.relative_to(ROOT).with_suffix("").parts
    package = [PACKAGE, *(rel[:-1] if rel[-1] != "__init__" else rel[:-1])]
    out: set[Path] = set()
    for node in _top_level_imports(ast.parse(path.read_bytes(), str(path))):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        else:
            base = node.module or ""
            if node.level:
                base = ".".join(package[:len(package) - node.level + 1] + ([base] if base else []))
            # ``from a.b import c``: c may be a module of a.b or a name in it
            names = [base] + [f"{base}.{a.name}" for a in node.names]
        out.update(p for p in map(_module_file, names) if p is not None and p != path)
    return frozenset(out)


@cache
def dependencies(path: Path) -> tuple[Path, ...]:
    """``path`` and every botlab module it imports at module level, transitively, sorted."""
    seen = {Path(path).resolve()}
    todo = list(seen)
    while todo:
        for dep in imported_modules(todo.pop()):
            if dep not in seen:
                seen.add(dep)
                todo.append(dep)
    return tuple(sorted(seen))


@cache
def source_stamp(path: Path) -> bytes:
    """SHA-256 of the sources of :func:`dependencies` (names relative to botlab, and contents)."""
    h = hashlib.sha256()
    for dep in dependencies(Path(path).resolve()):
        h.update(str(dep.relative_to(ROOT)).encode())
        h.update(dep.read_bytes())
    return h.digest()


def _remove_other_versions(cache_dir: Path, prefix: str, tag: str) -> None:
    """Delete the cached files of one kernel (``{prefix}-*.py*.nbi`` / ``.nbc``, prefix
    ``module.qualname``) written by other source versions or at other lines."""
    for old in cache_dir.glob(f"{prefix}-*.py*.nb[ic]"):
        if f"-{tag}." in old.name:
            continue
        try:
            old.unlink()
        except OSError:
            pass   # another process removed it first


def _locator(base: type, folder: Path, name: str) -> type[object]:
    class Locator(base):
        def get_source_stamp(self):
            return source_stamp(Path(self._py_file))

        def get_disambiguator(self):
            # One index file per source version: an index written by other sources (another
            # branch, an older checkout) is never unpickled, so the types it names (a record
            # since renamed) need not exist here; the files of other versions are removed.
            tag = f"{super().get_disambiguator()}-{self.get_source_stamp().hex()[:12]}"
            prefix = f"{Path(self._py_file).stem}.{self._qualname}"
            _remove_other_versions(Path(self.get_cache_path()), prefix, tag)
            return tag

        @classmethod
        def from_function(cls, py_func, py_file):
            if not Path(os.path.abspath(py_file)).is_relative_to(folder):
                return None
            self = super().from_function(py_func, py_file)
            if self is not None:
                self._qualname = getattr(py_func, "__qualname__", py_func.__name__)
            return self

    Locator.__name__ = Locator.__qualname__ = f"{name}{base.__name__}"
    return Locator


def install(folder: str | Path, name: str) -> None:
    """Put locators keyed on :func:`source_stamp` first in Numba's list for the kernels of the
    files under ``folder`` (once per ``name``)."""
    folder = Path(folder).resolve()
    classes = caching.CacheImpl._locator_classes
    if any(c.__name__.startswith(name) for c in classes):
        return
    bases = (caching.UserProvidedCacheLocator, caching.InTreeCacheLocator, caching.UserWideCacheLocator)
    classes[:0] = [_locator(b, folder, name) for b in bases]


class CompileWatch(event.Listener):
    """Calls ``on_compile(module, qualname)`` as each botlab kernel starts compiling (a cache
    hit compiles nothing); counts them and their seconds (outermost compilations only)."""

    def __init__(self, on_compile: Callable[[str, str], None]) -> None:
        self.on_compile = on_compile
        self.kernels = 0
        self.seconds = 0.0
        self._depth = 0
        self._t0 = 0.0

    def on_start(self, ev: event.Event) -> None:
        if self._depth == 0:
            self._t0 = time.perf_counter()
        self._depth += 1
        func = ev.data["dispatcher"].py_func
        if func.__module__.split(".")[0] == PACKAGE:
            self.kernels += 1
            self.on_compile(func.__module__, func.__qualname__)

    def on_end(self, ev: event.Event) -> None:
        self._depth -= 1
        if self._depth == 0:
            self.seconds += time.perf_counter() - self._t0

    def __enter__(self) -> "CompileWatch":
        event.register("numba:compile", self)
        return self

    def __exit__(self, *exc) -> None:
        event.unregister("numba:compile", self)
