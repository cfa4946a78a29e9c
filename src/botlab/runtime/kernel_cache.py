"""Numba's on-disk kernel cache keyed on the sources a kernel can depend on, and a watch on
compilations (for the first run's "compiling kernels" line).

Numba keys a cached kernel on its own file's time stamp and size only. A kernel that compiles in
kernels of other modules (``inline="always"`` or plain calls alike), or freezes their constants,
would keep a stale compiled copy after an edit to one of those. :func:`install` keys every
cached kernel of the files under a folder on a hash of its own module and of every botlab module
that module imports at module level, transitively (a kernel sees only its module's globals, and
those come from its module-level imports), so an edit rebuilds exactly the kernels that can see
it. Call it in the package's ``__init__`` before any of its kernels is defined.

A cold start compiles every kernel a job needs, one after another, as the job first calls each.
:func:`precompile` runs a job's warm-ups (each calls some of its kernels with the types the job
will) at once, each in a forked process: the cache is files, so the job then loads what they
compiled. A warm-up that has run leaves a record (the index files it filled) beside the cached
kernels, and is not run again while those files are there.
"""

from __future__ import annotations

import ast
import hashlib
import inspect
import json
import logging
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Mapping
from functools import cache
from multiprocessing import connection
from pathlib import Path
from typing import Any, ClassVar, cast

import numba
from numba.core import caching, event
from numba.core.dispatcher import Dispatcher

from botlab.fileio import atomic_open

log = logging.getLogger(__name__)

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
    hit compiles nothing); counts them and their seconds (outermost compilations only). An open
    watch also counts the kernels that :func:`precompile`'s processes compile, and the wait."""

    active: ClassVar[list["CompileWatch"]] = []

    def __init__(self, on_compile: Callable[[str, str], None]) -> None:
        self.on_compile = on_compile
        self.kernels = 0
        self.seconds = 0.0
        self._depth = 0
        self._t0 = 0.0

    def note(self, module: str, qualname: str) -> None:
        """A botlab kernel starts compiling (here or in a :func:`precompile` process)."""
        self.kernels += 1
        self.on_compile(module, qualname)

    def on_start(self, ev: event.Event) -> None:
        if self._depth == 0:
            self._t0 = time.perf_counter()
        self._depth += 1
        func = ev.data["dispatcher"].py_func
        if func.__module__.split(".")[0] == PACKAGE:
            self.note(func.__module__, func.__qualname__)

    def on_end(self, ev: event.Event) -> None:
        self._depth -= 1
        if self._depth == 0:
            self.seconds += time.perf_counter() - self._t0

    def __enter__(self) -> "CompileWatch":
        event.register("numba:compile", self)
        CompileWatch.active.append(self)
        return self

    def __exit__(self, *exc) -> None:
        event.unregister("numba:compile", self)
        CompileWatch.active.remove(self)


def _record_path(name: str, task: Callable[[], None]) -> Path:
    """The record of warm-up ``name`` (a function of any module): beside the cached kernels of
    its module, tagged with that file's time stamp and size (as Numba keys its own cache),
    Numba's and Python's versions. The kernels' sources need no tag: an edit renames the index
    files of the kernels that can see it (:func:`install`), and a record naming a file that is
    gone is void."""
    source = inspect.getfile(task)
    classes: list[Any] = caching.CacheImpl._locator_classes
    for cls in classes:
        locator = cls.from_function(task, source)
        if locator is not None:
            break
    else:
        raise RuntimeError(f"no cache folder for {source}")
    locator.ensure_cache_path()
    st = os.stat(source)
    tag = hashlib.sha256(f"{st.st_mtime_ns} {st.st_size} {numba.__version__} {sys.implementation.cache_tag}".encode())
    return Path(locator.get_cache_path()) / f"{Path(source).stem}.{name}-{tag.hexdigest()[:12]}.warm"


def _index_files() -> list[str]:
    """The index files of the botlab kernels compiled (or loaded) in this process."""
    files = set()
    for name, module in list(sys.modules.items()):
        if name.split(".")[0] != PACKAGE or module is None:
            continue
        for obj in list(vars(module).values()):
            if isinstance(obj, Dispatcher) and obj.overloads:
                index = getattr(getattr(getattr(obj, "_cache", None), "_cache_file", None), "_index_path", None)
                if index:
                    files.add(str(index))
    return sorted(files)


def _warm(name: str, task: Callable[[], None]) -> bool:
    """Whether warm-up ``name`` has run for these sources and its kernels' index files remain."""
    try:
        files = json.loads(_record_path(name, task).read_text())
    except (OSError, ValueError):
        return False
    return isinstance(files, list) and all(os.path.exists(f) for f in files)


def _warm_up(name: str, task: Callable[[], None]) -> None:
    """Run ``task``, then record the index files it filled (and drop older records of it)."""
    task()
    record = _record_path(name, task)
    for old in record.parent.glob(f"{record.name.rsplit('-', 1)[0]}-*.warm"):
        if old != record:
            old.unlink(missing_ok=True)
    with atomic_open(record) as fh:
        json.dump(_index_files(), fh)


def _child(name: str, task: Callable[[], None], conn: connection.Connection) -> None:
    """A forked process's warm-up: the kernels it compiles go to the parent, which says so."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # the parent stops its children
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    for inherited in list(CompileWatch.active):
        inherited.__exit__()
    try:
        with CompileWatch(lambda module, qualname: conn.send(("compile", module, qualname))):
            _warm_up(name, task)
    except Exception as exc:  # the job then compiles what is missing itself
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
        sys.exit(1)
    finally:
        conn.close()


def _cores() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def precompile(tasks: Mapping[str, Callable[[], None]]) -> int:
    """Compile the kernels that ``tasks`` call (name -> a function that calls some of a job's
    kernels with the job's types) ahead of the job: each task whose record does not show its
    kernels cached runs in a forked process of its own, all at once, and this process waits
    for them, then finds every kernel in the cache. One such task, a single core, no ``fork``,
    or other threads in this process (a fork copies only the calling thread, and a lock another
    one held stays locked in the child): they run here. Returns how many processes started."""
    cold = {name: task for name, task in tasks.items() if not _warm(name, task)}
    if (len(cold) < 2 or _cores() < 2 or threading.active_count() > 1
            or "fork" not in multiprocessing.get_all_start_methods()):
        for name, task in cold.items():
            try:
                _warm_up(name, task)
            except Exception as exc:
                log.warning("compiling ahead (%s) failed: %s: %s; the job compiles what it needs itself", name,
                            type(exc).__name__, exc)
        return 0
    ctx = multiprocessing.get_context("fork")
    t0 = time.perf_counter()
    children = []
    errors: dict[str, str] = {}
    try:
        for name, task in cold.items():
            recv, send = ctx.Pipe(duplex=False)
            proc = ctx.Process(target=_child, args=(name, task, send), name=f"botlab-compile-{name}", daemon=True)
            proc.start()
            send.close()
            children.append((name, proc, recv))
        pending = [recv for _, _, recv in children]
        while pending:
            for ready in connection.wait(pending):
                conn = cast(connection.Connection, ready)
                try:
                    kind, *what = conn.recv()
                except EOFError:
                    pending.remove(conn)
                    continue
                if kind == "compile":
                    for watch in CompileWatch.active:
                        watch.note(*what)
                else:
                    errors[next(n for n, _, r in children if r is conn)] = what[0]
        for name, proc, _ in children:
            proc.join()
            if proc.exitcode:
                log.warning("compiling ahead (%s) failed: %s; the job compiles what it needs itself", name,
                            errors.get(name, f"exit status {proc.exitcode}"))
    finally:
        for _, proc, recv in children:
            if proc.is_alive():
                proc.terminate()
                proc.join()
            recv.close()
        for watch in CompileWatch.active:
            watch.seconds += time.perf_counter() - t0
    return len(children)
