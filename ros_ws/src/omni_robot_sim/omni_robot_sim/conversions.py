"""All message <-> core conversions of the simulator node, in one place.

Messages are filled through `array.array` for large sequences (the generated setters take
them without a per-element check), so a 640x480 image costs one memory copy.
"""

from __future__ import annotations

import array
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TypeAlias

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Pose, PoseStamped, Quaternion, TwistStamped
from nav_msgs.msg import OccupancyGrid, Odometry
from numpy.typing import NDArray
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, LaserScan
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from .world import ScanData

MAP_FRAME = "map"
ODOM_FRAME = "odom"
BASE_FRAME = "base_link"
LASER_FRAME = "laser"
CAMERA_FRAME = "camera_optical"
OBJECTS_NS = "sim_objects"
CMD_FRAMES = (BASE_FRAME, "")  # an empty frame_id is read as base_link

PoseLike: TypeAlias = Sequence[float] | NDArray[np.float64]


def stamp(ns: int) -> Time:
    """builtin_interfaces/Time from integer nanoseconds."""
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def set_stamp(t: Time, ns: int) -> None:
    """Write integer nanoseconds into an existing Time (messages published often are reused)."""
    t.sec = ns // 1_000_000_000
    t.nanosec = ns % 1_000_000_000


def clock_msg(ns: int) -> Clock:
    return Clock(clock=stamp(ns))


def yaw_quaternion(theta: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=math.sin(0.5 * theta), w=math.cos(0.5 * theta))


def pose_msg(x: float, y: float, theta: float, z: float = 0.0) -> Pose:
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = float(x), float(y), float(z)
    pose.orientation = yaw_quaternion(float(theta))
    return pose


def set_pose(msg: Pose, x: float, y: float, theta: float) -> None:
    """Write a planar pose into an existing Pose (z stays as it is)."""
    msg.position.x, msg.position.y = float(x), float(y)
    msg.orientation.z, msg.orientation.w = math.sin(0.5 * theta), math.cos(0.5 * theta)


def pose_stamped_msg(pose: PoseLike, ns: int, frame: str = MAP_FRAME) -> PoseStamped:
    msg = PoseStamped()
    msg.header.frame_id = frame
    fill_pose_stamped(msg, pose, ns)
    return msg


def fill_pose_stamped(msg: PoseStamped, pose: PoseLike, ns: int) -> None:
    set_stamp(msg.header.stamp, ns)
    set_pose(msg.pose, float(pose[0]), float(pose[1]), float(pose[2]))


@dataclass(frozen=True)
class Rejected:
    """Why an incoming message was not used: a kind (for throttling) and a one-line reason."""

    kind: str
    reason: str


def twist_from_msg(msg: TwistStamped) -> tuple[float, float, float] | Rejected:
    """(vx, vy, wz) of a base command, or why the message is rejected."""
    frame = msg.header.frame_id
    if frame not in CMD_FRAMES:
        return Rejected("frame", f"cmd_vel in frame {frame!r} rejected: commands must be in {BASE_FRAME!r}")
    values = (msg.twist.linear.x, msg.twist.linear.y, msg.twist.angular.z)
    if not all(math.isfinite(v) for v in values):
        shown = ", ".join(str(v) for v in values)
        return Rejected("non-finite", f"cmd_vel with non-finite velocity ({shown}) rejected")
    return (float(values[0]), float(values[1]), float(values[2]))


def scan_msg(scan: ScanData, range_min: float, range_max: float, scan_time: float) -> LaserScan:
    msg = LaserScan()
    msg.header.stamp = stamp(scan.stamp_ns)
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
    msg.header.stamp = stamp(ns)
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
    set_stamp(msg.header.stamp, ns)
    np.copyto(np.frombuffer(msg.data, dtype=np.uint8), image.reshape(-1))


def camera_info_msg(width: int, height: int, fx: float, fy: float, cx: float, cy: float, ns: int) -> CameraInfo:
    msg = CameraInfo()
    msg.header.stamp = stamp(ns)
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
    set_stamp(msg.header.stamp, ns)
    set_pose(msg.pose.pose, float(pose[0]), float(pose[1]), float(pose[2]))
    msg.twist.twist.linear.x = float(twist[0])
    msg.twist.twist.linear.y = float(twist[1])
    msg.twist.twist.angular.z = float(twist[2])


def grid_msg(grid: NDArray[np.int8], resolution: float, ns: int) -> OccupancyGrid:
    """OccupancyGrid in map, origin (0, 0), rows = y (row-major from the lower-left cell)."""
    msg = OccupancyGrid()
    msg.header.stamp = stamp(ns)
    msg.header.frame_id = MAP_FRAME
    msg.info.map_load_time = stamp(ns)
    msg.info.resolution = float(resolution)
    msg.info.height, msg.info.width = int(grid.shape[0]), int(grid.shape[1])
    msg.info.origin = pose_msg(0.0, 0.0, 0.0)
    data = array.array("b")
    data.frombytes(np.ascontiguousarray(grid, dtype=np.int8).tobytes())
    msg.data = data
    return msg


def objects_msg(
    poses: Mapping[str, PoseLike], sizes: Mapping[str, tuple[float, float]], height: float, lifted: str | None, ns: int
) -> MarkerArray:
    """Ground truth: one CUBE per object (ns sim_objects, id = scenario index, text = object id)."""
    out = MarkerArray()
    for index, (oid, pose) in enumerate(poses.items()):
        m = Marker()
        m.header.stamp = stamp(ns)
        m.header.frame_id = MAP_FRAME
        m.ns = OBJECTS_NS
        m.id = index
        m.type = Marker.CUBE
        m.action = Marker.ADD
        m.pose = pose_msg(pose[0], pose[1], pose[2], z=0.5 * height)
        m.scale.x, m.scale.y, m.scale.z = float(sizes[oid][0]), float(sizes[oid][1]), float(height)
        m.color = ColorRGBA(r=0.9, g=0.5, b=0.1, a=0.8) if oid == lifted else ColorRGBA(r=0.73, g=0.58, b=0.4, a=0.8)
        m.text = oid
        out.markers.append(m)
    return out


def _floats(values: NDArray[np.float32]) -> array.array[float]:
    data = array.array("f")
    data.frombytes(np.ascontiguousarray(values, dtype=np.float32).tobytes())
    return data
