"""The explorer's handling of reflector candidates: which are new, approaching one, deferring one
that has no reachable approach pose, giving one up (a layer of `mission.Explorer`)."""
from __future__ import annotations

import math
from collections.abc import Callable

from subgoal_common.occupancy import MapGrid

from .approach import Candidate, approach_poses, near_known_object
from .grid import KnownObject
from .mission_types import RETRY_MOVE_M, RETRY_OBJECT_MOVE_M, MissionConfig, Phase, _Deferred, _Goal, _Task, fmt_pose
from .planner import ExplorationPlanner


class CandidateHandling:
    """Candidates: the attributes it shares with `mission.Explorer` (which sets them) and its methods."""

    cfg: MissionConfig
    grid: MapGrid | None
    planner: ExplorationPlanner | None
    robot: tuple[float, float, float] | None
    objects: list[KnownObject]
    candidates: list[Candidate]
    phase: Phase
    goal: _Goal | None
    task: _Task | None
    handled: list[tuple[float, float]]
    deferred: list[_Deferred]
    approached: int
    returned: bool
    _log: Callable[[str], None]

    def _maybe_start_task(self) -> None:
        assert self.robot is not None and self.planner is not None
        rx, ry = self.robot[0], self.robot[1]
        fresh = [c for c in self.candidates if self._is_new(c)]
        if not fresh:
            return
        cand = min(fresh, key=lambda c: math.hypot(c.x - rx, c.y - ry))
        space = self.planner.space
        free = space.free_mask(self.obstacles())
        reach = space.reachable(free, rx, ry)
        poses = approach_poses(cand, space, free, reach, self.cfg.approach_distance)
        resume = Phase.EXPLORING if self.phase is Phase.EXPLORING else Phase.RETURNING
        if not poses:
            self._defer(cand, (rx, ry))
            return
        self.returned = False
        self.deferred = [d for d in self.deferred if not self._same_candidate(d.x, d.y, cand)]
        self.task = _Task(cand, poses, resume=resume)
        self.goal = None
        self.phase = Phase.APPROACHING
        self._log(f"new candidate ({cand.x:.2f}, {cand.y:.2f}): approaching {fmt_pose(poses[0].pose)}")

    def obstacles(self) -> list[KnownObject]:
        """The recognized objects to plan around: not one whose estimate overlaps the robot itself.

        The robot cannot stand inside an object, so such an estimate is stale (perception saw it
        while it was carried, e.g. just after it was set down); planning around it would wall the
        robot in, and a reflector then looked unreachable and was skipped for good."""
        if self.robot is None or self.planner is None:
            return list(self.objects)
        r = self.planner.space.robot_radius
        return [o for o in self.objects if not near_known_object(self.robot[0], self.robot[1], [o], r)]

    def _same_candidate(self, x: float, y: float, c: Candidate) -> bool:
        return math.hypot(c.x - x, c.y - y) <= self.cfg.candidate_merge_dist

    def _defer(self, cand: Candidate, robot: tuple[float, float]) -> None:
        """No reachable approach pose from here. Try again once the robot has moved `RETRY_MOVE_M` or
        a recognized object `RETRY_OBJECT_MOVE_M` (what blocked the way, e.g. an object not recognized
        yet or a stale estimate, may be gone); give it up after `approach_attempts` tries."""
        entry = next((d for d in self.deferred if self._same_candidate(d.x, d.y, cand)), None)
        if entry is None:
            entry = _Deferred(cand.x, cand.y, robot, self._object_positions())
            self.deferred.append(entry)
        else:
            entry.robot, entry.objects, entry.times = robot, self._object_positions(), entry.times + 1
        if entry.times >= self.cfg.approach_attempts:
            self.deferred.remove(entry)
            self.handled.append((cand.x, cand.y))
            self._log(f"candidate ({cand.x:.2f}, {cand.y:.2f}): no collision-free approach pose "
                      f"in {entry.times} tries, given up")
        else:
            self._log(f"candidate ({cand.x:.2f}, {cand.y:.2f}): no collision-free approach pose from here, "
                      f"tried again after the robot moved {RETRY_MOVE_M} m or an object {RETRY_OBJECT_MOVE_M} m")

    def _is_new(self, c: Candidate) -> bool:
        if near_known_object(c.x, c.y, self.objects, self.cfg.object_margin):
            return False
        if any(self._same_candidate(hx, hy, c) for hx, hy in self.handled):
            return False
        return all(self._due(d) for d in self.deferred if self._same_candidate(d.x, d.y, c))

    def _object_positions(self) -> dict[str, tuple[float, float]]:
        return {o.object_id: (o.pose[0], o.pose[1]) for o in self.objects}

    def _due(self, d: _Deferred) -> bool:
        """A deferred candidate is tried again when the robot or the recognized objects moved."""
        robot = self.robot
        if robot is not None and math.hypot(robot[0] - d.robot[0], robot[1] - d.robot[1]) >= RETRY_MOVE_M:
            return True
        now = self._object_positions()
        if now.keys() != d.objects.keys():
            return True
        return any(math.hypot(now[k][0] - x, now[k][1] - y) >= RETRY_OBJECT_MOVE_M for k, (x, y) in d.objects.items())

    def _next_try(self, why: str) -> None:
        """The current approach pose did not do it: the next one at least 0.15 m away, or give up."""
        task = self.task
        assert task is not None
        task.tries += 1
        task.tried.append(task.current.pose[:2])
        rest = [p for p in task.poses[1:]
                if all(math.hypot(p.pose[0] - x, p.pose[1] - y) >= 0.15 for x, y in task.tried)]
        still_reported = any(self._same_candidate(task.cand.x, task.cand.y, c) for c in self.candidates)
        if task.tries < self.cfg.approach_attempts and rest and still_reported:
            task.poses = rest
            self.phase = Phase.APPROACHING
            self.goal = None
            self._log(f"candidate ({task.cand.x:.2f}, {task.cand.y:.2f}): {why}; trying {fmt_pose(rest[0].pose)}")
        else:
            self._finish_task(f"candidate ({task.cand.x:.2f}, {task.cand.y:.2f}) given up after {task.tries} "
                              f"tries ({why})")

    def _finish_task(self, why: str) -> None:
        task = self.task
        assert task is not None
        self.handled.append((task.cand.x, task.cand.y))
        self.approached += 1
        self.task = None
        self.goal = None
        self.phase = Phase.EXPLORING if task.resume is Phase.EXPLORING else Phase.RETURNING
        self._log(f"{why}: resuming {self.phase.value}")
