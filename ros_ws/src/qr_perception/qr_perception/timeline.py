"""The perception node's time bookkeeping, without ROS: robot poses by stamp, the scans kept for
fusion with camera frames, and the per-topic stamp order check.

Stamps are float seconds (the node converts message stamps with `subgoal_ros.conversions.stamp_sec`).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from enum import Enum

import numpy as np

from .geometry import Pose2D, interpolate_pose
from .reflectors import Cluster

RESTART_AFTER = 10  # consecutive older stamps on a topic that mean its publisher restarted
CLOCK_JUMP_S = 1.0  # the node's clock going back by more than this means a restarted simulation


@dataclass(frozen=True)
class ScanRecord:
    """A processed scan: its stamp, the robot pose then, its points and reflector clusters in map."""

    stamp: float
    robot: Pose2D
    points_map: np.ndarray
    clusters_map: list[Cluster]


class PoseHistory:
    """Robot poses by stamp; `at(t)` interpolates between the two around t (if at most 4 max_dt
    apart), else takes the nearest within max_dt."""

    def __init__(self, keep_s: float, max_dt: float) -> None:
        self.keep_s, self.max_dt = keep_s, max_dt
        self.stamps: list[float] = []
        self.poses: list[Pose2D] = []

    def add(self, t: float, pose: Pose2D) -> None:
        if self.stamps and t == self.stamps[-1]:
            self.poses[-1] = pose
            return
        self.stamps.append(t)
        self.poses.append(pose)
        cut = bisect.bisect_left(self.stamps, t - self.keep_s)
        if cut > 0:
            del self.stamps[:cut]
            del self.poses[:cut]

    def clear(self) -> None:
        self.stamps.clear()
        self.poses.clear()

    def at(self, t: float) -> Pose2D | None:
        if not self.stamps:
            return None
        i = bisect.bisect_left(self.stamps, t)
        if i < len(self.stamps) and self.stamps[i] == t:
            return self.poses[i]
        if 0 < i < len(self.stamps):
            t0, t1 = self.stamps[i - 1], self.stamps[i]
            if t1 - t0 <= 4.0 * self.max_dt:
                return interpolate_pose(self.poses[i - 1], self.poses[i], (t - t0) / (t1 - t0))
        best = min((j for j in (i - 1, i) if 0 <= j < len(self.stamps)), key=lambda j: abs(self.stamps[j] - t))
        return self.poses[best] if abs(self.stamps[best] - t) <= self.max_dt else None


class Stamp(Enum):
    """Verdict on a message's stamp."""

    OK = "ok"
    NON_FINITE = "non_finite"
    OLDER = "older"  # older than the last accepted one on its topic: refuse it
    RESTART = "restart"  # RESTART_AFTER older ones in a row: a new timeline, clear the histories


class StampOrder:
    """The last accepted stamp per topic, and how many older ones came in a row since."""

    def __init__(self, restart_after: int = RESTART_AFTER) -> None:
        self.restart_after = restart_after
        self.last: dict[str, float] = {}
        self._older: dict[str, int] = {}
        self._last_now: float | None = None

    def clock_jumped(self, now: float) -> bool:
        """Whether the node's clock went back by more than CLOCK_JUMP_S since the last call."""
        jumped = self._last_now is not None and now + CLOCK_JUMP_S < self._last_now
        self._last_now = now
        return jumped

    def clear(self) -> None:
        self.last.clear()
        self._older.clear()

    def check(self, topic: str, stamp: float) -> Stamp:
        """OK and RESTART accept the stamp (after RESTART the caller clears its histories; this
        order is cleared already); NON_FINITE and OLDER refuse it."""
        if not math.isfinite(stamp):
            return Stamp.NON_FINITE
        last = self.last.get(topic)
        verdict = Stamp.OK
        if last is not None and stamp < last:
            self._older[topic] = self._older.get(topic, 0) + 1
            if self._older[topic] < self.restart_after:
                return Stamp.OLDER
            self.clear()
            verdict = Stamp.RESTART
        self._older[topic] = 0
        self.last[topic] = stamp
        return verdict
