"""What the executive core asks of the world: plain commands the node turns into messages and calls."""
from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from typing import Any

from subgoal_common.geometry import FloatArray


def goal_key(stamp_ns: int) -> str:
    """The goal id the driver reports in /driver/status for a goal stamped `stamp_ns`:
    '<sec>.<nanosec zero-padded to 9 digits>' of the goal's header stamp."""
    return f"{stamp_ns // 1_000_000_000}.{stamp_ns % 1_000_000_000:09d}"


@dataclass(frozen=True)
class SendGoal:
    """Publish a driver goal (map frame) stamped `stamp_ns`; the driver's status names it goal_key(stamp_ns)."""

    pose: FloatArray
    stamp_ns: int


class LiftKind(Enum):
    """Why a lift request was made (its answer goes back to that part of the machine)."""

    STARTUP = "startup"  # after a (re)start: lower whatever may be on the lift
    TASK = "task"


@dataclass(frozen=True)
class RequestLift:
    """Call the driver's lift service (up: lift, else lower); answer with on_lift_result(request_id, ...)."""

    up: bool
    request_id: int
    kind: LiftKind = LiftKind.TASK


@dataclass(frozen=True)
class RequestCancel:
    """Call the driver's cancel service; answer with on_cancel_done(request_id)."""

    request_id: int


@dataclass(frozen=True)
class Event:
    """One /executive/events record (`t` is the ROS time in s)."""

    type: str
    data: dict[str, Any]


class LogLevel(Enum):
    INFO = "info"
    WARNING = "warning"


@dataclass(frozen=True)
class Log:
    level: LogLevel
    text: str


@dataclass(frozen=True)
class Outline:
    """An object outline to draw: the current intermediate goal or the rest of the series."""

    ns: str
    mid: int
    pose: FloatArray
    size: tuple[float, float]
    current: bool


@dataclass(frozen=True)
class Markers:
    """The executive's view for RViz/Foxglove: the series still to go and what it decided."""

    outlines: list[Outline]
    text: str
    text_xy: tuple[float, float]


@dataclass(frozen=True)
class PublishState:
    """The latched /executive/state document changed."""

    doc: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class SaveLibrary:
    """The library grew (a series planned at run time): write it to its file, atomically."""

    series: int  # series in the library now


Command = SendGoal | RequestLift | RequestCancel | Event | Log | Markers | PublishState | SaveLibrary
