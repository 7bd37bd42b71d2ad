"""A node's recovery state on disk: one small JSON file per node, written atomically, read back
when the node is started again (after a crash or a SIGKILL).

Why a file and not a latched topic: a transient-local topic is kept by its publisher, so what a
node published dies with it; a restarted node cannot read its own last message back. The file
holds only what the node cannot learn again from the graph (docs/restart.md lists it per node).

`write_state` writes to a temporary file in the same directory and renames it over the old one
(`os.replace`): a reader (the restarted node) sees the old or the new state, never half of one.
`read_state` trusts nothing: a missing file is a fresh start, an unreadable or foreign one is
ignored with one line saying why (the node then starts fresh, as without the file).
"""
from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

STATE_SCHEMA = 1
MAX_STATE_BYTES = 4_000_000  # a state file is small (the explorer's coverage grid is the largest part)


class StateError(ValueError):
    """A state file that cannot be used; str() is one line naming the file and the problem."""


def write_state(path: str | Path, kind: str, data: Mapping[str, Any]) -> None:
    """Write `data` (JSON-serialisable) as node `kind`'s state to `path`, atomically."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps({"schema": STATE_SCHEMA, "kind": kind, "state": dict(data)}, allow_nan=False,
                      separators=(",", ":"))
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def read_state(path: str | Path, kind: str) -> dict[str, Any] | None:
    """Node `kind`'s state from `path`; None when there is no file (a first start). StateError
    when the file is there but unusable (not JSON, another node's, another schema, too large)."""
    source = Path(path)
    try:
        raw = source.read_bytes()
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise StateError(f"{source}: cannot read: {exc.strerror or exc}") from None
    if len(raw) > MAX_STATE_BYTES:
        raise StateError(f"{source}: {len(raw)} bytes, more than a state file has ({MAX_STATE_BYTES})")
    try:
        doc = json.loads(raw.decode("utf-8"), parse_constant=_no_constant)
    except (UnicodeDecodeError, json.JSONDecodeError, ValueError) as exc:
        raise StateError(f"{source}: not a JSON state file ({exc})") from None
    if not isinstance(doc, dict) or doc.get("schema") != STATE_SCHEMA or not isinstance(doc.get("state"), dict):
        raise StateError(f"{source}: not a schema-{STATE_SCHEMA} state file")
    if doc.get("kind") != kind:
        raise StateError(f"{source}: the state of {doc.get('kind')!r}, not of {kind!r}")
    return dict(doc["state"])


def _no_constant(name: str) -> float:
    raise ValueError(f"{name} is not a number")


def finite_floats(value: Any, n: int, what: str) -> tuple[float, ...]:
    """`value` as n finite floats (a list of numbers, not booleans); StateError naming `what` otherwise."""
    if not isinstance(value, list) or len(value) != n or any(
            isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) for v in value):
        raise StateError(f"{what}: {value!r} is not {n} finite numbers")
    return tuple(float(v) for v in value)
