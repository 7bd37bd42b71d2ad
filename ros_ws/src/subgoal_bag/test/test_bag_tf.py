"""/tf and /tf_static derived from /odom and /robot_pose: the CDR codec against rosbags, and `check-tf`."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.qos import qos_profile_sensor_data
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from subgoal_bag.cli import main
from subgoal_bag.errors import BagError
from subgoal_bag.qos import qos_from_rclpy
from subgoal_bag.tf import (
    TF_QOS,
    TF_STATIC_QOS,
    TF_STATIC_TOPIC,
    TF_TOPIC,
    TF_TYPE,
    TfCodecError,
    TfFeed,
    read_pose,
    tf_message,
)
from subgoal_bag.tfcheck import check_bag_tf
from subgoal_bag.writer import BagWriter
from subgoal_common.frames import Transform, compose

STORE = get_typestore(Stores.ROS2_JAZZY)


def odom(ns: int, pose: tuple[float, float, float], frame: str = "odom") -> bytes:
    m = Odometry()
    m.header.frame_id, m.child_frame_id = frame, "base_link"
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(ns, 1_000_000_000)
    m.pose.pose.position.x, m.pose.pose.position.y = float(pose[0]), float(pose[1])
    m.pose.pose.orientation.z, m.pose.pose.orientation.w = math.sin(pose[2] / 2), math.cos(pose[2] / 2)
    m.pose.covariance[0] = 0.5
    return serialize_message(m)


def pose_stamped(ns: int, pose: tuple[float, float, float], frame: str = "map") -> bytes:
    m = PoseStamped()
    m.header.frame_id = frame
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(ns, 1_000_000_000)
    m.pose.position.x, m.pose.position.y = float(pose[0]), float(pose[1])
    m.pose.orientation.z, m.pose.orientation.w = math.sin(pose[2] / 2), math.cos(pose[2] / 2)
    return serialize_message(m)


@pytest.mark.parametrize("frame", ["", "o", "odom", "odom_frame_12"])  # every string padding
def test_reads_stamp_and_pose_like_rosbags(frame: str) -> None:
    data = odom(12_000_000_005, (1.5, -2.25, 0.6), frame)
    ref: Any = STORE.deserialize_cdr(data, "nav_msgs/msg/Odometry")
    stamp, (x, y, th) = read_pose(data, odometry=True)
    assert stamp == ref.header.stamp.sec * 10**9 + ref.header.stamp.nanosec
    assert (x, y, th) == pytest.approx((1.5, -2.25, 0.6))
    stamp, (x, y, th) = read_pose(pose_stamped(7, (0.1, 0.2, -3.0), frame), odometry=False)
    assert stamp == 7 and (x, y, th) == pytest.approx((0.1, 0.2, -3.0))
    with pytest.raises(TfCodecError):
        read_pose(data[:40], odometry=True)


def test_tf_message_is_what_rosbags_reads() -> None:
    tfs = [Transform.planar("map", "odom", 3_000_000_001, (1.0, -2.0, 0.3)),
           Transform("base_link", "camera_optical", 0, (0.0, 0.0, 0.17), (-0.5, 0.5, -0.5, 0.5))]
    msg: Any = STORE.deserialize_cdr(tf_message(tfs), TF_TYPE)
    assert [(t.header.frame_id, t.child_frame_id) for t in msg.transforms] == [("map", "odom"),
                                                                             ("base_link", "camera_optical")]
    assert (msg.transforms[0].header.stamp.sec, msg.transforms[0].header.stamp.nanosec) == (3, 1)
    assert msg.transforms[0].transform.translation.y == -2.0
    assert msg.transforms[1].transform.rotation.x == -0.5
    # and what rosbags writes for it byte for byte
    assert STORE.serialize_cdr(msg, TF_TYPE) == tf_message(tfs)


def test_static_topic_is_stored_latched_and_tf_reliable() -> None:
    assert TF_STATIC_QOS.durability.name == "TRANSIENT_LOCAL" and TF_STATIC_QOS.depth == 1
    assert TF_QOS.durability.name == "VOLATILE" and TF_QOS.reliability.name == "RELIABLE"


def write_run(bag: Path, localisation_error: float, seed: int = 3) -> None:
    """A bag as the recorder writes it: ground truth, drifting odometry, localisation, derived /tf."""
    rng = np.random.default_rng(seed)
    w = BagWriter(bag)
    sensor = qos_from_rclpy(qos_profile_sensor_data)
    c_truth = w.add_topic("/sim/robot_pose", "geometry_msgs/msg/PoseStamped", [sensor])
    c_odom = w.add_topic("/odom", "nav_msgs/msg/Odometry", [sensor])
    c_pose = w.add_topic("/robot_pose", "geometry_msgs/msg/PoseStamped", [sensor])
    c_tf = w.add_topic(TF_TOPIC, TF_TYPE, [TF_QOS])
    c_static = w.add_topic(TF_STATIC_TOPIC, TF_TYPE, [TF_STATIC_QOS])
    feed = TfFeed.create()
    w.write(c_static, 1, feed.static_message())
    drift = (0.0, 0.0, 0.0)
    for i in range(1, 1500):
        t = i * 20_000_000  # 50 Hz
        truth = (2.0 + math.cos(i / 200), 2.0 + math.sin(i / 200), i / 200 + math.pi / 2)
        drift = (drift[0] + 1e-4, drift[1] - 5e-5, drift[2] + 2e-5)
        odo = compose(drift, truth)  # odometry: the truth in a drifting frame
        loc = (truth[0] + localisation_error + rng.normal(0, 0.005), truth[1] + rng.normal(0, 0.005), truth[2])
        w.write(c_truth, t, pose_stamped(t, truth))
        for conn, topic, data in ((c_odom, "/odom", odom(t, odo)), (c_pose, "/robot_pose", pose_stamped(t, loc))):
            if topic == "/odom" and i % 7 == 0:
                continue  # a lost best-effort odometry sample: the lookup interpolates
            w.write(conn, t, data)
            out = feed.feed(topic, data)
            if out is not None:
                w.write(c_tf, t, out)
    w.close()


def test_check_tf_passes_an_accurate_localisation_and_fails_a_biased_one(tmp_path: Path,
                                                                           capsys: pytest.CaptureFixture[str]) -> None:
    write_run(tmp_path / "good", 0.0)
    good = check_bag_tf(tmp_path / "good")
    assert good.samples > 1400 and good.p95_m < 0.015 and good.map_odom > 1400
    with AnyReader([tmp_path / "good"]) as reader:
        static = [c for c in reader.connections if c.topic == TF_STATIC_TOPIC]
        ext: Any = static[0].ext  # rosbag2's connection extension (rosbag1's has no QoS)
        assert ext.offered_qos_profiles[0].durability.name == "TRANSIENT_LOCAL"
    write_run(tmp_path / "biased", 0.08)
    bad = check_bag_tf(tmp_path / "biased")
    assert 0.07 < bad.p95_m < 0.1
    assert main(["check-tf", str(tmp_path / "good")]) == 0
    assert main(["check-tf", str(tmp_path / "biased")]) == 1
    assert "ABOVE 5 cm" in capsys.readouterr().out
    assert main(["check-tf", str(tmp_path / "missing")]) == 2


def test_check_tf_names_a_bag_without_tf(tmp_path: Path) -> None:
    w = BagWriter(tmp_path / "bag")
    w.add_topic("/odom", "nav_msgs/msg/Odometry", [TF_QOS])
    w.close()
    with pytest.raises(BagError, match="no /tf"):
        check_bag_tf(tmp_path / "bag")
