"""Where a carried object may be set down when a transfer is interrupted or fails.

Not next to an object that is not recognized yet: the laser shows its reflector strips (perception's
candidates) before its code is read, and the executive's beliefs do not have it. In a noise benchmark
run (field3, seed 3) B's carry and its undo both ended blocked against C, not recognized yet; B was set
down where the robot stood, "free" by the beliefs, touching C. Once C was recognized, C's holding
pose lay under B, B overlapped C in the planning world (every carry of B blocked from its start) and
A, B, C and the wall closed the robot's pocket: no feasible move, for good. So a set-down keeps
clear of the space such an object may occupy around its strip."""
from __future__ import annotations

import math

import numpy as np
from subgoal_common.geometry import FloatArray, compose, point_rect_distance, rect_corners, rects_overlap
from subgoal_common.world import World

from .beliefs import Beliefs


def unknown_reach(sizes: FloatArray) -> float:
    """How far an object of one of these sizes can extend from the centre of a reflector strip on one
    of its faces: to the far corners, hypot(shorter side / 2, longer side) for a strip on a short face."""
    s = np.asarray(sizes, dtype=np.float64).reshape(-1, 2)
    return max((math.hypot(float(lo) / 2.0, float(hi)) for lo, hi in np.sort(s, axis=1)), default=0.0)


CARRIED_STRIP_M = 0.1  # m: a strip this close to the carried object's footprint, facing out, is its own


def unrecognized_strips(candidates: FloatArray, beliefs: Beliefs, carrying: str | None,
                        carried_pose: FloatArray | None, margin: float) -> FloatArray:
    """The (x, y) of `unrecognized_candidates` (K, 2)."""
    return unrecognized_candidates(candidates, beliefs, carrying, carried_pose, margin)[:, :2]


def unrecognized_candidates(candidates: FloatArray, beliefs: Beliefs, carrying: str | None,
                            carried_pose: FloatArray | None, margin: float) -> FloatArray:
    """Candidates (K, 3: x, y, the face normal's yaw) that no recognized object accounts for: none
    within `margin` of another object's footprint at its believed or perceived pose, and not one of
    the carried object's at `carried_pose` (on its footprint, within CARRIED_STRIP_M, its normal pointing out of it).

    Unlike `new_candidate`, the traces and the given-up candidates count (C's strips lay on B's trace
    in that run, and a code that could not be read is still an object's), and the carried object is
    not given the wide margin: an unknown object's strip facing the load from close by is what
    matters here."""
    if not len(candidates):
        return np.zeros((0, 3))
    cand = np.asarray(candidates, dtype=np.float64)
    keep = np.ones(len(cand), dtype=bool)
    known = beliefs.known
    others = [i for i in known if i != carrying]
    if others:
        corners = rect_corners(np.array([beliefs.belief[i] for i in others] + [known[i].pose for i in others]),
                               np.array([known[i].size for i in others] * 2))
        keep &= ~(point_rect_distance(cand[:, None, :2], corners[None]) <= margin).any(axis=1)
    if carrying is not None and carried_pose is not None:
        corners = rect_corners(np.asarray(carried_pose, dtype=np.float64), np.array(known[carrying].size))
        out = np.cos(cand[:, 2]) * (cand[:, 0] - carried_pose[0]) + np.sin(cand[:, 2]) * (cand[:, 1] - carried_pose[1])
        keep &= ~((point_rect_distance(cand[:, :2], corners[None]) <= CARRIED_STRIP_M) & (out > 0.0))
    return cand[keep]


def near_strips(corners: FloatArray, strips: FloatArray, reach: float) -> bool:
    """Whether the footprint `corners` (4, 2) comes within `reach` of one of the strips (K, 2)."""
    return bool(len(strips)) and bool((point_rect_distance(strips, corners[None]) < reach).any())


def free_placement(world: World, order: tuple[str, ...], beliefs: Beliefs, robot_radius: float, oid: str,
                   pose: FloatArray, robot: FloatArray | None, strips: FloatArray, reach: float) -> bool:
    """The object can stand at `pose`: inside the field, off walls and other objects, farther than
    `reach` from the strips of objects not recognized yet, liftable again, and it cuts off no free
    space the robot reaches now (e.g. the only way to the bay)."""
    known = beliefs.known
    i = order.index(oid)
    corners = rect_corners(pose, np.array(known[oid].size))
    w, h = world.grid.width, world.grid.height
    if (corners[:, 0] < 0).any() or (corners[:, 0] > w).any() or (corners[:, 1] < 0).any() or (
            corners[:, 1] > h).any():
        return False
    if near_strips(corners, strips, reach):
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
                        rng: np.random.Generator, strips: FloatArray, reach: float, tries: int = 200) -> FloatArray:
    """A random free configuration, farther than `reach` from the strips of objects not recognized
    yet, that the robot can carry `oid` to from where it is now. When none of `tries` is: the last
    one away from the strips (the carry to it may fail, but a load set down next to an unknown object
    can box it in for good), else the last random one."""
    i = order.index(oid)
    state = np.array([beliefs.belief[j] for j in order])
    known = beliefs.known[oid]
    away: FloatArray | None = None
    for _ in range(tries):
        conf = world.random_temporary(i, rng)
        if near_strips(rect_corners(conf, np.array(known.size)), strips, reach):
            continue
        away = conf
        if world.plan_carry(i, robot, compose(conf, known.holding), state, smooth=False).ok:
            return conf
    return away if away is not None else world.random_temporary(i, rng)
