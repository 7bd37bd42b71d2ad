"""Every conversion between ROS messages and this package's plain types, in both directions.

Inbound conversions validate: they raise InputError (reason = a short category) for messages
that cannot be used, and never anything else for any field values a message can carry.
Outbound: the /objects MarkerArray (the contract in docs/interfaces.md), the candidates
PoseArray, the stats String; plus the messages the tests and benchmarks feed the node.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseArray, PoseStamped
from nav_msgs.msg import OccupancyGrid
from numpy.typing import NDArray
from sensor_msgs.msg import CameraInfo, CompressedImage, Image, LaserScan
from std_msgs.msg import String
from subgoal_common.geometry import yaw_from_quaternion
from subgoal_common.payload import FieldBounds
from subgoal_ros import conversions as rc
from subgoal_ros.conversions import ObjectMarker
from subgoal_ros.conversions import sec_to_stamp as sec_to_stamp
from subgoal_ros.conversions import stamp_sec as stamp_sec
from subgoal_ros.errors import InputError as InputError
from visualization_msgs.msg import MarkerArray

from .geometry import Pose2D
from .reflectors import MAX_SCAN_POINTS, Scan
from .tracker import Candidate, TrackedObject

FloatArray = NDArray[np.float64]
UInt8Array = NDArray[np.uint8]
ENCODINGS = {"rgb8": 3, "bgr8": 3, "mono8": 1}
MAX_IMAGE_SIDE = 8192


# ---------------------------------------------------------------- inbound


def scan_from_msg(msg: LaserScan) -> Scan:
    """The scan's arrays (float64); shape/NaN checks are reflectors.validate_scan's job."""
    if len(msg.ranges) > MAX_SCAN_POINTS or len(msg.intensities) > MAX_SCAN_POINTS:
        raise InputError(f"scan has {len(msg.ranges)} ranges, more than {MAX_SCAN_POINTS}", "size_mismatch")
    return Scan(
        angle_min=float(msg.angle_min),
        angle_max=float(msg.angle_max),
        angle_increment=float(msg.angle_increment),
        range_min=float(msg.range_min),
        range_max=float(msg.range_max),
        ranges=np.asarray(msg.ranges, dtype=np.float64),
        intensities=np.asarray(msg.intensities, dtype=np.float64),
    )


@dataclass(frozen=True)
class CameraModel:
    k: FloatArray
    dist: FloatArray
    width: int
    height: int
    frame_id: str


def camera_from_msg(msg: CameraInfo) -> CameraModel:
    k = np.asarray(msg.k, dtype=np.float64).reshape(3, 3) if len(msg.k) == 9 else None
    if k is None or not np.isfinite(k).all():
        raise InputError("camera_info K is not 9 finite numbers", "camera_info")
    if not (
        k[0, 0] > 0.0 and k[1, 1] > 0.0 and k[2, 2] == 1.0 and k[1, 0] == 0.0 and k[2, 0] == 0.0 and k[2, 1] == 0.0
    ):
        raise InputError("camera_info K is not a pinhole matrix with positive focal lengths", "camera_info")
    if not (0 < msg.width <= MAX_IMAGE_SIDE and 0 < msg.height <= MAX_IMAGE_SIDE):
        raise InputError(f"camera_info size {msg.width}x{msg.height} out of range", "camera_info")
    d = np.asarray(msg.d, dtype=np.float64)
    if len(d) > 14 or not np.isfinite(d).all():
        raise InputError("camera_info D is not finite", "camera_info")
    if np.any(d != 0.0) and msg.distortion_model not in ("plumb_bob", "rational_polynomial"):
        raise InputError(f"distortion model {msg.distortion_model[:32]!r} unsupported", "camera_info")
    if len(d) not in (0, 4, 5, 8, 12, 14):
        raise InputError(f"camera_info has {len(d)} distortion coefficients", "camera_info")
    return CameraModel(k, d, int(msg.width), int(msg.height), str(msg.header.frame_id))


def image_to_gray(msg: Image, expected: tuple[int, int] | None = None) -> UInt8Array:
    """The image as 2-D uint8 grayscale; expected = (width, height) from camera_info."""
    enc = str(msg.encoding)
    channels = ENCODINGS.get(enc)
    if channels is None:
        raise InputError(f"unsupported encoding {enc[:32]!r} (expected rgb8, bgr8 or mono8)", "encoding")
    w, h, step = int(msg.width), int(msg.height), int(msg.step)
    if not (0 < w <= MAX_IMAGE_SIDE and 0 < h <= MAX_IMAGE_SIDE):
        raise InputError(f"image size {w}x{h} out of range", "size")
    if expected is not None and (w, h) != expected:
        raise InputError(f"image is {w}x{h}, camera_info says {expected[0]}x{expected[1]}", "size")
    if step < w * channels or step > 4 * w * channels:
        raise InputError(f"image step {step} does not fit width {w} x {channels} channel(s)", "size")
    data = msg.data
    if len(data) != step * h:
        raise InputError(f"image data is {len(data)} bytes, expected {step * h}", "size")
    buf = np.frombuffer(data, dtype=np.uint8).reshape(h, step)[:, : w * channels]
    if channels == 1:
        return np.ascontiguousarray(buf)
    img = np.ascontiguousarray(buf).reshape(h, w, 3)
    code = cv2.COLOR_RGB2GRAY if enc == "rgb8" else cv2.COLOR_BGR2GRAY
    gray: UInt8Array = np.asarray(cv2.cvtColor(img, code), np.uint8)
    return gray


def compressed_to_gray(msg: CompressedImage, expected: tuple[int, int] | None = None) -> UInt8Array:
    """A CompressedImage (PNG or JPEG, as image_transport and `subgoal-bag record --compress-images`
    store camera frames) as 2-D uint8 grayscale. Decoded to colour first and converted with the
    same cvtColor as `image_to_gray`, so a PNG of a frame gives exactly that frame's gray image."""
    fmt = str(msg.format)
    original = fmt.split(";", 1)[0].strip()
    if original and original not in ENCODINGS:
        raise InputError(f"unsupported encoding {original[:32]!r} in format {fmt[:48]!r} "
                         "(expected rgb8, bgr8 or mono8)", "encoding")
    buf = np.frombuffer(bytes(msg.data), dtype=np.uint8)
    if buf.size == 0 or buf.size > MAX_IMAGE_SIDE * MAX_IMAGE_SIDE * 3:
        raise InputError(f"compressed image of {buf.size} bytes", "size")
    img = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
    if img is None:
        raise InputError(f"compressed image ({fmt[:48]!r}, {buf.size} bytes) does not decode", "decode")
    if img.dtype != np.uint8 or img.ndim not in (2, 3) or (img.ndim == 3 and img.shape[2] != 3):
        raise InputError(f"compressed image decodes to {img.dtype} {img.shape}, not 8-bit gray or colour",
                         "encoding")
    h, w = img.shape[:2]
    if expected is not None and (w, h) != expected:
        raise InputError(f"image is {w}x{h}, camera_info says {expected[0]}x{expected[1]}", "size")
    if img.ndim == 2:
        return np.ascontiguousarray(img)
    # OpenCV decodes colour as BGR whatever the original order was
    gray: UInt8Array = np.asarray(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY), np.uint8)
    return gray


def pose_from_msg(msg: PoseStamped) -> Pose2D:
    p, q = msg.pose.position, msg.pose.orientation
    vals = (p.x, p.y, p.z, q.x, q.y, q.z, q.w)
    if not all(math.isfinite(v) for v in vals):
        raise InputError("pose has non-finite values", "non_finite")
    if abs(p.x) > 1e6 or abs(p.y) > 1e6:
        raise InputError("pose is absurdly far from the origin", "range")
    norm = math.sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w)
    if norm < 1e-6:
        raise InputError("pose orientation is a zero quaternion", "quaternion")
    return Pose2D(float(p.x), float(p.y), yaw_from_quaternion(q.x / norm, q.y / norm, q.z / norm, q.w / norm))


def bounds_from_map(msg: OccupancyGrid) -> FieldBounds:
    """The field a target must lie in: [0, origin + extent] along x and y (map frame)."""
    if not (0 < msg.info.width <= 100_000 and 0 < msg.info.height <= 100_000):
        raise InputError(f"map is {msg.info.width}x{msg.info.height} cells with {len(msg.data)} values", "map")
    try:
        grid = rc.map_from_msg(msg)
    except InputError as exc:
        raise InputError(str(exc), "map") from None
    width, height = grid.origin[0] + grid.width, grid.origin[1] + grid.height
    if not (0.0 < width <= 1e4 and 0.0 < height <= 1e4):
        raise InputError(f"map extent {width:.3g} x {height:.3g} m does not contain a field at the origin", "map")
    return FieldBounds(width, height)


# ---------------------------------------------------------------- outbound


def object_info(obj: TrackedObject) -> dict[str, Any]:
    """The JSON of an object's TEXT_VIEW_FACING marker: exactly the contract's keys."""
    p = obj.payload
    return {
        "id": p.id,
        "target": list(p.target),
        "holding": list(p.holding),
        "size": list(p.size),
        "faces": sorted(obj.faces),
        "seen": obj.seen,
        "stamp": round(obj.pose_stamp, 6),
    }


def objects_to_markers(objects: Iterable[TrackedObject], frame_id: str, stamp: Time, height: float) -> MarkerArray:
    """The /objects contract (`subgoal_ros.conversions.objects_msg`): per object a CUBE, its label and
    the objects_info payload, whose JSON is {"id","target","holding","size","faces","seen","stamp"}: the
    contract the driver, explorer and executive read. The payload is fully transparent (alpha 0), so
    no viewer draws JSON over the objects; the shipped RViz and Foxglove views leave its namespace out."""
    return rc.objects_msg([ObjectMarker(o.payload.id, o.index, (o.pose.x, o.pose.y, o.pose.yaw),
                                        (float(o.payload.size[0]), float(o.payload.size[1])), height, object_info(o))
                           for o in objects], frame_id, stamp)


def candidates_to_pose_array(cands: Sequence[Candidate], frame_id: str, stamp: Time) -> PoseArray:
    """Each candidate: position = reflector centre (z 0), orientation = estimated outward face normal."""
    msg = PoseArray()
    msg.header.frame_id, msg.header.stamp = frame_id, stamp
    msg.poses = [rc.pose_msg(c.x, c.y, c.normal_yaw) for c in cands]
    return msg


def stats_to_msg(text: str) -> String:
    return String(data=text)


# ------------------------------------------- the other direction (tests, tools, consumers)


@dataclass(frozen=True)
class ObjectView:
    """One object as read back from /objects."""

    id: str
    pose: Pose2D
    size: tuple[float, float]
    info: dict[str, Any]


def objects_from_markers(msg: MarkerArray) -> list[ObjectView]:
    views, _problems = rc.objects_from_msg(msg)
    return [ObjectView(v.id, Pose2D(*v.pose), v.size, dict(v.info)) for v in views]


def scan_to_msg(
    angle_min: float,
    angle_increment: float,
    ranges: FloatArray,
    intensities: FloatArray,
    stamp: Time,
    frame_id: str = "laser",
    range_min: float = 0.05,
    range_max: float = 10.0,
) -> LaserScan:
    msg = LaserScan()
    msg.header.frame_id, msg.header.stamp = frame_id, stamp
    msg.angle_min = float(angle_min)
    msg.angle_increment = float(angle_increment)
    msg.angle_max = float(angle_min + angle_increment * (len(ranges) - 1))
    msg.range_min, msg.range_max = float(range_min), float(range_max)
    msg.ranges = [float(r) for r in ranges]
    msg.intensities = [float(i) for i in intensities]
    return msg


def image_to_msg(rgb: UInt8Array, stamp: Time, frame_id: str = "camera_optical", encoding: str = "rgb8") -> Image:
    msg = Image()
    msg.header.frame_id, msg.header.stamp = frame_id, stamp
    msg.height, msg.width = int(rgb.shape[0]), int(rgb.shape[1])
    msg.encoding = encoding
    channels = 1 if rgb.ndim == 2 else int(rgb.shape[2])
    msg.step = msg.width * channels
    msg.data = np.ascontiguousarray(rgb).tobytes()
    return msg


def camera_info_msg(
    k: FloatArray, width: int, height: int, stamp: Time, frame_id: str = "camera_optical"
) -> CameraInfo:
    msg = CameraInfo()
    msg.header.frame_id, msg.header.stamp = frame_id, stamp
    msg.width, msg.height = int(width), int(height)
    msg.distortion_model = "plumb_bob"
    msg.d = [0.0] * 5
    msg.k = [float(v) for v in np.asarray(k).reshape(9)]
    msg.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    msg.p = [
        float(k[0][0]),
        0.0,
        float(k[0][2]),
        0.0,
        0.0,
        float(k[1][1]),
        float(k[1][2]),
        0.0,
        0.0,
        0.0,
        1.0,
        0.0,
    ]
    return msg


def pose_to_msg(pose: Pose2D, stamp: Time, frame_id: str = "map") -> PoseStamped:
    msg = PoseStamped()
    msg.header.frame_id, msg.header.stamp = frame_id, stamp
    msg.pose = rc.pose_msg(pose.x, pose.y, pose.yaw)
    return msg


def map_msg(width_m: float, height_m: float, resolution: float, stamp: Time, frame_id: str = "map") -> OccupancyGrid:
    msg = OccupancyGrid()
    msg.header.frame_id, msg.header.stamp = frame_id, stamp
    msg.info.resolution = float(resolution)
    msg.info.width, msg.info.height = round(width_m / resolution), round(height_m / resolution)
    msg.info.origin.orientation.w = 1.0
    msg.data = [0] * (msg.info.width * msg.info.height)
    return msg
