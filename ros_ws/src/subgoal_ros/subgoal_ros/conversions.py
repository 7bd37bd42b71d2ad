"""The message codecs every node shares: stamps, yaw <-> quaternion, poses, the /map OccupancyGrid,
the /objects MarkerArray, /driver/status, markers.

The math is ROS-free in `subgoal_common` (`geometry.yaw_from_quaternion`, `occupancy`); this
module only moves it in and out of messages. Inbound codecs validate and raise `InputError`
(str(): one line; `kind`: a category for throttled warnings), never anything else.

/map rule (the one of the code base, pinned by test_conversions.py): data row-major from the
lower-left cell, row = y; a cell is occupied when its value is > 50 or unknown (-1)
(`subgoal_common.occupancy.OCCUPIED_ABOVE`); `info.origin` is the map-frame position of the
lower-left corner of cell (0, 0) and must be unrotated.

/objects contract (docs/interfaces.md): per object a CUBE (ns "objects", id = the object's index,
pose = centre, scale = size x height, text = its id), a TEXT_VIEW_FACING label (ns "objects_label",
same id, text = its id) and a transparent TEXT_VIEW_FACING (ns "objects_info", same id, text =
JSON with at least "id").
"""
from __future__ import annotations

import array
import json
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Pose, PoseStamped, Quaternion
from nav_msgs.msg import OccupancyGrid
from numpy.typing import NDArray
from std_msgs.msg import String
from subgoal_common.errors import InputError
from subgoal_common.geometry import quaternion_from_yaw, yaw_from_quaternion
from subgoal_common.occupancy import MapGrid, occupied_from_values
from subgoal_common.protocol import DriverStatus, driver_status_json, parse_driver_status
from visualization_msgs.msg import Marker, MarkerArray

MAP_FRAME = "map"
OBJECTS_NS = "objects"
OBJECTS_INFO_NS = "objects_info"
OBJECTS_LABEL_NS = "objects_label"
PLANAR_TOLERANCE = 1e-3  # |qx|, |qy| of a normalised quaternion above this: not a rotation about z
ORIGIN_YAW_TOLERANCE = 1e-6  # rad; a /map origin rotated more than this is refused
NS_PER_S = 1_000_000_000
Rgba = tuple[float, float, float, float]


# ---------------------------------------------------------------- time
def stamp_ns(t: Time) -> int:
    """builtin_interfaces/Time -> integer nanoseconds."""
    return int(t.sec) * NS_PER_S + int(t.nanosec)


def to_stamp(ns: int) -> Time:
    """Integer nanoseconds -> builtin_interfaces/Time."""
    return Time(sec=ns // NS_PER_S, nanosec=ns % NS_PER_S)


def set_stamp(t: Time, ns: int) -> None:
    """Write integer nanoseconds into an existing Time (messages published often are reused)."""
    t.sec, t.nanosec = ns // NS_PER_S, ns % NS_PER_S


def stamp_sec(t: Time) -> float:
    """builtin_interfaces/Time -> seconds."""
    return float(t.sec) + 1e-9 * float(t.nanosec)


def sec_to_stamp(t: float) -> Time:
    """Seconds -> builtin_interfaces/Time (nanoseconds rounded)."""
    sec = math.floor(t)
    nsec = round((t - sec) * 1e9)
    if nsec >= NS_PER_S:
        sec, nsec = sec + 1, nsec - NS_PER_S
    return Time(sec=int(sec), nanosec=int(nsec))


# ---------------------------------------------------------------- orientation and poses
def yaw_of(q: Quaternion) -> float:
    """Yaw of a geometry_msgs/Quaternion (normalised first; 0 for a zero quaternion)."""
    x, y, z, w = float(q.x), float(q.y), float(q.z), float(q.w)
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if norm > 0.0 and math.isfinite(norm):
        x, y, z, w = x / norm, y / norm, z / norm, w / norm
    return yaw_from_quaternion(x, y, z, w)


def planar_yaw(q: Quaternion) -> float:
    """Yaw of a rotation about z, or InputError (kind "orientation") saying why it is not one."""
    vals = (float(q.x), float(q.y), float(q.z), float(q.w))
    if not all(math.isfinite(v) for v in vals):
        raise InputError("non-finite orientation", "orientation")
    norm = math.sqrt(sum(v * v for v in vals))
    if norm < 1e-6:
        raise InputError("zero quaternion", "orientation")
    x, y, z, w = (v / norm for v in vals)
    if abs(x) > PLANAR_TOLERANCE or abs(y) > PLANAR_TOLERANCE:
        raise InputError(f"orientation ({q.x:g}, {q.y:g}, {q.z:g}, {q.w:g}) is not a rotation about z",
                         "orientation")
    return 2.0 * math.atan2(z, w)


def quaternion(yaw: float) -> Quaternion:
    """geometry_msgs/Quaternion of the rotation by `yaw` about z."""
    x, y, z, w = quaternion_from_yaw(float(yaw))
    return Quaternion(x=x, y=y, z=z, w=w)


def set_pose(msg: Pose, x: float, y: float, yaw: float, z: float | None = None) -> None:
    """Write a planar pose into an existing Pose (z kept unless given)."""
    msg.position.x, msg.position.y = float(x), float(y)
    if z is not None:
        msg.position.z = float(z)
    qx, qy, qz, qw = quaternion_from_yaw(float(yaw))
    msg.orientation.x, msg.orientation.y, msg.orientation.z, msg.orientation.w = qx, qy, qz, qw


def pose_msg(x: float, y: float, yaw: float, z: float = 0.0) -> Pose:
    """geometry_msgs/Pose of a planar pose at height z."""
    msg = Pose()
    set_pose(msg, x, y, yaw, z)
    return msg


def pose_stamped(x: float, y: float, yaw: float, ns: int, frame: str = MAP_FRAME) -> PoseStamped:
    """PoseStamped of a planar pose, stamped with integer nanoseconds."""
    msg = PoseStamped()
    msg.header.frame_id = frame
    set_stamp(msg.header.stamp, ns)
    set_pose(msg.pose, x, y, yaw)
    return msg


def planar_pose(msg: Pose) -> tuple[float, float, float]:
    """(x, y, yaw) of a Pose with a finite position and a rotation about z, or InputError."""
    p = msg.position
    if not (math.isfinite(p.x) and math.isfinite(p.y) and math.isfinite(p.z)):
        raise InputError(f"non-finite position ({p.x}, {p.y}, {p.z})", "position")
    return float(p.x), float(p.y), planar_yaw(msg.orientation)


# ---------------------------------------------------------------- /map
def map_from_msg(msg: OccupancyGrid) -> MapGrid:
    """The static map (the rule in the module docstring), or InputError (kind map_size / map_origin).

    The frame is the caller's to check (nodes differ in whether an empty frame_id is map)."""
    info = msg.info
    w, h, res = int(info.width), int(info.height), float(info.resolution)
    if not (math.isfinite(res) and res > 0.0) or w <= 0 or h <= 0:
        raise InputError(f"map with resolution {res} and size {w}x{h} ignored", "map_size")
    if len(msg.data) != w * h:
        raise InputError(f"map data has {len(msg.data)} cells, not {w}x{h}: ignored", "map_size")
    o = info.origin.position
    if not (math.isfinite(o.x) and math.isfinite(o.y)):
        raise InputError("map with a non-finite origin ignored", "map_origin")
    try:
        yaw = planar_yaw(info.origin.orientation)
    except InputError:
        yaw = math.inf
    if abs(yaw) > ORIGIN_YAW_TOLERANCE:
        raise InputError("map with a rotated origin ignored (only translations are supported)", "map_origin")
    return MapGrid(occupied_from_values(msg.data, h, w), res, (float(o.x), float(o.y)))


def grid_msg(values: NDArray[np.int8], resolution: float, ns: int, origin: tuple[float, float] = (0.0, 0.0),
             frame: str = MAP_FRAME) -> OccupancyGrid:
    """OccupancyGrid of (ny, nx) int8 values (rows = y, from the lower-left cell) at `origin`.

    Filled through array.array: one memory copy, no per-element check."""
    msg = OccupancyGrid()
    set_stamp(msg.header.stamp, ns)
    msg.header.frame_id = frame
    set_stamp(msg.info.map_load_time, ns)
    msg.info.resolution = float(resolution)
    msg.info.height, msg.info.width = int(values.shape[0]), int(values.shape[1])
    set_pose(msg.info.origin, origin[0], origin[1], 0.0, 0.0)
    data = array.array("b")
    data.frombytes(np.ascontiguousarray(values, dtype=np.int8).tobytes())
    msg.data = data
    return msg


# ---------------------------------------------------------------- /objects
@dataclass(frozen=True)
class ObjectMarker:
    """One object of /objects: its id, marker index, pose (x, y, yaw) in map, size (x, y), height
    and the objects_info JSON ({} when its TEXT marker is missing)."""

    id: str
    index: int
    pose: tuple[float, float, float]
    size: tuple[float, float]
    height: float = 0.0
    info: Mapping[str, Any] = field(default_factory=dict)


def objects_from_msg(msg: MarkerArray) -> tuple[list[ObjectMarker], list[str]]:
    """The objects of a /objects MarkerArray (by marker index) and one line per marker skipped."""
    cubes = {m.id: m for m in msg.markers if m.ns == OBJECTS_NS and m.type == Marker.CUBE and m.action == Marker.ADD}
    texts = {m.id: m for m in msg.markers if m.ns == OBJECTS_INFO_NS and m.type == Marker.TEXT_VIEW_FACING}
    out: list[ObjectMarker] = []
    problems: list[str] = []
    for mid in sorted(cubes):
        cube = cubes[mid]
        info: Any = {}
        if mid in texts:
            try:
                info = json.loads(texts[mid].text)
            except (ValueError, TypeError):
                problems.append(f"object marker {mid}: objects_info is not JSON")
                continue
            if not isinstance(info, dict):
                problems.append(f"object marker {mid}: objects_info is not a JSON object")
                continue
        oid = info.get("id") if isinstance(info.get("id"), str) and info.get("id") else (cube.text or str(mid))
        if cube.header.frame_id not in (MAP_FRAME, ""):
            problems.append(f"object {oid}: frame {cube.header.frame_id!r} is not {MAP_FRAME!r}")
            continue
        try:
            x, y, yaw = planar_pose(cube.pose)
        except InputError as exc:
            problems.append(f"object {oid}: invalid pose ({exc})")
            continue
        size = (float(cube.scale.x), float(cube.scale.y))
        if not all(math.isfinite(s) and s > 0.0 for s in size):
            problems.append(f"object {oid}: invalid size {size}")
            continue
        out.append(ObjectMarker(str(oid), int(mid), (x, y, yaw), size, float(cube.scale.z), info))
    return out, problems


def marker(ns: str, mid: int, mtype: int, pose: Pose, scale: tuple[float, float, float], rgba: Rgba,
           frame: str, stamp: Time, text: str = "") -> Marker:
    """A visualization_msgs/Marker (action ADD) with everything a node sets."""
    m = Marker()
    m.header.frame_id, m.header.stamp = frame, stamp
    m.ns, m.id, m.type, m.action = ns, int(mid), int(mtype), Marker.ADD
    m.pose = pose
    m.scale.x, m.scale.y, m.scale.z = (float(v) for v in scale)
    m.color.r, m.color.g, m.color.b, m.color.a = (float(v) for v in rgba)
    m.text = text
    return m


OBJECT_RGBA: Rgba = (0.2, 0.6, 1.0, 0.8)
LABEL_RGBA: Rgba = (1.0, 1.0, 1.0, 1.0)
INFO_RGBA: Rgba = (1.0, 1.0, 1.0, 0.0)  # fully transparent: no viewer draws the JSON over the objects


def objects_msg(objects: Iterable[ObjectMarker], frame: str, stamp: Time) -> MarkerArray:
    """/objects: per object the CUBE (centre at half its height), a TEXT_VIEW_FACING label above it (ns
    "objects_label", text = the id: what RViz and Foxglove draw) and the objects_info TEXT (the JSON)."""
    out = MarkerArray()
    for o in sorted(objects, key=lambda o: o.index):
        x, y, yaw = o.pose
        cube = marker(OBJECTS_NS, o.index, Marker.CUBE, pose_msg(x, y, yaw, o.height / 2.0),
                      (o.size[0], o.size[1], o.height), OBJECT_RGBA, frame, stamp, o.id)
        label = marker(OBJECTS_LABEL_NS, o.index, Marker.TEXT_VIEW_FACING, pose_msg(x, y, yaw, o.height + 0.1),
                       (0.0, 0.0, 0.15), LABEL_RGBA, frame, stamp, o.id)
        text = marker(OBJECTS_INFO_NS, o.index, Marker.TEXT_VIEW_FACING, pose_msg(x, y, yaw, o.height + 0.1),
                      (0.0, 0.0, 0.08), INFO_RGBA, frame, stamp, json.dumps(dict(o.info), separators=(",", ":")))
        out.markers.extend([cube, label, text])
    return out


# ---------------------------------------------------------------- /driver/status
def driver_status_from_msg(msg: String) -> DriverStatus:
    """/driver/status -> DriverStatus, or InputError (a ProtocolError, kind "protocol")."""
    return parse_driver_status(msg.data)


def driver_status_msg(goal: str, state: str, remaining_m: float, message: str) -> String:
    """/driver/status (`subgoal_common.protocol.driver_status_json`)."""
    return String(data=driver_status_json(goal, state, remaining_m, message))
