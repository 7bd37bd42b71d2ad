"""Memoised transfer costs on the candidate set (`TransferCache`): the two legs of `World.transfer`,
each planned once."""
from __future__ import annotations

import numpy as np
from subgoal_common.geometry import FloatArray
from subgoal_common.world import World

from .candidates import CandidateSet


class TransferCache:
    """Memoised transfer costs on the candidate set, one per planning problem (shared by the passes
    of an anytime search).

    `World.transfer` is the sum of two legs that depend on less than the whole node: the empty leg
    on (every object's configuration, robot pose, object), the loaded leg on (the other objects'
    configurations, object, from, to). Each leg is planned once, by the same `World.plan_empty` /
    `World.plan_carry` calls (with the same smoothing) that `World.transfer` makes, so the sum is
    the distance `World.transfer` returns and infeasible exactly when it is (checked in the tests).
    """

    def __init__(self, world: World, cands: CandidateSet, robot: FloatArray) -> None:
        self.world = world
        self.cands = cands
        self.robot = np.asarray(robot, dtype=np.float64)
        self.empty: dict[tuple[tuple[int, ...], int, int], float | None] = {}
        self.loaded: dict[tuple[tuple[int, ...], int, int, int], float | None] = {}
        self.evaluations = 0  # path queries made (memo misses)

    def state(self, idx: tuple[int, ...]) -> FloatArray:
        return np.array([self.cands.poses[i][k] for i, k in enumerate(idx)], dtype=np.float64)

    def robot_at(self, idx: tuple[int, ...], last: int) -> FloatArray:
        if last < 0:
            return self.robot
        return self.world.holding_pose(last, self.cands.poses[last][idx[last]])

    def cost(self, idx: tuple[int, ...], last: int, i: int, to: int) -> float | None:
        """Cost of carrying object i to its candidate `to` from node (idx, last); None: infeasible."""
        lkey = ((*idx[:i], -1, *idx[i + 1:]), i, idx[i], to)
        loaded = self.loaded.get(lkey, -1.0)
        if loaded is None:
            return None
        ekey = (idx, last, i)
        empty = self.empty.get(ekey, -1.0)
        if empty is None:
            return None
        state: FloatArray | None = None
        if loaded is not None and loaded < 0:
            state = self.state(idx)
            self.evaluations += 1
            plan = self.world.plan_carry(i, self.world.holding_pose(i, state[i]),
                                         self.world.holding_pose(i, self.cands.poses[i][to]), state)
            loaded = plan.length if plan.ok else None
            self.loaded[lkey] = loaded
            if loaded is None:
                return None
        if empty is not None and empty < 0:
            state = self.state(idx) if state is None else state
            self.evaluations += 1
            plan = self.world.plan_empty(self.robot_at(idx, last), self.world.holding_pose(i, state[i]), state)
            empty = plan.length if plan.ok else None
            self.empty[ekey] = empty
            if empty is None:
                return None
        assert loaded is not None and empty is not None
        return empty + loaded
