"""/tf and /tf_static as serialized (CDR) `tf2_msgs/msg/TFMessage`, derived from /odom and /robot_pose.

`tf2_msgs` is not in the PyPI wheels we run on, so no rclpy node can publish it here; but rosbags'
Jazzy type store knows the type, so a bag can carry it and every reader (rosbags, mcap-ros2-support,
Foxglove) decodes it. `TfFeed` takes the raw bytes the recorder (or the Foxglove bridge) already
receives on /odom and /robot_pose and returns the TFMessage bytes for the transforms
`subgoal_common.frames.TfBuilder` makes of them.

Why a hand-written codec for these three fixed layouts: the recorder's callback thread is its
bottleneck (under load it runs many seconds behind), and it gets ~200 odometry and ~200 pose
messages per wall second at 4x real time. Reading the header and pose prefix and writing a
TFMessage with `struct` takes about 4 and 6 microseconds; rosbags' generic (de)serializer about
40 and 35, rclpy's deserializer about 220 for an Odometry (its 2 x 36 covariances become numpy
arrays) (`benchmarks/bench_tf.py`). The tests check both directions against rosbags.
"""
from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from subgoal_common.frames import Pose2D, TfBuilder, Transform, static_transforms

from .errors import BagError

TF_TOPIC = "/tf"
TF_STATIC_TOPIC = "/tf_static"
TF_TYPE = "tf2_msgs/msg/TFMessage"
ODOM_TOPIC = "/odom"  # nav_msgs/msg/Odometry from the simulator: odom -> base_link
LOCALISED_TOPIC = "/robot_pose"  # geometry_msgs/msg/PoseStamped from the driver: map -> odom

_INFINITE = QosTime(9223372036, 854775807)
_ZERO = QosTime(0, 0)
# what tf2_ros' broadcasters offer (and so what rosbag2 stores for them): /tf reliable volatile
# depth 100, /tf_static reliable transient local depth 1 ("latched")
TF_QOS = Qos(QosHistory.KEEP_LAST, 100, QosReliability.RELIABLE, QosDurability.VOLATILE, _INFINITE, _INFINITE,
             QosLiveliness.AUTOMATIC, _INFINITE, False)
TF_STATIC_QOS = Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL, _INFINITE,
                    _INFINITE, QosLiveliness.AUTOMATIC, _INFINITE, False)


class TfCodecError(BagError):
    """A message too short or malformed for its type."""


def _align(offset: int, n: int) -> int:
    """CDR aligns relative to the payload after the 4-byte encapsulation header."""
    rel = offset - 4
    return offset + (-rel % n)


def _string_end(data: bytes, offset: int) -> int:
    offset = _align(offset, 4)
    length: int
    (length,) = struct.unpack_from("<I", data, offset)
    return offset + 4 + length


def _check_le(data: bytes) -> None:
    if len(data) < 4 or data[1] != 0x01:  # CDR_LE (0x0001) or PL_CDR_LE (0x0003): little-endian
        raise TfCodecError("not little-endian CDR")


def read_pose(data: bytes, odometry: bool) -> tuple[int, Pose2D]:
    """(stamp in ns, planar pose) of a serialized PoseStamped, or of an Odometry (`odometry`: pose.pose)."""
    try:
        _check_le(data)
        sec, nsec = struct.unpack_from("<iI", data, 4)
        offset = _string_end(data, 12)  # header.frame_id
        if odometry:
            offset = _string_end(data, offset)  # child_frame_id
        offset = _align(offset, 8)
        x, y, _z, qx, qy, qz, qw = struct.unpack_from("<7d", data, offset)
    except struct.error:
        raise TfCodecError(f"{'Odometry' if odometry else 'PoseStamped'} too short ({len(data)} bytes)") from None
    yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    return sec * 1_000_000_000 + nsec, (x, y, yaw)


def _put_string(out: bytearray, text: str) -> None:
    raw = text.encode() + b"\0"
    out += b"\0" * (-(len(out) - 4) % 4)
    out += struct.pack("<I", len(raw)) + raw


def tf_message(transforms: Sequence[Transform]) -> bytes:
    """A serialized `tf2_msgs/msg/TFMessage` (CDR little-endian)."""
    out = bytearray(b"\x00\x01\x00\x00")
    out += struct.pack("<I", len(transforms))
    for tf in transforms:
        sec, nsec = divmod(int(tf.stamp_ns), 1_000_000_000)
        out += b"\0" * (-(len(out) - 4) % 4)
        out += struct.pack("<iI", sec, nsec)
        _put_string(out, tf.parent)
        _put_string(out, tf.child)
        out += b"\0" * (-(len(out) - 4) % 8)
        out += struct.pack("<7d", *tf.translation, *tf.rotation)
    return bytes(out)


@dataclass
class TfFeed:
    """Raw /odom and /robot_pose bytes in, TFMessage bytes out (None when nothing new is known yet)."""

    builder: TfBuilder
    odom_topic: str = ODOM_TOPIC
    localised_topic: str = LOCALISED_TOPIC

    @classmethod
    def create(cls) -> TfFeed:
        return cls(TfBuilder())

    @property
    def sources(self) -> tuple[str, str]:
        return (self.odom_topic, self.localised_topic)

    def feed(self, topic: str, data: bytes) -> bytes | None:
        """The /tf message for one source message; TfCodecError for a malformed one."""
        if topic == self.odom_topic:
            stamp, pose = read_pose(data, odometry=True)
            tfs = self.builder.on_odom(stamp, pose)
        elif topic == self.localised_topic:
            stamp, pose = read_pose(data, odometry=False)
            tfs = self.builder.on_localised(stamp, pose)
        else:
            return None
        return tf_message(tfs) if tfs else None

    @staticmethod
    def static_message(stamp_ns: int = 0) -> bytes:
        """The /tf_static message: the sensor mounts."""
        return tf_message(static_transforms(stamp_ns))
