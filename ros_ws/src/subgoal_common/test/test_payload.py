"""The QR payload validator: every valid payload accepted, everything else a PayloadError (and only that)."""

from __future__ import annotations

import json
import math
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from subgoal_common.payload import (
    KEYS,
    MAX_PAYLOAD_BYTES,
    REASONS,
    FieldBounds,
    Payload,
    PayloadError,
    encode_payload,
    parse_payload,
)

FIELD = FieldBounds(2.7, 3.5)
ID_CHARS = "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_-"
PI = 3.14159  # encode_payload rounds angles to 5 decimals: stay inside [-pi, pi] after rounding

ids = st.text(alphabet=ID_CHARS, min_size=1, max_size=32)
sizes = st.floats(0.05, 2.0)
angles = st.floats(-PI, PI)
offsets = st.floats(-2.0, 2.0)


@st.composite
def payloads(draw: st.DrawFn) -> Payload:
    return Payload(
        id=draw(ids),
        face=draw(st.integers(0, 3)),
        size=(draw(sizes), draw(sizes)),
        target=(draw(st.floats(0.0, FIELD.width)), draw(st.floats(0.0, FIELD.height)), draw(angles)),
        holding=(draw(offsets), draw(offsets), draw(angles)),
    )


def valid_dict() -> dict[str, Any]:
    return {
        "v": 1,
        "id": "A",
        "face": 0,
        "size": [0.4, 0.3],
        "target": [2.45, 3.175, 0.0],
        "holding": [-0.45, 0.0, 0.0],
    }


def reason_of(text: str | bytes, bounds: FieldBounds | None = FIELD) -> str:
    with pytest.raises(PayloadError) as info:
        parse_payload(text, bounds)
    assert info.value.reason in REASONS
    assert "\n" not in str(info.value)
    return info.value.reason


@settings(max_examples=400, suppress_health_check=[HealthCheck.too_slow])
@given(payloads())
def test_every_valid_payload_is_accepted_and_round_trips(p: Payload) -> None:
    text = encode_payload(p)
    assert len(text.encode()) <= MAX_PAYLOAD_BYTES
    q = parse_payload(text, FIELD)
    assert (q.id, q.face) == (p.id, p.face)
    for a, b in zip((*q.size, *q.target, *q.holding), (*p.size, *p.target, *p.holding), strict=True):
        assert math.isclose(a, b, abs_tol=1e-4)
    assert parse_payload(text.encode(), FIELD) == q  # bytes the same as text


@settings(max_examples=400)
@given(st.one_of(st.text(max_size=400), st.binary(max_size=400)))
def test_random_text_and_bytes_never_raise_anything_but_payload_error(data: str | bytes) -> None:
    try:
        parse_payload(data, FIELD)
    except PayloadError as exc:
        assert exc.reason in REASONS


json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=4),
    max_leaves=12,
)


@settings(max_examples=400)
@given(st.dictionaries(st.sampled_from([*KEYS, "x", "V", "id "]), json_values, max_size=8))
def test_random_json_objects_are_rejected_with_a_reason(data: dict[str, Any]) -> None:
    text = json.dumps(data)  # may contain NaN / Infinity literals: those must be refused too
    try:
        p = parse_payload(text, FIELD)
    except PayloadError as exc:
        assert exc.reason in REASONS
    else:  # astronomically unlikely, but then it must really be valid
        assert parse_payload(encode_payload(p), FIELD) == p


HOSTILE_VALUES: list[Any] = [float("nan"), float("inf"), -float("inf"), True, None, "1 ", [], {}, [1.0], 1e308 * 10]


@settings(max_examples=300)
@given(st.sampled_from(KEYS), st.sampled_from(HOSTILE_VALUES), st.integers(0, 2))
def test_a_hostile_value_anywhere_is_rejected(key: str, bad: Any, pos: int) -> None:
    d = valid_dict()
    if isinstance(d[key], list):
        d[key][min(pos, len(d[key]) - 1)] = bad
    else:
        d[key] = bad
    reason_of(json.dumps(d))


finite_json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False, allow_infinity=False) | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=4),
    max_leaves=8,
)


@settings(max_examples=200)
@given(st.text(min_size=1, max_size=10).filter(lambda k: k not in KEYS), finite_json_values)
def test_any_extra_key_is_rejected(key: str, value: Any) -> None:
    d = valid_dict()
    d[key] = value
    text = json.dumps(d)
    if len(text.encode()) <= MAX_PAYLOAD_BYTES:
        assert reason_of(text) == "unknown_keys"


@settings(max_examples=100)
@given(st.sampled_from(KEYS))
def test_any_missing_key_is_rejected(key: str) -> None:
    d = valid_dict()
    del d[key]
    assert reason_of(json.dumps(d)) == "missing_keys"


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        ("", "not_json"),
        ("hello", "not_json"),
        ("{", "not_json"),
        ("[1, 2]", "not_object"),
        ("1", "not_object"),
        ('"A"', "not_object"),
        ("[" * 200 + "]" * 50, "not_json"),
        (b"\xff\xfe{}", "not_json"),
        ('{"v":1,"v":1,"id":"A","face":0,"size":[0.4,0.3],"target":[1,1,0],"holding":[0,0,0]}', "duplicate_keys"),
        ('{"v":1.0,"id":"A","face":0,"size":[0.4,0.3],"target":[1,1,0],"holding":[0,0,0]}', "version"),
        ('{"v":true,"id":"A","face":0,"size":[0.4,0.3],"target":[1,1,0],"holding":[0,0,0]}', "version"),
        ('{"v":2,"id":"A","face":0,"size":[0.4,0.3],"target":[1,1,0],"holding":[0,0,0]}', "version"),
        ('{"v":1,"id":"","face":0,"size":[0.4,0.3],"target":[1,1,0],"holding":[0,0,0]}', "id"),
        ('{"v":1,"id":"a b","face":0,"size":[0.4,0.3],"target":[1,1,0],"holding":[0,0,0]}', "id"),
        ('{"v":1,"id":"\\u00e9","face":0,"size":[0.4,0.3],"target":[1,1,0],"holding":[0,0,0]}', "id"),
        ('{"v":1,"id":"' + "x" * 33 + '","face":0,"size":[0.4,0.3],"target":[1,1,0],"holding":[0,0,0]}', "id"),
        ('{"v":1,"id":"A","face":4,"size":[0.4,0.3],"target":[1,1,0],"holding":[0,0,0]}', "face"),
        ('{"v":1,"id":"A","face":1.0,"size":[0.4,0.3],"target":[1,1,0],"holding":[0,0,0]}', "face"),
        ('{"v":1,"id":"A","face":false,"size":[0.4,0.3],"target":[1,1,0],"holding":[0,0,0]}', "face"),
        ('{"v":1,"id":"A","face":0,"size":[NaN,0.3],"target":[1,1,0],"holding":[0,0,0]}', "non_finite"),
        ('{"v":1,"id":"A","face":0,"size":[0.4,0.3],"target":[Infinity,1,0],"holding":[0,0,0]}', "non_finite"),
        ('{"v":1,"id":"A","face":0,"size":[0.4,0.3],"target":[1e999,1,0],"holding":[0,0,0]}', "non_finite"),
        ('{"v":1,"id":"A","face":0,"size":[0.4,0.3],"target":[-Infinity,1,0],"holding":[0,0,0]}', "non_finite"),
        ('{"v":1,"id":"A","face":0,"size":[0.4,0.3,0.1],"target":[1,1,0],"holding":[0,0,0]}', "type"),
        ('{"v":1,"id":"A","face":0,"size":"big","target":[1,1,0],"holding":[0,0,0]}', "type"),
        ('{"v":1,"id":"A","face":0,"size":[0.4,"0.3"],"target":[1,1,0],"holding":[0,0,0]}', "type"),
        ('{"v":1,"id":"A","face":0,"size":[0.01,0.3],"target":[1,1,0],"holding":[0,0,0]}', "size"),
        ('{"v":1,"id":"A","face":0,"size":[0.4,30],"target":[1,1,0],"holding":[0,0,0]}', "size"),
        ('{"v":1,"id":"A","face":0,"size":[-0.4,0.3],"target":[1,1,0],"holding":[0,0,0]}', "size"),
        ('{"v":1,"id":"A","face":0,"size":[0.4,0.3],"target":[1,1,4],"holding":[0,0,0]}', "angle"),
        ('{"v":1,"id":"A","face":0,"size":[0.4,0.3],"target":[1,1,0],"holding":[0,0,-7]}', "angle"),
        ('{"v":1,"id":"A","face":0,"size":[0.4,0.3],"target":[2.8,1,0],"holding":[0,0,0]}', "target"),
        ('{"v":1,"id":"A","face":0,"size":[0.4,0.3],"target":[-0.01,1,0],"holding":[0,0,0]}', "target"),
        ('{"v":1,"id":"A","face":0,"size":[0.4,0.3],"target":[1,3.6,0],"holding":[0,0,0]}', "target"),
        ('{"v":1,"id":"A","face":0,"size":[0.4,0.3],"target":[1,1,0],"holding":[2.5,0,0]}', "holding"),
        ('{"v":1,"id":"A","face":0,"size":[0.4,0.3],"target":[1,1,0],"holding":[0,0,0]}' + " " * 300, "too_long"),
        ("x" * 10_000, "too_long"),
    ],
)
def test_hostile_examples_are_rejected_for_the_right_reason(text: str | bytes, reason: str) -> None:
    assert reason_of(text) == reason


def test_field_check_needs_bounds_and_is_skipped_without() -> None:
    text = '{"v":1,"id":"A","face":0,"size":[0.4,0.3],"target":[9,9,0],"holding":[0,0,0]}'
    assert parse_payload(text).target[:2] == (9.0, 9.0)
    assert reason_of(text, FieldBounds(float("nan"), 3.0)) == "target"


def test_non_text_input_is_a_payload_error() -> None:
    for bad in (None, 12, 1.5, ["{}"]):
        with pytest.raises(PayloadError):
            parse_payload(bad)  # type: ignore[arg-type]


def test_encode_refuses_payloads_that_do_not_fit() -> None:
    p = Payload("A" * 300, 0, (0.4, 0.3), (1.0, 1.0, 0.0), (0.0, 0.0, 0.0))
    with pytest.raises(PayloadError):
        encode_payload(p)
