"""The messages a synthetic scene sends the perception node (tests, benchmarks, manual runs).

A Scene holds boxes (synth.SynthObject) in a field; for a robot pose and a stamp it renders
the /scan, /camera/image_raw, /camera/camera_info, /robot_pose and /map messages the simulator
and driver would publish, with the simulator's default constants.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import OccupancyGrid
from sensor_msgs.msg import CameraInfo, Image, LaserScan

from . import conversions as conv
from .geometry import Pose2D, face_pose
from .synth import CameraSpec, LaserSpec, SynthObject, render_scan, render_view


def look_at_face(obj: SynthObject, face: int, distance: float, angle_deg: float = 0.0) -> Pose2D:
    """A robot pose `distance` from the face's centre, `angle_deg` off its normal, facing it."""
    fp = face_pose(obj.pose, face, obj.payload.size)
    bearing = fp.yaw + math.radians(angle_deg)
    x, y = fp.x + distance * math.cos(bearing), fp.y + distance * math.sin(bearing)
    return Pose2D(x, y, math.atan2(fp.y - y, fp.x - x))


class Scene:
    def __init__(
        self,
        objects: Sequence[SynthObject],
        field: tuple[float, float] = (2.7, 3.5),
        cam: CameraSpec | None = None,
        laser: LaserSpec | None = None,
        seed: int = 0,
    ) -> None:
        self.objects = list(objects)
        self.field = field
        self.cam = cam or CameraSpec()
        self.laser = laser or LaserSpec()
        self.rng = np.random.default_rng(seed)

    def map(self, t: float = 0.0, resolution: float = 0.05) -> OccupancyGrid:
        return conv.map_msg(self.field[0], self.field[1], resolution, conv.sec_to_stamp(t))

    def camera_info(self, t: float) -> CameraInfo:
        return conv.camera_info_msg(self.cam.k(), self.cam.width, self.cam.height, conv.sec_to_stamp(t))

    def pose(self, robot: Pose2D, t: float) -> PoseStamped:
        return conv.pose_to_msg(robot, conv.sec_to_stamp(t))

    def scan(self, robot: Pose2D, t: float) -> LaserScan:
        a0, inc, r, inten = render_scan(self.objects, robot, laser=self.laser, rng=self.rng, walls=self.field)
        return conv.scan_to_msg(
            a0, inc, r, inten, conv.sec_to_stamp(t), range_min=self.laser.range_min, range_max=self.laser.range_max
        )

    def image(self, robot: Pose2D, t: float, **render: Any) -> Image:
        rgb = render_view(self.objects, robot, cam=self.cam, rng=self.rng, **render)
        return conv.image_to_msg(rgb, conv.sec_to_stamp(t))
