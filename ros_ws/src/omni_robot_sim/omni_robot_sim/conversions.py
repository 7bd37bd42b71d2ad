"""All message <-> core conversions of the simulator node, in one place.

Messages are filled through `array.array` for large sequences (the generated setters take
them without a per-element check), so a 640x480 image costs one memory copy.
"""

from __future__ import annotations

import array
import math
from collections.abc import Mapping, Sequence
from typing import TypeAlias

import numpy as np
from geometry_msgs.msg import PoseStamped, TwistStamped
from nav_msgs.msg import Odometry
from numpy.typing import NDArray
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, LaserScan
from subgoal_ros import conversions as rc
from subgoal_ros.errors import InputError
from visualization_msgs.msg import Marker, MarkerArray

from .world import ScanData

MAP_FRAME = "map"
ODOM_FRAME = "odom"
BASE_FRAME = "base_link"
LASER_FRAME = "laser"
CAMERA_FRAME = "camera_optical"
OBJECTS_NS = "sim_objects"
CMD_FRAMES = (BASE_FRAME, "")  # an empty frame_id is read as base_link
LIFTED_RGBA = (0.9, 0.5, 0.1, 0.8)
OBJECT_RGBA = (0.73, 0.58, 0.4, 0.8)

PoseLike: TypeAlias = Sequence[float] | NDArray[np.float64]


def clock_msg(ns: int) -> Clock:
    return Clock(clock=rc.to_stamp(ns))


def pose_stamped_msg(pose: PoseLike, ns: int, frame: str = MAP_FRAME) -> PoseStamped:
    msg = PoseStamped()
    msg.header.frame_id = frame
    fill_pose_stamped(msg, pose, ns)
    return msg


def fill_pose_stamped(msg: PoseStamped, pose: PoseLike, ns: int) -> None:
    rc.set_stamp(msg.header.stamp, ns)
    rc.set_pose(msg.pose, float(pose[0]), float(pose[1]), float(pose[2]))


def twist_from_msg(msg: TwistStamped) -> tuple[float, float, float]:
    """(vx, vy, wz) of a base command, or InputError saying why the message is rejected."""
    frame = msg.header.frame_id
    if frame not in CMD_FRAMES:
        raise InputError(f"cmd_vel in frame {frame!r} rejected: commands must be in {BASE_FRAME!r}", "frame")
    values = (msg.twist.linear.x, msg.twist.linear.y, msg.twist.angular.z)
    if not all(math.isfinite(v) for v in values):
        shown = ", ".join(str(v) for v in values)
        raise InputError(f"cmd_vel with non-finite velocity ({shown}) rejected", "non-finite")
    return (float(values[0]), float(values[1]), float(values[2]))


def scan_msg(scan: ScanData, range_min: float, range_max: float, scan_time: float) -> LaserScan:
    msg = LaserScan()
    msg.header.stamp = rc.to_stamp(scan.stamp_ns)
    msg.header.frame_id = LASER_FRAME
    n = len(scan.ranges)
    msg.angle_min = float(scan.angle_min)
    msg.angle_max = float(scan.angle_min + (n - 1) * scan.angle_increment)
    msg.angle_increment = float(scan.angle_increment)
    msg.time_increment = 0.0
    msg.scan_time = float(scan_time)
    msg.range_min = float(range_min)
    msg.range_max = float(range_max)
    msg.ranges = _floats(scan.ranges)
    msg.intensities = _floats(scan.intensities)
    return msg


def image_msg(image: NDArray[np.uint8], ns: int) -> Image:
    msg = Image()
    msg.header.stamp = rc.to_stamp(ns)
    msg.header.frame_id = CAMERA_FRAME
    msg.height, msg.width = int(image.shape[0]), int(image.shape[1])
    msg.encoding = "rgb8"
    msg.is_bigendian = 0
    msg.step = 3 * msg.width
    data = array.array("B")
    data.frombytes(np.ascontiguousarray(image).tobytes())
    msg.data = data
    return msg


def fill_image(msg: Image, image: NDArray[np.uint8], ns: int) -> None:
    """Overwrite the pixels and stamp of an Image made by `image_msg` for an image of the same shape."""
    rc.set_stamp(msg.header.stamp, ns)
    np.copyto(np.frombuffer(msg.data, dtype=np.uint8), image.reshape(-1))


def camera_info_msg(width: int, height: int, fx: float, fy: float, cx: float, cy: float, ns: int) -> CameraInfo:
    msg = CameraInfo()
    msg.header.stamp = rc.to_stamp(ns)
    msg.header.frame_id = CAMERA_FRAME
    msg.width, msg.height = int(width), int(height)
    msg.distortion_model = "plumb_bob"
    msg.d = array.array("d", [0.0] * 5)
    msg.k = np.array([fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0])
    msg.r = np.eye(3).ravel()
    msg.p = np.array([fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0])
    return msg


def odom_msg(pose: PoseLike, twist: PoseLike, ns: int) -> Odometry:
    msg = Odometry()
    msg.header.frame_id = ODOM_FRAME
    msg.child_frame_id = BASE_FRAME
    fill_odom(msg, pose, twist, ns)
    # a planar base: z, roll and pitch are known exactly; x, y, yaw grow with travel (nominal values)
    pose_cov = np.zeros(36)
    pose_cov[[0, 7, 35]] = (0.02**2, 0.02**2, 0.03**2)
    pose_cov[[14, 21, 28]] = 1e-9
    msg.pose.covariance = pose_cov
    twist_cov = np.zeros(36)
    twist_cov[[0, 7, 35]] = (0.01**2, 0.01**2, 0.02**2)
    twist_cov[[14, 21, 28]] = 1e-9
    msg.twist.covariance = twist_cov
    return msg


def fill_odom(msg: Odometry, pose: PoseLike, twist: PoseLike, ns: int) -> None:
    """Write the odometry pose and measured twist into an existing Odometry from `odom_msg`."""
    rc.set_stamp(msg.header.stamp, ns)
    rc.set_pose(msg.pose.pose, float(pose[0]), float(pose[1]), float(pose[2]))
    msg.twist.twist.linear.x = float(twist[0])
    msg.twist.twist.linear.y = float(twist[1])
    msg.twist.twist.angular.z = float(twist[2])


def objects_msg(
    poses: Mapping[str, PoseLike], sizes: Mapping[str, tuple[float, float]], height: float, lifted: str | None, ns: int
) -> MarkerArray:
    """Ground truth: one CUBE per object (ns sim_objects, id = scenario index, text = object id)."""
    out = MarkerArray()
    for index, (oid, pose) in enumerate(poses.items()):
        color = LIFTED_RGBA if oid == lifted else OBJECT_RGBA
        where = rc.pose_msg(pose[0], pose[1], pose[2], z=0.5 * height)
        out.markers.append(rc.marker(OBJECTS_NS, index, Marker.CUBE, where, (sizes[oid][0], sizes[oid][1], height),
                                     color, MAP_FRAME, rc.to_stamp(ns), oid))
    return out


def _floats(values: NDArray[np.float32]) -> array.array[float]:
    data = array.array("f")
    data.frombytes(np.ascontiguousarray(values, dtype=np.float32).tobytes())
    return data
