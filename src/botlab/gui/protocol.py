"""The wire protocol between the GUI server and the page.

Server -> page: binary frames. A frame is ``b"BLG1"``, a little-endian uint32 header length,
the header as UTF-8 JSON (padded with spaces to a multiple of 4 bytes), then the arrays the
header's ``blobs`` list names (``name``, ``dtype``, byte ``offset`` from the frame start,
element ``count``), each little-endian and 4-byte aligned, so that the page views them as typed
arrays without copying. Replies to the page's requests are small JSON text messages.

Page -> server: JSON text messages, each an object with a ``type`` and exactly the fields that
type takes (:data:`SCHEMAS`). Anything else -- not JSON, too large, an unknown type or field, a
value of the wrong type or out of range, nested deeper than :data:`MAX_DEPTH` -- is refused
with a :class:`ProtocolError` (never a crash of the parser: depth is measured before JSON is
parsed, so a deeply nested message cannot exhaust the recursion limit).
"""

from __future__ import annotations

import json
import math
import re
import struct
from dataclasses import dataclass
from typing import Any

import numpy as np

MAGIC = b"BLG1"
# Page messages are flat objects; allow a little room, refuse anything deeper before parsing.
MAX_DEPTH = 4
_STRING = re.compile(r'"(?:[^"\\]|\\.)*"')
# The dtypes a blob may have (what the page maps onto typed arrays).
DTYPES: dict[str, np.dtype] = {"f4": np.dtype("<f4"), "i1": np.dtype("i1"), "u1": np.dtype("u1"), "i4": np.dtype("<i4")}


class ProtocolError(ValueError):
    """A message from the page was refused; the text says why."""


def _pad4(n: int) -> int:
    return (-n) % 4


def encode_frame(header: dict[str, Any], blobs: dict[str, np.ndarray]) -> bytes:
    """One binary frame: ``header`` (JSON) plus the named arrays."""
    specs, parts, off = [], [], 0
    for name, arr in blobs.items():
        arr = np.asarray(arr)
        code = next((c for c, dt in DTYPES.items() if dt == arr.dtype.newbyteorder("<")), None)
        if code is None:
            raise TypeError(f"blob {name}: unsupported dtype {arr.dtype}")
        data = np.ascontiguousarray(arr, dtype=DTYPES[code]).tobytes()
        specs.append({"name": name, "dtype": code, "offset": off, "count": int(arr.size)})
        parts += [data, b"\0" * _pad4(len(data))]
        off += len(data) + _pad4(len(data))
    text = json.dumps(dict(header, blobs=specs), separators=(",", ":"), allow_nan=False).encode()
    text += b" " * _pad4(len(text))
    return b"".join([MAGIC, struct.pack("<I", len(text)), text, *parts])


def decode_frame(frame: bytes) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The header and arrays of a frame (what the page does; for tests and tools). Blob
    offsets count from the end of the header."""
    if len(frame) < 8 or frame[:4] != MAGIC:
        raise ProtocolError("not a botlab GUI frame")
    (n,) = struct.unpack_from("<I", frame, 4)
    header = json.loads(frame[8:8 + n])
    blobs = {}
    for spec in header.get("blobs", []):
        blobs[spec["name"]] = np.frombuffer(frame, DTYPES[spec["dtype"]], spec["count"],
                                            8 + n + spec["offset"])
    return header, blobs


# ----- messages from the page --------------------------------------------------------------

@dataclass(frozen=True)
class Field:
    """One field of a page message: its kind and, for numbers, its range; for strings, the
    longest allowed and, optionally, the allowed values."""

    kind: type
    lo: float | None = None
    hi: float | None = None
    max_len: int = 256
    choices: tuple[str, ...] = ()
    optional: bool = False


_NUM = float
# World coordinates a click may carry: generous (a map 2 km across) but finite.
_COORD = Field(_NUM, -1000.0, 1000.0)

SCHEMAS: dict[str, dict[str, Field]] = {
    # Teleop: forward / turn in -1..1 (keys), wheel speed (m/s) and right-wheel trim (fraction).
    "drive": {"forward": Field(_NUM, -1.0, 1.0), "turn": Field(_NUM, -1.0, 1.0),
              "speed": Field(_NUM, 0.0, 2.0), "trim": Field(_NUM, -0.5, 0.5)},
    "stop": {},
    # A click on the map (map frame, metres): plan with A* from SLAM_POSE.
    "goal": {"x": _COORD, "y": _COORD},
    # A modified click: a two-pose path in the odometry frame, no planning.
    "odometry_goal": {"x": _COORD, "y": _COORD},
    "exploration": {"command": Field(str, choices=("start", "stop", "reset"))},
    "save_map": {"name": Field(str, max_len=128)},
    # Which optional layers this page draws (the obstacle-distance layer is sent only if so).
    "layers": {"distance": Field(bool)},
    "replay": {"action": Field(str, choices=("play", "pause", "seek", "speed")),
               "t": Field(_NUM, 0.0, 1e7, optional=True),          # s from the log's start
               "speed": Field(_NUM, 0.01, 100.0, optional=True)},
}


@dataclass(frozen=True)
class ClientMessage:
    """A validated message from the page."""

    type: str
    fields: dict[str, Any]
    id: int | None = None

    def __getitem__(self, key: str) -> Any:
        return self.fields[key]

    def get(self, key: str, default: Any = None) -> Any:
        return self.fields.get(key, default)


def parse_client_message(data: str | bytes, max_bytes: int) -> ClientMessage:
    """Validate one message from the page against :data:`SCHEMAS`."""
    size = len(data.encode() if isinstance(data, str) else data)
    if size > max_bytes:
        raise ProtocolError(f"message of {size} bytes is over the limit of {max_bytes}")
    try:
        text = data.decode() if isinstance(data, bytes) else data
    except UnicodeDecodeError as exc:
        raise ProtocolError(f"not UTF-8 ({exc})") from None
    depth = nesting_depth(text)
    if depth > MAX_DEPTH:
        raise ProtocolError(f"message nested {depth} deep, over the limit of {MAX_DEPTH}")
    try:
        obj = json.loads(text)
    except (ValueError, RecursionError) as exc:
        raise ProtocolError(f"not JSON ({str(exc)[:80]})") from None
    if not isinstance(obj, dict):
        raise ProtocolError("a message must be a JSON object")
    kind = obj.get("type")
    if not isinstance(kind, str) or kind not in SCHEMAS:
        raise ProtocolError(f"unknown message type {str(kind)[:40]!r}")
    msg_id = obj.get("id")
    if msg_id is not None and (isinstance(msg_id, bool) or not isinstance(msg_id, int)
                               or not 0 <= msg_id < 2**53):
        raise ProtocolError("id must be a non-negative integer")
    schema = SCHEMAS[kind]
    unknown = set(obj) - set(schema) - {"type", "id"}
    if unknown:
        raise ProtocolError(f"{kind}: unknown field {sorted(unknown)[0][:40]!r}")
    fields = {}
    for name, spec in schema.items():
        if name not in obj:
            if spec.optional:
                continue
            raise ProtocolError(f"{kind}: missing field {name!r}")
        fields[name] = _check(kind, name, spec, obj[name])
    return ClientMessage(kind, fields, msg_id)


def nesting_depth(text: str) -> int:
    """The deepest nesting of ``[`` and ``{`` in JSON ``text``, brackets inside strings not
    counted (one vectorised pass; unbalanced text gives some depth and fails to parse later)."""
    stripped = _STRING.sub('""', text).encode()
    codes = np.frombuffer(stripped, np.uint8)
    step = (np.isin(codes, (ord("["), ord("{"))).astype(np.int32)
            - np.isin(codes, (ord("]"), ord("}"))).astype(np.int32))
    return int(np.cumsum(step).max(initial=0))


def _check(kind: str, name: str, spec: Field, value: Any) -> Any:
    where = f"{kind}.{name}"
    if spec.kind is bool:
        if not isinstance(value, bool):
            raise ProtocolError(f"{where}: expected true or false")
        return value
    if spec.kind is str:
        if not isinstance(value, str):
            raise ProtocolError(f"{where}: expected a string")
        if len(value) > spec.max_len:
            raise ProtocolError(f"{where}: longer than {spec.max_len} characters")
        if spec.choices and value not in spec.choices:
            raise ProtocolError(f"{where}: must be one of {', '.join(spec.choices)}")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ProtocolError(f"{where}: expected a number")
    value = float(value)
    if not math.isfinite(value):
        raise ProtocolError(f"{where}: must be finite")
    if (spec.lo is not None and value < spec.lo) or (spec.hi is not None and value > spec.hi):
        raise ProtocolError(f"{where}: must be in [{spec.lo:g}, {spec.hi:g}]")
    return value
