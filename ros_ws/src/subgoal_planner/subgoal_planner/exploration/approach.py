"""Where to stand to read a reflector candidate's QR code: in front of the face, facing it."""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from subgoal_common.geometry import BoolArray, point_rect_distance, rect_corners

from .grid import DiskSpace, KnownObject

DEFAULT_DISTANCES = (0.6, 0.5, 0.7, 0.45, 0.8)
DEFAULT_ANGLES_DEG = (0.0, 15.0, -15.0, 30.0, -30.0)


@dataclass(frozen=True)
class Candidate:
    """A reflector strip reported by perception: centre (map) and the face's outward normal (yaw)."""

    x: float
    y: float
    normal: float


@dataclass(frozen=True)
class ApproachPose:
    """A robot pose looking at the candidate: distance from the face centre, angle off its normal."""

    pose: tuple[float, float, float]
    distance: float
    angle: float  # rad



def approach_poses(cand: Candidate, space: DiskSpace, free: BoolArray, reachable: BoolArray | None = None,
                   distance: float = DEFAULT_DISTANCES[0],
                   distances: Sequence[float] | None = None,
                   angles_deg: Sequence[float] = DEFAULT_ANGLES_DEG) -> list[ApproachPose]:
    """Collision-free poses in front of the face, facing its centre, best first.

    A pose at distance d along the normal turned by angle a: p = c + d (cos(n + a), sin(n + a)),
    heading n + a + pi (the forward camera looks at the face centre). `distances` default to
    `distance` and a few around it. Kept when the disk robot stands there (`free`, the static map
    and the known objects) and, if given, it lies in `reachable`.
    """
    ds = tuple(distances) if distances is not None else _around(distance)
    out: list[ApproachPose] = []
    for d in ds:
        for a_deg in angles_deg:
            a = math.radians(a_deg)
            th = cand.normal + a
            x, y = cand.x + d * math.cos(th), cand.y + d * math.sin(th)
            if not space.standable(free, x, y):
                continue
            cell = space.grid.cell_of(x, y)
            if reachable is not None and (cell is None or not reachable[cell]):
                continue
            heading = math.atan2(cand.y - y, cand.x - x)
            out.append(ApproachPose((x, y, heading), d, a))
    base = ds[0]
    out.sort(key=lambda p: (abs(p.distance - base) / 0.1 + abs(math.degrees(p.angle)) / 15.0, p.distance))
    return out


def _around(d: float) -> tuple[float, ...]:
    """d first, then d -/+ 0.1 m, -0.15 m, +0.2 m (never below 0.3 m)."""
    seq = [d, d - 0.1, d + 0.1, d - 0.15, d + 0.2]
    out: list[float] = []
    for v in seq:
        if v >= 0.3 and all(abs(v - w) > 1e-9 for w in out):
            out.append(round(v, 6))
    return tuple(out)


def near_known_object(x: float, y: float, objects: Sequence[KnownObject], margin: float) -> bool:
    """Whether (x, y) lies within `margin` of a known object's footprint."""
    if not objects:
        return False
    corners = rect_corners(np.array([o.pose for o in objects]), np.array([o.size for o in objects]))
    d = point_rect_distance(np.array([x, y], dtype=np.float64)[None, :], corners)
    return bool((d <= margin).any())
