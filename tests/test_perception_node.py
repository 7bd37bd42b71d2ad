"""The real `perception` process, fed synthetic sensor topics by a probe node (no simulator).

The probe publishes what the simulator and the driver would (/map, /camera/camera_info,
/robot_pose, /scan, /camera/image_raw, rendered by qr_perception.scenes from known boxes) and
watches /objects, /perception/candidates and /perception/stats.
"""

from __future__ import annotations

import json
import math
import signal
import time
from typing import Any

import numpy as np
import pytest
from geometry_msgs.msg import PoseArray, PoseStamped
from nav_msgs.msg import OccupancyGrid
from qr_perception import conversions as conv
from qr_perception.geometry import Pose2D, angle_diff
from qr_perception.scenes import Scene, look_at_face
from qr_perception.synth import SynthObject
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, CompressedImage, Image, LaserScan
from std_msgs.msg import String
from subgoal_common.payload import Payload
from visualization_msgs.msg import MarkerArray

pytestmark = [pytest.mark.node, pytest.mark.topic]

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)

A = SynthObject(Payload("A", 0, (0.4, 0.3), (2.0, 3.0, 1.0), (-0.45, 0.0, 0.0)), Pose2D(1.0, 1.2, 0.4))
B = SynthObject(Payload("B", 0, (0.3, 0.3), (0.5, 0.5, 0.0), (0.0, -0.4, 1.57)), Pose2D(2.0, 2.6, -0.3))


class Feeder:
    """Publishers on the probe node for every input of the perception node."""

    def __init__(self, probe: Any, scene: Scene, compressed: bool = False) -> None:
        n = probe.node
        self.probe, self.scene, self.compressed = probe, scene, compressed
        self.map = n.create_publisher(OccupancyGrid, "/map", LATCHED)
        self.info = n.create_publisher(CameraInfo, "/camera/camera_info", qos_profile_sensor_data)
        self.pose = n.create_publisher(PoseStamped, "/robot_pose", RELIABLE)
        self.scan = n.create_publisher(LaserScan, "/scan", qos_profile_sensor_data)
        self.image = n.create_publisher(Image, "/camera/image_raw", qos_profile_sensor_data)
        # frames as PNG, as a bag recorded with --compress-images png replays them
        self.png = n.create_publisher(CompressedImage, "/camera/image_raw/compressed", qos_profile_sensor_data)
        self.t = 1000.0
        probe.subscribe("/objects", MarkerArray, LATCHED)
        probe.subscribe("/perception/stats", String, LATCHED)
        probe.subscribe("/perception/candidates", PoseArray, RELIABLE)

    def wait_connected(self, timeout: float = 30.0) -> None:
        pubs = [self.map, self.info, self.pose, self.scan, self.image, self.png]
        self.probe.wait_for(
            lambda: all(p.get_subscription_count() > 0 for p in pubs), timeout, "perception to subscribe to its inputs"
        )
        self.probe.wait_for(lambda: self.stats() is not None, timeout, "the latched /perception/stats")
        self.map.publish(self.scene.map())

    def step(
        self,
        robot: Pose2D,
        image: bool = True,
        scan: LaserScan | None = None,
        img: Image | CompressedImage | None = None,
        period: float = 0.2,
        keep_stamp: bool = False,
    ) -> float:
        """One sensor cycle at stamp t: pose first, then scan and frame with the same stamp
        (a given scan/img is restamped unless keep_stamp)."""
        self.t += period
        t = self.t
        for given in (scan, img):
            if given is not None and not keep_stamp:
                given.header.stamp = conv.sec_to_stamp(t)
        self.pose.publish(self.scene.pose(robot, t))
        self.info.publish(self.scene.camera_info(t))
        time.sleep(0.03)
        self.scan.publish(scan if scan is not None else self.scene.scan(robot, t))
        if image:
            frame = img if img is not None else self.scene.image(robot, t)
            if self.compressed and isinstance(frame, Image):
                frame = to_png(frame)
            if isinstance(frame, CompressedImage):
                self.png.publish(frame)
            else:
                self.image.publish(frame)
        time.sleep(period)
        return t

    def stats(self) -> dict[str, Any] | None:
        msg = self.probe.latest("/perception/stats")
        return None if msg is None else json.loads(msg.data)

    def objects(self) -> list[conv.ObjectView]:
        msg = self.probe.latest("/objects")
        return [] if msg is None else conv.objects_from_markers(msg)

    def run_until(self, robot: Pose2D, predicate: Any, what: str, max_steps: int = 40, **kw: Any) -> None:
        """Repeat sensor cycles until predicate(): best-effort frames may be lost under load."""
        for _ in range(max_steps):
            self.step(robot, **kw)
            if predicate():
                return
        raise AssertionError(f"not reached after {max_steps} sensor cycles: {what}; stats {self.stats()}")


def to_png(img: Image) -> CompressedImage:
    """The frame as image_transport's compressed PNG (BGR order inside, format names the original)."""
    import cv2

    rgb = np.frombuffer(bytes(img.data), np.uint8).reshape(img.height, img.width, 3)
    ok, buf = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    assert ok
    return CompressedImage(header=img.header, format=f"{img.encoding}; png compressed bgr8", data=buf.tobytes())


def stat(f: Feeder, *path: str) -> Any:
    cur: Any = f.stats() or {}
    for p in path:
        cur = cur.get(p, 0) if isinstance(cur, dict) else 0
    return cur


def test_recognized_once_across_faces_with_the_right_pose(launch: Any, probe: Any) -> None:
    node = launch("qr_perception", "perception", params={"publish_rate_hz": 10.0})
    f = Feeder(probe, Scene([A, B], seed=1))
    f.wait_connected()
    # B only scanned (the camera looks elsewhere): a candidate, not an object
    near_b = look_at_face(B, 3, 0.6)
    f.run_until(
        near_b,
        lambda: (
            len(probe.latest("/perception/candidates").poses) >= 1 if probe.latest("/perception/candidates") else False
        ),
        "a candidate near B",
        image=False,
    )
    cand = probe.latest("/perception/candidates")
    assert cand.header.frame_id == "map"
    fb = B.pose.transform(0.0, -0.15)  # face 3's strip
    assert min(math.hypot(p.position.x - fb[0], p.position.y - fb[1]) for p in cand.poses) < 0.03
    # A from face 0
    f.run_until(look_at_face(A, 0, 0.55, 10.0), lambda: len(f.objects()) == 1, "A recognized")
    for _ in range(3):
        f.step(look_at_face(A, 0, 0.55, 10.0))
    # then from face 2: the same object, both faces, not a second entry
    f.run_until(
        look_at_face(A, 2, 0.5, -20.0),
        lambda: f.objects() and f.objects()[0].info["faces"] == [0, 2],
        "face 2 merged into A",
    )
    for _ in range(3):
        f.step(look_at_face(A, 2, 0.5, -20.0))
    objs = f.objects()
    assert [o.id for o in objs] == ["A"]
    (a,) = objs
    err = math.hypot(a.pose.x - A.pose.x, a.pose.y - A.pose.y)
    yaw_err = abs(angle_diff(a.pose.yaw, A.pose.yaw))
    print(f"\nA: position error {err * 100:.2f} cm, yaw error {math.degrees(yaw_err):.2f} deg, seen {a.info['seen']}")
    print("stats", f.stats())
    assert err <= 0.02 and math.degrees(yaw_err) <= 2.0
    assert a.size == pytest.approx((0.4, 0.3))
    assert a.info == {
        "id": "A",
        "target": [2.0, 3.0, 1.0],
        "holding": [-0.45, 0.0, 0.0],
        "size": [0.4, 0.3],
        "faces": [0, 2],
        "seen": a.info["seen"],
        "stamp": a.info["stamp"],
    }
    msg = probe.latest("/objects")
    cubes = [m for m in msg.markers if m.ns == "objects"]
    assert len(cubes) == 1 and cubes[0].scale.z == pytest.approx(0.25) and cubes[0].header.frame_id == "map"
    # B's candidate near its face stays; no candidate near A (it is identified)
    cand = probe.latest("/perception/candidates")
    assert all(math.hypot(p.position.x - A.pose.x, p.position.y - A.pose.y) > 0.4 for p in cand.poses)
    assert stat(f, "decoded") >= 2 and node.alive()
    assert node.stop(signal.SIGTERM) == 0
    assert "Traceback" not in node.log_path.read_text()


def test_hostile_inputs_are_counted_and_the_node_keeps_working(launch: Any, probe: Any) -> None:
    node = launch("qr_perception", "perception", params={"publish_rate_hz": 10.0, "warn_throttle_s": 60.0})
    corrupt = '{"v":1,"id":"A","face":0,"size":[0.4,0.3],"target":[2.0,3.0,1.0],"holding":[-0.45,'
    bad = SynthObject(
        A.payload,
        A.pose,
        codes={
            0: corrupt,
            1: '{"v":1,"id":"A","face":1,"size":[0.4,0.3],"target":[9.0,3.0,1.0],"holding":[-0.45,0.0,0.0]}',
        },
    )
    scene = Scene([bad], seed=2)
    f = Feeder(probe, scene)
    f.wait_connected()
    robot0, robot1 = look_at_face(bad, 0, 0.5), look_at_face(bad, 1, 0.5)
    f.run_until(robot0, lambda: stat(f, "rejected", "not_json") >= 3, "the truncated code rejected")
    f.run_until(robot1, lambda: stat(f, "rejected", "target") >= 3, "the out-of-field target rejected")
    assert f.objects() == []
    # a NaN scan, a wrong encoding, a truncated image, an out-of-order stamp
    nan_scan = scene.scan(robot0, 0.0)
    nan_scan.ranges = [math.nan] * len(nan_scan.ranges)
    f.run_until(
        robot0, lambda: stat(f, "bad_scans", "nan") >= 1, "NaN scan counted", scan=nan_scan, image=False, max_steps=20
    )
    wrong = conv.image_to_msg(np.zeros((480, 640, 2), np.uint8), conv.sec_to_stamp(0.0), encoding="yuv422")
    f.run_until(
        robot0, lambda: stat(f, "bad_images", "encoding") >= 1, "wrong encoding counted", img=wrong, max_steps=20
    )
    old = scene.scan(robot0, f.t - 100.0)
    f.run_until(
        robot0,
        lambda: stat(f, "bad_stamps", "scan") >= 1,
        "old stamp counted",
        scan=old,
        image=False,
        keep_stamp=True,
        max_steps=20,
    )
    logs = node.log()
    assert logs.count("rejected/not_json") == 1  # throttled: one warning line for many rejections
    # still working: the valid code is recognized
    scene.objects = [A]
    f.run_until(look_at_face(A, 0, 0.5), lambda: [o.id for o in f.objects()] == ["A"], "A recognized after all that")
    assert node.alive()
    assert node.stop() == 0
    assert "Traceback" not in node.log_path.read_text()


def test_compressed_frames_are_recognized_as_raw_ones_are(launch: Any, probe: Any) -> None:
    """/camera/image_raw/compressed (PNG) gives the same object and pose; an undecodable frame is
    counted and the node keeps working."""
    node = launch("qr_perception", "perception", params={"publish_rate_hz": 10.0})
    f = Feeder(probe, Scene([A], seed=3), compressed=True)
    f.wait_connected()
    view = look_at_face(A, 0, 0.55, 10.0)
    garbage = CompressedImage(format="rgb8; png compressed bgr8", data=b"\x89PNG not really")
    f.run_until(view, lambda: stat(f, "bad_images", "decode") >= 1, "undecodable frame counted", img=garbage,
                max_steps=20)
    f.run_until(view, lambda: [o.id for o in f.objects()] == ["A"], "A recognized from PNG frames")
    for _ in range(3):
        f.step(view)
    (a,) = f.objects()
    assert math.hypot(a.pose.x - A.pose.x, a.pose.y - A.pose.y) <= 0.02
    assert math.degrees(abs(angle_diff(a.pose.yaw, A.pose.yaw))) <= 2.0
    assert stat(f, "decoded") >= 1 and node.alive()
    assert node.stop(signal.SIGTERM) == 0
    assert "Traceback" not in node.log_path.read_text()


def test_use_sim_time_stamps_outputs_with_the_clock(launch: Any, probe: Any) -> None:
    launch("qr_perception", "perception", params={"use_sim_time": True, "publish_rate_hz": 10.0})
    clock = probe.node.create_publisher(Clock, "/clock", 10)
    probe.subscribe("/perception/candidates", PoseArray, RELIABLE)
    sim = [500.0]

    def tick() -> None:
        sim[0] += 0.05
        clock.publish(Clock(clock=conv.sec_to_stamp(sim[0])))

    probe.wait_for(lambda: clock.get_subscription_count() > 0, 30, "perception to subscribe to /clock")
    end = time.monotonic() + 20
    while time.monotonic() < end and probe.count("/perception/candidates") < 3:
        tick()
        time.sleep(0.05)
    msg = probe.latest("/perception/candidates")
    assert msg is not None, "no candidates published on simulated time"
    stamp = conv.stamp_sec(msg.header.stamp)
    assert 500.0 < stamp <= sim[0] + 1e-6


@pytest.mark.parametrize(
    ("param", "value"), [("sensing_radius", -1.0), ("qr_backend", "magic"), ("min_cluster_points", 2.5)]
)
def test_a_bad_parameter_is_one_error_line_and_exit_code_2(launch: Any, param: str, value: Any) -> None:
    node = launch("qr_perception", "perception", params={param: value})
    end = time.monotonic() + 30
    while node.alive() and time.monotonic() < end:
        time.sleep(0.1)
    assert not node.alive()
    assert node.proc.returncode == 2
    lines = [ln for ln in node.log().splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("perception: error: parameter " + param), lines
