"""The JSON strings of the graph (docs/interfaces.md): /driver/status written and parsed, /executive/state
parsed, without ROS."""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from enum import Enum
from typing import Any

from .errors import InputError

STAMP_MATCH_NS = 1000  # a status names our goal when its stamp is within 1 us of the one we sent


class DriverState(Enum):
    """`state` of /driver/status."""

    ACTIVE = "active"
    REACHED = "reached"
    BLOCKED = "blocked"
    ABORTED = "aborted"
    REFUSED = "refused"


@dataclass(frozen=True)
class DriverStatus:
    """One /driver/status message: which goal (stamp in ns, None if unreadable) and how it stands."""

    goal_ns: int | None
    state: DriverState
    remaining_m: float = math.nan
    message: str = ""


class ProtocolError(InputError):
    """A JSON message that does not follow docs/interfaces.md; str() says why."""

    def __init__(self, message: str) -> None:
        super().__init__(message, "protocol")


def stamp_to_ns(value: Any) -> int | None:
    """A goal stamp as the driver may write it: "sec.nanosec" (9 digits), a number of seconds,
    or {"sec": s, "nanosec": n}; None when it is none of these."""
    if isinstance(value, bool):
        return None
    if isinstance(value, dict):
        sec, nsec = value.get("sec"), value.get("nanosec")
        if isinstance(sec, int) and isinstance(nsec, int):
            return sec * 1_000_000_000 + nsec
        return None
    if isinstance(value, int | float):
        return round(float(value) * 1e9) if math.isfinite(value) else None
    if isinstance(value, str):
        text = value.strip()
        head, dot, tail = text.partition(".")
        if dot and head.lstrip("-").isdigit() and tail.isdigit() and len(tail) == 9:
            return int(head) * 1_000_000_000 + int(tail)
        try:
            f = float(text)
        except ValueError:
            return None
        return round(f * 1e9) if math.isfinite(f) else None
    return None


def ns_to_stamp_text(ns: int) -> str:
    """"sec.nanosec" with 9 digits, the form docs/interfaces.md uses for goal stamps."""
    return f"{ns // 1_000_000_000}.{ns % 1_000_000_000:09d}"


def same_stamp(a: int | None, b: int | None) -> bool:
    return a is not None and b is not None and abs(a - b) <= STAMP_MATCH_NS


def _object(text: str, topic: str) -> dict[str, Any]:
    try:
        data = json.loads(text)
    except (ValueError, TypeError) as exc:
        raise ProtocolError(f"{topic}: not JSON ({exc})") from None
    if not isinstance(data, dict):
        raise ProtocolError(f"{topic}: not a JSON object")
    return data


def parse_driver_status(text: str) -> DriverStatus:
    """/driver/status -> DriverStatus, or ProtocolError."""
    data = _object(text, "/driver/status")
    try:
        state = DriverState(data.get("state"))
    except ValueError:
        raise ProtocolError(f"/driver/status: unknown state {data.get('state')!r}") from None
    rem = data.get("remaining_m", math.nan)
    remaining = float(rem) if isinstance(rem, int | float) and not isinstance(rem, bool) else math.nan
    msg = data.get("message", "")
    return DriverStatus(stamp_to_ns(data.get("goal")), state, remaining, msg if isinstance(msg, str) else str(msg))


def driver_status_json(goal: str, state: str, remaining_m: float, message: str) -> str:
    """The /driver/status JSON: {"goal": "sec.nanosec", "state", "remaining_m" (-1: unknown), "message"}."""
    remaining = float(remaining_m) if math.isfinite(remaining_m) else -1.0
    return json.dumps({"goal": goal, "state": state, "remaining_m": round(remaining, 4), "message": message},
                      separators=(",", ":"))


def parse_executive_state(text: str) -> str:
    """/executive/state -> its `state` string, or ProtocolError."""
    data = _object(text, "/executive/state")
    state = data.get("state")
    if not isinstance(state, str) or not state:
        raise ProtocolError(f"/executive/state: no state string in {text[:80]!r}")
    return state


def parse_exploration_state(text: str) -> tuple[str, float | None]:
    """/exploration/state -> its `state` string and its `coverage` (0..1; None when missing), or
    ProtocolError."""
    data = _object(text, "/exploration/state")
    state = data.get("state")
    if not isinstance(state, str) or not state:
        raise ProtocolError(f"/exploration/state: no state string in {text[:80]!r}")
    cov = data.get("coverage")
    if not isinstance(cov, int | float) or isinstance(cov, bool) or not math.isfinite(cov) or not 0.0 <= cov <= 1.0:
        return state, None
    return state, float(cov)


class Milestone(Enum):
    """An /exploration/events `type`: the points of a mission the run's timeline shows."""

    STARTED = "exploration_started"  # the first state other than `waiting`
    RETURNING = "returning"  # the first `returning`: the tour is done
    RETURNED = "returned"  # each change into `done`: field covered and back at the start


@dataclass
class MilestoneTracker:
    """Turns the explorer's successive /exploration/state names into milestones.

    The explorer publishes them as events (reliable, depth 100), because a depth-1 latched state
    lets a slow subscriber skip states; the run evaluation applies the same rules to the states
    of a bag recorded before /exploration/events existed."""

    started: bool = False
    returning: bool = False
    previous: str | None = None

    def update(self, state: str) -> list[Milestone]:
        """The milestones reached by changing into `state` (usually none)."""
        out: list[Milestone] = []
        if state != "waiting" and not self.started:
            self.started = True
            out.append(Milestone.STARTED)
        if state == "returning" and not self.returning:
            self.returning = True
            out.append(Milestone.RETURNING)
        if state == "done" and state != self.previous:
            out.append(Milestone.RETURNED)
        self.previous = state
        return out
