"""Every message <-> core conversion of the driver node, in one place (the shared codecs are
`subgoal_ros.conversions`).

Inbound conversions validate: they return the core value or raise `InputError` (a kind for
throttled warnings and a one-line reason). Times are integer nanoseconds; poses (x, y, theta)
numpy arrays.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from geometry_msgs.msg import PoseStamped, TwistStamped
from nav_msgs.msg import OccupancyGrid, Odometry, Path
from numpy.typing import NDArray
from sensor_msgs.msg import LaserScan
from std_msgs.msg import String
from subgoal_common.occupancy import MapGrid
from subgoal_ros import conversions as rc
from subgoal_ros.errors import InputError
from visualization_msgs.msg import MarkerArray

from .goals import Goal, Status, stamp_text
from .localization import scan_points
from .planning import KnownObject

FloatArray = NDArray[np.float64]
MAP_FRAME = rc.MAP_FRAME
BASE_FRAME = "base_link"


# ---------------------------------------------------------------- poses
def pose_msg(pose: FloatArray, ns: int, frame: str = MAP_FRAME) -> PoseStamped:
    return rc.pose_stamped(float(pose[0]), float(pose[1]), float(pose[2]), ns, frame)


# ---------------------------------------------------------------- inbound
def goal_from_msg(msg: PoseStamped, frame: str = MAP_FRAME) -> Goal:
    """A goal in `frame`, or InputError (wrong frame, non-finite, not planar)."""
    stamp = stamp_text(msg.header.stamp.sec, msg.header.stamp.nanosec)
    if msg.header.frame_id != frame:
        raise InputError(f"goal {stamp} refused: frame {msg.header.frame_id!r}, goals must be in {frame!r}",
                         "goal_frame")
    p = msg.pose.position
    if not all(math.isfinite(v) for v in (p.x, p.y, p.z)):
        raise InputError(f"goal {stamp} refused: non-finite position ({p.x}, {p.y}, {p.z})", "goal_nan")
    try:
        yaw = rc.planar_yaw(msg.pose.orientation)
    except InputError as exc:
        raise InputError(f"goal {stamp} refused: {exc}", "goal_orientation") from None
    return Goal(stamp, np.array([p.x, p.y, yaw]))


def odom_from_msg(msg: Odometry) -> tuple[int, FloatArray, tuple[float, float, float]]:
    """(stamp ns, odom pose, measured body twist (vx, vy, wz)) of an odometry message."""
    p = msg.pose.pose.position
    if not (math.isfinite(p.x) and math.isfinite(p.y)):
        raise InputError("odometry with a non-finite position ignored", "odom_nan")
    try:
        yaw = rc.planar_yaw(msg.pose.pose.orientation)
    except InputError as exc:
        raise InputError(f"odometry ignored: {exc}", "odom_orientation") from None
    tw = msg.twist.twist
    twist = (float(tw.linear.x), float(tw.linear.y), float(tw.angular.z))
    if not all(math.isfinite(v) for v in twist):
        twist = (0.0, 0.0, 0.0)
    return rc.stamp_ns(msg.header.stamp), np.array([p.x, p.y, yaw]), twist


def scan_from_msg(msg: LaserScan) -> tuple[int, FloatArray]:
    """(stamp ns, points (N, 2) in the laser frame = base_link) of a scan."""
    n = len(msg.ranges)
    if n == 0:
        raise InputError("empty scan ignored", "scan_empty")
    if not (math.isfinite(msg.angle_min) and math.isfinite(msg.angle_increment) and msg.angle_increment != 0.0):
        raise InputError("scan with invalid angles ignored", "scan_angles")
    if not (math.isfinite(msg.range_min) and math.isfinite(msg.range_max) and msg.range_max > msg.range_min):
        raise InputError("scan with invalid range limits ignored", "scan_limits")
    ranges = np.asarray(msg.ranges, dtype=np.float32)
    pts = scan_points(msg.angle_min, msg.angle_increment, ranges, msg.range_min, msg.range_max)
    return rc.stamp_ns(msg.header.stamp), pts


def map_from_msg(msg: OccupancyGrid, frame: str = MAP_FRAME) -> MapGrid:
    """The static map (`subgoal_ros.conversions.map_from_msg`), which must be in `frame`."""
    if msg.header.frame_id != frame:
        raise InputError(f"map in frame {msg.header.frame_id!r} ignored: it must be {frame!r}", "map_frame")
    return rc.map_from_msg(msg)


def _triple(value: object) -> FloatArray | None:
    if not isinstance(value, list | tuple) or len(value) != 3:
        return None
    if any(isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) for v in value):
        return None
    return np.array(value, dtype=np.float64)


def objects_from_msg(msg: MarkerArray) -> tuple[list[KnownObject], list[str]]:
    """Perception's objects with their holding pose (objects_info "holding") and what was skipped."""
    markers, problems = rc.objects_from_msg(msg)
    out: list[KnownObject] = []
    for m in markers:
        if not m.info:
            problems.append(f"object marker {m.index} has no objects_info text")
            continue
        oid, holding = m.info.get("id"), _triple(m.info.get("holding"))
        if not isinstance(oid, str) or not oid or holding is None:
            problems.append(f"object marker {m.index}: objects_info lacks a valid id or holding")
            continue
        out.append(KnownObject(oid, np.array(m.pose), np.array(m.size, dtype=np.float64), holding))
    return out, problems


# ---------------------------------------------------------------- outbound
def twist_msg(cmd: Sequence[float], ns: int) -> TwistStamped:
    msg = TwistStamped()
    rc.set_stamp(msg.header.stamp, ns)
    msg.header.frame_id = BASE_FRAME
    msg.twist.linear.x, msg.twist.linear.y, msg.twist.angular.z = float(cmd[0]), float(cmd[1]), float(cmd[2])
    return msg


def path_msg(poses: FloatArray, ns: int, frame: str = MAP_FRAME) -> Path:
    msg = Path()
    rc.set_stamp(msg.header.stamp, ns)
    msg.header.frame_id = frame
    msg.poses = [pose_msg(p, ns, frame) for p in poses]
    return msg


def status_msg(status: Status) -> String:
    return String(data=status.to_json())
