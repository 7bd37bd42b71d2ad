"""What the executive believes about the objects: perception's estimates, where it put them itself,
and the trace of every pose an object stood at or was carried through."""
from __future__ import annotations

import math

import numpy as np
from subgoal_common.cspace import GridSpec
from subgoal_common.geometry import FloatArray, point_rect_distance, rect_corners, wrap_angle
from subgoal_common.objects import RecognizedObject
from subgoal_common.world import same_configs

TRACE_STEP_M = 0.05  # an object's trace gets a new entry when it is this far from the last one
REFRESH_M, REFRESH_RAD = 0.02, 0.035  # smaller refinements of an estimate would only restart the plan


class Beliefs:
    """Recognized objects and the pose the executive uses for each.

    An object the executive has moved is believed where it was put (perception sees it again only
    when it looks there), unless perception has a new estimate since that differs by more than the
    moved tolerance: then someone else moved it."""

    def __init__(self, at_goal_tolerance_m: float, at_goal_tolerance_deg: float, candidate_margin_m: float) -> None:
        self.at_goal_m = at_goal_tolerance_m
        self.at_goal_rad = math.radians(at_goal_tolerance_deg)
        self.margin = candidate_margin_m
        self.known: dict[str, RecognizedObject] = {}
        self.belief: dict[str, FloatArray] = {}
        self.placed: set[str] = set()  # objects the executive has moved (belief = where it put them)
        # perception's estimate of a placed object when it was put down, and when: /objects repeats every
        # object on any change, and an estimate from before (e.g. a sighting while it was carried) says
        # nothing about where it stands now
        self.perceived_at_placement: dict[str, FloatArray] = {}
        self.placed_at: dict[str, float] = {}
        # the cells within candidate_margin_m of every pose a recognized object stood at or was carried
        # through: perception keeps a reflector cluster until it looks there again, so strips of objects
        # that have moved on (and of the carried one) linger as candidates; a candidate on this trace is
        # not new
        self.grid: GridSpec | None = None
        self.traced: np.ndarray | None = None
        self._trace_last: dict[str, FloatArray] = {}

    def reset_trace(self, grid: GridSpec) -> None:
        """A new map: the trace anew, with every recognized object where perception has it."""
        self.grid = grid
        self.traced = np.zeros((grid.ny, grid.nx), dtype=bool)
        self._trace_last.clear()
        for oid, obj in self.known.items():
            self.add_trace(oid, obj.pose)

    def add_trace(self, oid: str, pose: FloatArray) -> None:
        """Mark the cells within the candidate margin of object `oid` standing at `pose`."""
        last = self._trace_last.get(oid)
        if self.traced is None or self.grid is None or (
                last is not None and math.hypot(pose[0] - last[0], pose[1] - last[1]) < TRACE_STEP_M):
            return
        self._trace_last[oid] = np.array(pose, dtype=np.float64)
        corners = rect_corners(np.asarray(pose, dtype=np.float64), np.asarray(self.known[oid].size))
        c, margin = self.grid.cell, self.margin
        lo = np.floor((corners.min(axis=0) - margin) / c).astype(int)
        hi = np.ceil((corners.max(axis=0) + margin) / c).astype(int)
        q0, r0 = max(lo[0], 0), max(lo[1], 0)
        q1, r1 = min(hi[0], self.grid.nx), min(hi[1], self.grid.ny)
        if q0 >= q1 or r0 >= r1:
            return
        qs, rs = np.meshgrid(np.arange(q0, q1), np.arange(r0, r1))
        centres = np.stack([(qs.ravel() + 0.5) * c, (rs.ravel() + 0.5) * c], axis=1)
        near = point_rect_distance(centres, corners[None]) <= margin
        self.traced[rs.ravel()[near], qs.ravel()[near]] = True

    def on_trace(self, x: float, y: float) -> bool:
        if self.traced is None or self.grid is None:
            return False
        q, r = int(math.floor(x / self.grid.cell)), int(math.floor(y / self.grid.cell))
        return 0 <= r < self.traced.shape[0] and 0 <= q < self.traced.shape[1] and bool(self.traced[r, q])

    def perceived(self, obj: RecognizedObject) -> FloatArray:
        """Perception's estimate as a belief: its goal when within the at-goal tolerance."""
        dth = abs(float(wrap_angle(obj.pose[2] - obj.target[2])))
        if np.hypot(*(obj.pose[:2] - obj.target[:2])) <= self.at_goal_m and dth <= self.at_goal_rad:
            return np.asarray(obj.target, dtype=np.float64).copy()
        return obj.pose

    def estimate_changed_since_placement(self, obj: RecognizedObject) -> bool:
        """Whether perception has a new estimate of a placed object since it was put down.

        By the stamp of the latest sighting in the estimate where perception gives one: the executive
        may handle an /objects message published before the set-down after it (its callbacks queue
        behind a long decision), and such a message can carry a mid-carry estimate it never saw."""
        placed_at = self.placed_at.get(obj.id)
        if obj.stamp is not None and placed_at is not None:
            return obj.stamp > placed_at
        before = self.perceived_at_placement.get(obj.id)
        return before is None or not np.allclose(obj.pose, before, atol=1e-4)

    def refresh(self, carrying: str | None) -> None:
        """Objects the executive has not moved: take perception's latest estimate when it differs by
        more than 2 cm or 2 degrees."""
        for oid, obj in self.known.items():
            if oid in self.placed or oid == carrying:
                continue
            old = self.belief[oid]
            dth = abs(float(wrap_angle(obj.pose[2] - old[2])))
            if np.hypot(*(obj.pose[:2] - old[:2])) > REFRESH_M or dth > REFRESH_RAD:
                self.belief[oid] = self.perceived(obj)

    def put(self, oid: str, where: FloatArray, now: float) -> None:
        """The executive set `oid` down at `where`."""
        self.belief[oid] = np.asarray(where, dtype=np.float64)
        self.placed.add(oid)
        self.perceived_at_placement[oid] = self.known[oid].pose.copy()
        self.placed_at[oid] = now

    def take_perceived(self, oid: str) -> None:
        """Believe perception, not where the object was put (the two disagree)."""
        self.belief[oid] = self.known[oid].pose
        self.placed.discard(oid)

    def all_at_goal(self) -> bool:
        """Every recognized object stands (as believed) at its target."""
        return bool(self.known) and all(same_configs(self.belief[i], self.known[i].target) for i in self.known)
