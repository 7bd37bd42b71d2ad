"""The real `sim` process (what `ros2 run omni_robot_sim sim` starts) seen through its topics and service.

Each test starts the node with the `launch` fixture on a private loopback domain and watches it
with the `probe` fixture. Motion tests drive the base from the probe, timed by the sim's own
ground-truth stamps (the probe is a controller on sim time, as the driver will be).
"""

from __future__ import annotations

import itertools
import math
import signal
import threading
import time
from typing import Any

import pytest
from geometry_msgs.msg import PoseStamped, TwistStamped
from nav_msgs.msg import OccupancyGrid, Odometry
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, LaserScan
from std_msgs.msg import String
from std_srvs.srv import SetBool
from visualization_msgs.msg import MarkerArray

pytestmark = [pytest.mark.node, pytest.mark.topic]

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
START_TIMEOUT = 60.0  # s wall: process start, imports, world build, discovery on a loaded machine


def t_of(stamp: Any) -> float:
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def yaw_of(q: Any) -> float:
    return 2.0 * math.atan2(q.z, q.w)


def assert_period(messages: list[Any], period: float) -> None:
    """Stamps lie on the sim-time grid of `period`, and at least two are one period apart.

    (A best-effort message may be dropped on its way to the probe; it is never stamped off-grid.)"""
    stamps = sorted({t_of(m.header.stamp) for m in messages})
    gaps = [b - a for a, b in itertools.pairwise(stamps)]
    assert gaps and min(gaps) == pytest.approx(period, abs=1e-6), gaps
    assert all(abs(g / period - round(g / period)) < 1e-6 for g in gaps), gaps


def start_sim(launch: Any, probe: Any, **params: Any) -> Any:
    """Start `sim` and wait until its clock runs."""
    probe.subscribe("/clock", Clock, RELIABLE)
    proc = launch("omni_robot_sim", "sim", params=params)
    probe.wait_for(lambda: probe.count("/clock") > 2 or not proc.alive(), START_TIMEOUT, "/clock from sim")
    assert proc.alive(), proc.log()
    return proc


class GroundTruthController:
    """Publishes /cmd_vel from the probe's thread on every ground-truth pose (50 Hz sim time).

    mode "velocity": a fixed body command until sim time `until`; mode "goal": a proportional
    controller to a map pose (the test's stand-in for the driver, on ground truth)."""

    def __init__(self, probe: Any) -> None:
        self.pub = probe.node.create_publisher(TwistStamped, "/cmd_vel", RELIABLE)
        self.lock = threading.Lock()
        self.cmd: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.until = -1.0
        self.goal: tuple[float, float, float] | None = None
        self.poses: list[tuple[float, float, float, float]] = []  # (t, x, y, theta)
        self.last_sent = -1.0
        probe.node.create_subscription(PoseStamped, "/sim/robot_pose", self._on_pose, RELIABLE)

    def latest(self) -> tuple[float, float, float, float]:
        with self.lock:
            return self.poses[-1]

    def drive(self, vx: float, vy: float, wz: float, seconds: float) -> float:
        """Command a body velocity for `seconds` of sim time from now; returns the end time."""
        with self.lock:
            now = self.poses[-1][0] if self.poses else 0.0
            self.goal, self.cmd, self.until = None, (vx, vy, wz), now + seconds
            return self.until

    def go_to(self, x: float, y: float, theta: float) -> None:
        with self.lock:
            self.goal, self.until = (x, y, theta), math.inf

    def stop_sending(self) -> float:
        with self.lock:
            self.goal, self.until = None, -1.0
            return self.last_sent

    def _on_pose(self, msg: PoseStamped) -> None:
        t = t_of(msg.header.stamp)
        x, y, th = msg.pose.position.x, msg.pose.position.y, yaw_of(msg.pose.orientation)
        with self.lock:
            self.poses.append((t, x, y, th))
            if t > self.until:
                return
            if self.goal is None:
                cmd = self.cmd
            else:
                gx, gy, gth = self.goal
                ex, ey = gx - x, gy - y
                c, s = math.cos(th), math.sin(th)
                bx, by = c * ex + s * ey, -s * ex + c * ey
                k, limit = 1.5, 0.3
                vx, vy = k * bx, k * by
                norm = math.hypot(vx, vy)
                if norm > limit:
                    vx, vy = vx * limit / norm, vy * limit / norm
                eth = math.remainder(gth - th, 2 * math.pi)
                cmd = (vx, vy, max(-1.0, min(1.0, 2.0 * eth)))
            self.last_sent = t
        out = TwistStamped()
        out.header.stamp = msg.header.stamp
        out.header.frame_id = "base_link"
        out.twist.linear.x, out.twist.linear.y, out.twist.angular.z = cmd
        self.pub.publish(out)


def test_clock_runs_faster_than_wall_time(launch: Any, probe: Any) -> None:
    start_sim(launch, probe)  # default real_time_factor 0: unthrottled
    t0, s0 = time.monotonic(), t_of(probe.latest("/clock").clock)
    time.sleep(4.0)
    t1, s1 = time.monotonic(), t_of(probe.latest("/clock").clock)
    assert (s1 - s0) / (t1 - t0) > 1.5, f"{s1 - s0:.2f} s sim in {t1 - t0:.2f} s wall"


def test_real_time_factor_throttles_the_clock(launch: Any, probe: Any) -> None:
    start_sim(launch, probe, real_time_factor=1.0)
    t0, s0 = time.monotonic(), t_of(probe.latest("/clock").clock)
    time.sleep(3.0)
    t1, s1 = time.monotonic(), t_of(probe.latest("/clock").clock)
    assert (s1 - s0) / (t1 - t0) == pytest.approx(1.0, abs=0.15)


def test_scan_has_541_rays_with_sensor_qos_and_sees_the_walls(launch: Any, probe: Any) -> None:
    probe.subscribe("/scan", LaserScan, qos_profile_sensor_data)
    start_sim(launch, probe)
    probe.wait_for(lambda: probe.count("/scan") >= 3, 30.0, "/scan")
    scan = probe.latest("/scan")
    assert len(scan.ranges) == 541 and len(scan.intensities) == 541
    assert scan.header.frame_id == "laser"
    assert scan.angle_min == pytest.approx(-0.75 * math.pi, abs=1e-6)
    assert scan.angle_max == pytest.approx(0.75 * math.pi, abs=1e-6)
    assert (scan.range_min, scan.range_max) == pytest.approx((0.05, 8.0))
    # the robot starts at (0.4, 0.4, 0) in field3: south wall 0.4 m to its right, east wall 2.3 m ahead
    assert scan.ranges[90] == pytest.approx(0.4, abs=0.05)
    assert scan.ranges[270] == pytest.approx(2.3, abs=0.05)
    assert_period(probe.messages["/scan"], 0.1)
    infos = probe.node.get_publishers_info_by_topic("/scan")
    assert infos and all(i.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for i in infos)
    assert all(i.qos_profile.durability == DurabilityPolicy.VOLATILE for i in infos)


def test_map_and_ground_truth_reach_a_late_transient_local_subscriber(launch: Any, probe: Any) -> None:
    start_sim(launch, probe)
    time.sleep(2.0)  # long after the one-time publication
    probe.subscribe("/map", OccupancyGrid, LATCHED)
    probe.subscribe("/sim/objects", MarkerArray, LATCHED)
    probe.subscribe("/sim/lifted", String, LATCHED)
    probe.wait_for(lambda: probe.count("/map") > 0, 30.0, "the latched /map")
    grid = probe.latest("/map")
    assert (grid.info.width, grid.info.height) == (54, 70)
    assert grid.info.resolution == pytest.approx(0.05)
    assert grid.header.frame_id == "map"
    assert (grid.info.origin.position.x, grid.info.origin.position.y) == (0.0, 0.0)
    assert sum(1 for v in grid.data if v == 100) == 68  # the bay wall, 1.7 m x 0.1 m
    probe.wait_for(lambda: probe.count("/sim/objects") > 0 and probe.count("/sim/lifted") > 0, 30.0, "latched truth")
    markers = probe.latest("/sim/objects").markers
    assert sorted(m.text for m in markers) == ["A", "B", "C"]
    a = next(m for m in markers if m.text == "A")
    assert (a.ns, a.type) == ("sim_objects", a.CUBE)
    assert (a.pose.position.x, a.pose.position.y) == pytest.approx((0.55, 1.6))
    assert yaw_of(a.pose.orientation) == pytest.approx(math.pi / 2)
    assert probe.latest("/sim/lifted").data == ""


def test_camera_image_and_info_at_5_hz(launch: Any, probe: Any) -> None:
    probe.subscribe("/camera/image_raw", Image, qos_profile_sensor_data)
    probe.subscribe("/camera/camera_info", CameraInfo, qos_profile_sensor_data)
    probe.subscribe("/odom", Odometry, qos_profile_sensor_data)
    start_sim(launch, probe)
    probe.wait_for(lambda: probe.count("/camera/image_raw") >= 3, 60.0, "camera images")
    img = probe.latest("/camera/image_raw")
    assert (img.width, img.height, img.encoding, img.step) == (640, 480, "rgb8", 1920)
    assert img.header.frame_id == "camera_optical" and len(img.data) == 640 * 480 * 3
    assert_period(probe.messages["/camera/image_raw"], 0.2)
    info = probe.latest("/camera/camera_info")
    f = 320.0 / math.tan(math.radians(30.0))
    assert list(info.k) == pytest.approx([f, 0.0, 320.0, 0.0, f, 239.0, 0.0, 0.0, 1.0])
    assert info.header.frame_id == "camera_optical" and info.distortion_model == "plumb_bob"
    probe.wait_for(lambda: probe.count("/odom") >= 3, 30.0, "/odom")
    odom = probe.latest("/odom")
    assert (odom.header.frame_id, odom.child_frame_id) == ("odom", "base_link")
    assert_period(probe.messages["/odom"], 0.02)


def test_cmd_vel_moves_the_robot_and_the_watchdog_stops_it(launch: Any, probe: Any) -> None:
    # real time: the probe (a Python thread on a shared machine) must not stall for the 0.5 s
    # watchdog period while it is commanding, or the base would stop and restart in the middle
    start_sim(launch, probe, real_time_factor=1.0)
    ctl = GroundTruthController(probe)
    probe.wait_for(lambda: len(ctl.poses) > 5, 30.0, "/sim/robot_pose")
    t0, x0, y0, _ = ctl.latest()
    end = ctl.drive(0.3, 0.0, 0.0, 2.0)
    probe.wait_for(lambda: ctl.latest()[0] > end + 0.1, 30.0, "2 s of driving")
    last = ctl.stop_sending()
    probe.wait_for(lambda: ctl.latest()[0] > last + 1.5, 30.0, "1.5 s sim after the last command")
    with ctl.lock:
        poses = list(ctl.poses)
    at_last = min(poses, key=lambda p: abs(p[0] - last))
    # 2 s at 0.3 m/s after a 0.15 s ramp: ~0.58 m forward (+x), no sideways drift
    assert at_last[1] - x0 == pytest.approx(0.3 * (last - t0) - 0.0225, abs=0.06)
    assert abs(at_last[2] - y0) < 0.01
    # the base keeps going for 0.5 s (watchdog) and brakes (0.15 s at 2 m/s^2), then stands still
    before_timeout = min(poses, key=lambda p: abs(p[0] - (last + 0.4)))
    assert before_timeout[1] - at_last[1] == pytest.approx(0.3 * 0.4, abs=0.02)
    settled = [p for p in poses if p[0] >= last + 0.5 + 0.15 + 0.05]
    assert settled and max(p[1] for p in settled) - min(p[1] for p in settled) < 1e-9
    assert settled[0][1] - at_last[1] == pytest.approx(0.3 * 0.5 + 0.0225, abs=0.02)


def test_lift_is_refused_away_from_a_holding_pose_and_lower_without_load(launch: Any, probe: Any) -> None:
    start_sim(launch, probe)
    reply = probe.call(SetBool, "/lift", SetBool.Request(data=True))
    assert not reply.success
    assert "not at a holding pose" in reply.message and "nearest is object A" in reply.message
    assert "tolerance 0.05 m, 0.1 rad" in reply.message
    reply = probe.call(SetBool, "/lift", SetBool.Request(data=False))
    assert not reply.success and "nothing is lifted" in reply.message


def test_lift_at_the_holding_pose_carries_the_object(launch: Any, probe: Any) -> None:
    probe.subscribe("/sim/objects", MarkerArray, LATCHED)
    probe.subscribe("/sim/lifted", String, LATCHED)
    start_sim(launch, probe, real_time_factor=2.0)
    ctl = GroundTruthController(probe)
    probe.wait_for(lambda: len(ctl.poses) > 5, 30.0, "/sim/robot_pose")
    hold = (0.55, 1.15, math.pi / 2)  # A at (0.55, 1.6, pi/2) with holding (-0.45, 0, 0)
    ctl.go_to(*hold)

    def arrived() -> bool:
        _, x, y, th = ctl.latest()
        return math.hypot(x - hold[0], y - hold[1]) < 0.01 and abs(math.remainder(th - hold[2], 2 * math.pi)) < 0.02

    probe.wait_for(arrived, 120.0, "the robot at A's holding pose")
    ctl.stop_sending()
    reply = probe.call(SetBool, "/lift", SetBool.Request(data=True))
    assert reply.success and reply.message == "A"
    probe.wait_for(lambda: probe.latest("/sim/lifted").data == "A", 10.0, "/sim/lifted = A")
    _, x1, y1, _ = ctl.latest()
    end = ctl.drive(-0.2, 0.0, 0.0, 1.0)  # back up 0.2 m (to the south at heading pi/2)
    probe.wait_for(lambda: ctl.latest()[0] > end + 1.0, 60.0, "backing up and the watchdog stop")
    _, x2, y2, _ = ctl.latest()
    reply = probe.call(SetBool, "/lift", SetBool.Request(data=False))
    assert reply.success and "lowered object A" in reply.message
    probe.wait_for(lambda: probe.latest("/sim/lifted").data == "", 10.0, "/sim/lifted empty")
    a = next(m for m in probe.latest("/sim/objects").markers if m.text == "A")
    assert (a.pose.position.x - 0.55, a.pose.position.y - 1.6) == pytest.approx((x2 - x1, y2 - y1), abs=0.002)
    assert y2 - y1 < -0.15


def test_malformed_commands_are_rejected_and_the_node_keeps_running(launch: Any, probe: Any) -> None:
    proc = start_sim(launch, probe, real_time_factor=2.0)
    ctl = GroundTruthController(probe)
    probe.wait_for(lambda: len(ctl.poses) > 5, 30.0, "/sim/robot_pose")
    _, x0, y0, _ = ctl.latest()
    for frame, vx in (("base_link", math.nan), ("map", 0.3), ("base_link", math.inf)):
        msg = TwistStamped()
        msg.header.frame_id = frame
        msg.twist.linear.x = vx
        for _ in range(5):
            ctl.pub.publish(msg)
            time.sleep(0.05)
    probe.wait_for(lambda: "rejected" in proc.log(), 20.0, "a rejection warning")
    time.sleep(1.0)
    assert proc.alive()
    _, x1, y1, _ = ctl.latest()
    assert (x1, y1) == pytest.approx((x0, y0), abs=1e-9)
    log = proc.log()
    assert "non-finite" in log and "frame 'map' rejected" in log
    assert "Traceback" not in log


@pytest.mark.parametrize(
    ("params", "needle"),
    [({"scan_rate": -1.0}, "parameter scan_rate"), ({"scenario": "no_such_field"}, "parameter scenario"),
     ({"real_time_factor": "fast"}, "parameter real_time_factor"), ({"use_sim_time": True}, "use_sim_time")],
)
def test_a_bad_parameter_exits_with_code_2_and_one_error_line(
    launch: Any, params: dict[str, Any], needle: str
) -> None:
    proc = launch("omni_robot_sim", "sim", params=params)
    proc.proc.wait(START_TIMEOUT)
    assert proc.proc.returncode == 2
    log = proc.log()
    errors = [line for line in log.splitlines() if "error" in line.lower()]
    assert len(errors) == 1 and needle in errors[0], log
    assert "Traceback" not in log


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_clean_shutdown_on_sigint_and_sigterm(launch: Any, probe: Any, sig: int) -> None:
    proc = start_sim(launch, probe)
    time.sleep(1.0)
    assert proc.stop(sig) == 0
    log = proc.log_path.read_text(encoding="utf-8")
    assert "Traceback" not in log and "rror" not in log, log
