"""The incremental JSON decoder and the protocol helpers (no sockets)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.errors import (
    CommandFailedError,
    MotionFailedError,
    NotInServoModeError,
    PermissionDeniedError,
    ProtocolError,
    RobotCommandError,
)
from drivers.framing import JsonStreamDecoder
from drivers.jaka.protocol import check_reply, encode_servo_j, parse_flag, wire_rad
from drivers.limits import ArmLimits
from drivers.stop_profile import deceleration_setpoints, estimate_motion

REPLIES = [
    {"errorCode": "0", "errorMsg": "", "cmdName": "servo_j"},
    {"errorCode": "-1", "errorMsg": "servoj command can only be excuted in servo move mode"},
    {"errorCode": "0", "errorMsg": "", "cmdName": "get_joint_pos", "joint_pos": [1.5, -2.25, 0, 90, 1e-7, 3]},
    {"errorCode": "2", "errorMsg": 'tricky "}{" text \\ with braces', "cmdName": "joint_move"},
    {"len": 42, "errcode": "0x0", "nested": {"a": [{"b": "}"}]}, "unicode": "关节 ✓"},
]


def encode(objects: list[dict]) -> bytes:
    return b"".join(json.dumps(o, separators=(", ", ": "), ensure_ascii=False).encode() for o in objects)


def test_every_split_position_gives_the_same_objects() -> None:
    data = encode(REPLIES)
    for cut in range(len(data) + 1):
        decoder = JsonStreamDecoder()
        assert decoder.feed(data[:cut]) + decoder.feed(data[cut:]) == REPLIES
        assert decoder.pending_bytes == 0


def test_byte_by_byte_and_all_in_one_read() -> None:
    data = encode(REPLIES * 20)
    decoder = JsonStreamDecoder()
    assert [o for i in range(len(data)) for o in decoder.feed(data[i : i + 1])] == REPLIES * 20
    assert JsonStreamDecoder().feed(data) == REPLIES * 20


def test_newline_terminated_objects() -> None:
    data = b"\n".join(json.dumps(o).encode() for o in REPLIES) + b"\r\n"
    assert JsonStreamDecoder().feed(data) == REPLIES


@pytest.mark.parametrize(
    "garbage",
    [b"hello", b'{"a": tru}', b'{"a": [1}', b'{"a": 1}]', b"[1, 2]", b'{"a": "\xff\xfe"}', b"{} 7"],
)
def test_garbage_raises_protocol_error(garbage: bytes) -> None:
    with pytest.raises(ProtocolError):
        JsonStreamDecoder().feed(garbage)


def test_incomplete_object_waits_and_oversized_object_raises() -> None:
    decoder = JsonStreamDecoder(max_object_bytes=100)
    assert decoder.feed(b'{"errorCode": "0", "err') == []
    with pytest.raises(ProtocolError, match="longer than"):
        decoder.feed(b"x" * 200)


json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-(10**9), 10**9) | st.floats(allow_nan=False, allow_infinity=False) | st.text(),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=12,
)
json_objects = st.dictionaries(st.text(max_size=10), json_values, max_size=6)


@settings(max_examples=200, deadline=None)
@given(objects=st.lists(json_objects, min_size=1, max_size=6), data=st.data())
def test_random_splits_reproduce_the_objects(objects: list[dict], data: st.DataObject) -> None:
    raw = encode(objects)
    cuts = sorted(data.draw(st.lists(st.integers(0, len(raw)), max_size=10)))
    decoder = JsonStreamDecoder()
    out = []
    for start, end in zip([0, *cuts], [*cuts, len(raw)], strict=True):
        out += decoder.feed(raw[start:end])
    assert out == objects


@settings(max_examples=300, deadline=None)
@given(garbage=st.binary(max_size=200), cut=st.integers(0, 200))
def test_arbitrary_bytes_give_objects_or_protocol_error(garbage: bytes, cut: int) -> None:
    decoder = JsonStreamDecoder(max_object_bytes=150)
    try:
        objects = decoder.feed(garbage[:cut]) + decoder.feed(garbage[cut:])
    except ProtocolError:
        return
    assert all(isinstance(o, dict) for o in objects)


@settings(max_examples=100, deadline=None)
@given(valid=st.lists(json_objects, min_size=1, max_size=3), junk=st.binary(min_size=1, max_size=20))
def test_junk_between_objects_is_detected(valid: list[dict], junk: bytes) -> None:
    stripped = junk.lstrip(b" \t\r\n")
    if not stripped or stripped[:1] == b"{":
        return
    with pytest.raises(ProtocolError):
        JsonStreamDecoder().feed(encode(valid) + stripped)


# -- protocol helpers ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("value", "expected"),
    [("powered_on", True), ("powered_off", False), ("robot_enabled", True), ("robot_disabled", False),
     (1, True), (0, False), (True, True), (False, False), ("true", True), ("0", False)],
)
def test_state_flag_forms(value: object, expected: bool) -> None:
    assert parse_flag(value) is expected


def test_unknown_state_flag_is_a_protocol_error() -> None:
    with pytest.raises(ProtocolError):
        parse_flag("maybe")


@pytest.mark.parametrize(
    ("code", "cls"),
    [("1", CommandFailedError), ("2", MotionFailedError), ("3", PermissionDeniedError),
     ("-1", NotInServoModeError), ("7", RobotCommandError)],
)
def test_error_codes_map_to_specific_exceptions(code: str, cls: type) -> None:
    with pytest.raises(cls) as info:
        check_reply("servo_j", {"errorCode": code, "errorMsg": "robot says no"})
    assert info.value.error_msg == "robot says no" and info.value.error_code == code
    check_reply("servo_j", {"errorCode": "0", "errorMsg": ""})


def test_servo_j_is_sent_in_degrees_with_six_decimals() -> None:
    q = np.radians([10.0, -20.5, 0.1234564, 90.0, 0.0, -179.999999])
    request = json.loads(encode_servo_j(wire_rad(q), step_num=1))
    assert request["cmdName"] == "servo_j" and request["relFlag"] == 0 and request["stepNum"] == 1
    np.testing.assert_allclose(request["jointPosition"], [10.0, -20.5, 0.123456, 90.0, 0.0, -179.999999], atol=1e-9)
    assert np.abs(wire_rad(q) - q).max() <= math.radians(0.5e-6) + 1e-15


def test_stop_profile_reaches_rest_within_jerk_limits() -> None:
    limits = ArmLimits(np.full(6, -10.0), np.full(6, 10.0), np.full(6, 3.0), np.full(6, 12.0), np.full(6, 120.0))
    history = np.array([[0.0] * 6, [0.01] * 6, [0.0205] * 6])  # 1.3 rad/s, 7.8 rad/s^2
    p, v, a = estimate_motion(history, 0.008)
    np.testing.assert_allclose(v, (3 * 0.0205 - 4 * 0.01) / 0.016)
    samples = deceleration_setpoints(p, v, a, limits, 0.008)
    q = np.vstack([history, samples])
    jerk = np.diff(q, n=3, axis=0) / 0.008**3
    assert np.abs(jerk).max() <= 120.0 * 1.05
    assert np.abs(samples[-1] - samples[-2]).max() / 0.008 < 0.01
