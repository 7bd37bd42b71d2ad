"""Every message <-> core conversion of the driver node, in one place.

Inbound conversions validate: they return the core value or a `Rejected` (a kind for throttled
warnings and a one-line reason). Times are integer nanoseconds; poses (x, y, theta) numpy arrays.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, Quaternion, TwistStamped
from nav_msgs.msg import OccupancyGrid, Odometry, Path
from numpy.typing import NDArray
from sensor_msgs.msg import LaserScan
from std_msgs.msg import String
from subgoal_common.occupancy import MapGrid
from visualization_msgs.msg import Marker, MarkerArray

from .goals import Goal, Status, stamp_text
from .localization import scan_points
from .planning import KnownObject

FloatArray = NDArray[np.float64]
MAP_FRAME = "map"
BASE_FRAME = "base_link"
OBJECTS_NS = "objects"
OBJECTS_INFO_NS = "objects_info"
PLANAR_TOLERANCE = 1e-3  # |qx|, |qy| of a normalised quaternion above this: not a rotation about z


@dataclass(frozen=True)
class Rejected:
    """Why an incoming message was not used."""

    kind: str
    reason: str


# ---------------------------------------------------------------- time and poses
def stamp_ns(t: Time) -> int:
    return int(t.sec) * 1_000_000_000 + int(t.nanosec)


def to_time(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def planar_yaw(q: Quaternion) -> float | str:
    """Yaw of a rotation about z, or why the quaternion is not one."""
    vals = (q.x, q.y, q.z, q.w)
    if not all(math.isfinite(v) for v in vals):
        return "non-finite orientation"
    norm = math.sqrt(sum(v * v for v in vals))
    if norm < 1e-6:
        return "zero quaternion"
    x, y, z, w = (v / norm for v in vals)
    if abs(x) > PLANAR_TOLERANCE or abs(y) > PLANAR_TOLERANCE:
        return f"orientation ({q.x:g}, {q.y:g}, {q.z:g}, {q.w:g}) is not a rotation about z"
    return 2.0 * math.atan2(z, w)


def yaw_quaternion(theta: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=math.sin(0.5 * theta), w=math.cos(0.5 * theta))


def pose_msg(pose: FloatArray, ns: int, frame: str = MAP_FRAME) -> PoseStamped:
    msg = PoseStamped()
    msg.header.stamp = to_time(ns)
    msg.header.frame_id = frame
    msg.pose.position.x, msg.pose.position.y = float(pose[0]), float(pose[1])
    msg.pose.orientation = yaw_quaternion(float(pose[2]))
    return msg


# ---------------------------------------------------------------- inbound
def goal_from_msg(msg: PoseStamped, frame: str = MAP_FRAME) -> Goal | Rejected:
    """A goal in `frame`, or why not (wrong frame, non-finite, not planar)."""
    stamp = stamp_text(msg.header.stamp.sec, msg.header.stamp.nanosec)
    if msg.header.frame_id != frame:
        return Rejected("goal_frame",
                        f"goal {stamp} refused: frame {msg.header.frame_id!r}, goals must be in {frame!r}")
    p = msg.pose.position
    if not all(math.isfinite(v) for v in (p.x, p.y, p.z)):
        return Rejected("goal_nan", f"goal {stamp} refused: non-finite position ({p.x}, {p.y}, {p.z})")
    yaw = planar_yaw(msg.pose.orientation)
    if isinstance(yaw, str):
        return Rejected("goal_orientation", f"goal {stamp} refused: {yaw}")
    return Goal(stamp, np.array([p.x, p.y, yaw]))


def odom_from_msg(msg: Odometry) -> tuple[int, FloatArray, tuple[float, float, float]] | Rejected:
    """(stamp ns, odom pose, measured body twist (vx, vy, wz)) of an odometry message."""
    p = msg.pose.pose.position
    if not (math.isfinite(p.x) and math.isfinite(p.y)):
        return Rejected("odom_nan", "odometry with a non-finite position ignored")
    yaw = planar_yaw(msg.pose.pose.orientation)
    if isinstance(yaw, str):
        return Rejected("odom_orientation", f"odometry ignored: {yaw}")
    tw = msg.twist.twist
    twist = (float(tw.linear.x), float(tw.linear.y), float(tw.angular.z))
    if not all(math.isfinite(v) for v in twist):
        twist = (0.0, 0.0, 0.0)
    return stamp_ns(msg.header.stamp), np.array([p.x, p.y, yaw]), twist


def scan_from_msg(msg: LaserScan) -> tuple[int, FloatArray] | Rejected:
    """(stamp ns, points (N, 2) in the laser frame = base_link) of a scan."""
    n = len(msg.ranges)
    if n == 0:
        return Rejected("scan_empty", "empty scan ignored")
    if not (math.isfinite(msg.angle_min) and math.isfinite(msg.angle_increment) and msg.angle_increment != 0.0):
        return Rejected("scan_angles", "scan with invalid angles ignored")
    if not (math.isfinite(msg.range_min) and math.isfinite(msg.range_max) and msg.range_max > msg.range_min):
        return Rejected("scan_limits", "scan with invalid range limits ignored")
    ranges = np.asarray(msg.ranges, dtype=np.float32)
    pts = scan_points(msg.angle_min, msg.angle_increment, ranges, msg.range_min, msg.range_max)
    return stamp_ns(msg.header.stamp), pts


def map_from_msg(msg: OccupancyGrid, frame: str = MAP_FRAME) -> MapGrid | Rejected:
    """The static map: occupied = value > 50 or unknown (-1); the origin must be unrotated."""
    info = msg.info
    if msg.header.frame_id != frame:
        return Rejected("map_frame", f"map in frame {msg.header.frame_id!r} ignored: it must be {frame!r}")
    if not (info.resolution > 0.0 and math.isfinite(info.resolution)) or info.width == 0 or info.height == 0:
        return Rejected("map_size", f"map with resolution {info.resolution} and size {info.width}x{info.height} "
                        "ignored")
    if len(msg.data) != info.width * info.height:
        return Rejected("map_size", f"map data has {len(msg.data)} cells, not {info.width}x{info.height}: ignored")
    yaw = planar_yaw(info.origin.orientation)
    if isinstance(yaw, str) or abs(yaw) > 1e-6:
        return Rejected("map_origin", "map with a rotated origin ignored (only translations are supported)")
    o = info.origin.position
    if not (math.isfinite(o.x) and math.isfinite(o.y)):
        return Rejected("map_origin", "map with a non-finite origin ignored")
    data = np.asarray(msg.data, dtype=np.int8).reshape(info.height, info.width)
    occupied = (data > 50) | (data < 0)
    return MapGrid(occupied, float(info.resolution), (float(o.x), float(o.y)))


def _triple(value: object) -> FloatArray | None:
    if not isinstance(value, list | tuple) or len(value) != 3:
        return None
    if any(isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) for v in value):
        return None
    return np.array(value, dtype=np.float64)


def objects_from_msg(msg: MarkerArray) -> tuple[list[KnownObject], list[str]]:
    """Perception's objects (CUBE ns "objects" + TEXT ns "objects_info" JSON) and what was skipped."""
    cubes = {m.id: m for m in msg.markers if m.ns == OBJECTS_NS and m.type == Marker.CUBE and m.action == Marker.ADD}
    infos = {m.id: m for m in msg.markers if m.ns == OBJECTS_INFO_NS and m.type == Marker.TEXT_VIEW_FACING}
    out: list[KnownObject] = []
    problems: list[str] = []
    for mid in sorted(cubes):
        cube = cubes[mid]
        if mid not in infos:
            problems.append(f"object marker {mid} has no objects_info text")
            continue
        try:
            info = json.loads(infos[mid].text)
        except json.JSONDecodeError:
            problems.append(f"object marker {mid}: objects_info is not JSON")
            continue
        oid = info.get("id") if isinstance(info, dict) else None
        holding = _triple(info.get("holding")) if isinstance(info, dict) else None
        if not isinstance(oid, str) or not oid or holding is None:
            problems.append(f"object marker {mid}: objects_info lacks a valid id or holding")
            continue
        yaw = planar_yaw(cube.pose.orientation)
        p = cube.pose.position
        size = (cube.scale.x, cube.scale.y)
        if isinstance(yaw, str) or not (math.isfinite(p.x) and math.isfinite(p.y)):
            problems.append(f"object {oid}: invalid pose")
            continue
        if not all(math.isfinite(s) and s > 0.0 for s in size):
            problems.append(f"object {oid}: invalid size {size}")
            continue
        if cube.header.frame_id not in (MAP_FRAME, ""):
            problems.append(f"object {oid}: frame {cube.header.frame_id!r} is not {MAP_FRAME!r}")
            continue
        out.append(KnownObject(oid, np.array([p.x, p.y, yaw]), np.array(size, dtype=np.float64), holding))
    return out, problems


# ---------------------------------------------------------------- outbound
def twist_msg(cmd: Sequence[float], ns: int) -> TwistStamped:
    msg = TwistStamped()
    msg.header.stamp = to_time(ns)
    msg.header.frame_id = BASE_FRAME
    msg.twist.linear.x, msg.twist.linear.y, msg.twist.angular.z = float(cmd[0]), float(cmd[1]), float(cmd[2])
    return msg


def path_msg(poses: FloatArray, ns: int, frame: str = MAP_FRAME) -> Path:
    msg = Path()
    msg.header.stamp = to_time(ns)
    msg.header.frame_id = frame
    msg.poses = [pose_msg(p, ns, frame) for p in poses]
    return msg


def status_msg(status: Status) -> String:
    return String(data=status.to_json())
