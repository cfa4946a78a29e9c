"""The GUI wire protocol: frames round-trip, and every page message is validated."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from botlab.gui.protocol import SCHEMAS, ProtocolError, decode_frame, encode_frame, parse_client_message

LIMIT = 65536


@given(st.lists(st.tuples(st.sampled_from(["f4", "i1", "u1", "i4"]), st.integers(0, 37)), max_size=6),
       st.dictionaries(st.text(max_size=8), st.integers() | st.text(max_size=8), max_size=4))
def test_frames_round_trip_aligned(specs, header):
    rng = np.random.default_rng(0)
    blobs = {f"b{i}": (rng.normal(size=n) * 100).astype(dt) for i, (dt, n) in enumerate(specs)}
    frame = encode_frame(header, blobs)
    got_header, got = decode_frame(frame)
    assert {k: v for k, v in got_header.items() if k != "blobs"} == header
    n = int.from_bytes(frame[4:8], "little")
    for spec in got_header["blobs"]:
        # The page views blobs as typed arrays in place: each must start 4-byte aligned.
        assert (8 + n + spec["offset"]) % 4 == 0
    for name, arr in blobs.items():
        np.testing.assert_array_equal(got[name], arr)


def test_frame_refuses_unknown_dtype_and_garbage():
    with pytest.raises(TypeError):
        encode_frame({}, {"x": np.zeros(3, np.float64)})
    with pytest.raises(ProtocolError):
        decode_frame(b"nope")


@pytest.mark.parametrize("msg", [
    {"type": "drive", "forward": 1, "turn": -0.5, "speed": 0.3, "trim": 0.05},
    {"type": "stop", "id": 7},
    {"type": "goal", "x": 1.5, "y": -2},
    {"type": "odometry_goal", "x": 0, "y": 0},
    {"type": "exploration", "command": "start"},
    {"type": "save_map", "name": "lab.map"},
    {"type": "replay", "action": "seek", "t": 3.5},
    {"type": "replay", "action": "play"},
])
def test_valid_messages(msg):
    m = parse_client_message(json.dumps(msg), LIMIT)
    assert m.type == msg["type"] and m.id == msg.get("id")
    assert set(m.fields) == set(msg) - {"type", "id"}


@pytest.mark.parametrize("text, why", [
    ("not json", "not JSON"),
    ("[1, 2]", "JSON object"),
    ('{"type": "launch_missiles"}', "unknown message type"),
    ('{"type": "goal", "x": 1}', "missing field"),
    ('{"type": "goal", "x": 1, "y": 2, "z": 3}', "unknown field"),
    ('{"type": "goal", "x": "1", "y": 2}', "expected a number"),
    ('{"type": "goal", "x": true, "y": 2}', "expected a number"),
    ('{"type": "goal", "x": NaN, "y": 2}', "finite"),
    ('{"type": "goal", "x": 1e9, "y": 2}', "must be in"),
    ('{"type": "drive", "forward": 2, "turn": 0, "speed": 0.3, "trim": 0}', "must be in"),
    ('{"type": "exploration", "command": "explode"}', "must be one of"),
    ('{"type": "save_map", "name": 5}', "expected a string"),
    ('{"type": "layers", "distance": 1}', "expected true or false"),
    ('{"type": "stop", "id": -1}', "id must be"),
    ('{"type": "stop", "id": "x"}', "id must be"),
])
def test_malformed_messages_are_refused(text, why):
    with pytest.raises(ProtocolError, match=why):
        parse_client_message(text, LIMIT)


def test_oversized_message_is_refused_before_parsing():
    text = json.dumps({"type": "save_map", "name": "a" * 100})
    with pytest.raises(ProtocolError, match="over the limit"):
        parse_client_message(text, len(text) - 1)


@settings(max_examples=300)
@given(st.recursive(st.none() | st.booleans() | st.floats() | st.integers() | st.text(max_size=20),
                    lambda kids: st.lists(kids, max_size=4) | st.dictionaries(st.text(max_size=10), kids, max_size=5),
                    max_leaves=12),
       st.sampled_from(sorted(SCHEMAS)))
def test_any_json_is_accepted_or_refused_cleanly(value, kind):
    """Whatever a page sends, the parser answers with a message or a ProtocolError, nothing else."""
    for obj in (value, dict(value, type=kind) if isinstance(value, dict) else {"type": kind, "x": value}):
        try:
            text = json.dumps(obj)
        except ValueError:
            continue
        try:
            msg = parse_client_message(text, LIMIT)
        except ProtocolError:
            continue
        assert msg.type in SCHEMAS


def test_deep_nesting_is_refused_before_parsing():
    # 40 KB of brackets: json.loads would exhaust the recursion limit (a RecursionError).
    deep = '{"type":' + "[" * 20_000 + "]" * 20_000 + "}"
    with pytest.raises(ProtocolError, match="nested 20001 deep"):
        parse_client_message(deep, LIMIT)
    with pytest.raises(ProtocolError, match="nested"):
        parse_client_message('{"type":' + "[" * 30_000, LIMIT)  # unbalanced too
    # Brackets inside strings do not count.
    msg = parse_client_message(json.dumps({"type": "save_map", "name": "[[[[[[[[" + '\\"{{{{'}), LIMIT)
    assert msg.type == "save_map"


@given(st.recursive(st.none() | st.booleans() | st.integers() | st.text(max_size=5),
                    lambda c: st.lists(c, max_size=3) | st.dictionaries(st.text(max_size=3), c, max_size=3),
                    max_leaves=30))
@settings(max_examples=200)
def test_nesting_depth_matches_the_parsed_value(value):
    from botlab.gui.protocol import nesting_depth

    def depth(v):
        if isinstance(v, list):
            return 1 + max((depth(x) for x in v), default=0)
        if isinstance(v, dict):
            return 1 + max((depth(x) for x in v.values()), default=0)
        return 0

    assert nesting_depth(json.dumps(value)) == depth(value)
