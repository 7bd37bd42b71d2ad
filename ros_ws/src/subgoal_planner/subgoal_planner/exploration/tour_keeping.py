"""The explorer's bookkeeping of its tour: planning it, points skipped or moved off recognized
objects, the mop-up rounds for cells still not sensed, and looking again once the executive has
moved an object aside (a layer of `mission.Explorer`)."""
from __future__ import annotations

import math

from .candidates import CandidateHandling
from .coverage import CoverageGrid
from .mission_types import RETRY_OBJECT_MOVE_M, Phase, PointStatus, _Point, fmt_pose
from .planner import CoverMethod, ExplorationPlan


class TourKeeping(CandidateHandling):
    """The tour: the attributes it shares with `mission.Explorer` (which sets them) and its methods."""

    start: tuple[float, float, float] | None
    plan: ExplorationPlan | None
    coverage: CoverageGrid | None
    points: list[_Point]
    index: int
    mop_ups: int
    return_failures: int
    _mop_up_ended: dict[str, tuple[float, float]] | None
    _restored_cells: list[int] | None
    _restored_shape: tuple[int, ...] | None

    def _try_plan(self) -> None:
        if self.planner is None or self.start is None or self.plan is not None:
            return
        plan = self.planner.plan(self.start, method=self.cfg.cover_method, prune_along_path=self.cfg.prune_along_path)
        self.plan = plan
        assert self.grid is not None
        self.coverage = CoverageGrid(self.grid, self.cfg.sensing_radius, plan.target)
        self.points = [_Point(p) for p in plan.points]
        self.index = 0
        if self._restored_cells is not None and self._restored_shape != self.coverage.covered.shape:
            self._log(f"restart state for a {self._restored_shape} map, not this {self.coverage.covered.shape} one: "
                      "covering the field again")
            self._restored_cells = None
        if self._restored_cells is not None:
            flat = self.coverage.covered.reshape(-1)
            cells = [c for c in self._restored_cells if c < len(flat)]
            flat[cells] = True
            self.coverage.version += 1
            self._restored_cells = None
        self._log(f"tour: {len(plan.points)} points, {plan.length:.2f} m (grid: nearest neighbour "
                  f"{plan.grid_length_nn:.2f} m, 2-opt {plan.grid_length:.2f} m), {plan.n_target} of {plan.n_free} "
                  f"free cells to sense, planned in {plan.seconds * 1000:.0f} ms")

    def _moved_off_objects(self, i: int) -> bool:
        """After a failure: move point i off the recognized objects if it stands on one (once)."""
        if self.planner is None or self.robot is None or self.coverage is None or not 0 <= i < len(self.points):
            return False
        entry = self.points[i]
        if entry.retried:
            return False
        moved = self.planner.relocate(entry.point, self.robot, self.obstacles(), self.coverage.uncovered.reshape(-1))
        if moved is None or moved is entry.point:
            return False
        self._log(f"tour point {i} moved off a recognized object after a failure: {fmt_pose(entry.point.pose)} -> "
                  f"{fmt_pose(moved.pose)}")
        entry.point = moved
        entry.retried = True
        return True

    def _still_usable(self, i: int) -> bool:
        """Point i, moved off a recognized object if need be (False: nowhere senses its cells)."""
        if self.planner is None or self.robot is None or self.coverage is None:
            return True
        entry = self.points[i]
        moved = self.planner.relocate(entry.point, self.robot, self.obstacles(), self.coverage.uncovered.reshape(-1))
        if moved is None:
            self._mark(i, PointStatus.SKIPPED, "no free position senses its cells")
            self._log(f"tour point {i} skipped: a recognized object leaves no free position sensing its cells")
            return False
        if moved is not entry.point:
            self._log(f"tour point {i} moved off a recognized object: {fmt_pose(entry.point.pose)} -> "
                      f"{fmt_pose(moved.pose)}")
            entry.point = moved
        return True

    def _point_covered(self, i: int) -> bool:
        if self.coverage is None or not 0 <= i < len(self.points):
            return False
        return bool(self.coverage.covered.reshape(-1)[self.points[i].point.cells].all())

    def _mark(self, i: int, status: PointStatus, note: str = "") -> None:
        if 0 <= i < len(self.points):
            self.points[i].status = status
            self.points[i].note = note

    def _mop_up(self) -> bool:
        """After the tour: plan points for target cells still not sensed; False when there is nothing
        (more) to do."""
        if self.coverage is None or self.planner is None or self.robot is None:
            return False
        left = self.coverage.uncovered
        if not left.any() or self.mop_ups >= self.cfg.mop_up_rounds:
            return False
        self.mop_ups += 1
        plan = self.planner.plan(self.robot, objects=self.obstacles(), target=left, closed=False,
                                 method=CoverMethod.GREEDY)
        if not plan.points:
            self._log(f"{int(left.sum())} cells not sensed and no reachable position senses them")
            return False
        self.points += [_Point(p) for p in plan.points]
        self._log(f"mop-up {self.mop_ups}: {int(left.sum())} cells not sensed yet, {len(plan.points)} more points")
        return True

    def _resumed(self, phase: Phase) -> Phase:
        """The phase to go back to after waiting for the executive (goals are re-sent)."""
        if phase in (Phase.APPROACHING, Phase.DWELLING):
            return Phase.APPROACHING if self.task is not None else Phase.EXPLORING
        if phase in (Phase.DONE, Phase.RETURNING) and self._look_again():
            return Phase.EXPLORING
        if phase is Phase.DONE and self.start is not None and self.robot is not None:
            far = math.hypot(self.robot[0] - self.start[0], self.robot[1] - self.start[1]) > self.cfg.return_tolerance
            if far:
                self.returned = False
                self.return_failures = 0
                return Phase.RETURNING
        if phase is Phase.STARTING:
            return Phase.EXPLORING
        return phase

    def _look_again(self) -> bool:
        """After the tour: the objects moved since the mop-up found cells no reachable position senses
        (the executive moved one aside so that exploration can look), and some are still not sensed:
        one more mop-up round, from where the robot is."""
        ended = self._mop_up_ended
        if ended is None or self.coverage is None or not self.coverage.uncovered.any():
            return False
        now = self._object_positions()
        moved = now.keys() != ended.keys() or any(
            math.hypot(now[k][0] - x, now[k][1] - y) >= RETRY_OBJECT_MOVE_M for k, (x, y) in ended.items())
        if not moved:
            return False
        self._mop_up_ended = None
        self.mop_ups = min(self.mop_ups, self.cfg.mop_up_rounds - 1)
        self.index = len(self.points)
        self.returned = False
        self.return_failures = 0
        self._log(f"objects moved since the field was last found uncoverable: looking again "
                  f"({int(self.coverage.uncovered.sum())} cells not sensed)")
        return True
