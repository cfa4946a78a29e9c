"""The command lines the README prints: every line of its ``bash`` blocks and every inline code
span that starts with ``botlab `` and is a command line rather than a synopsis (no ``[...]``,
``A|B``, ``...`` or metavariable such as ``FILE``)."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

METAVARS = {"FILE", "LOG", "IN", "OUT", "A", "B", "PATH", "NAME", "N", "URL", "DIR", "MODE", "X,Y",
            "OUT.log", "FILE.map", "OLD=NEW", "LOG_slam.map", "LOG_slam.log", "SECTION.KEY=VALUE"}


def is_synopsis(line: str) -> bool:
    if any(mark in line for mark in ("[", "|", "...")):
        return True
    return any(tok in METAVARS or tok.startswith("section.key") for tok in shlex.split(line, posix=True))


def readme_commands(readme: Path) -> list[str]:
    """The README's command lines, in order, each once."""
    text = readme.read_text()
    lines: list[str] = []
    for block in re.findall(r"```bash\n(.*?)```", text, flags=re.S):
        lines += [ln.split("  #")[0].strip() for ln in block.splitlines() if ln.strip()]
    prose = re.sub(r"```.*?```", "", text, flags=re.S)
    for span in re.findall(r"`([^`\n]+)`", prose.replace("\n", " ")):
        span = " ".join(span.split())
        if span.startswith(("botlab ", "BOTLAB_")) and not is_synopsis(span):
            lines.append(span)
    return list(dict.fromkeys(lines))
