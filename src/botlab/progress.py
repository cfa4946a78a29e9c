"""The progress bar every long job shows on stderr (hidden when stderr is not a terminal), and
counts in words."""

from __future__ import annotations

import sys
from collections.abc import Iterable
from typing import Any

from tqdm import tqdm


def progress(iterable: Iterable | None = None, total: float | None = None, desc: str = "",
             unit: str = "it", **kw: Any) -> tqdm:
    """A progress bar on stderr (hidden when stderr is not a terminal)."""
    return tqdm(iterable, total=total, desc=desc, unit=unit, file=sys.stderr, leave=False,
                disable=not sys.stderr.isatty(), dynamic_ncols=True, **kw)


def counted(n: int, noun: str, plural: str | None = None) -> str:
    """``n`` and ``noun``, plural unless ``n`` is 1 ("1 lap", "4 laps")."""
    return f"{n} {noun if n == 1 else plural or noun + 's'}"
