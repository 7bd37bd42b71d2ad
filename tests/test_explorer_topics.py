"""The real `explorer` process, with the driver, perception and executive faked from the probe.

The probe publishes /map (field3), /robot_pose, /driver/status, /perception/candidates,
/objects and /executive/state as those nodes would, and answers every /goal_pose like a
driver: "active", then the robot pose moved along the lead planner's path, then "reached".
"""
from __future__ import annotations

import json
import math
import signal
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import pytest
from geometry_msgs.msg import Pose, PoseArray, PoseStamped
from nav_msgs.msg import OccupancyGrid, Path
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
from subgoal_common.scenario import load_scenario
from subgoal_common.world import World, occupancy_from_scenario
from visualization_msgs.msg import Marker, MarkerArray

pytestmark = [pytest.mark.node, pytest.mark.topic]

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
EVENTS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
START_TIMEOUT = 60.0  # s wall: process start, imports, discovery on a loaded machine
STEP = 0.05  # m per fake pose update
PERIOD = 0.02  # s wall between fake pose updates (2.5 m/s)
PARAMS = {"dwell_s": 0.5, "tick_rate_hz": 20.0, "coverage_period_s": 0.2, "start_pose": [0.4, 0.4, 0.0]}


def yaw_of(q: Any) -> float:
    return 2.0 * math.atan2(q.z, q.w)


def pose_msg(x: float, y: float, th: float) -> Pose:
    p = Pose()
    p.position.x, p.position.y = float(x), float(y)
    p.orientation.z, p.orientation.w = math.sin(th / 2), math.cos(th / 2)
    return p


class FakeGraph:
    """Driver, perception and executive stand-ins on the probe node."""

    def __init__(self, probe: Any) -> None:
        self.probe = probe
        n = probe.node
        self.scen = load_scenario("field3")
        self.occ = occupancy_from_scenario(self.scen)
        self.world = World.from_scenario(self.scen.subset([]), check=False)
        self.map_pub = n.create_publisher(OccupancyGrid, "/map", LATCHED)
        self.pose_pub = n.create_publisher(PoseStamped, "/robot_pose", RELIABLE)
        self.status_pub = n.create_publisher(String, "/driver/status", LATCHED)
        self.cand_pub = n.create_publisher(PoseArray, "/perception/candidates", RELIABLE)
        self.objects_pub = n.create_publisher(MarkerArray, "/objects", LATCHED)
        self.exec_pub = n.create_publisher(String, "/executive/state", LATCHED)
        probe.subscribe("/goal_pose", PoseStamped, RELIABLE)
        probe.subscribe("/exploration/state", String, LATCHED)
        probe.subscribe("/exploration/events", String, EVENTS)
        probe.subscribe("/exploration/coverage", OccupancyGrid, LATCHED)
        probe.subscribe("/exploration/path", Path, LATCHED)
        self.robot = np.array(self.scen.robot_start, dtype=np.float64)
        self.answered = 0  # goals taken from the probe's /goal_pose list
        self.candidates: list[tuple[float, float, float]] = []

    # --- what the other nodes publish
    def publish_map(self) -> None:
        msg = OccupancyGrid()
        msg.header.frame_id = "map"
        msg.info.resolution = self.scen.cell
        msg.info.height, msg.info.width = self.occ.shape
        msg.info.origin.orientation.w = 1.0
        msg.data = (self.occ.astype(np.int8) * 100).reshape(-1).tolist()
        self.map_pub.publish(msg)

    def publish_pose(self) -> None:
        msg = PoseStamped()
        msg.header.frame_id = "map"
        msg.header.stamp = self.probe.node.get_clock().now().to_msg()
        msg.pose = pose_msg(*self.robot)
        self.pose_pub.publish(msg)

    def publish_candidates(self) -> None:
        msg = PoseArray()
        msg.header.frame_id = "map"
        msg.poses = [pose_msg(*c) for c in self.candidates]
        self.cand_pub.publish(msg)

    def publish_objects(self, objects: list[tuple[str, tuple[float, float, float], tuple[float, float]]]) -> None:
        out = MarkerArray()
        for i, (oid, pose, size) in enumerate(objects):
            m = Marker()
            m.header.frame_id = "map"
            m.ns, m.id, m.type, m.action, m.text = "objects", i, Marker.CUBE, Marker.ADD, oid
            m.pose = pose_msg(*pose)
            m.scale.x, m.scale.y, m.scale.z = size[0], size[1], 0.25
            out.markers.append(m)
        self.objects_pub.publish(out)

    def executive(self, state: str) -> None:
        self.exec_pub.publish(String(data=json.dumps({"state": state})))

    def status(self, goal: PoseStamped, state: str, message: str = "") -> None:
        stamp = f"{goal.header.stamp.sec}.{goal.header.stamp.nanosec:09d}"
        self.status_pub.publish(String(data=json.dumps(
            {"goal": stamp, "state": state, "remaining_m": 0.0, "message": message})))

    # --- what the explorer says
    def state(self) -> dict[str, Any]:
        msg = self.probe.latest("/exploration/state")
        return {} if msg is None else json.loads(msg.data)

    def events(self) -> list[dict[str, Any]]:
        with self.probe._lock:
            return [json.loads(m.data) for m in self.probe.messages.get("/exploration/events") or []]

    def path(self) -> list[tuple[float, float]]:
        msg = self.probe.latest("/exploration/path")
        return [] if msg is None else [(p.pose.position.x, p.pose.position.y) for p in msg.poses]

    def goals(self) -> list[PoseStamped]:
        with self.probe._lock:
            return list(self.probe.messages.get("/goal_pose") or [])

    def wait_goal(self, timeout: float = 20.0) -> PoseStamped:
        """The next /goal_pose not answered yet (pose updates keep flowing meanwhile)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            goals = self.goals()
            if len(goals) > self.answered:
                self.answered = len(goals)
                return goals[-1]
            self.publish_pose()
            self.publish_candidates()
            time.sleep(0.05)
        raise AssertionError(f"no new /goal_pose in {timeout} s; state {self.state()}")

    def drive(self, goal: PoseStamped) -> bool:
        """Drive to the goal like the driver (False if a newer goal pre-empted it on the way)."""
        self.status(goal, "active")
        target = np.array([goal.pose.position.x, goal.pose.position.y, yaw_of(goal.pose.orientation)])
        plan = self.world.plan_empty(self.robot, target, np.zeros((0, 3)))
        assert plan.ok, f"the explorer sent an unreachable goal {target} ({plan.status})"
        for a, b in zip(plan.poses[:-1], plan.poses[1:], strict=True):
            n = max(1, math.ceil(float(np.hypot(*(b[:2] - a[:2]))) / STEP))
            for k in range(1, n + 1):
                self.robot = np.array([*(a[:2] + (b[:2] - a[:2]) * k / n), b[2]])
                self.publish_pose()
                self.publish_candidates()
                time.sleep(PERIOD)
                if len(self.goals()) > self.answered:
                    self.status(goal, "aborted", "pre-empted by a new goal")
                    return False
        self.robot = target
        self.publish_pose()
        self.status(goal, "reached")
        return True

    def idle(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.publish_pose()
            self.publish_candidates()
            time.sleep(0.05)


def g_xy(goal: PoseStamped) -> tuple[float, float]:
    return (goal.pose.position.x, goal.pose.position.y)


@contextmanager
def log_on_failure(*procs: Any) -> Iterator[None]:
    """Print the processes' logs when the block fails."""
    try:
        yield
    except BaseException:
        for p in procs:
            print(f"\n----- {p.name} log -----\n{p.log()[-20000:]}")
        raise


def start_explorer(launch: Any, probe: Any, **params: Any) -> tuple[Any, FakeGraph]:
    fake = FakeGraph(probe)
    proc = launch("subgoal_planner", "explorer", params={**PARAMS, **params})
    probe.wait_for(lambda: fake.state() != {} or not proc.alive(), START_TIMEOUT, "the latched /exploration/state")
    assert proc.alive(), proc.log()
    assert fake.state()["state"] == "waiting"
    fake.publish_map()
    fake.publish_objects([])
    fake.publish_pose()
    return proc, fake


def test_walks_the_tour_interrupts_for_a_candidate_waits_for_the_executive_and_returns(launch: Any,
                                                                                       probe: Any) -> None:
    proc, fake = start_explorer(launch, probe)
    with log_on_failure(proc):
        _tour_with_interruptions(proc, fake, probe)


def _tour_with_interruptions(proc: Any, fake: FakeGraph, probe: Any) -> None:
    probe.wait_for(lambda: len(fake.path()) >= 3, 30.0, "the latched /exploration/path")
    tour = fake.path()
    assert tour[0] == pytest.approx((0.4, 0.4)) and tour[-1] == pytest.approx((0.4, 0.4))
    # 1. the first tour points, in order
    for k in range(2):
        goal = fake.wait_goal()
        # (the first point's cells may be sensed before it is reached: then it is pre-empted)
        probe.wait_for(lambda k=k: fake.state().get("next") == k, 10.0, f"state next = {k}")
        st = fake.state()
        assert st["state"] == "exploring" and st["of"] == len(tour) - 2
        assert g_xy(goal) == pytest.approx(tour[k + 1], abs=1e-6)
        assert goal.header.frame_id == "map"
        if k == 0:
            fake.drive(goal)
    interrupted = goal
    interrupted_index = fake.state()["next"]
    # 2. a reflector shows up (a face 1 m to the robot's left, looking at it): interrupt
    rx, ry = fake.robot[:2]
    face = (float(rx) + 0.0, float(ry) + 1.0, -math.pi / 2)
    fake.candidates = [face]
    goal = fake.wait_goal()
    probe.wait_for(lambda: fake.state().get("state") == "approaching", 10.0, "state approaching")
    st = fake.state()
    assert st["candidate"] == pytest.approx(face[:2], abs=1e-3)
    gx, gy = g_xy(goal)
    gth = yaw_of(goal.pose.orientation)
    dist = math.hypot(gx - face[0], gy - face[1])
    assert 0.45 <= dist <= 0.8
    # in front of the face, looking at it
    assert (gx - face[0]) * math.cos(face[2]) + (gy - face[1]) * math.sin(face[2]) > 0.4
    assert abs(math.remainder(math.atan2(face[1] - gy, face[0] - gx) - gth, 2 * math.pi)) < 1e-6
    assert fake.drive(goal)
    # dwell: no goal for a while (the camera reads the code), then perception recognizes the object
    t0 = time.monotonic()
    fake.idle(0.3)
    assert len(fake.goals()) == fake.answered
    fake.candidates = []
    fake.publish_objects([("X", (face[0], face[1] + 0.15, 0.0), (0.4, 0.3))])
    # 3. the tour resumes where it stopped
    goal = fake.wait_goal()
    assert time.monotonic() - t0 >= 0.3
    probe.wait_for(lambda: fake.state().get("state") == "exploring", 10.0, "state exploring")
    st = fake.state()
    assert st["state"] == "exploring" and st["candidate"] is None
    assert st["next"] >= interrupted_index
    assert g_xy(goal) == pytest.approx(tour[st["next"] + 1], abs=1e-6)
    if st["next"] == interrupted_index:
        assert g_xy(goal) == pytest.approx(g_xy(interrupted), abs=1e-6)
    # 4. the executive takes over: no goal while busy, even when the current one ends
    fake.executive("busy")
    probe.wait_for(lambda: fake.state().get("state") == "waiting", 10.0, "state waiting")
    fake.status(goal, "aborted", "pre-empted by the executive")
    n_goals = len(fake.goals())
    fake.idle(2.0)
    assert len(fake.goals()) == n_goals
    fake.executive("idle")
    goal = fake.wait_goal()
    probe.wait_for(lambda: fake.state().get("state") == "exploring", 10.0, "state exploring again")
    # 5. the rest of the tour, then back to the start
    for _ in range(60):
        fake.drive(goal)
        probe.wait_for(lambda: len(fake.goals()) > fake.answered or fake.state().get("state") == "done", 20.0,
                       "a goal or done")
        if len(fake.goals()) == fake.answered:
            break
        goal = fake.wait_goal()
    probe.wait_for(lambda: fake.state().get("state") == "done", 20.0, "state done")
    st = fake.state()
    assert st["returned"] is True and st["coverage"] == 1.0 and st["next"] == st["of"]
    last = fake.goals()[-1]
    assert g_xy(last) == pytest.approx((0.4, 0.4), abs=1e-6)
    probe.wait_for(lambda: probe.latest("/exploration/coverage") is not None
                   and 100 not in probe.latest("/exploration/coverage").data, 10.0, "a fully covered grid")
    cov = probe.latest("/exploration/coverage")
    occ = np.asarray(cov.data, dtype=np.int8).reshape(cov.info.height, cov.info.width)
    assert ((occ == -1) == fake.occ).all()
    # the milestones, once each although the tour was interrupted and waited (stamped on the
    # explorer's clock)
    probe.wait_for(lambda: len(fake.events()) >= 3, 10.0, "three /exploration/events")
    events = fake.events()
    assert [e["type"] for e in events] == ["exploration_started", "returning", "returned"], events
    assert all(isinstance(e["t"], float) for e in events)
    assert [e["t"] for e in events] == sorted(e["t"] for e in events)
    assert events[0]["coverage"] < 1.0 and events[2]["coverage"] == 1.0
    print(f"\nexplorer: {st}")
    assert proc.alive()
    assert proc.stop(signal.SIGTERM) == 0, proc.log()


def test_refused_points_are_skipped_and_a_blocked_return_is_retried(launch: Any, probe: Any) -> None:
    proc, fake = start_explorer(launch, probe, retry_delay_s=0.1)
    with log_on_failure(proc):
        _refusals(proc, fake, probe)


def _refusals(proc: Any, fake: FakeGraph, probe: Any) -> None:
    probe.wait_for(lambda: len(fake.path()) >= 3, 30.0, "the latched /exploration/path")
    n = len(fake.path()) - 2
    seen = []
    for _ in range(n + 5):
        goal = fake.wait_goal()
        seen.append(g_xy(goal))
        if len(seen) <= 2:
            fake.status(goal, "refused", "goal inside an obstacle")
            continue
        if seen[-1] == (0.4, 0.4) and seen.count((0.4, 0.4)) == 1:
            fake.status(goal, "blocked", "no path")  # the first return: blocked, retried
            continue
        fake.drive(goal)
        probe.wait_for(lambda: len(fake.goals()) > fake.answered or fake.state().get("state") == "done", 20.0,
                       "a goal or done")
        if len(fake.goals()) == fake.answered:
            break
    probe.wait_for(lambda: fake.state().get("state") == "done", 20.0, "state done")
    st = fake.state()
    assert st["points"]["skipped"] == 2
    assert st["returned"] is True
    assert seen[0] != seen[1] and seen.count((0.4, 0.4)) >= 2
    assert proc.stop(signal.SIGINT) == 0, proc.log()


@pytest.mark.parametrize(("param", "value"), [("sensing_radius", -1.0), ("start_pose", [1.0, 2.0, 3.0, 4.0]),
                                              ("cover_method", "spiral"), ("approach_attempts", 0)])
def test_a_bad_parameter_is_one_line_and_exit_2(launch: Any, param: str, value: Any) -> None:
    proc = launch("subgoal_planner", "explorer", params={param: value})
    assert proc.proc.wait(START_TIMEOUT) == 2
    lines = [ln for ln in proc.log().splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("explorer: error: parameter " + param), lines
