"""Certificates of infeasibility that take a few path queries (no search), each with the reason a
person can act on: two goals overlap; a goal where the object cannot be held; an object that no
loaded robot brings to its goal even alone in the field; objects that cannot be lifted because each
one's holding pose lies under another (a cycle of starts); goals whose holding poses lie under each
other's goals (a cycle no order of final placements breaks).

The two cycle tests are exact, not heuristic: the robot disk at a holding pose that overlaps another
object's rectangle cannot stand there, so
- lifting i from its start needs every object j under i's holding pose (at j's start) moved before;
  j then must move too. A cycle among objects that must move means none of them is lifted first.
- setting i down at its goal for the last time needs every j under i's goal holding pose away from
  its goal; so j's last placement comes after i's (an object never moved was "placed" before
  everything). A cycle means no order of last placements exists.
"""
from __future__ import annotations

import numpy as np
from subgoal_common.geometry import FloatArray, point_rect_distance, rect_corners
from subgoal_common.world import TransferStatus, World, same_config

from .candidates import _overlaps_any
from .plan_types import NoPlanReason


def find_cycle(adj: list[set[int]]) -> list[int] | None:
    """A directed cycle of the graph (adj[i]: successors of i) as its nodes in order, or None."""
    n = len(adj)
    colour = [0] * n  # 0 new, 1 on the stack, 2 done
    parent = [-1] * n
    for root in range(n):
        if colour[root]:
            continue
        stack = [(root, iter(sorted(adj[root])))]
        colour[root] = 1
        while stack:
            u, it = stack[-1]
            v = next(it, None)
            if v is None:
                colour[u] = 2
                stack.pop()
                continue
            if colour[v] == 1:
                cyc = [u]
                while cyc[-1] != v:
                    cyc.append(parent[cyc[-1]])
                return cyc[::-1]
            if colour[v] == 0:
                colour[v] = 1
                parent[v] = u
                stack.append((v, iter(sorted(adj[v]))))
    return None


def hold_blocked_by(world: World, state: FloatArray) -> list[set[int]]:
    """out[i]: the objects j whose rectangle (in `state`) the robot disk at i's holding pose (i in
    `state`) overlaps: the robot cannot stand there while j is in place."""
    n = len(state)
    corners = rect_corners(np.asarray(state, dtype=np.float64), world.sizes).reshape(n, 4, 2)
    out: list[set[int]] = [set() for _ in range(n)]
    for i in range(n):
        hold = world.holding_pose(i, state[i])[:2]
        d = point_rect_distance(np.broadcast_to(hold, (n, 2)), corners)
        out[i] = {j for j in range(n) if j != i and d[j] < world.robot_radius - 1e-9}
    return out


def _names(world: World, cyc: list[int]) -> str:
    return " -> ".join(world.ids[k] for k in [*cyc, cyc[0]])


def quick_no_plan(world: World, start: FloatArray, goal: FloatArray) -> tuple[NoPlanReason, str] | None:
    """The first certificate of infeasibility that holds (module docstring), or None."""
    n = len(start)
    for i in range(n):
        for j in range(i + 1, n):
            if _overlaps_any(goal[i], world.sizes[i], goal[j][None], world.sizes[j][None]):
                return NoPlanReason.GOAL_OVERLAP, f"the goals of {world.ids[i]} and {world.ids[j]} overlap"
    # objects that must move: the misplaced ones and, closed under it, those under their start holding poses
    lift = hold_blocked_by(world, start)
    must = {i for i in range(n) if not same_config(start[i], goal[i])}
    todo = list(must)
    while todo:
        for j in lift[todo.pop()]:
            if j not in must:
                must.add(j)
                todo.append(j)
    cyc = find_cycle([lift[i] & must if i in must else set() for i in range(n)])
    if cyc is not None:
        return NoPlanReason.LIFT_BLOCKED, (f"no object of {_names(world, cyc)} can be lifted first: each one's "
                                           "holding pose at its start lies under the next one")
    cyc = find_cycle(hold_blocked_by(world, goal))
    if cyc is not None:
        return NoPlanReason.HOLD_UNDER_GOAL, (f"no object of {_names(world, cyc)} can be set down at its goal last: "
                                              "each one's holding pose at its goal lies under the next one's goal")
    for i in range(n):
        if same_config(start[i], goal[i]):
            continue
        if not world.liftable(i, goal[i]):
            return NoPlanReason.GOAL_UNUSABLE, f"{world.ids[i]} could not be set down at its goal {goal[i].tolist()}"
        solo = world.subset([i])
        hold = world.holding_pose(i, start[i])
        res = solo.transfer(start[i][None], hold, 0, goal[i])
        if res.status is not TransferStatus.DONE:
            return NoPlanReason.OBJECT_ALONE, (f"{world.ids[i]} cannot be carried from {start[i].tolist()} to its goal "
                                               f"even with every other object removed: no loaded robot reaches it")
    return None
