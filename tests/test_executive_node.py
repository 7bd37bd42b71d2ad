"""Process-level smoke tests of the real `executive` node (its behaviours are unit-tested against
the core in subgoal_planner/test/test_executive_core.py). The test plays driver and perception
(a test double in the probe): goals are 'reached' at once, lifting succeeds only at a holding
pose, and a lowered object is reported where the robot put it."""
from __future__ import annotations

import json
import math
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from geometry_msgs.msg import PoseArray, PoseStamped
from nav_msgs.msg import OccupancyGrid
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
from std_srvs.srv import SetBool, Trigger
from subgoal_common.geometry import compose, inverse
from subgoal_common.scenario import load_scenario
from subgoal_common.world import occupancy_from_scenario
from subgoal_planner.core.library import build_library
from subgoal_planner.executive import goal_key
from subgoal_ros.conversions import planar_pose, pose_msg, pose_stamped, stamp_ns
from visualization_msgs.msg import Marker, MarkerArray

AT_GOAL_ERROR = np.array([0.008, -0.006, math.radians(1.2)])  # 1.0 cm, 1.2 deg: within the executive's default
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
pytestmark = [pytest.mark.node, pytest.mark.topic]


class FakeRobot:
    """Driver + perception stand-in: exact poses, instant motion."""

    def __init__(self, probe: Any, scenario: str, known: list[str], lagging: bool = False,
                 late: bool = False, overshoot: float = 0.0) -> None:
        self.scen = load_scenario(scenario)
        # lagging: like the real perception, which sees a carried object moving and the placed one
        # only when it looks again, /objects gives a carried object a mid-carry estimate, repeated
        # after it is set down (on any change) until the robot drives off (a goal where it stands is not)
        self.lagging = lagging
        # late: like the real perception on a busy machine, /objects gives each object's "stamp" (of
        # the sighting in its estimate), says nothing of a carried object while it is carried, and a
        # mid-carry estimate (stamped mid-carry) reaches the executive only after the set-down; until
        # the robot drives off. Objects at their goals are perceived AT_GOAL_ERROR off (never exact)
        self.late = late
        # overshoot: the first carry ends this far past its goal (along x) and is reported "reached",
        # like a driver that stalled under load and judged on a stale pose (a CI run of the graph)
        self.overshoot = overshoot
        self.stamps: dict[str, float] = {}
        self.late_due: tuple[str, float, np.ndarray, float] | None = None  # object, when, estimate, its stamp
        self.late_mid: tuple[np.ndarray, float] = (np.zeros(3), 0.0)  # the last carry's mid-way pose and when
        self.reported: dict[str, np.ndarray] = {}
        self.stale: set[str] = set()
        self.node = probe.node
        self.lock = threading.Lock()
        self.robot = np.array(self.scen.robot_start)
        self.poses = {o.id: np.array(o.start) for o in self.scen.objects}
        self.known = list(known)
        self.carrying: str | None = None
        self.lift_calls: list[bool] = []
        self.pending: tuple[str, float] | None = None
        # reflector candidates: (x, y, normal yaw, id of the object whose code is read in front of it or None)
        self.candidates: list[tuple[float, float, float, str | None]] = []
        self.approaches: list[np.ndarray] = []  # goals sent while a candidate was published
        self.pub_map = self.node.create_publisher(OccupancyGrid, "/map", LATCHED)
        self.pub_objects = self.node.create_publisher(MarkerArray, "/objects", LATCHED)
        self.pub_pose = self.node.create_publisher(PoseStamped, "/robot_pose", 10)
        self.pub_status = self.node.create_publisher(String, "/driver/status", LATCHED)
        self.pub_cands = self.node.create_publisher(PoseArray, "/perception/candidates", 10)
        self.node.create_subscription(PoseStamped, "/goal_pose", self.on_goal, 10)
        self.node.create_service(SetBool, "/driver/lift", self.on_lift)
        self.node.create_service(Trigger, "/driver/cancel", lambda req, res: res)
        self.node.create_timer(0.1, self.tick)
        self.publish_map()
        self.publish_objects()

    def publish_map(self) -> None:
        occ = occupancy_from_scenario(self.scen)
        msg = OccupancyGrid()
        msg.header.frame_id = "map"
        msg.info.resolution = self.scen.cell
        msg.info.width, msg.info.height = occ.shape[1], occ.shape[0]
        msg.info.origin.orientation.w = 1.0
        msg.data = [100 if v else 0 for v in occ.ravel()]
        self.pub_map.publish(msg)

    def publish_objects(self) -> None:
        out = MarkerArray()
        for k, oid in enumerate(self.known):
            obj = self.scen.objects[self.scen.index(oid)]
            p = self.reported.get(oid, self.poses[oid])
            if self.late and oid not in self.reported and self.at_goal(oid):
                p = p + AT_GOAL_ERROR
            cube = Marker(ns="objects", id=k, type=Marker.CUBE, action=Marker.ADD, text=oid)
            cube.header.frame_id = "map"
            cube.pose = pose_msg(p[0], p[1], p[2], 0.125)
            cube.scale.x, cube.scale.y, cube.scale.z = obj.size[0], obj.size[1], 0.25
            text = Marker(ns="objects_info", id=k, type=Marker.TEXT_VIEW_FACING, action=Marker.ADD)
            text.header.frame_id = "map"
            info = {"id": oid, "target": list(obj.goal), "holding": list(obj.holding), "size": list(obj.size),
                    "faces": [0], "seen": 1}
            if self.late:
                info["stamp"] = self.stamps.get(oid, 0.0)
            text.text = json.dumps(info)
            out.markers += [cube, text]
        self.pub_objects.publish(out)

    def now(self) -> float:
        return float(self.node.get_clock().now().nanoseconds) * 1e-9

    def tick(self) -> None:
        late = None
        with self.lock:
            if self.late_due is not None and time.monotonic() >= self.late_due[1]:
                oid, _, estimate, stamp = self.late_due
                self.late_due = None
                self.reported[oid], self.stamps[oid] = estimate, stamp
                self.stale.add(oid)
                late = oid
        if late is not None:
            self.publish_objects()
        with self.lock:
            self.pub_pose.publish(pose_stamped(float(self.robot[0]), float(self.robot[1]), float(self.robot[2]),
                                              self.node.get_clock().now().nanoseconds))
            cands = PoseArray()
            cands.header.frame_id = "map"
            cands.poses = [pose_msg(x, y, n) for x, y, n, _ in self.candidates]
        self.pub_cands.publish(cands)
        self.report()

    def read_codes(self) -> None:
        """A robot within 0.8 m of a candidate, facing its face (within 35 deg), reads its code."""
        read = []
        with self.lock:
            for c in list(self.candidates):
                x, y, n, oid = c
                d = math.hypot(self.robot[0] - x, self.robot[1] - y)
                facing = abs(math.remainder(float(self.robot[2]) - (n + math.pi), 2 * math.pi)) < 0.6
                if oid is not None and d <= 0.8 and facing:
                    self.candidates.remove(c)
                    read.append(oid)
        for oid in read:
            self.recognize(oid)

    def on_goal(self, msg: PoseStamped) -> None:
        with self.lock:
            goal = np.array(planar_pose(msg.pose))
            drives_off = math.hypot(*(goal[:2] - self.robot[:2])) > 0.01 or abs(
                math.remainder(float(goal[2] - self.robot[2]), 2 * math.pi)) > 0.01
            self.robot = goal
            if self.overshoot and self.carrying is not None:
                self.robot = goal + np.array([self.overshoot, 0.0, 0.0])
                self.overshoot = 0.0
            refresh = bool(self.stale) and drives_off
            if drives_off:  # perception sees the placed object again; a goal where the robot stands does not
                for oid in self.stale:
                    self.reported.pop(oid, None)
                    self.stamps[oid] = self.now()
                self.stale.clear()
            if self.carrying is not None:
                obj = self.scen.objects[self.scen.index(self.carrying)]
                before = self.poses[self.carrying]
                self.poses[self.carrying] = compose(self.robot, inverse(np.array(obj.holding)))
                mid = (before + self.poses[self.carrying]) / 2.0
                mid[2] = self.poses[self.carrying][2]
                if self.lagging:
                    self.reported[self.carrying] = mid
                    refresh = True
                if self.late:
                    self.late_mid = (mid, self.now())
        if refresh:
            self.publish_objects()
        with self.lock:
            if self.candidates:
                self.approaches.append(self.robot.copy())
        self.read_codes()
        with self.lock:
            # carrying takes a while (so a test can kill the executive mid-carry); driving empty is instant
            self.pending = (goal_key(stamp_ns(msg.header.stamp)), time.monotonic() + (2.0 if self.carrying else 0.0))

    def report(self) -> None:
        with self.lock:
            if self.pending is None or time.monotonic() < self.pending[1]:
                return
            key, self.pending = self.pending[0], None
        self.pub_status.publish(String(data=json.dumps({"goal": key, "state": "reached", "remaining_m": 0.0,
                                                        "message": ""})))

    def on_lift(self, req: SetBool.Request, res: SetBool.Response) -> SetBool.Response:
        with self.lock:
            self.lift_calls.append(bool(req.data))
            if req.data:
                for o in self.scen.objects:
                    hold = compose(self.poses[o.id], np.array(o.holding))
                    if math.hypot(*(hold[:2] - self.robot[:2])) < 0.01:
                        self.carrying = o.id
                        res.success, res.message = True, o.id
                        return res
                res.success, res.message = False, "refused: not at a holding pose"
                return res
            if self.carrying is None:
                res.success, res.message = False, "refused: nothing is lifted"
                return res
            oid, self.carrying = self.carrying, None
            if oid in self.reported:
                self.stale.add(oid)
            res.success, res.message = True, f"lowered object {oid}"
            if self.late:
                mid, stamp = self.late_mid
                self.late_due = (oid, time.monotonic() + 0.5, mid, stamp)
                return res  # nothing new is seen at once
        self.publish_objects()
        return res

    def recognize(self, oid: str) -> None:
        self.known.append(oid)
        self.publish_objects()

    def at_goal(self, oid: str) -> bool:
        g = np.array(self.scen.objects[self.scen.index(oid)].goal)
        return bool(np.abs(self.poses[oid] - g).max() < 1e-6)


@pytest.fixture(scope="module")
def library(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("lib") / "field3.npz"
    build_library(load_scenario("field3"), initial_states=4, seed=3, workers=2).save(path)
    return path


def events(probe: Any) -> list[dict[str, Any]]:
    return [json.loads(m.data) for m in list(probe.messages["/executive/events"])]


def state(probe: Any) -> dict[str, Any] | None:
    msg = probe.latest("/executive/state")
    return None if msg is None else json.loads(msg.data)


def test_one_object_then_reselection_for_three(launch: Any, probe: Any, library: Path) -> None:
    probe.subscribe("/executive/events", String, QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    probe.subscribe("/executive/state", String, LATCHED)
    probe.subscribe("/executive/markers", MarkerArray, LATCHED)
    fake = FakeRobot(probe, "field3", ["A"])
    exe = launch("subgoal_planner", "executive", params={"scenario": "field3", "library": str(library)})
    # one recognized object: carried straight to its goal, then idle
    probe.wait_for(lambda: fake.at_goal("A") and (state(probe) or {}).get("state") == "idle", 120,
                   "A carried to its goal")
    assert exe.alive()
    sel = [e for e in events(probe) if e["type"] == "selected"]
    assert sel and sel[0]["kind"] == "direct" and sel[0]["goal_set"] == ["A"]
    # two more objects appear: the library's series for {A, B, C} is selected and followed
    fake.recognize("B")
    fake.recognize("C")
    probe.wait_for(lambda: all(fake.at_goal(o) for o in "ABC") and fake.carrying is None
                   and (state(probe) or {}).get("all_at_goal"), 180, "all objects at their goals")
    ev = events(probe)
    kinds = [e["type"] for e in ev]
    assert kinds.count("discovered") == 3
    lib_sel = [e for e in ev if e["type"] == "selected" and e["kind"] == "library"]
    assert lib_sel and lib_sel[-1]["goal_set"] == ["A", "B", "C"] and lib_sel[-1]["series"] is not None
    done = [e for e in ev if e["type"] == "task_done"]
    assert done and all(e["ok"] for e in done)
    assert "finished" in kinds
    assert probe.count("/executive/markers") > 0
    assert fake.carrying is None


def test_restart_resumes_from_transient_local_topics(launch: Any, probe: Any, library: Path) -> None:
    probe.subscribe("/executive/events", String, QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    probe.subscribe("/executive/state", String, LATCHED)
    fake = FakeRobot(probe, "field3", ["A", "B", "C"])
    exe = launch("subgoal_planner", "executive", params={"scenario": "field3", "library": str(library)})
    probe.wait_for(lambda: fake.carrying is not None, 120, "the executive to lift an object")
    exe.kill()  # SIGKILL while carrying
    carried = fake.carrying
    n_lifts = len(fake.lift_calls)
    exe2 = launch("subgoal_planner", "executive", params={"scenario": "field3", "library": str(library)})
    # the new process first lowers what is on the lift, then finishes the job with no object lost
    probe.wait_for(lambda: len(fake.lift_calls) > n_lifts, 60, "the restarted executive to use the lift")
    assert fake.lift_calls[n_lifts] is False and carried is not None
    probe.wait_for(lambda: all(fake.at_goal(o) for o in "ABC") and fake.carrying is None, 180,
                   "all objects set down at their goals after restart")
    assert exe2.alive() and fake.carrying is None


def test_bad_parameter_exits_2_with_one_line(launch: Any, tmp_path: Path) -> None:
    proc = launch("subgoal_planner", "executive", params={"library": str(tmp_path / "missing.npz")})
    assert proc.proc.wait(60) == 2
    lines = [x for x in proc.log().splitlines() if x.strip()]
    assert lines[-1].startswith("executive: error: parameter library") and "Traceback" not in proc.log()


def test_an_integer_for_a_float_parameter_is_taken_and_a_negative_one_refused(launch: Any) -> None:
    """`goal_timeout_s:=60` is an integer on the command line: taken as 60.0 (rclpy alone refuses it);
    a value below the parameter's range exits 2 with one line naming it."""
    ok = launch("subgoal_planner", "executive", params={"goal_timeout_s": 60})
    time.sleep(3.0)
    assert ok.alive() and "Traceback" not in ok.log()
    ok.kill()
    bad = launch("subgoal_planner", "executive", params={"goal_timeout_s": -5.0})
    assert bad.proc.wait(60) == 2
    lines = [x for x in bad.log().splitlines() if x.strip()]
    assert lines[-1].startswith("executive: error:") and "goal_timeout_s" in lines[-1]
    assert "Traceback" not in bad.log()



def test_the_node_turns_every_command_into_its_message_or_call(ros_domain: int) -> None:
    """In-process: every command kind the core returns is applied (log lines of both severities from
    the same place: rclpy refuses to change a call site's severity, which once killed the node)."""
    import rclpy
    from subgoal_planner.executive import Event, Log, LogLevel, Markers, Outline, PublishState, SendGoal
    from subgoal_planner.nodes.executive import ExecutiveNode

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    try:
        node = ExecutiveNode(context=ctx)
        outline = Outline("intermediate_goal", 0, np.array([1.0, 1.0, 0.0]), (0.3, 0.3), True)
        for _ in range(2):
            node._apply([Log(LogLevel.INFO, "a"), Log(LogLevel.WARNING, "b"), Log(LogLevel.INFO, "c"),
                         Event("finished", {"t": 1.0, "type": "finished"}), PublishState({"state": "idle"}),
                         Markers([outline], "text", (0.1, 0.1)), SendGoal(np.array([1.0, 2.0, 0.5]), 3_000_000_001)])
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
