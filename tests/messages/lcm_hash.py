"""LCM's type fingerprint, computed from `.lcm` text independently of lcm-gen.

The algorithm is lcmgen.c's ``lcm_struct_hash``: starting from 0x12345678, fold in each member's
name, its type name when primitive, and its dimensions; nested structs contribute their own
recursive hash, rotated left by one bit (``_get_hash_recursive`` in generated code).
"""

from __future__ import annotations

import re
from pathlib import Path

PRIMITIVES = {"int8_t", "int16_t", "int32_t", "int64_t", "byte", "float", "double", "string", "boolean"}
MASK = 0xFFFFFFFFFFFFFFFF


def _to_signed(v: int) -> int:
    v &= MASK
    return v - (1 << 64) if v >> 63 else v


def _update(v: int, c: int) -> int:
    # C: v = ((v<<8) ^ (v>>55)) + c on a signed int64 (arithmetic shift), c a signed char.
    c = c - 256 if c > 127 else c
    return _to_signed(((v << 8) ^ (v >> 55)) + c)


def _update_str(v: int, s: str) -> int:
    v = _update(v, len(s))
    for ch in s.encode():
        v = _update(v, ch)
    return v


def parse(text: str) -> list[tuple[str, str, list[str]]]:
    """Members of the one struct in ``text`` as (type, name, dimension sizes)."""
    body = text[text.index("{") + 1 : text.rindex("}")]
    body = re.sub(r"//.*", "", body)
    members = []
    for stmt in body.split(";"):
        stmt = stmt.strip()
        if not stmt or stmt.startswith("const"):
            continue
        m = re.fullmatch(r"(\w+)\s+(\w+)((?:\s*\[\s*\w+\s*\])*)", stmt)
        assert m, stmt
        dims = re.findall(r"\[\s*(\w+)\s*\]", m.group(3))
        members.append((m.group(1), m.group(2), dims))
    return members


def base_hash(members) -> int:
    v = 0x12345678
    for typ, name, dims in members:
        v = _update_str(v, name)
        if typ in PRIMITIVES:
            v = _update_str(v, typ)
        v = _update(v, len(dims))
        for size in dims:
            v = _update(v, 0 if size.isdigit() else 1)
            v = _update_str(v, size)
    return v & MASK


def fingerprint(type_name: str, sources: dict[str, str], parents: tuple[str, ...] = ()) -> int:
    """Recursive fingerprint of ``type_name`` given all `.lcm` texts by struct name."""
    if type_name in parents:
        return 0
    members = parse(sources[type_name])
    h = base_hash(members)
    for typ, _name, _dims in members:
        if typ not in PRIMITIVES:
            h = (h + fingerprint(typ, sources, parents + (type_name,))) & MASK
    return (((h << 1) & MASK) + (h >> 63)) & MASK


def load_sources(folder: Path) -> dict[str, str]:
    return {p.stem: p.read_text() for p in sorted(folder.glob("*.lcm"))}
