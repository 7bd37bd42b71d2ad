"""The robot's coordinate frames and the transforms between them (no ROS): what /tf and /tf_static carry.

Tree: `map -> odom -> base_link -> {laser, camera_optical}`.

- `odom -> base_link`: the simulated (drifting) odometry, one transform per `/odom` message.
- `map -> odom`: the driver's localisation. The driver publishes `/robot_pose` (map) once per
  odometry message, stamped with that message's stamp, so `map -> odom = robot_pose * odom^-1`
  with the odometry pose at the same stamp (interpolated if that very sample was lost).
- `base_link -> laser`, `base_link -> camera_optical`: fixed mounts (static, latched).

`TfBuilder` turns the two pose streams into transforms; the bag recorder, the live TF broadcaster
and the Foxglove bridge all use it, so every view of a run has the same tree. Why our own and not
tf2: tf2 is not in the PyPI wheels we run on, and this is two planar compositions.
"""
from __future__ import annotations

import bisect
import math
from collections import deque
from dataclasses import dataclass

from .geometry import wrap_angle

MAP_FRAME = "map"
ODOM_FRAME = "odom"
BASE_FRAME = "base_link"
LASER_FRAME = "laser"
CAMERA_FRAME = "camera_optical"

LASER_HEIGHT_M = 0.10  # the simulator's laser_height: the scan plane above base_link's origin
CAMERA_HEIGHT_M = 0.17  # the simulator's (and perception's) camera_height

# base_link -> camera_optical rotation (z forward, x right, y down) as a quaternion (x, y, z, w):
# the rotation whose matrix has columns (0,-1,0), (0,0,-1), (1,0,0) in base_link.
OPTICAL_QUATERNION = (-0.5, 0.5, -0.5, 0.5)

Pose2D = tuple[float, float, float]


@dataclass(frozen=True)
class Transform:
    """`parent -> child` at `stamp_ns`: translation (m) and rotation quaternion (x, y, z, w)."""

    parent: str
    child: str
    stamp_ns: int
    translation: tuple[float, float, float]
    rotation: tuple[float, float, float, float]

    @classmethod
    def planar(cls, parent: str, child: str, stamp_ns: int, pose: Pose2D) -> Transform:
        """A transform in the plane: (x, y, yaw)."""
        x, y, th = pose
        return cls(parent, child, stamp_ns, (float(x), float(y), 0.0),
                   (0.0, 0.0, math.sin(0.5 * th), math.cos(0.5 * th)))

    def yaw(self) -> float:
        """Rotation about z (the planar part)."""
        qx, qy, qz, qw = self.rotation
        return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))

    def pose2d(self) -> Pose2D:
        return (self.translation[0], self.translation[1], self.yaw())


def compose(a: Pose2D, b: Pose2D) -> Pose2D:
    """a followed by b (b given in a's frame)."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return (a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], wrap_angle(a[2] + b[2]))


def inverse(a: Pose2D) -> Pose2D:
    """compose(a, inverse(a)) is the identity."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return (-(c * a[0] + s * a[1]), -(-s * a[0] + c * a[1]), wrap_angle(-a[2]))


def interpolate(t0: int, p0: Pose2D, t1: int, p1: Pose2D, t: int) -> Pose2D:
    """Linear in x, y and (shortest way) in yaw between two stamped poses."""
    if t1 == t0:
        return p1
    f = (t - t0) / (t1 - t0)
    return (p0[0] + f * (p1[0] - p0[0]), p0[1] + f * (p1[1] - p0[1]), wrap_angle(p0[2] + f * wrap_angle(p1[2] - p0[2])))


def static_transforms(stamp_ns: int = 0, laser_height: float = LASER_HEIGHT_M,
                      camera_height: float = CAMERA_HEIGHT_M) -> list[Transform]:
    """The sensor mounts: laser and camera on the robot's vertical axis, the camera looking along +x."""
    return [
        Transform(BASE_FRAME, LASER_FRAME, stamp_ns, (0.0, 0.0, float(laser_height)), (0.0, 0.0, 0.0, 1.0)),
        Transform(BASE_FRAME, CAMERA_FRAME, stamp_ns, (0.0, 0.0, float(camera_height)), OPTICAL_QUATERNION),
    ]


class StampedPoses:
    """The last `capacity` poses by stamp (arriving roughly in order), interpolated at any stamp inside."""

    def __init__(self, capacity: int = 2000) -> None:
        self._stamps: deque[int] = deque(maxlen=capacity)
        self._poses: deque[Pose2D] = deque(maxlen=capacity)

    def add(self, stamp_ns: int, pose: Pose2D) -> None:
        if self._stamps and stamp_ns <= self._stamps[-1]:
            if stamp_ns == self._stamps[-1]:
                self._poses[-1] = pose
            return  # out of order (an old sample): the buffer stays sorted
        self._stamps.append(stamp_ns)
        self._poses.append(pose)

    def newest(self) -> int | None:
        return self._stamps[-1] if self._stamps else None

    def at(self, stamp_ns: int) -> Pose2D | None:
        """The pose at `stamp_ns`, interpolated between its neighbours; None outside the buffer."""
        stamps = self._stamps
        if not stamps or stamp_ns < stamps[0] or stamp_ns > stamps[-1]:
            return None
        i = bisect.bisect_left(stamps, stamp_ns)
        if stamps[i] == stamp_ns:
            return self._poses[i]
        return interpolate(stamps[i - 1], self._poses[i - 1], stamps[i], self._poses[i], stamp_ns)


class TfBuilder:
    """Odometry and localised poses in, transforms out (see the module docstring).

    `on_odom` returns `odom -> base_link`, plus any `map -> odom` that waited for this odometry;
    `on_localised` returns `map -> odom` once the odometry at its stamp is known (else it waits,
    at most `max_pending` of them)."""

    def __init__(self, max_pending: int = 200) -> None:
        self._odom = StampedPoses()
        self._pending: deque[tuple[int, Pose2D]] = deque(maxlen=max_pending)

    def on_odom(self, stamp_ns: int, pose: Pose2D) -> list[Transform]:
        self._odom.add(stamp_ns, pose)
        out = [Transform.planar(ODOM_FRAME, BASE_FRAME, stamp_ns, pose)]
        while self._pending and self._pending[0][0] <= stamp_ns:
            t, localised = self._pending.popleft()
            tf = self._map_odom(t, localised)
            if tf is not None:
                out.append(tf)
        return out

    def on_localised(self, stamp_ns: int, pose: Pose2D) -> list[Transform]:
        newest = self._odom.newest()
        if newest is None or stamp_ns > newest:
            self._pending.append((stamp_ns, pose))
            return []
        tf = self._map_odom(stamp_ns, pose)
        return [tf] if tf is not None else []

    def _map_odom(self, stamp_ns: int, localised: Pose2D) -> Transform | None:
        odom = self._odom.at(stamp_ns)
        if odom is None:  # older than the buffer
            return None
        return Transform.planar(MAP_FRAME, ODOM_FRAME, stamp_ns, compose(localised, inverse(odom)))
