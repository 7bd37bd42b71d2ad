"""Message <-> core-type conversions for the subgoal_planner nodes (the one place that knows both)."""
from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Pose, PoseArray, PoseStamped, Quaternion
from nav_msgs.msg import OccupancyGrid
from std_msgs.msg import ColorRGBA, String
from subgoal_common.cspace import GridSpec
from subgoal_common.geometry import FloatArray, rect_corners
from subgoal_common.objects import RecognizedObject
from visualization_msgs.msg import Marker, MarkerArray

OBJECTS_NS = "objects"
OBJECTS_INFO_NS = "objects_info"


class ConversionError(ValueError):
    """A message that cannot be used (NaN, missing fields, wrong frame)."""


def yaw_to_quaternion(yaw: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0))


def quaternion_to_yaw(q: Quaternion) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def pose_msg(x: float, y: float, yaw: float, z: float = 0.0) -> Pose:
    return Pose(position=Point(x=float(x), y=float(y), z=float(z)), orientation=yaw_to_quaternion(float(yaw)))


def pose_stamped(pose: FloatArray, stamp: Time, frame: str = "map") -> PoseStamped:
    msg = PoseStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame
    msg.pose = pose_msg(float(pose[0]), float(pose[1]), float(pose[2]))
    return msg


def pose_from_msg(msg: Pose) -> FloatArray:
    """(x, y, yaw); ConversionError on non-finite values."""
    out = np.array([msg.position.x, msg.position.y, quaternion_to_yaw(msg.orientation)], dtype=np.float64)
    if not np.isfinite(out).all():
        raise ConversionError("pose has non-finite values")
    return out


def candidates_from_posearray(msg: PoseArray) -> FloatArray:
    """Perception's reflector candidates as (K, 3): strip centre x, y and the face normal's yaw (map).
    ConversionError on another frame or a non-finite pose."""
    if msg.header.frame_id != "map":
        raise ConversionError(f"frame {msg.header.frame_id!r}, expected 'map'")
    out = np.zeros((len(msg.poses), 3), dtype=np.float64)
    for k, p in enumerate(msg.poses):
        try:
            out[k] = pose_from_msg(p)
        except ConversionError:
            raise ConversionError(f"candidate {k} has non-finite values") from None
    return out


def stamp_key(stamp: Time) -> str:
    """The goal id the driver reports in /driver/status: '<sec>.<nanosec zero-padded to 9 digits>'."""
    return f"{int(stamp.sec)}.{int(stamp.nanosec):09d}"


def grid_from_map(msg: OccupancyGrid) -> tuple[GridSpec, np.ndarray]:
    """GridSpec and occupied cells (row = y) of a map whose origin is the map frame's origin."""
    info = msg.info
    if info.width == 0 or info.height == 0 or not math.isfinite(info.resolution) or info.resolution <= 0:
        raise ConversionError(f"map of size {info.width}x{info.height} at resolution {info.resolution}")
    if abs(info.origin.position.x) > 1e-6 or abs(info.origin.position.y) > 1e-6:
        raise ConversionError("map origin must be the map frame's origin (the field's lower-left corner)")
    data = np.asarray(msg.data, dtype=np.int16)
    if data.size != info.width * info.height:
        raise ConversionError(f"map data has {data.size} cells, not {info.width}x{info.height}")
    grid = GridSpec(info.width * info.resolution, info.height * info.resolution, info.resolution)
    occupied = (data.reshape(info.height, info.width) > 50) | (data.reshape(info.height, info.width) < 0)
    return grid, occupied


def objects_from_markers(msg: MarkerArray) -> list[RecognizedObject]:
    """Perception's recognized objects; ConversionError when a marker pair is unusable."""
    cubes = {m.id: m for m in msg.markers if m.ns == OBJECTS_NS and m.type == Marker.CUBE and m.action == Marker.ADD}
    texts = {m.id: m for m in msg.markers if m.ns == OBJECTS_INFO_NS and m.type == Marker.TEXT_VIEW_FACING}
    out = []
    for mid, cube in sorted(cubes.items()):
        if mid not in texts:
            raise ConversionError(f"object marker {mid} has no info marker")
        try:
            info = json.loads(texts[mid].text)
            oid = str(info["id"])
            target = np.array(info["target"], dtype=np.float64).reshape(3)
            holding = np.array(info["holding"], dtype=np.float64).reshape(3)
            size = (float(info["size"][0]), float(info["size"][1]))
            stamp = None if info.get("stamp") is None else float(info["stamp"])
        except (ValueError, KeyError, TypeError, IndexError) as exc:
            raise ConversionError(f"object marker {mid}: bad info JSON ({type(exc).__name__})") from None
        pose = pose_from_msg(cube.pose)
        if not (np.isfinite(target).all() and np.isfinite(holding).all() and all(map(math.isfinite, size))
                and (stamp is None or math.isfinite(stamp))):
            raise ConversionError(f"object {oid}: non-finite values")
        out.append(RecognizedObject(oid, pose, size, target, holding, stamp))
    return out


def json_msg(data: dict[str, Any]) -> String:
    return String(data=json.dumps(data, separators=(",", ":"), default=_jsonable))


def _jsonable(x: object) -> object:
    if isinstance(x, np.ndarray):
        return [round(float(v), 4) for v in x.ravel()]
    if isinstance(x, np.floating | np.integer):
        return x.item()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


def outline_marker(ns: str, mid: int, pose: FloatArray, size: tuple[float, float], stamp: Time, color: ColorRGBA,
                   width: float = 0.02, frame: str = "map") -> Marker:
    """A closed LINE_STRIP around an object's footprint (RViz)."""
    m = Marker()
    m.header.stamp = stamp
    m.header.frame_id = frame
    m.ns, m.id, m.type, m.action = ns, mid, Marker.LINE_STRIP, Marker.ADD
    m.pose.orientation.w = 1.0
    m.scale.x = width
    m.color = color
    corners = rect_corners(pose, np.array(size))
    m.points = [Point(x=float(c[0]), y=float(c[1]), z=0.02) for c in [*corners, corners[0]]]
    return m


def text_marker(ns: str, mid: int, text: str, x: float, y: float, stamp: Time, frame: str = "map") -> Marker:
    m = Marker()
    m.header.stamp = stamp
    m.header.frame_id = frame
    m.ns, m.id, m.type, m.action = ns, mid, Marker.TEXT_VIEW_FACING, Marker.ADD
    m.pose = pose_msg(x, y, 0.0, 0.5)
    m.scale.z = 0.12
    m.color = ColorRGBA(r=1.0, g=1.0, b=1.0, a=1.0)
    m.text = text
    return m


def delete_all(stamp: Time, frame: str = "map") -> Marker:
    m = Marker()
    m.header.stamp = stamp
    m.header.frame_id = frame
    m.action = Marker.DELETEALL
    return m


def marker_array(markers: list[Marker]) -> MarkerArray:
    return MarkerArray(markers=markers)
