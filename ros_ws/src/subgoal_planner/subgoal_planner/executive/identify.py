"""Reading the code of a reflector candidate: which candidate is new, and where to stand to read it.

The laser sees reflector strips farther and all round; an object is recognized only once its QR code
is read, so the robot goes in front of a new strip's face to read it (the paper: the laser finds an
object, the robot approaches to read its code)."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from subgoal_common.geometry import FloatArray, point_rect_distance, rect_corners
from subgoal_common.world import World

from .beliefs import Beliefs

IDENTIFY_LOOK_S = 3.0  # s at an approach pose waiting for a candidate's code to be read
APPROACH_DISTANCES = (0.6, 0.5, 0.7)  # m from a candidate's face to read its code
APPROACH_ANGLES = (0.0, 0.2618, -0.2618, 0.5236, -0.5236)  # rad off the face's normal
APPROACH_POSES = 3  # approach poses tried before a candidate is given up


@dataclass
class GoalLink:
    """The goal last sent to the driver: the key its status reports carry, and whether one came."""

    key: str = ""
    pose: FloatArray | None = None
    stamp_ns: int = 0
    acked: bool = False
    sent_at: float = 0.0


@dataclass
class Identify:
    """Reading the code of one reflector candidate."""

    cand: FloatArray  # strip centre x, y and the face normal's yaw
    poses: list[FloatArray]  # approach poses still to try, best first
    known_before: frozenset[str]
    goal: GoalLink = field(default_factory=GoalLink)
    reached_at: float | None = None
    age: float = 0.0  # s, counted tick by tick like a goal's age
    last_tick: float = math.inf


def new_candidates(candidates: FloatArray, robot: FloatArray, beliefs: Beliefs, carrying: str | None,
                   carried_pose: FloatArray | None, given_up: list[FloatArray], margin: float) -> list[FloatArray]:
    """Every candidate that is no recognized object's (at its believed or perceived pose, on its
    trace, or carried) and was not given up, nearest to the robot first."""
    if not len(candidates):
        return []
    known = beliefs.known
    poses = [beliefs.belief[i] for i in known if i != carrying] + [o.pose for o in known.values()]
    sizes = [known[i].size for i in known if i != carrying] + [o.size for o in known.values()]
    if carried_pose is not None and carrying is not None:
        poses.append(carried_pose)
        sizes.append(known[carrying].size)
    corners = rect_corners(np.array(poses), np.array(sizes)) if poses else np.zeros((0, 4, 2))
    out: list[FloatArray] = []
    for c in candidates:
        if beliefs.on_trace(float(c[0]), float(c[1])):
            continue
        if len(corners) and (point_rect_distance(c[None, :2], corners) <= margin).any():
            continue
        if any(math.hypot(c[0] - g[0], c[1] - g[1]) <= margin for g in given_up):
            continue
        out.append(np.asarray(c, dtype=np.float64).copy())
    return sorted(out, key=lambda c: math.hypot(c[0] - robot[0], c[1] - robot[1]))


def new_candidate(candidates: FloatArray, robot: FloatArray, beliefs: Beliefs, carrying: str | None,
                  carried_pose: FloatArray | None, given_up: list[FloatArray], margin: float) -> FloatArray | None:
    """The nearest of `new_candidates`; None if there is none."""
    found = new_candidates(candidates, robot, beliefs, carrying, carried_pose, given_up, margin)
    return found[0] if found else None


def approach_poses(world: World, robot: FloatArray, state: FloatArray, cand: FloatArray) -> list[FloatArray]:
    """Poses in front of the candidate's face, facing it, that the empty robot can reach."""
    out: list[FloatArray] = []
    for d in APPROACH_DISTANCES:
        for a in APPROACH_ANGLES:
            th = float(cand[2]) + a
            x, y = float(cand[0]) + d * math.cos(th), float(cand[1]) + d * math.sin(th)
            pose = np.array([x, y, math.atan2(cand[1] - y, cand[0] - x)])
            if world.plan_empty(robot, pose, state, smooth=False).ok:
                out.append(pose)
                if len(out) >= APPROACH_POSES:
                    return out
    return out
