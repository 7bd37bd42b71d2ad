"""ROS messages -> the plain records of `subgoal_evaluation.summary` (the same code for live and bag messages).

The functions only read message attributes (no ROS import here), so they take rclpy message
objects from a live subscription as well as ones deserialized from a bag. `WATCHED` lists the
topics the evaluation reads, their types and QoS kind (docs/interfaces.md).
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any

from subgoal_common.geometry import yaw_from_quaternion

from .summary import DistanceRecord, JsonRecord, ObjectsRecord, OutlineRecord, Point, Pose, PoseRecord, RunRecords

MARKER_CUBE, MARKER_LINE_STRIP, MARKER_LINE_LIST = 1, 4, 5
MARKER_DELETE, MARKER_DELETEALL = 2, 3
SIM_OBJECTS_NS = "sim_objects"
OBJECTS_NS = "objects"
INTERMEDIATE_NS = "intermediate_goal"
RUN_INFO_TOPIC = "/demo/run"
"""Latched std_msgs/String the runner publishes (JSON: scenario mapping, options), so a bag of
the run says which scenario it was."""


@dataclass(frozen=True)
class Watched:
    """A topic the evaluation reads: its type, QoS kind ("latched", "reliable", "latched_events")
    and the `RunRecords` list its messages go to."""

    topic: str
    msgtype: str
    qos: str
    field: str


WATCHED: tuple[Watched, ...] = (
    Watched("/sim/robot_pose", "geometry_msgs/msg/PoseStamped", "reliable", "robot"),
    Watched("/robot_pose", "geometry_msgs/msg/PoseStamped", "reliable", "localized"),
    Watched("/sim/objects", "visualization_msgs/msg/MarkerArray", "latched", "sim_objects"),
    Watched("/objects", "visualization_msgs/msg/MarkerArray", "latched", "recognized"),
    # transient local as the executive publishes it: a watcher that matched late still gets the first events
    Watched("/executive/events", "std_msgs/msg/String", "latched_events", "events"),
    Watched("/executive/state", "std_msgs/msg/String", "latched", "executive"),
    Watched("/exploration/state", "std_msgs/msg/String", "latched", "exploration"),
    Watched("/exploration/events", "std_msgs/msg/String", "latched_events", "exploration_events"),
    Watched("/executive/markers", "visualization_msgs/msg/MarkerArray", "latched", "intermediate"),
    Watched("/sim/odometer", "std_msgs/msg/Float64", "latched", "odometer"),
)


def stamp_s(stamp: Any) -> float:
    """builtin_interfaces/Time -> seconds."""
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def yaw(q: Any) -> float:
    """Yaw (rad) of a geometry_msgs/Quaternion (read by attribute: a rosbags or an rclpy message)."""
    return yaw_from_quaternion(float(q.x), float(q.y), float(q.z), float(q.w))


def pose2d(pose: Any) -> Pose:
    """geometry_msgs/Pose -> (x, y, yaw)."""
    return (float(pose.position.x), float(pose.position.y), yaw(pose.orientation))


def pose_record(msg: Any, received: float) -> PoseRecord:
    """PoseStamped -> PoseRecord at its header stamp (the receive time if the stamp is zero)."""
    t = stamp_s(msg.header.stamp)
    return PoseRecord(t if t > 0.0 else received, pose2d(msg.pose))


def _marker_time(msg: Any, received: float) -> float:
    stamps = [stamp_s(m.header.stamp) for m in msg.markers]
    t = max(stamps, default=0.0)
    return t if t > 0.0 else received


def objects_record(msg: Any, received: float, ns: str) -> ObjectsRecord:
    """A MarkerArray of objects (one CUBE per object in namespace `ns`, `text` = object id)."""
    poses: dict[str, Pose] = {}
    sizes: dict[str, Point] = {}
    for m in msg.markers:
        if m.ns != ns or m.type != MARKER_CUBE or m.action in (MARKER_DELETE, MARKER_DELETEALL):
            continue
        oid = str(m.text) or f"{ns}{m.id}"
        poses[oid] = pose2d(m.pose)
        sizes[oid] = (float(m.scale.x), float(m.scale.y))
    return ObjectsRecord(_marker_time(msg, received), poses, sizes)


def outline_record(msg: Any, received: float, ns: str = INTERMEDIATE_NS) -> OutlineRecord:
    """The outlines drawn in namespace `ns` of a MarkerArray (CUBEs as rectangles, line strips
    and lists as polygons); a DELETEALL clears what came before it in the array."""
    outlines: list[tuple[str, tuple[Point, ...]]] = []
    for m in msg.markers:
        if m.action == MARKER_DELETEALL:
            outlines.clear()
            continue
        if m.ns != ns or m.action == MARKER_DELETE:
            continue
        label = str(m.text)  # the executive's outlines carry no text: unlabelled
        if m.type == MARKER_CUBE:
            x, y, th = pose2d(m.pose)
            hx, hy = 0.5 * float(m.scale.x), 0.5 * float(m.scale.y)
            c, s = math.cos(th), math.sin(th)
            pts = tuple((x + c * u - s * v, y + s * u + c * v) for u, v in ((-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy)))
            outlines.append((label, pts))
        elif m.type in (MARKER_LINE_STRIP, MARKER_LINE_LIST) and m.points:
            x0, y0, th = pose2d(m.pose)
            c, s = math.cos(th), math.sin(th)
            pts = tuple((x0 + c * p.x - s * p.y, y0 + s * p.x + c * p.y) for p in m.points)
            outlines.append((label, pts))
    return OutlineRecord(_marker_time(msg, received), tuple(outlines))


def json_record(msg: Any, received: float) -> JsonRecord | None:
    """std_msgs/String holding a JSON object -> JsonRecord (None if it is not one)."""
    try:
        data = json.loads(msg.data)
    except (TypeError, ValueError):
        return None
    return JsonRecord(received, data) if isinstance(data, dict) else None


def add_message(records: RunRecords, field: str, msg: Any, received: float) -> bool:
    """Convert `msg` for the `RunRecords` list `field` and append it; False if it was unusable."""
    rec: Any
    if field in ("robot", "localized"):
        rec = pose_record(msg, received)
    elif field == "sim_objects":
        rec = objects_record(msg, received, SIM_OBJECTS_NS)
    elif field == "recognized":
        rec = objects_record(msg, received, OBJECTS_NS)
    elif field == "intermediate":
        rec = outline_record(msg, received)
    elif field == "odometer":
        metres = float(msg.data)
        rec = DistanceRecord(received, metres) if math.isfinite(metres) and metres >= 0.0 else None
    else:
        rec = json_record(msg, received)
    if rec is None:
        return False
    getattr(records, field).append(rec)
    return True
