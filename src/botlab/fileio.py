"""Atomic file writes: write a temporary file beside the target, then rename it over the target,
so that a crash never leaves a half-written output.

A temporary file is named ``.NAME.PID.*.tmp`` after its target and the writing process. An
exception or a signal (the ``botlab`` command turns SIGTERM into :class:`Terminated`) removes it;
a process killed outright (SIGKILL) cannot, so the next write to the same target removes the
temporary files of processes that no longer exist (:func:`remove_stale_temps`)."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from botlab.errors import BotlabError

# Kernel file systems: nothing of ours belongs there.
_SYSTEM = (Path("/proc"), Path("/sys"), Path("/dev"))


def read_yaml(path: Path, max_bytes: int):
    """The YAML document at ``path``, refusing a file over ``max_bytes`` (ValueError) and
    aliases (``yaml.YAMLError``: ``*name`` can grow a small file without bound, the "billion
    laughs"); OSError and UnicodeDecodeError as they come."""
    import yaml

    class NoAliasLoader(yaml.SafeLoader):
        def compose_node(self, parent, index):
            if self.check_event(yaml.AliasEvent):
                raise yaml.YAMLError("aliases are not allowed")
            return super().compose_node(parent, index)

    if path.exists() and not path.is_file():
        raise ValueError(f"{path}: not a regular file")
    with path.open("rb") as fh:
        data = fh.read(max_bytes + 1)
    if len(data) > max_bytes:
        raise ValueError(f"{path}: over {max_bytes} bytes, too large for this YAML file")
    return yaml.load(data.decode("utf-8"), Loader=NoAliasLoader)


class OutputError(BotlabError):
    """An output path that cannot be written (a folder, under a file, a kernel file system,
    no permission) or that is one of the job's inputs; the message names the path."""


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


class Terminated(BaseException):
    """SIGTERM, raised where the program is (as SIGINT raises ``KeyboardInterrupt``), so that
    every ``finally`` and ``with`` block runs: temporary files go, recordings are kept."""


def temp_prefix(path: Path) -> str:
    """The start of this process's temporary files for ``path``."""
    return f".{path.name}.{os.getpid()}."


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale_temps(path: Path) -> list[Path]:
    """Remove the temporary files beside ``path`` (``.NAME.PID.*tmp``) left by processes that
    are gone (killed outright); return them."""
    removed = []
    with contextlib.suppress(OSError):
        for tmp in path.parent.glob(f".{glob_escape(path.name)}.*.tmp"):
            pid = tmp.name[len(path.name) + 2:].split(".", 1)[0]
            if pid.isdigit() and int(pid) != os.getpid() and not _alive(int(pid)):
                with contextlib.suppress(OSError):
                    tmp.unlink()
                    removed.append(tmp)
    return removed


def glob_escape(name: str) -> str:
    return "".join(f"[{c}]" if c in "*?[" else c for c in name)


def output_problem(path: str | Path, folder: bool = False) -> str | None:
    """Why ``path`` cannot be written as an output file (``folder``: an output folder), or None."""
    p = Path(os.path.abspath(path))
    if any(p == s or s in p.parents for s in _SYSTEM):
        return "is under /proc, /sys or /dev, not a place for output files"
    if p.exists() and p.is_dir() != folder:
        return "is a file, not a folder" if folder else "is a folder, not a file"
    ancestor = p.parent
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        return f"cannot be made: {ancestor} is a file, not a folder"
    if not os.access(ancestor, os.W_OK | os.X_OK):
        return f"cannot be written: no permission to write in {ancestor}"
    return None


def _same(a: Path, b: Path) -> bool:
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return False


def check_outputs(outputs: dict[str, str | Path | None] | list[tuple[str, str | Path | None]],
                  inputs: tuple = (), folders: tuple[str, ...] = ()) -> None:
    """Refuse, before any work, outputs (``{option: path}`` or ``(option, path)`` pairs; None
    skipped; the options named in ``folders`` are output folders) that cannot be written or
    that are one of the ``inputs`` (an output never replaces an input): :class:`OutputError`,
    one line."""
    ins = [Path(i) for i in inputs if i is not None]
    for option, path in (outputs.items() if isinstance(outputs, dict) else outputs):
        if path is None:
            continue
        problem = output_problem(path, folder=option in folders)
        if problem:
            raise OutputError(f"{option} {path}: {problem}")
        out = Path(path)
        for i in ins:
            if _same(out, i) or os.path.abspath(out) == os.path.abspath(i):
                raise OutputError(f"{option} {path}: is an input of this job ({i}); "
                                  "refusing to write over it")


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success rename it to ``path``."""
    path = Path(path)
    problem = output_problem(path)
    if problem:
        raise OutputError(f"{path}: {problem}")
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temps(path)
    fd, tmp = tempfile.mkstemp(prefix=temp_prefix(path), suffix=".tmp", dir=path.parent)
    os.close(fd)
    os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give what open() would
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def atomic_open(path: str | Path, mode: str = "w") -> Iterator[IO]:
    """Open a temporary file for writing that becomes ``path`` when the block succeeds."""
    with atomic_path(path) as tmp, open(tmp, mode) as fh:
        yield fh
