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
Unknown or missing keys, wrong types, NaN/inf, and out-of-range values are rejected.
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


class PayloadError(ValueError):
    """A QR payload is not a valid schema-v1 payload; str() is a one-line reason."""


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
        raise PayloadError(f"encoded payload is {len(text)} bytes, more than {MAX_PAYLOAD_BYTES}")
    return text


def _reject_constant(name: str) -> float:
    raise PayloadError(f"non-finite number {name}")


def _number(value: object, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise PayloadError(f"{what} must be a number, got {type(value).__name__}")
    x = float(value)
    if not math.isfinite(x):
        raise PayloadError(f"{what} is not finite")
    return x


def _vector(value: object, what: str, n: int) -> list[float]:
    if not isinstance(value, list) or len(value) != n:
        raise PayloadError(f"{what} must be a list of {n} numbers")
    return [_number(x, f"{what}[{k}]") for k, x in enumerate(value)]


def parse_payload(text: str | bytes, bounds: FieldBounds | None = None) -> Payload:
    """Validate a decoded QR text; raises PayloadError with the reason."""
    raw = text.encode("utf-8", "replace") if isinstance(text, str) else bytes(text)
    if len(raw) > MAX_PAYLOAD_BYTES:
        raise PayloadError(f"payload is {len(raw)} bytes, more than {MAX_PAYLOAD_BYTES}")
    try:
        s = raw.decode("utf-8")
        data = json.loads(s, parse_constant=_reject_constant)
    except PayloadError:
        raise
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise PayloadError(f"not JSON: {type(exc).__name__}") from None
    if not isinstance(data, dict):
        raise PayloadError(f"payload must be a JSON object, got {type(data).__name__}")
    extra = sorted(set(data) - set(KEYS))
    if extra:
        raise PayloadError(f"unknown keys {extra[:3]}")
    missing = [k for k in KEYS if k not in data]
    if missing:
        raise PayloadError(f"missing keys {missing}")
    if data["v"] != SCHEMA_VERSION or isinstance(data["v"], bool):
        raise PayloadError(f"unsupported schema version {data['v']!r}")
    oid = data["id"]
    if not isinstance(oid, str) or not 1 <= len(oid) <= 32 or not all(c.isascii() and (c.isalnum() or c in "_-") for c in oid):
        raise PayloadError("id must be 1-32 ASCII letters, digits, '_' or '-'")
    face = data["face"]
    if isinstance(face, bool) or not isinstance(face, int) or not 0 <= face <= 3:
        raise PayloadError("face must be an integer 0..3")
    size = _vector(data["size"], "size", 2)
    if not all(MIN_SIZE <= s <= MAX_SIZE for s in size):
        raise PayloadError(f"size {size} outside [{MIN_SIZE}, {MAX_SIZE}] m")
    target = _vector(data["target"], "target", 3)
    holding = _vector(data["holding"], "holding", 3)
    if abs(target[2]) > math.pi + 1e-6 or abs(holding[2]) > math.pi + 1e-6:
        raise PayloadError("angles must be within [-pi, pi]")
    if bounds is not None and not (0.0 <= target[0] <= bounds.width and 0.0 <= target[1] <= bounds.height):
        raise PayloadError(f"target ({target[0]:.3f}, {target[1]:.3f}) outside the field")
    if abs(holding[0]) > MAX_HOLDING_OFFSET or abs(holding[1]) > MAX_HOLDING_OFFSET:
        raise PayloadError(f"holding offset ({holding[0]:.3f}, {holding[1]:.3f}) larger than {MAX_HOLDING_OFFSET} m")
    return Payload(
        id=oid,
        face=face,
        size=(size[0], size[1]),
        target=(target[0], target[1], target[2]),
        holding=(holding[0], holding[1], holding[2]),
    )
