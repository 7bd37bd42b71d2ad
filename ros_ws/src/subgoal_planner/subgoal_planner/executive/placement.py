"""Where a carried object may be set down when a transfer is interrupted or fails."""
from __future__ import annotations

import numpy as np
from subgoal_common.geometry import FloatArray, compose, point_rect_distance, rect_corners, rects_overlap
from subgoal_common.world import World

from .beliefs import Beliefs


def free_placement(world: World, order: tuple[str, ...], beliefs: Beliefs, robot_radius: float, oid: str,
                   pose: FloatArray, robot: FloatArray | None) -> bool:
    """The object can stand at `pose`: inside the field, off walls and other objects, liftable again,
    and it cuts off no free space the robot reaches now (e.g. the only way to the bay)."""
    known = beliefs.known
    i = order.index(oid)
    corners = rect_corners(pose, np.array(known[oid].size))
    w, h = world.grid.width, world.grid.height
    if (corners[:, 0] < 0).any() or (corners[:, 0] > w).any() or (corners[:, 1] < 0).any() or (
            corners[:, 1] > h).any():
        return False
    others = [j for j in order if j != oid]
    if others:
        oc = rect_corners(np.array([beliefs.belief[j] for j in others]), np.array([known[j].size for j in others]))
        if rects_overlap(corners[None], oc).any():
            return False
        robot_here = compose(pose, known[oid].holding)
        if (point_rect_distance(robot_here[None, :2], oc) < robot_radius).any():
            return False
    if not world.liftable(i, pose):
        return False
    state = np.array([beliefs.belief[j] for j in order])
    return robot is None or not world.cuts_free_space(state, i, pose, robot)


def reachable_temporary(world: World, order: tuple[str, ...], beliefs: Beliefs, oid: str, robot: FloatArray,
                        rng: np.random.Generator, tries: int = 200) -> FloatArray:
    """A random free configuration the robot can carry `oid` to from where it is now (the last random
    one when none of `tries` is reachable)."""
    i = order.index(oid)
    state = np.array([beliefs.belief[j] for j in order])
    holding = beliefs.known[oid].holding
    for _ in range(tries):
        conf = world.random_temporary(i, rng)
        if world.plan_carry(i, robot, compose(conf, holding), state, smooth=False).ok:
            return conf
    return world.random_temporary(i, rng)
