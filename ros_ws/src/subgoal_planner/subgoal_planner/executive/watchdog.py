"""The watchdog over the mission's progress: turns a loop into a decision.

Progress is what a looping mission does not make: more objects at their goals than ever before, a
new object recognized, a reflector candidate read or given up, more of the field sensed. Failed
transfers, transfers back to states already visited, and more transfers than a plan for the set
needs (3 N + 6 for N objects: each aside and back, and some) are not progress. When too many of
them come without progress, or none comes for `stall_s`, the watchdog says why;
the executive then stops trying (it waits for exploration, moves an object aside so that exploration
can look, or ends the mission with that reason: `stuck.py`)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from subgoal_common.geometry import FloatArray

STATE_CELL_M, STATE_CELL_RAD = 0.05, 0.1  # a state is "visited" within this rounding
MAX_FAILURES = 3  # failed transfers without progress before the watchdog decides
MAX_REPEATS = 6  # transfers to states visited already without progress before it decides
STALL_S = 600.0  # s (ROS time) of work without any progress before it decides
COVERAGE_STEP = 0.01  # more of the field sensed (fraction) that counts as progress


@dataclass(frozen=True)
class Verdict:
    """Why the mission is not getting anywhere."""

    reason: str
    failures: int
    repeats: int
    since_s: float


def state_key(state: FloatArray, ids: tuple[str, ...]) -> bytes:
    """The state (N, 3) rounded to the watchdog's cells, with the set it is of."""
    s = np.asarray(state, dtype=np.float64).reshape(-1, 3)
    turns = round(2 * math.pi / STATE_CELL_RAD)
    cells = np.column_stack([np.round(s[:, :2] / STATE_CELL_M),
                             np.round(np.mod(s[:, 2], 2 * math.pi) / STATE_CELL_RAD) % turns])
    return ",".join(ids).encode() + b"|" + cells.astype(np.int64).tobytes()


class Watchdog:
    """Counts failures and repeats since the last progress; `verdict()` says when they are a loop."""

    def __init__(self, stall_s: float = STALL_S) -> None:
        self.stall_s = stall_s
        self.visited: set[bytes] = set()
        self.best_at_goal = 0
        self.last_progress = 0.0
        self.failures = 0
        self.repeats = 0
        self.transfers = 0  # transfers since the last progress
        self.allowed = 0  # ... allowed before that is a loop (3 N + 6 for the set's N objects)
        self.decisions = 0  # decisions taken so far (events name them)
        self.coverage_mark = -1.0  # the coverage at its last progress (none yet)

    def progress(self, now: float) -> None:
        """Something new happened (an object recognized, a candidate read, more of the field sensed)."""
        self._restart(now)

    def decided(self, now: float) -> None:
        """A decision was taken on a verdict: its counts start afresh (else the same verdict would come
        again before anything was tried)."""
        self._restart(now)

    def coverage(self, coverage: float, now: float) -> None:
        """The explorer's coverage: COVERAGE_STEP more than at the last such progress is progress."""
        if coverage >= self.coverage_mark + COVERAGE_STEP:
            self.coverage_mark = coverage
            self.progress(now)

    def _restart(self, now: float) -> None:
        self.last_progress = now
        self.failures = self.repeats = self.transfers = 0

    def transfer_done(self, key: bytes, at_goal: int, n_objects: int, now: float) -> None:
        """A transfer ended with the objects (`n_objects` recognized) in state `key` and `at_goal` of
        them at their goals."""
        new = key not in self.visited
        self.visited.add(key)
        self.allowed = 3 * n_objects + 6
        if at_goal > self.best_at_goal:
            self.best_at_goal = at_goal
            self.progress(now)
            return
        self.transfers += 1
        if not new:
            self.repeats += 1

    def transfer_failed(self) -> None:
        self.failures += 1

    def verdict(self, now: float) -> Verdict | None:
        """A loop (None: the mission is getting somewhere)."""
        since = now - self.last_progress
        if self.failures >= MAX_FAILURES:
            why = f"{self.failures} failed transfers without progress"
        elif self.repeats >= MAX_REPEATS:
            why = f"{self.repeats} transfers back to states visited before without progress"
        elif self.allowed and self.transfers > self.allowed:
            why = f"{self.transfers} transfers without an object more at its goal"
        elif since > self.stall_s:
            why = f"no progress in {since:.0f} s"
        else:
            return None
        return Verdict(why, self.failures, self.repeats, since)
