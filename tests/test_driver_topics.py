"""The real `driver` and `sim` processes (`ros2 run omni_robot_driver driver`, `ros2 run omni_robot_sim sim`),
seen through topics.

Each test starts both nodes with the `launch` fixture on a private loopback domain and watches them
with the `probe` fixture. The driver is told the objects by a synthetic `/objects` MarkerArray
published (latched) from the probe with the scenario's start poses, built with perception's own
`objects_to_markers` (the real perception node is not run here). Ground truth (`/sim/*`) is read
by the tests only. The simulator runs at `real_time_factor` 2 (twice real time).
"""

from __future__ import annotations

import itertools
import json
import math
import signal
import time
from typing import Any

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path
from qr_perception.conversions import objects_to_markers
from qr_perception.geometry import Pose2D
from qr_perception.tracker import TrackedObject
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String
from std_srvs.srv import SetBool, Trigger
from subgoal_common.geometry import point_rect_distance, rect_corners
from subgoal_common.payload import Payload
from subgoal_common.scenario import load_scenario
from visualization_msgs.msg import MarkerArray

pytestmark = [pytest.mark.subgraph, pytest.mark.topic]

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
LATCHED_ALL = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
START_TIMEOUT = 90.0  # s wall: two processes starting, imports, world builds, discovery on a loaded machine
RTF = 2.0
SCENARIO = load_scenario("field3")


def t_of(stamp: Any) -> float:
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def yaw_of(q: Any) -> float:
    return 2.0 * math.atan2(q.z, q.w)


class Rig:
    """sim + driver + the probe's publishers of goals and synthetic objects."""

    def __init__(self, launch: Any, probe: Any, objects: bool = True, **driver_params: Any) -> None:
        self.probe = probe
        for topic, kind, qos in [("/clock", Clock, qos_profile_sensor_data), ("/driver/status", String, LATCHED_ALL),
                                 ("/driver/path", Path, LATCHED), ("/robot_pose", PoseStamped, RELIABLE),
                                 ("/sim/robot_pose", PoseStamped, RELIABLE), ("/sim/objects", MarkerArray, LATCHED),
                                 ("/odom", Odometry, qos_profile_sensor_data)]:
            probe.subscribe(topic, kind, qos)
        self.goal_pub = probe.node.create_publisher(PoseStamped, "/goal_pose", RELIABLE)
        self.objects_pub = probe.node.create_publisher(MarkerArray, "/objects", LATCHED)
        if objects:
            self.objects_pub.publish(scenario_objects())
        self.sim = launch("omni_robot_sim", "sim", params={"real_time_factor": RTF})
        self.driver = launch("omni_robot_driver", "driver", params=driver_params)
        probe.wait_for(lambda: probe.count("/robot_pose") > 3 or not self.alive(), START_TIMEOUT,
                       "/robot_pose from the driver")
        assert self.alive(), self.sim.log() + self.driver.log()
        probe.wait_for(lambda: "planner ready: 3 objects" in self.driver.log() or not objects, START_TIMEOUT,
                       "the driver's planner")
        # the probe's own subscription to the ground truth may match later than the driver's (a CI run
        # read no /sim/robot_pose yet right after start-up)
        probe.wait_for(lambda: probe.count("/sim/robot_pose") > 0 or not self.alive(), START_TIMEOUT,
                       "/sim/robot_pose")
        self.stamp = 100

    def alive(self) -> bool:
        alive: bool = self.sim.alive() and self.driver.alive()
        return alive

    def goal(self, x: float, y: float, theta: float, frame: str = "map") -> str:
        """Publish a goal; returns its status key."""
        self.stamp += 1
        msg = PoseStamped()
        msg.header.frame_id = frame
        msg.header.stamp = Time(sec=self.stamp, nanosec=0)
        msg.pose.position.x, msg.pose.position.y = x, y
        msg.pose.orientation.z, msg.pose.orientation.w = math.sin(0.5 * theta), math.cos(0.5 * theta)
        self.goal_pub.publish(msg)
        return f"{self.stamp}.000000000"

    def statuses(self, key: str) -> list[dict[str, Any]]:
        with self.probe._lock:
            msgs = list(self.probe.messages["/driver/status"])
        return [d for d in (json.loads(m.data) for m in msgs) if d["goal"] == key]

    def final(self, key: str, timeout: float = 90.0) -> dict[str, Any]:
        """Wait for the goal's final status (not "active")."""
        def done() -> bool:
            mine = self.statuses(key)
            return bool(mine) and mine[-1]["state"] != "active"
        self.probe.wait_for(done, timeout, f"a final status of goal {key}")
        return self.statuses(key)[-1]

    def truth(self) -> tuple[float, float, float, float]:
        """(t, x, y, theta) of the newest ground-truth pose."""
        m = self.probe.latest("/sim/robot_pose")
        return t_of(m.header.stamp), m.pose.position.x, m.pose.position.y, yaw_of(m.pose.orientation)

    def settle(self, seconds: float = 0.5) -> None:
        """Wait `seconds` of sim time (truth stamps)."""
        t0 = self.truth()[0]
        self.probe.wait_for(lambda: self.truth()[0] > t0 + seconds, 30.0, f"{seconds} s of sim time")

    def object_pose(self, oid: str) -> tuple[float, float, float]:
        m = next(m for m in self.probe.latest("/sim/objects").markers if m.text == oid)
        return m.pose.position.x, m.pose.position.y, yaw_of(m.pose.orientation)

    def lift(self, up: bool) -> Any:
        return self.probe.call(SetBool, "/driver/lift", SetBool.Request(data=up), timeout=30.0)


def scenario_objects() -> MarkerArray:
    """The scenario's objects at their start poses, as perception would publish them."""
    tracked = []
    for k, o in enumerate(SCENARIO.objects):
        payload = Payload(id=o.id, face=0, size=o.size, target=o.goal, holding=o.holding)
        tracked.append(TrackedObject(payload=payload, pose=Pose2D(*o.start), weight=1.0, index=k, faces={0}))
    return objects_to_markers(tracked, "map", Time(sec=0), 0.25)


def pose_errors(probe: Any) -> tuple[float, float, int]:
    """Max position error of /robot_pose and of raw /odom (mapped by the start pose) against
    /sim/robot_pose at the same stamps, and how many stamps matched."""
    with probe._lock:
        truth = {round(t_of(m.header.stamp), 3): (m.pose.position.x, m.pose.position.y)
                 for m in probe.messages["/sim/robot_pose"]}
        loc = [(round(t_of(m.header.stamp), 3), m.pose.position.x, m.pose.position.y)
               for m in probe.messages["/robot_pose"]]
        odom = [(round(t_of(m.header.stamp), 3), m.pose.pose.position.x, m.pose.pose.position.y)
                for m in probe.messages["/odom"]]
    x0, y0, th0 = SCENARIO.robot_start
    c, s = math.cos(th0), math.sin(th0)
    loc_err = [math.hypot(x - truth[t][0], y - truth[t][1]) for t, x, y in loc if t in truth]
    odo_err = [math.hypot(x0 + c * x - s * y - truth[t][0], y0 + s * x + c * y - truth[t][1])
               for t, x, y in odom if t in truth]
    return max(loc_err), max(odo_err), len(loc_err)


def test_a_goal_2_m_away_is_reached_within_5_cm_around_an_object(launch: Any, probe: Any) -> None:
    rig = Rig(launch, probe)
    goal = (0.4, 2.4, math.pi / 2)  # 2 m north of the start; object A (x 0.4..0.7, y 1.4..1.8) in between
    key = rig.goal(*goal)
    status = rig.final(key)
    assert status["state"] == "reached", status
    states = [s["state"] for s in rig.statuses(key)]
    assert states[0] == "active" and states.count("reached") == 1
    rig.settle(0.5)
    _, x, y, th = rig.truth()
    err = math.hypot(x - goal[0], y - goal[1])
    print(f"\ngoal 2 m away: ground truth {err * 1000:.1f} mm and {math.degrees(abs(th - goal[2])):.2f} deg off")
    assert err < 0.05 and abs(math.remainder(th - goal[2], 2 * math.pi)) < math.radians(2.0)
    # the planned path keeps the robot's disk off object A
    path = probe.latest("/driver/path")
    pts = [(p.pose.position.x, p.pose.position.y) for p in path.poses]
    assert path.header.frame_id == "map" and len(pts) >= 3
    assert pts[0] == pytest.approx(SCENARIO.robot_start[:2], abs=0.01) and pts[-1] == pytest.approx(goal[:2])
    a = SCENARIO.objects[0]
    corners = rect_corners(np.array(a.start), np.array(a.size))
    samples = np.array([np.array(p) + f * (np.array(q) - np.array(p))
                        for p, q in itertools.pairwise(pts) for f in np.linspace(0, 1, 50)])
    assert float(point_rect_distance(samples, corners[None]).min()) > SCENARIO.robot_radius
    assert "Traceback" not in rig.driver.log()


def test_a_goal_inside_a_wall_or_malformed_is_refused(launch: Any, probe: Any) -> None:
    rig = Rig(launch, probe)
    status = rig.final(rig.goal(1.5, 2.8, 0.0))  # inside the bay's wall (x 1.0..2.7, y 2.75..2.85)
    assert status["state"] == "refused"
    assert "inside a wall or static obstacle" in status["message"] and status["remaining_m"] == 0.0
    status = rig.final(rig.goal(-0.5, 1.0, 0.0))
    assert status["state"] == "refused" and "outside the map" in status["message"]
    status = rig.final(rig.goal(math.nan, 1.0, 0.0))
    assert status["state"] == "refused" and "non-finite position" in status["message"]
    status = rig.final(rig.goal(1.0, 1.0, 0.0, frame="odom"))
    assert status["state"] == "refused" and "goals must be in 'map'" in status["message"]
    probe.wait_for(lambda: "goals must be in 'map'" in rig.driver.log(), 20.0, "the driver's warning")
    time.sleep(1.0)
    _, x, y, _ = rig.truth()
    assert (x, y) == pytest.approx(SCENARIO.robot_start[:2], abs=1e-6)  # nothing moved
    assert rig.alive() and "Traceback" not in rig.driver.log()


def test_lift_at_a_holding_pose_carry_1_m_and_lower_moves_the_object(launch: Any, probe: Any) -> None:
    rig = Rig(launch, probe)
    reply = rig.lift(True)  # at the start: no holding pose here
    assert not reply.success and "not at a holding pose" in reply.message
    hold = (0.55, 1.15, math.pi / 2)  # A at (0.55, 1.6, pi/2) with holding (-0.45, 0, 0)
    status = rig.final(rig.goal(*hold))
    assert status["state"] == "reached", status
    rig.settle(0.3)
    probe.wait_for(lambda: probe.latest("/sim/objects") is not None, 20.0, "/sim/objects")
    a0 = rig.object_pose("A")
    reply = rig.lift(True)
    assert reply.success and reply.message == "A", reply.message
    probe.wait_for(lambda: "lifted object A: planning with its footprint" in rig.driver.log(), 20.0, "carry mode")
    key = rig.goal(0.55, 2.15, math.pi / 2)  # 1 m north: A ends at (0.55, 2.6), clear of the bay wall
    status = rig.final(key)
    assert status["state"] == "reached", status
    assert any("carrying object A" in s["message"] for s in rig.statuses(key))
    rig.settle(0.3)
    reply = rig.lift(False)
    assert reply.success and "lowered object A" in reply.message
    probe.wait_for(lambda: rig.object_pose("A") != a0, 20.0, "A's ground truth moving")
    rig.settle(0.3)
    a1 = rig.object_pose("A")
    moved = math.hypot(a1[0] - a0[0], a1[1] - a0[1])
    print(f"\nobject A moved {moved:.4f} m (from {a0[:2]} to {a1[:2]})")
    assert moved == pytest.approx(1.0, abs=0.05)
    assert abs(math.remainder(a1[2] - a0[2], 2 * math.pi)) < math.radians(3.0)
    reply = rig.lift(False)
    assert not reply.success and "nothing is lifted" in reply.message


def test_localised_pose_stays_within_3_cm_over_10_m_while_odometry_drifts(launch: Any, probe: Any) -> None:
    rig = Rig(launch, probe, pose_rate=0.0)  # /robot_pose at every odometry stamp, as /sim/robot_pose
    tour = [(2.3, 0.4, 0.0), (2.4, 2.45, math.pi / 2), (0.4, 2.5, math.pi), (0.4, 0.45, -math.pi / 2),
            (2.3, 0.4, 0.0), (2.4, 2.45, math.pi / 2)]
    travelled = 0.0
    last = rig.truth()
    for goal in tour:
        assert rig.final(rig.goal(*goal), 120.0)["state"] == "reached"
        now = rig.truth()
        travelled += math.hypot(now[1] - last[1], now[2] - last[2])  # straight-line: a lower bound
        last = now
    loc, odo, n = pose_errors(probe)
    print(f"\n>= {travelled:.1f} m driven: /robot_pose error max {loc * 1000:.1f} mm over {n} stamps, "
          f"raw /odom error max {odo * 1000:.0f} mm")
    assert travelled > 10.0 and n > 500
    assert loc < 0.03
    assert odo > 0.05 and odo > 3 * loc


def test_a_new_goal_preempts_and_cancel_aborts_and_stops_the_base(launch: Any, probe: Any) -> None:
    rig = Rig(launch, probe)
    first = rig.goal(2.3, 0.4, 0.0)
    probe.wait_for(lambda: probe.latest("/sim/robot_pose") is not None and rig.truth()[1] > 0.7, 60.0,
                   "the robot on its way")
    second = rig.goal(0.4, 2.4, 0.0)
    status = rig.final(first)
    assert status["state"] == "aborted" and status["message"] == f"pre-empted by goal {second}"
    probe.wait_for(lambda: rig.statuses(second) and rig.statuses(second)[-1]["remaining_m"] < 1.5, 60.0,
                   "progress toward the second goal")
    reply = probe.call(Trigger, "/driver/cancel", Trigger.Request())
    assert reply.success and reply.message == f"cancelled goal {second}"
    status = rig.final(second)
    assert status["state"] == "aborted" and status["message"] == "cancelled"
    # the base stops: within 0.5 s of sim time (zero commands; the watchdog at the latest) it stands still
    rig.settle(0.6)
    t0, x0, y0, _ = rig.truth()
    rig.settle(1.0)
    t1, x1, y1, _ = rig.truth()
    assert t1 > t0 and math.hypot(x1 - x0, y1 - y0) < 1e-6
    reply = probe.call(Trigger, "/driver/cancel", Trigger.Request())
    assert not reply.success and reply.message == "no active goal"


@pytest.mark.parametrize(
    ("params", "needle"),
    [({"max_speed": -1.0}, "parameter max_speed"), ({"scenario": "no_such_field"}, "parameter scenario"),
     ({"control_rate": "fast"}, "parameter control_rate"), ({"initial_pose": [1.0]}, "parameter initial_pose")],
)
def test_a_bad_parameter_exits_with_code_2_and_one_error_line(launch: Any, params: dict[str, Any],
                                                              needle: str) -> None:
    proc = launch("omni_robot_driver", "driver", params=params)
    proc.proc.wait(START_TIMEOUT)
    assert proc.proc.returncode == 2
    log = proc.log()
    errors = [line for line in log.splitlines() if "error" in line.lower()]
    assert len(errors) == 1 and needle in errors[0], log
    assert "Traceback" not in log


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_clean_shutdown_on_sigint_and_sigterm(launch: Any, probe: Any, sig: int) -> None:
    rig = Rig(launch, probe)
    rig.goal(2.3, 0.4, 0.0)  # stopped while driving
    probe.wait_for(lambda: probe.latest("/sim/robot_pose") is not None and rig.truth()[1] > 0.5, 60.0,
                   "the robot moving")
    assert rig.driver.stop(sig) == 0
    log = rig.driver.log_path.read_text(encoding="utf-8")
    assert "Traceback" not in log and "rror" not in log, log


def test_lift_without_the_simulator_is_refused_by_the_driver(launch: Any, probe: Any) -> None:
    proc = launch("omni_robot_driver", "driver")
    reply = probe.call(SetBool, "/driver/lift", SetBool.Request(data=True), timeout=START_TIMEOUT)
    assert not reply.success
    assert reply.message == "refused by the driver: the simulator's /lift service is not available"
    assert proc.alive()
