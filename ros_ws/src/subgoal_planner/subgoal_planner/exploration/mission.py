"""The exploration mission as an event-driven state machine (no ROS): feed it what the topics
say, call `tick` periodically, publish the goals it returns.

Phases: STARTING (no map, start pose or robot pose yet) -> EXPLORING (drive the tour point by
point; a point whose cells the path has sensed already is skipped, even while driving to it)
-> RETURNING (every point done, and a mop-up tour for cells still not sensed, if any) -> DONE.
A new reflector candidate interrupts EXPLORING, RETURNING or DONE: APPROACHING its approach
pose, DWELLING there (so the camera reads the code), then back to where it was. Whenever the
executive says "busy" the mission is WAITING (no goals at all); "idle" (or "done", or no
executive yet) resumes what was interrupted, re-sending the goal.

Goals are identified by their stamp (ns): a /driver/status naming another stamp is another
commander's goal (while it is active, no goal is sent, for at most `foreign_hold_s`) or an old
goal of ours (ignored).
"""
from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from subgoal_common.occupancy import MapGrid
from subgoal_common.protocol import DriverState, DriverStatus, same_stamp
from subgoal_common.statefile import StateError, finite_floats

from .approach import Candidate, near_known_object
from .coverage import CoverageGrid
from .grid import KnownObject
from .mission_types import (
    GoalCommand,
    GoalKind,
    MissionConfig,
    Phase,
    PointStatus,
    _Deferred,
    _Goal,
    _Point,
    _Task,
)
from .planner import ExplorationPlan, ExplorationPlanner
from .tour_keeping import TourKeeping

__all__ = ["IDLE_STATES", "NS", "Explorer", "GoalCommand", "GoalKind", "MissionConfig", "Phase", "PointStatus"]

NS = 1_000_000_000
IDLE_STATES = ("idle", "done")  # executive states in which the explorer drives the robot


class Explorer(TourKeeping):
    """The mission. Inputs: set_map, on_pose, on_driver_status, on_candidates, on_objects,
    on_executive; `tick(now_ns)` -> a GoalCommand to publish or None."""

    def __init__(self, cfg: MissionConfig, start: Sequence[float] | None = None,
                 log: Callable[[str], None] | None = None) -> None:
        self.cfg = cfg
        self.start: tuple[float, float, float] | None = _pose3(start) if start is not None else None
        self.start_from_param = start is not None
        self._log = log or (lambda _msg: None)
        self.grid: MapGrid | None = None
        self.planner: ExplorationPlanner | None = None
        self.plan: ExplorationPlan | None = None
        self.coverage: CoverageGrid | None = None
        self.points: list[_Point] = []
        self.index = 0
        self.phase = Phase.STARTING
        self.reason = "no map yet"
        self.robot: tuple[float, float, float] | None = None
        self.objects: list[KnownObject] = []
        self.candidates: list[Candidate] = []
        self.executive: str | None = None
        self.goal: _Goal | None = None
        self.task: _Task | None = None
        self.handled: list[tuple[float, float]] = []  # candidates approached (or given up)
        self.deferred: list[_Deferred] = []  # candidates without an approach pose so far
        self.approached = 0
        self.mop_ups = 0
        self.return_failures = 0
        self.returned = False
        self._resume = Phase.EXPLORING
        self._dwell_until = 0
        self._hold_until = 0  # retry delay after an abort / a failed return
        self._foreign_until = 0
        self._settle_until = 0
        self._streak = 0  # goals failed in a row
        self._last_stamp = 0
        self._target: tuple[GoalKind, tuple[float, float, float]] | None = None
        self._aborts = 0  # aborts of the current target in a row
        self._ours: deque[int] = deque(maxlen=64)
        # the recognized objects' positions when the last mop-up ended with cells no reachable position
        # senses: once they have moved (the executive moved one aside), exploration looks again
        self._mop_up_ended: dict[str, tuple[float, float]] | None = None
        self._restored_cells: list[int] | None = None  # covered cells of a restart, applied with the plan
        self._restored_shape: tuple[int, ...] | None = None  # ... on a map of this shape

    # ------------------------------------------------------------------ restart
    def snapshot(self) -> dict[str, Any]:
        """What a restarted explorer needs to go on with the tour instead of starting it again
        (docs/restart.md): the start pose (where it returns to at the end), the cells sensed so far
        (tour points whose cells are sensed are skipped: the tour's progress), the candidates it has
        approached or given up, and its counters."""
        cov = self.coverage
        cells = [] if cov is None else np.flatnonzero(cov.covered).tolist()
        return {"start": None if self.start is None else list(self.start), "covered": cells,
                "shape": None if cov is None else list(cov.covered.shape),
                "handled": [list(h) for h in self.handled], "approached": self.approached, "mop_ups": self.mop_ups}

    def restore(self, state: dict[str, Any]) -> None:
        """Take a snapshot back, before the map and the first pose arrive (the covered cells are
        applied when the tour is planned). StateError naming the first unusable field."""
        start = state.get("start")
        cells = state.get("covered")
        handled = state.get("handled")
        if not isinstance(cells, list) or any(isinstance(c, bool) or not isinstance(c, int) or c < 0 for c in cells):
            raise StateError("explorer state covered: not a list of cell indices")
        if not isinstance(handled, list):
            raise StateError("explorer state handled: not a list")
        marks = [finite_floats(h, 2, "explorer state handled[]") for h in handled]
        for name in ("approached", "mop_ups"):
            if not isinstance(state.get(name), int):
                raise StateError(f"explorer state {name}: not an integer")
        if start is not None:
            self.start = _pose3(finite_floats(start, 3, "explorer state start"))
        self.handled = [(h[0], h[1]) for h in marks]
        self.approached = int(state["approached"])
        self.mop_ups = int(state["mop_ups"])
        shape = state.get("shape")
        self._restored_cells = cells
        self._restored_shape = None if shape is None else tuple(int(v) for v in finite_floats(shape, 2, "shape"))
        self._log(f"restarted: start {self.start}, {len(cells)} cells sensed before, {len(marks)} candidates handled")

    # ------------------------------------------------------------------ inputs
    def set_map(self, grid: MapGrid) -> bool:
        """The static map; the first one is kept (False: a later, different one was ignored)."""
        if self.grid is not None:
            same = self.grid.occupied.shape == grid.occupied.shape and bool((self.grid.occupied == grid.occupied).all())
            if not same:
                self._log("a different /map arrived after the tour was planned: ignored (restart the explorer)")
            return same
        self.grid = grid
        self.planner = ExplorationPlanner(grid, self.cfg.robot_radius, self.cfg.sensing_radius, self.cfg.plan_margin,
                                          self.cfg.candidate_spacing)
        self._try_plan()
        return True

    def on_pose(self, x: float, y: float, yaw: float, now_ns: int) -> None:
        """The robot's localised pose (map frame)."""
        self.robot = (x, y, yaw)
        if self.start is None:
            self.start = self.robot
            self._log(f"start pose = first /robot_pose ({x:.3f}, {y:.3f}, {yaw:.3f})")
        if self.plan is None:
            self._try_plan()
        if self.coverage is not None:
            self.coverage.mark(x, y)

    def on_objects(self, objects: Sequence[KnownObject], now_ns: int) -> None:
        """The recognized set. When it changes the driver rebuilds its planner: no goal for
        `object_settle_s`, so the next one is planned with the new objects."""
        new = list(objects)
        if sorted(o.object_id for o in new) != sorted(o.object_id for o in self.objects):
            self._settle_until = now_ns + round(self.cfg.object_settle_s * NS)
        self.objects = new

    def on_candidates(self, candidates: Sequence[Candidate]) -> None:
        self.candidates = list(candidates)

    def on_executive(self, state: str) -> None:
        if state != self.executive:
            self._log(f"executive: {state}")
        self.executive = state

    def on_driver_status(self, st: DriverStatus, now_ns: int) -> None:
        g = self.goal
        if g is not None and same_stamp(st.goal_ns, g.cmd.stamp_ns):
            self._foreign_until = 0
            if g.acked_ns is None:
                g.acked_ns = now_ns
            if st.state is DriverState.ACTIVE:
                return
            if st.state is DriverState.REACHED:
                self._reached(now_ns)
            elif st.state is DriverState.ABORTED:
                self._aborts += 1
                if self._aborts > self.cfg.max_aborts:
                    self._failed(now_ns, f"aborted {self._aborts} times: {st.message}")
                else:  # maybe pre-empted by another commander: re-send after a delay
                    self._log(f"goal {g.cmd.kind.value} aborted ({st.message}); "
                              f"re-sending in {self.cfg.retry_delay_s} s")
                    self._hold_until = now_ns + round(self.cfg.retry_delay_s * NS)
                    self.goal = None
            else:
                self._failed(now_ns, f"{st.state.value}: {st.message}")
            return
        if any(same_stamp(st.goal_ns, s) for s in self._ours):
            return  # an old goal of ours (pre-empted by a newer one)
        if st.state is DriverState.ACTIVE:
            self._foreign_until = now_ns + round(self.cfg.foreign_hold_s * NS)
        else:
            self._foreign_until = 0

    # ------------------------------------------------------------------ the clock
    def clock_jumped(self) -> None:
        """The clock went back (a restarted simulation): drop timers, re-send the current goal."""
        self.goal = None
        self._hold_until = self._foreign_until = self._dwell_until = self._settle_until = 0
        self._last_stamp = 0

    def tick(self, now: int) -> GoalCommand | None:
        """Advance the mission (now: ns of the node's clock); a goal to publish, or None."""
        if self.plan is None or self.coverage is None or self.robot is None:
            self.phase = Phase.STARTING
            self.reason = "no map yet" if self.grid is None else "no robot pose yet"
            return None
        if self.phase is Phase.STARTING:
            self.phase = Phase.EXPLORING
            self.reason = ""
        if self.executive is not None and self.executive not in IDLE_STATES:
            if self.phase is not Phase.WAITING:
                self._resume = self.phase
                self.phase = Phase.WAITING
                self.goal = None
                self.reason = f"executive {self.executive}"
                self._log(f"waiting: executive is {self.executive}")
            return None
        if self.phase is Phase.WAITING:
            self.phase = self._resumed(self._resume)
            self.reason = ""
            self._log(f"resuming: {self.phase.value}")
        if now < self._foreign_until:
            self.reason = "another goal is active on the driver"
            return None
        if now < self._hold_until or now < self._settle_until:
            return None
        self.reason = ""
        # the candidate being approached: read meanwhile, or done dwelling
        if self.task is not None:
            if near_known_object(self.task.cand.x, self.task.cand.y, self.objects, self.cfg.object_margin):
                self._finish_task(f"candidate ({self.task.cand.x:.2f}, {self.task.cand.y:.2f}) recognized")
            elif self.phase is Phase.DWELLING and now >= self._dwell_until:
                self._next_try("not recognized after dwelling")
        # a new candidate interrupts the tour, the return, or the rest
        if self.task is None and self.phase in (Phase.EXPLORING, Phase.RETURNING, Phase.DONE):
            self._maybe_start_task()
        # supervise the goal in flight
        g = self.goal
        if g is not None:
            if self.phase is Phase.EXPLORING and g.cmd.kind is GoalKind.TOUR and self._point_covered(self.index):
                self._mark(self.index, PointStatus.COVERED, "sensed on the way")
                self.index += 1
                self.goal = None
            elif g.acked_ns is None and now - g.sent_ns > self.cfg.status_timeout_s * NS:
                self._log(f"no /driver/status for goal {g.cmd.kind.value} after {self.cfg.status_timeout_s} s: "
                          "re-sending")
                self.goal = None
            elif now - g.sent_ns > self.cfg.goal_timeout_s * NS:
                self._failed(now, f"not reached within goal_timeout_s = {self.cfg.goal_timeout_s}")
            else:
                return None
        return self._next_goal(now)

    # ------------------------------------------------------------------ goals
    def _send(self, pose: tuple[float, float, float], kind: GoalKind, now: int) -> GoalCommand:
        stamp = max(now, self._last_stamp + 1_000_000)  # unique stamps, >= 1 ms apart
        self._last_stamp = stamp
        if (kind, pose) != self._target:
            self._target = (kind, pose)
            self._aborts = 0
        self._ours.append(stamp)
        cmd = GoalCommand(pose, stamp, kind)
        self.goal = _Goal(cmd, now)
        return cmd

    def _next_goal(self, now: int) -> GoalCommand | None:
        if self.phase is Phase.EXPLORING:
            while self.index < len(self.points) and self._point_covered(self.index):
                self._mark(self.index, PointStatus.COVERED, "sensed on the way")
                self.index += 1
            while self.index < len(self.points) and not self._still_usable(self.index):
                self.index += 1
            if self.index >= len(self.points) and not self._mop_up():
                self._mop_up_ended = self._object_positions()
                self.phase = Phase.RETURNING
                self._log(f"tour done, coverage {self.coverage_fraction:.1%}: returning to the start")
            else:
                return self._send(self.points[self.index].point.pose, GoalKind.TOUR, now)
        if self.phase is Phase.APPROACHING and self.task is not None:
            return self._send(self.task.current.pose, GoalKind.APPROACH, now)
        if self.phase is Phase.RETURNING and self.start is not None:
            return self._send(self.start, GoalKind.RETURN, now)
        return None

    def _reached(self, now: int) -> None:
        assert self.goal is not None
        kind = self.goal.cmd.kind
        self.goal = None
        self._streak = 0
        if kind is GoalKind.TOUR and self.phase is Phase.EXPLORING:
            self._mark(self.index, PointStatus.REACHED)
            self.index += 1
        elif kind is GoalKind.APPROACH and self.task is not None:
            self.phase = Phase.DWELLING
            self._dwell_until = now + round(self.cfg.dwell_s * NS)
        elif kind is GoalKind.RETURN:
            self.phase = Phase.DONE
            self.returned = True
            self._log(f"back at the start: done, coverage {self.coverage_fraction:.1%}")

    def _failed(self, now: int, why: str) -> None:
        assert self.goal is not None
        kind = self.goal.cmd.kind
        self.goal = None
        self._streak += 1
        if self._streak >= 2:  # failing everywhere: the robot's own situation, give it time
            backoff = self.cfg.retry_delay_s * 2 ** min(self._streak - 2, 2)
            self._hold_until = max(self._hold_until, now + round(backoff * NS))
            self._log(f"{self._streak} goals failed in a row: next one in {backoff:g} s")
        if kind is GoalKind.TOUR and self.phase is Phase.EXPLORING:
            if self._moved_off_objects(self.index):  # an object recognized meanwhile: once more, moved
                return
            self._log(f"tour point {self.index} skipped ({why})")
            self._mark(self.index, PointStatus.SKIPPED, why)
            self.index += 1
        elif kind is GoalKind.APPROACH and self.task is not None:
            self._next_try(why)
        elif kind is GoalKind.RETURN:
            self.return_failures += 1
            if self.return_failures >= self.cfg.return_attempts:
                self.phase = Phase.DONE
                self.returned = False
                self._log(f"return to the start failed {self.return_failures} times ({why}): done without it")
            else:
                self._log(f"return to the start failed ({why}): retrying")
                self._hold_until = now + round(5 * self.cfg.retry_delay_s * NS)

    # ------------------------------------------------------------------ outputs
    @property
    def coverage_fraction(self) -> float:
        return 0.0 if self.coverage is None else self.coverage.fraction

    def state_dict(self) -> dict[str, Any]:
        """The /exploration/state JSON."""
        task = self.task
        return {
            "state": self.phase.published,
            "phase": self.phase.value,
            "coverage": round(self.coverage_fraction, 4),
            "next": min(self.index, len(self.points)),
            "of": len(self.points),
            "candidate": None if task is None else [round(task.cand.x, 3), round(task.cand.y, 3)],
            "reason": self.reason,
            "executive": self.executive,
            "points": {s.value: sum(1 for p in self.points if p.status is s) for s in PointStatus},
            "approached": self.approached,
            "deferred": len(self.deferred),
            "mop_ups": self.mop_ups,
            "tour_length_m": None if self.plan is None else round(self.plan.length, 3),
            "start": None if self.start is None else [round(v, 3) for v in self.start],
            "returned": self.returned,
        }


def _pose3(p: Sequence[float]) -> tuple[float, float, float]:
    if len(p) not in (2, 3) or not all(math.isfinite(float(v)) for v in p):
        raise ValueError(f"a pose is (x, y[, theta]) finite, got {list(p)!r}")
    return (float(p[0]), float(p[1]), float(p[2]) if len(p) == 3 else 0.0)
