"""Quantities that bound every plan from below, computed once per problem:
- `root_lower_bound`: every misplaced object is carried from its start to its goal at least once, and
  its loaded travel over all its moves is at least its loaded path with every other object removed
  (more obstacles only lengthen a shortest path; up to the grid planner's 0.1 % tie-break tolerance);
  the robot's first empty leg is at least the straight line to the nearest holding pose;
- `min_feedback_vertex_set`: the fewest objects whose removal leaves the dependency graph acyclic
  (i -> j: i at its goal cuts j's way from its start to its goal). In a cycle some object makes a
  move that is not its final one (to a buffer, or away from its goal again), so a plan has at least
  (misplaced objects + the set's size) transfers (Han et al., IJRR 2018, for overhand grasps).
  Exact by enumeration in increasing size (fast when the set is small, as the suite's are).
"""
from __future__ import annotations

import math
from itertools import combinations

import numpy as np
from subgoal_common.geometry import FloatArray
from subgoal_common.world import World, same_config

from .certificates import find_cycle


def root_lower_bound(world: World, start: FloatArray, robot: FloatArray, goal: FloatArray) -> float:
    """The module docstring's bound on the cost of any plan from (start, robot) to goal."""
    n = len(start)
    loaded = 0.0
    misplaced = [i for i in range(n) if not same_config(start[i], goal[i])]
    if not misplaced:
        return 0.0
    for i in misplaced:
        solo = world.subset([i])
        plan = solo.plan_carry(0, world.holding_pose(i, start[i]), world.holding_pose(i, goal[i]), start[i][None])
        if not plan.ok:
            return math.inf
        loaded += plan.length / (1.0 + world.config.tie_break)
    first = min(float(np.hypot(*(world.holding_pose(i, start[i])[:2] - robot[:2]))) for i in range(n))
    return loaded + first


def min_feedback_vertex_set(adj: list[set[int]], max_size: int | None = None) -> frozenset[int] | None:
    """A minimum set of nodes whose removal leaves the directed graph (adj[i]: successors) acyclic;
    None when none of at most `max_size` nodes exists (the search stops there)."""
    n = len(adj)
    limit = n if max_size is None else min(max_size, n)
    for k in range(limit + 1):
        for drop in combinations(range(n), k):
            gone = set(drop)
            rest = [set() if i in gone else adj[i] - gone for i in range(n)]
            if find_cycle(rest) is None:
                return frozenset(gone)
    return None
