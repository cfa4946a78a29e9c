"""The report's page: ``index.html`` with every figure and table, grouped by section, each with
its caption and the command that made its data."""

from __future__ import annotations

import html
from pathlib import Path
from typing import Any

from botlab.fileio import atomic_open
from botlab.report.common import Figure, Item, Table

STYLE = """
body { font-family: sans-serif; max-width: 1200px; margin: 2em auto; color: #222; }
h1 { font-size: 1.6em; } h2 { border-bottom: 1px solid #ccc; margin-top: 2em; }
figure, .table { margin: 1.5em 0; padding: 0.5em; border: 1px solid #eee; }
figure img { max-width: 100%; }
figcaption, .caption { font-size: 0.9em; margin-top: 0.4em; }
code { background: #f4f4f4; padding: 0 0.2em; font-size: 0.85em; word-break: break-word; }
table { border-collapse: collapse; font-size: 0.85em; }
td, th { border: 1px solid #ddd; padding: 0.2em 0.5em; text-align: left; }
th { background: #f0f0f0; }
.error { color: #a00; border: 1px solid #a00; padding: 0.5em; }
.meta td { border: none; }
"""


def _e(v: Any) -> str:
    return html.escape(str(v))


def _item(item: Item) -> str:
    command = f"<div>made by: <code>{_e(item.command)}</code></div>"
    if isinstance(item, Figure):
        return (f'<figure><img src="{_e(item.png)}" alt="{_e(item.title)}"><figcaption><b>{_e(item.title)}</b>. '
                f"{_e(item.caption)}{command}</figcaption></figure>")
    assert isinstance(item, Table)
    head = "".join(f"<th>{_e(h)}</th>" for h in item.header)
    body = "".join("<tr>" + "".join(f"<td>{_e(c)}</td>" for c in row) + "</tr>" for row in item.rows)
    return (f'<div class="table"><b>{_e(item.title)}</b><table><tr>{head}</tr>{body}</table>'
            f'<div class="caption">{_e(item.caption)}{command}</div></div>')


def write_page(path: Path, title: str, meta: list[tuple[str, str]],
               sections: list[tuple[str, list[Item], list[str]]]) -> Path:
    """Write the page: ``meta`` rows at the top, then per section its items and any errors."""
    parts = [(f"<!doctype html><html><head><meta charset='utf-8'><title>{_e(title)}</title>"
              f"<style>{STYLE}</style></head><body><h1>{_e(title)}</h1>"),
             ('<table class="meta">' + "".join(f"<tr><td><b>{_e(k)}</b></td><td>{_e(v)}</td></tr>" for k, v in meta)
              + "</table>"),
             ("<ul>" + "".join(f'<li><a href="#s{i}">{_e(name)}</a></li>' for i, (name, _, _) in enumerate(sections))
              + "</ul>")]
    for i, (name, items, errors) in enumerate(sections):
        parts.append(f'<h2 id="s{i}">{_e(name)}</h2>')
        parts += [f'<div class="error">{_e(e)}</div>' for e in errors]
        parts += [_item(it) for it in items]
    parts.append("</body></html>")
    with atomic_open(path, "w") as fh:
        fh.write("\n".join(parts))
    return path
