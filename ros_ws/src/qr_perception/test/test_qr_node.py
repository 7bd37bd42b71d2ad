"""The perception node in this process, on a private rclpy Context, its callbacks fed directly.

Deterministic (no DDS timing): messages from a synthetic Scene go straight into the node's
callbacks (the same functions its subscriptions call); its state and outputs are checked.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
import rclpy
from qr_perception import conversions as conv
from qr_perception.geometry import Pose2D, angle_diff
from qr_perception.perception_node import PerceptionNode
from qr_perception.scenes import Scene, look_at_face
from qr_perception.synth import SynthObject
from qr_perception.timeline import PoseHistory
from rclpy.parameter import Parameter
from subgoal_common.errors import InputError
from subgoal_common.payload import Payload

A = SynthObject(Payload("A", 0, (0.4, 0.3), (2.0, 3.0, 1.0), (-0.45, 0.0, 0.0)), Pose2D(1.0, 1.2, 0.4))
B = SynthObject(Payload("B", 0, (0.3, 0.3), (0.5, 0.5, 0.0), (0.0, -0.4, 1.57)), Pose2D(2.0, 2.6, -0.3))


@pytest.fixture
def context(ros_domain: int) -> Iterator[Any]:
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    yield ctx
    ctx.try_shutdown()


def make_node(context: Any, **params: Any) -> PerceptionNode:
    overrides = [Parameter(k, value=v) for k, v in params.items()]
    return PerceptionNode(context=context, parameter_overrides=overrides)


@pytest.fixture
def node(context: Any) -> Iterator[PerceptionNode]:
    n = make_node(context)
    yield n
    n.destroy_node()


def feed(node: PerceptionNode, scene: Scene, robot: Pose2D, t: float, image: bool = True, **render: Any) -> None:
    node.on_pose(scene.pose(robot, t))
    node.on_scan(scene.scan(robot, t))
    if image:
        node.on_image(scene.image(robot, t, **render))


def start(node: PerceptionNode, scene: Scene) -> None:
    node.on_map(scene.map())
    node.on_camera_info(scene.camera_info(0.0))


def stats(node: PerceptionNode) -> dict[str, Any]:
    counters: dict[str, Any] = json.loads(node.stats.to_json())
    return counters


def test_one_face_recognizes_the_object_once_with_the_right_pose(node: PerceptionNode) -> None:
    scene = Scene([A, B])
    start(node, scene)
    robot = look_at_face(A, 0, 0.55, 10.0)
    for k in range(5):
        feed(node, scene, robot, 1.0 + 0.1 * k)
    assert list(node.objects.objects) == ["A"]
    obj = node.objects.objects["A"]
    assert math.hypot(obj.pose.x - A.pose.x, obj.pose.y - A.pose.y) < 0.02
    assert abs(angle_diff(obj.pose.yaw, A.pose.yaw)) < math.radians(2.0)
    assert obj.faces == {0} and obj.seen == 5
    s = stats(node)
    assert s["decoded"] == 5 and s["sightings_laser"] == 5 and s["frames"] == 5
    # the published contract
    markers = conv.objects_to_markers(node.objects.objects.values(), "map", conv.sec_to_stamp(0.0), 0.25)
    (view,) = conv.objects_from_markers(markers)
    assert view.id == "A" and view.size == (0.4, 0.3)
    assert set(view.info) == {"id", "target", "holding", "size", "faces", "seen", "stamp"}
    assert view.info["target"] == [2.0, 3.0, 1.0] and view.info["faces"] == [0]


def test_a_second_face_updates_and_does_not_duplicate(node: PerceptionNode) -> None:
    scene = Scene([A])
    start(node, scene)
    t = 1.0
    for face in (0, 1, 2, 3):
        robot = look_at_face(A, face, 0.5, -15.0)
        for _ in range(3):
            feed(node, scene, robot, t)
            t += 0.1
    assert list(node.objects.objects) == ["A"]
    obj = node.objects.objects["A"]
    assert obj.faces == {0, 1, 2, 3} and obj.seen == 12
    assert math.hypot(obj.pose.x - A.pose.x, obj.pose.y - A.pose.y) < 0.02
    assert abs(angle_diff(obj.pose.yaw, A.pose.yaw)) < math.radians(2.0)


def test_candidates_appear_then_go_when_identified(node: PerceptionNode) -> None:
    scene = Scene([A])
    start(node, scene)
    robot = look_at_face(A, 0, 0.6)
    for k in range(3):  # scans only: the camera sees nothing yet
        feed(node, scene, robot, 1.0 + 0.1 * k, image=False)
    cands = node.candidates.published()
    assert len(cands) >= 1
    near = min(cands, key=lambda c: math.hypot(c.x - robot.x, c.y - robot.y))
    fx, fy = A.pose.transform(0.2, 0.0)
    assert math.hypot(near.x - fx, near.y - fy) < 0.02
    feed(node, scene, robot, 1.5)
    assert "A" in node.objects.objects
    assert node.candidates.published() == []


def test_hostile_payloads_are_counted_and_the_node_goes_on(node: PerceptionNode) -> None:
    bad = SynthObject(
        A.payload,
        A.pose,
        codes={
            0: '{"v":1,"id":"A","face":0,"size":[0.4,0.3],"target":[9.0,3.0,1.0],"holding":[-0.45,0.0,0.0]}',
            1: "not json at all",
            2: '{"v":1,"id":"A","face":2,"size":[NaN,0.3],"target":[2.0,3.0,1.0],"holding":[0,0,0]}',
            3: '{"v":1,"id":"A","face":3,"size":[0.4,0.3],"target":[2.0,3.0,1.0],"holding":[0,0,0],"x":1}',
        },
    )
    scene = Scene([bad])
    start(node, scene)
    t = 1.0
    for face in range(4):
        feed(node, scene, look_at_face(bad, face, 0.5), t)
        t += 0.1
    assert node.objects.objects == {}
    rej = stats(node)["rejected"]
    assert rej == {"target": 1, "not_json": 1, "non_finite": 1, "unknown_keys": 1}
    # and a good code afterwards is still read
    scene.objects = [A]
    feed(node, scene, look_at_face(A, 0, 0.5), t)
    assert "A" in node.objects.objects


def test_a_code_contradicting_a_known_object_is_refused(node: PerceptionNode) -> None:
    liar = SynthObject(Payload("A", 0, (0.4, 0.3), (0.1, 0.1, 0.0), (-0.45, 0.0, 0.0)), A.pose)
    scene = Scene([A])
    start(node, scene)
    feed(node, scene, look_at_face(A, 0, 0.5), 1.0)
    scene.objects = [liar]
    feed(node, scene, look_at_face(A, 1, 0.5), 1.1)
    assert node.objects.objects["A"].payload.target == (2.0, 3.0, 1.0)
    assert stats(node)["rejected"] == {"conflict": 1}


def test_bad_scans_images_and_stamps_are_rejected_and_counted(node: PerceptionNode) -> None:
    scene = Scene([A])
    start(node, scene)
    robot = look_at_face(A, 0, 0.5)
    feed(node, scene, robot, 2.0)
    nan_scan = scene.scan(robot, 2.1)
    nan_scan.ranges = [math.nan] * len(nan_scan.ranges)
    node.on_scan(nan_scan)
    short = scene.scan(robot, 2.2)
    short.intensities = short.intensities[:10]
    node.on_scan(short)
    empty = scene.scan(robot, 2.3)
    empty.ranges, empty.intensities = [], []
    node.on_scan(empty)
    img = scene.image(robot, 2.4)
    img.encoding = "16UC1"
    node.on_image(img)
    small = conv.image_to_msg(np.zeros((240, 320, 3), np.uint8), conv.sec_to_stamp(2.5))
    node.on_image(small)
    trunc = scene.image(robot, 2.6)
    trunc.data = trunc.data[:1000]
    node.on_image(trunc)
    node.on_scan(scene.scan(robot, 1.0))  # older than the last scan
    node.on_image(scene.image(robot, 1.0))
    node.on_pose(scene.pose(robot, 1.0))
    s = stats(node)
    assert s["bad_scans"] == {"nan": 1, "size_mismatch": 1, "empty": 1}
    assert s["bad_images"] == {"encoding": 1, "size": 2}
    assert s["bad_stamps"] == {"scan": 1, "image": 1, "robot_pose": 1}
    assert s["decoded"] == 1 and s["frames"] == 1
    feed(node, scene, robot, 3.0)  # still working
    assert stats(node)["decoded"] == 2


def test_a_restarted_publisher_is_followed_after_ten_old_stamps(node: PerceptionNode) -> None:
    scene = Scene([A])
    start(node, scene)
    robot = look_at_face(A, 0, 0.5)
    feed(node, scene, robot, 100.0)
    for k in range(9):  # older stamps: refused, one by one
        node.on_pose(scene.pose(robot, 1.0 + 0.1 * k))
    assert stats(node)["bad_stamps"] == {"robot_pose": 9}
    node.on_pose(scene.pose(robot, 2.0))  # the tenth in a row: a new timeline
    node.on_scan(scene.scan(robot, 2.0))  # (the other topics' stamps were cleared too)
    node.on_image(scene.image(robot, 2.05))
    node.on_pose(scene.pose(robot, 2.1))
    s = stats(node)
    assert s["bad_stamps"] == {"robot_pose": 9} and s["frames"] == 2 and s["decoded"] == 2


def test_missing_inputs_are_counted_not_fatal(context: Any) -> None:
    node = make_node(context, pose_wait_s=0.0)  # no waiting for poses: judged on arrival
    scene = Scene([A])
    robot = look_at_face(A, 0, 0.5)
    node.on_image(scene.image(robot, 1.0))  # no camera_info yet
    node.on_camera_info(scene.camera_info(1.0))
    node.on_image(scene.image(robot, 1.1))  # no pose yet
    node.on_scan(scene.scan(robot, 1.1))
    node.on_pose(scene.pose(robot, 1.2))
    node.on_image(scene.image(robot, 1.2))  # no map yet
    s = stats(node)["dropped"]
    assert s == {"no_camera_info": 1, "image_no_pose": 1, "scan_no_pose": 1, "no_map": 1}
    bad_info = scene.camera_info(1.3)
    bad_info.k = [0.0] * 9
    node.on_camera_info(bad_info)
    bad_map = scene.map()
    bad_map.info.resolution = math.nan
    node.on_map(bad_map)
    bad_pose = scene.pose(robot, 1.4)
    bad_pose.pose.orientation.w = math.nan
    node.on_pose(bad_pose)
    other = scene.pose(robot, 1.5)
    other.header.frame_id = "odom"
    node.on_pose(other)
    s = stats(node)
    assert s["bad_inputs"] == {"camera_info": 1, "map": 1}
    assert s["bad_poses"] == {"non_finite": 1, "frame": 1}
    assert node.camera is not None  # the last good one stays


def test_sensors_wait_for_a_later_pose_and_use_the_interpolated_one(node: PerceptionNode) -> None:
    scene = Scene([A])
    start(node, scene)
    robot = look_at_face(A, 0, 0.55, 10.0)
    before = Pose2D(robot.x - 0.05, robot.y, robot.yaw - 0.1)
    after = Pose2D(robot.x + 0.05, robot.y, robot.yaw + 0.1)
    node.on_pose(scene.pose(before, 0.9))
    node.on_scan(scene.scan(robot, 1.0))  # as a driver that localises from this very scan:
    node.on_image(scene.image(robot, 1.0))  # the pose for t = 1.0 comes after the sensors
    assert node.objects.objects == {} and node.pending_frame is not None and len(node.pending_scans) == 1
    node.on_pose(scene.pose(after, 1.1))  # brackets t = 1.0: interpolated = robot
    assert node.pending_frame is None and not node.pending_scans
    obj = node.objects.objects["A"]
    assert math.hypot(obj.pose.x - A.pose.x, obj.pose.y - A.pose.y) < 0.02
    assert abs(angle_diff(obj.pose.yaw, A.pose.yaw)) < math.radians(2.0)
    assert stats(node)["dropped"] == {}


def test_a_newer_frame_supersedes_a_waiting_one_and_waiting_ends(context: Any) -> None:
    node = make_node(context, pose_wait_s=0.05)
    try:
        scene = Scene([A])
        start(node, scene)
        robot = look_at_face(A, 0, 0.5)
        node.on_pose(scene.pose(robot, 0.95))
        node.on_image(scene.image(robot, 1.0))
        node.on_image(scene.image(robot, 1.1))  # the first is still waiting for a pose: dropped
        assert stats(node)["dropped"] == {"superseded": 1}
        time.sleep(0.06)
        node.on_timer()  # waited long enough: nearest pose (0.15 s away > pose_max_dt): no pose
        assert node.pending_frame is None
        assert stats(node)["dropped"] == {"superseded": 1, "image_no_pose": 1}
    finally:
        node.destroy_node()


def test_a_crashing_callback_is_contained(node: PerceptionNode) -> None:
    guarded = node._guard("scan", node.on_scan)
    guarded(object())  # not a LaserScan at all
    assert stats(node)["bad_inputs"] == {"internal_scan": 1}


def test_frames_faster_than_the_rate_are_skipped(context: Any) -> None:
    node = make_node(context, image_rate_hz=5.0)
    try:
        scene = Scene([A])
        start(node, scene)
        robot = look_at_face(A, 0, 0.5)
        for k in range(10):
            feed(node, scene, robot, 1.0 + 0.05 * k)
        s = stats(node)
        assert s["frames"] == 3 and s["dropped"] == {"rate_limited": 7}
    finally:
        node.destroy_node()


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("sensing_radius", -1.0),
        ("sensing_radius", "far"),
        ("min_cluster_points", 2.5),
        ("qr_backend", "magic"),
        ("image_rate_hz", 0.0),
        ("code_size", math.nan),
        ("map_frame", " "),
    ],
)
def test_bad_parameters_raise_config_error(context: Any, name: str, value: Any) -> None:
    with pytest.raises(InputError, match=name):
        make_node(context, **{name: value})


def test_integer_for_a_float_parameter_is_accepted(context: Any) -> None:
    node = make_node(context, sensing_radius=1)
    assert node.cfg.sensing_radius == 1.0 and isinstance(node.cfg.sensing_radius, float)
    node.destroy_node()


def test_pose_history_interpolates_and_limits() -> None:
    h = PoseHistory(keep_s=1.0, max_dt=0.1)
    assert h.at(0.0) is None
    h.add(0.0, Pose2D(0.0, 0.0, 3.1))
    h.add(0.1, Pose2D(1.0, 0.0, -3.1))
    mid = h.at(0.05)
    assert mid is not None and mid.x == pytest.approx(0.5) and abs(angle_diff(mid.yaw, math.pi)) < 1e-9
    assert h.at(0.18) == Pose2D(1.0, 0.0, -3.1)  # nearest, within max_dt
    assert h.at(0.25) is None
    h.add(0.6, Pose2D(2.0, 0.0, 0.0))  # 0.5 s gap: too long to interpolate
    assert h.at(0.35) is None
    h.add(1.0, Pose2D(3.0, 0.0, 0.0))  # 0.4 s: interpolated
    assert h.at(0.8) == Pose2D(2.5, 0.0, 0.0)
    h.add(2.0, Pose2D(3.0, 0.0, 0.0))  # old poses pruned
    assert h.stamps == [1.0, 2.0]
