"""The QR payload printed on each face of an object (schema v1), and its strict validator.

The payload is data from the world: the perception node trusts nothing in it until
`parse_payload` accepts it. Encoding is compact JSON (UTF-8), at most MAX_PAYLOAD_BYTES:

    {"v": 1, "id": "A", "face": 0, "size": [0.4, 0.3],
     "target": [2.45, 3.175, 0.0], "holding": [-0.45, 0.0, 0.0]}

- v: schema version, the integer 1.
- id: object id, 1-32 characters of letters, digits, '_' or '-'.
- face: which face carries this code, 0..3, in the object's frame: 0 = +x, 1 = +y, 2 = -x, 3 = -y.
  The code is centred on that face and faces outward.
- size: the object's extents [along its x, along its y] in metres, each in [MIN_SIZE, MAX_SIZE].
- target: the object's goal configuration [x, y, theta] in the map frame (m, m, rad); x, y
  inside the field, theta in [-pi, pi].
- holding: the robot's pose [x, y, theta] in the object's frame when lifting it; |x|, |y| at
  most MAX_HOLDING_OFFSET, theta in [-pi, pi].
Unknown, duplicated or missing keys, wrong types (e.g. `true` or `1.0` for an integer),
NaN/inf, and out-of-range values are rejected. Every rejection is a PayloadError whose
`reason` is one short machine-readable category (REASONS) and whose str() is one line.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any

SCHEMA_VERSION = 1
MAX_PAYLOAD_BYTES = 256
MIN_SIZE = 0.05
MAX_SIZE = 2.0
MAX_HOLDING_OFFSET = 2.0
KEYS = ("v", "id", "face", "size", "target", "holding")
FACE_NORMALS = ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0))


# The categories a rejection is counted under (PayloadError.reason).
REASONS = (
    "too_long",
    "not_json",
    "not_object",
    "duplicate_keys",
    "unknown_keys",
    "missing_keys",
    "version",
    "id",
    "face",
    "non_finite",
    "type",
    "size",
    "angle",
    "target",
    "holding",
    "invalid",
)


class PayloadError(ValueError):
    """A QR payload is not a valid schema-v1 payload; str() is a one-line reason, `reason` its category."""

    def __init__(self, message: str, reason: str = "invalid") -> None:
        super().__init__(message)
        self.reason = reason if reason in REASONS else "invalid"


@dataclass(frozen=True)
class Payload:
    """A validated QR payload."""

    id: str
    face: int
    size: tuple[float, float]
    target: tuple[float, float, float]
    holding: tuple[float, float, float]


@dataclass(frozen=True)
class FieldBounds:
    """The rectangle [0, width] x [0, height] in which targets must lie."""

    width: float
    height: float


def encode_payload(p: Payload) -> str:
    """Compact JSON text for a payload (what the simulator prints into the QR code)."""
    data: dict[str, Any] = {
        "v": SCHEMA_VERSION,
        "id": p.id,
        "face": p.face,
        "size": [round(p.size[0], 4), round(p.size[1], 4)],
        "target": [round(p.target[0], 4), round(p.target[1], 4), round(p.target[2], 5)],
        "holding": [round(p.holding[0], 4), round(p.holding[1], 4), round(p.holding[2], 5)],
    }
    text = json.dumps(data, separators=(",", ":"))
    if len(text.encode("utf-8")) > MAX_PAYLOAD_BYTES:
        raise PayloadError(f"encoded payload is {len(text)} bytes, more than {MAX_PAYLOAD_BYTES}", "too_long")
    return text


def _reject_constant(name: str) -> float:
    raise PayloadError(f"non-finite number {name}", "non_finite")


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in pairs:
        if k in out:
            raise PayloadError(f"duplicate key {k[:16]!r}", "duplicate_keys")
        out[k] = v
    return out


def _number(value: object, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise PayloadError(f"{what} must be a number, got {type(value).__name__}", "type")
    try:
        x = float(value)
    except OverflowError:
        raise PayloadError(f"{what} is too large", "non_finite") from None
    if not math.isfinite(x):
        raise PayloadError(f"{what} is not finite", "non_finite")
    return x


def _vector(value: object, what: str, n: int) -> list[float]:
    if not isinstance(value, list) or len(value) != n:
        raise PayloadError(f"{what} must be a list of {n} numbers", "type")
    return [_number(x, f"{what}[{k}]") for k, x in enumerate(value)]


def parse_payload(text: str | bytes, bounds: FieldBounds | None = None) -> Payload:
    """Validate a decoded QR text; raises PayloadError (and nothing else) with the reason.

    `bounds` is the field the target must lie in; None skips that one check.
    """
    if isinstance(text, str):
        raw = text.encode("utf-8", "replace")
    elif isinstance(text, bytes | bytearray | memoryview):
        raw = bytes(text)
    else:
        raise PayloadError(f"payload must be text or bytes, got {type(text).__name__}", "type")
    if len(raw) > MAX_PAYLOAD_BYTES:
        raise PayloadError(f"payload is {len(raw)} bytes, more than {MAX_PAYLOAD_BYTES}", "too_long")
    try:
        s = raw.decode("utf-8")
        data = json.loads(s, parse_constant=_reject_constant, object_pairs_hook=_no_duplicates)
    except PayloadError:
        raise
    except (UnicodeDecodeError, ValueError, RecursionError, OverflowError) as exc:
        raise PayloadError(f"not JSON: {type(exc).__name__}", "not_json") from None
    if not isinstance(data, dict):
        raise PayloadError(f"payload must be a JSON object, got {type(data).__name__}", "not_object")
    extra = sorted(set(data) - set(KEYS))
    if extra:
        raise PayloadError(f"unknown keys {[k[:16] for k in extra[:3]]}", "unknown_keys")
    missing = [k for k in KEYS if k not in data]
    if missing:
        raise PayloadError(f"missing keys {missing}", "missing_keys")
    version = data["v"]
    if type(version) is not int or version != SCHEMA_VERSION:
        raise PayloadError(f"unsupported schema version {str(version)[:16]!r}", "version")
    oid = data["id"]
    if (
        not isinstance(oid, str)
        or not 1 <= len(oid) <= 32
        or not all(c.isascii() and (c.isalnum() or c in "_-") for c in oid)
    ):
        raise PayloadError("id must be 1-32 ASCII letters, digits, '_' or '-'", "id")
    face = data["face"]
    if type(face) is not int or not 0 <= face <= 3:
        raise PayloadError("face must be an integer 0..3", "face")
    size = _vector(data["size"], "size", 2)
    if not all(MIN_SIZE <= s <= MAX_SIZE for s in size):
        raise PayloadError(f"size [{size[0]:.3g}, {size[1]:.3g}] outside [{MIN_SIZE}, {MAX_SIZE}] m", "size")
    target = _vector(data["target"], "target", 3)
    holding = _vector(data["holding"], "holding", 3)
    if abs(target[2]) > math.pi + 1e-6 or abs(holding[2]) > math.pi + 1e-6:
        raise PayloadError("angles must be within [-pi, pi]", "angle")
    if bounds is not None and not (0.0 <= target[0] <= bounds.width and 0.0 <= target[1] <= bounds.height):
        raise PayloadError(f"target ({target[0]:.3g}, {target[1]:.3g}) outside the field", "target")
    if abs(holding[0]) > MAX_HOLDING_OFFSET or abs(holding[1]) > MAX_HOLDING_OFFSET:
        offset = f"({holding[0]:.3g}, {holding[1]:.3g})"
        raise PayloadError(f"holding offset {offset} larger than {MAX_HOLDING_OFFSET} m", "holding")
    return Payload(
        id=oid,
        face=face,
        size=(size[0], size[1]),
        target=(target[0], target[1], target[2]),
        holding=(holding[0], holding[1], holding[2]),
    )
