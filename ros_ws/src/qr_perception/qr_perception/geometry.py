"""Planar poses, the camera mount, and the box geometry shared by the perception modules (no ROS).

Frames: `map` (fixed), `base_link` (x forward, y left, z up; the laser frame coincides with it
in the plane), `camera_optical` (z forward, x right, y down) at height `camera_height` above
base_link's origin, looking along base_link +x.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from subgoal_common.geometry import wrap_angle
from subgoal_common.payload import FACE_NORMALS

FloatArray = NDArray[np.float64]

# base_link -> camera_optical rotation: columns are the optical axes expressed in base_link.
R_BASE_OPTICAL: FloatArray = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def angle_diff(a: float, b: float) -> float:
    """a - b wrapped to [-pi, pi)."""
    return wrap_angle(a - b)


def circular_mean(angles: Iterable[float], weights: Iterable[float] | None = None) -> float:
    a = list(angles)
    w = [1.0] * len(a) if weights is None else list(weights)
    s = sum(wi * math.sin(ai) for ai, wi in zip(a, w, strict=True))
    c = sum(wi * math.cos(ai) for ai, wi in zip(a, w, strict=True))
    return math.atan2(s, c)


@dataclass(frozen=True)
class Pose2D:
    """A planar pose (x, y, yaw) of a frame in its parent frame."""

    x: float
    y: float
    yaw: float

    def transform(self, px: float, py: float) -> tuple[float, float]:
        """A point given in this frame, expressed in the parent frame."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return self.x + c * px - s * py, self.y + s * px + c * py

    def transform_array(self, pts: FloatArray) -> FloatArray:
        """(N, 2) points in this frame -> (N, 2) in the parent frame."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        rot = np.array([[c, -s], [s, c]])
        out: FloatArray = pts @ rot.T + np.array([self.x, self.y])
        return out

    def inverse_transform(self, px: float, py: float) -> tuple[float, float]:
        """A point given in the parent frame, expressed in this frame."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        dx, dy = px - self.x, py - self.y
        return c * dx + s * dy, -s * dx + c * dy

    def compose(self, other: Pose2D) -> Pose2D:
        """self * other (other given in this frame)."""
        x, y = self.transform(other.x, other.y)
        return Pose2D(x, y, wrap_angle(self.yaw + other.yaw))

    def is_finite(self) -> bool:
        return all(math.isfinite(v) for v in (self.x, self.y, self.yaw))


def interpolate_pose(a: Pose2D, b: Pose2D, f: float) -> Pose2D:
    """Pose between a (f=0) and b (f=1), yaw along the shorter arc."""
    yaw = wrap_angle(a.yaw + f * angle_diff(b.yaw, a.yaw))
    return Pose2D(a.x + f * (b.x - a.x), a.y + f * (b.y - a.y), yaw)


def face_half_depth(face: int, size: Sequence[float]) -> float:
    """Distance from the object centre to the given face's plane."""
    return 0.5 * (size[0] if face in (0, 2) else size[1])


def face_width(face: int, size: Sequence[float]) -> float:
    """Horizontal width of the given face."""
    return size[1] if face in (0, 2) else size[0]


def face_normal_yaw(face: int) -> float:
    """Direction of the face's outward normal in the object frame."""
    nx, ny = FACE_NORMALS[face]
    return math.atan2(ny, nx)


def face_pose(obj: Pose2D, face: int, size: Sequence[float]) -> Pose2D:
    """Centre of a face (in the plane) with yaw = its outward normal, in obj's parent frame."""
    yaw = face_normal_yaw(face)
    d = face_half_depth(face, size)
    return obj.compose(Pose2D(d * math.cos(yaw), d * math.sin(yaw), yaw))


def object_from_face(face_centre: Pose2D, face: int, size: Sequence[float]) -> Pose2D:
    """The object pose from one face's centre and outward normal (inverse of face_pose)."""
    d = face_half_depth(face, size)
    cx = face_centre.x - d * math.cos(face_centre.yaw)
    cy = face_centre.y - d * math.sin(face_centre.yaw)
    return Pose2D(cx, cy, wrap_angle(face_centre.yaw - face_normal_yaw(face)))


def box_distance(obj: Pose2D, size: Sequence[float], px: float, py: float) -> float:
    """Distance from a point to the boundary of the object's footprint rectangle (0 on it)."""
    lx, ly = obj.inverse_transform(px, py)
    hx, hy = 0.5 * size[0], 0.5 * size[1]
    dx, dy = abs(lx) - hx, abs(ly) - hy
    if dx <= 0.0 and dy <= 0.0:
        return -max(dx, dy)  # inside: distance to the nearest edge
    return math.hypot(max(dx, 0.0), max(dy, 0.0))
