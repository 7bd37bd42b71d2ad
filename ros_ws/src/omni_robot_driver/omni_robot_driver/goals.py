"""Goals and their reports: the goal record, the status of /driver/status, progress (stall) watching.

/driver/status carries JSON `{"goal": "<sec>.<nanosec>", "state": ..., "remaining_m": float,
"message": str}`: `goal` is the goal's header stamp (nanoseconds zero-padded to 9 digits), the
state one of `GoalState`. No rclpy here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

import numpy as np
from numpy.typing import NDArray
from subgoal_common.protocol import driver_status_json

FloatArray = NDArray[np.float64]


class GoalState(Enum):
    """The states a goal's report can have."""

    ACTIVE = "active"
    REACHED = "reached"
    BLOCKED = "blocked"
    ABORTED = "aborted"
    REFUSED = "refused"

    @property
    def final(self) -> bool:
        return self is not GoalState.ACTIVE


def stamp_text(sec: int, nanosec: int) -> str:
    """A header stamp as the status's goal key: "<sec>.<nanosec, 9 digits>"."""
    return f"{int(sec)}.{int(nanosec):09d}"


@dataclass(frozen=True)
class Goal:
    """A goal pose in map, keyed by its header stamp."""

    stamp: str
    pose: FloatArray


@dataclass(frozen=True)
class Status:
    """One report on /driver/status."""

    goal: str
    state: GoalState
    remaining_m: float
    message: str

    def to_json(self) -> str:
        return driver_status_json(self.goal, self.state.value, self.remaining_m, self.message)


class ProgressMonitor:
    """Flags a stall: the progress measure has not dropped by `distance` for `timeout_ns`, over at
    least `min_updates` updates (a driver starved of CPU while sim time runs on is not stalled)."""

    def __init__(self, timeout_ns: int, distance: float, min_updates: int = 1) -> None:
        self.timeout_ns = timeout_ns
        self.distance = distance
        self.min_updates = min_updates
        self._best = math.inf
        self._since: int | None = None
        self._updates = 0

    def reset(self, now_ns: int) -> None:
        self._best = math.inf
        self._since = now_ns
        self._updates = 0

    def stalled(self, now_ns: int, progress: float) -> bool:
        """Feed the current remaining amount; True once it has not improved for the timeout."""
        if self._since is None:
            self._since = now_ns
        if progress < self._best - self.distance:
            self._best = progress
            self._since = now_ns
            self._updates = 0
            return False
        self._updates += 1
        return now_ns - self._since > self.timeout_ns and self._updates >= self.min_updates

    def idle_s(self, now_ns: int) -> float:
        return 0.0 if self._since is None else (now_ns - self._since) * 1e-9
