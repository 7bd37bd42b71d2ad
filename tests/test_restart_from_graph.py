"""What each node, started by hand with nothing but `use_sim_time` (docs/restart.md), learns from the graph.

The real node process; the probe plays the rest of the graph: a node named `sim` with the simulator's
`scenario` and `seed` parameters (served by rclpy's standard get_parameters service), and the latched
copies the executive (or, for the executive, the explorer) keeps of the restarted node's own state.
Each test asserts what the node took back, from its outputs where it has one (perception's /objects,
the explorer's /exploration/start_pose, the executive's kept copies) and from its log line otherwise.
No simulator runs: no /clock, so nothing moves; only the start-up is under test.
"""
from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import PoseStamped, TransformStamped
from nav_msgs.msg import OccupancyGrid
from nav_msgs.msg import Path as PathMsg
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosnodes import ROOT, NodeProcess, TopicProbe
from std_msgs.msg import String
from subgoal_common.scenario import load_scenario
from visualization_msgs.msg import MarkerArray

pytestmark = [pytest.mark.node, pytest.mark.topic]

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
SCENARIO = ROOT / "tests" / "fixtures" / "scenarios" / "field2.yaml"
PLAIN = {"use_sim_time": True}  # the operator's command: nothing else
START_TIMEOUT = 60.0


@pytest.fixture
def graph(ros_domain: int) -> Any:
    probe = TopicProbe(ros_domain, name="sim")  # answers /sim/get_parameters like the simulator
    probe.node.declare_parameter("scenario", str(SCENARIO))
    probe.node.declare_parameter("seed", 7)
    yield probe
    probe.close()


def _latched(probe: TopicProbe, topic: str, mtype: Any, msg: Any, keeper: str = "") -> Any:
    """Publish `msg` latched on `topic`, from the probe's node or from a node named `keeper` in its context
    (a restarted node waits past its discovery window only for the keeper it knows)."""
    node = probe.node
    if keeper:
        nodes: dict[str, Any] = probe.__dict__.setdefault("keepers", {})
        if keeper not in nodes:
            nodes[keeper] = rclpy.create_node(keeper, context=probe.context)
            probe._executor.add_node(nodes[keeper])
        node = nodes[keeper]
    pub = node.create_publisher(mtype, topic, LATCHED)
    pub.publish(msg)
    return pub


def _wait_log(node: NodeProcess, text: str, timeout: float = START_TIMEOUT) -> str:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        log = node.log()
        if text in log:
            return log
        assert node.alive(), log[-3000:]
        time.sleep(0.2)
    raise AssertionError(f"no {text!r} in the log:\n{node.log()[-3000:]}")


def _yaw(q: Any) -> float:
    return 2.0 * math.atan2(q.z, q.w)


def test_a_plain_driver_takes_the_scenario_correction_load_and_goal_from_the_graph(
        graph: TopicProbe, ros_domain: int, tmp_path: Path) -> None:
    tf = TransformStamped()
    tf.header.frame_id, tf.child_frame_id = "map", "odom"
    tf.transform.translation.x, tf.transform.translation.y = 0.7, 1.1
    tf.transform.rotation.z, tf.transform.rotation.w = math.sin(0.05), math.cos(0.05)  # 0.1 rad
    goal = PathMsg()
    goal.header.frame_id = "map"
    goal.header.stamp.sec, goal.header.stamp.nanosec = 41, 500_000_000
    ps = PoseStamped(header=goal.header)
    ps.pose.position.x, ps.pose.position.y, ps.pose.orientation.w = 1.5, 0.9, 1.0
    goal.poses.append(ps)
    pubs = [_latched(graph, "/executive/keep/driver/map_odom", TransformStamped, tf, "executive"),
            _latched(graph, "/executive/keep/driver/goal", PathMsg, goal, "executive"),
            _latched(graph, "/sim/lifted", String, String(data="B"))]
    node = NodeProcess("omni_robot_driver", "driver", ros_domain, tmp_path, PLAIN)
    try:
        log = _wait_log(node, "initial pose")
        assert f"scenario {SCENARIO} (the simulator's)" in log
        assert "restarting from the graph: map->odom (0.700, 1.100, 0.100)" in log
        assert "restarted carrying object B" in log
        assert "restarted with goal 41.500000000 in flight" in log
        # the driver publishes its correction for the next restart: the one it took back
        graph.subscribe("/driver/map_odom", TransformStamped, LATCHED)
        graph.wait_for(lambda: graph.latest("/driver/map_odom") is not None, START_TIMEOUT, "/driver/map_odom")
        t = graph.latest("/driver/map_odom").transform
        assert (t.translation.x, t.translation.y) == pytest.approx((0.7, 1.1), abs=1e-9)
        assert _yaw(t.rotation) == pytest.approx(0.1, abs=1e-9)
    finally:
        node.stop()
        del pubs


def test_a_plain_driver_on_a_first_start_takes_the_scenarios_start(graph: TopicProbe, ros_domain: int,
                                                                   tmp_path: Path) -> None:
    node = NodeProcess("omni_robot_driver", "driver", ros_domain, tmp_path, PLAIN)
    try:
        log = _wait_log(node, "initial pose")
        start = load_scenario(str(SCENARIO)).robot_start
        assert "restarting" not in log
        assert f"initial pose ({start[0]:g}, {start[1]:g}, {start[2]:g})" in log
    finally:
        node.stop()


def test_a_plain_perception_node_publishes_the_kept_objects_at_once(graph: TopicProbe, ros_domain: int,
                                                                   tmp_path: Path) -> None:
    from qr_perception.conversions import objects_to_markers
    from qr_perception.geometry import Pose2D
    from qr_perception.tracker import TrackedObject
    from subgoal_common.payload import Payload

    objs = [TrackedObject(Payload("A", 1, (0.4, 0.3), (2.75, 1.675, 0.0), (-0.45, 0.0, 0.0)), Pose2D(1.2, 0.6, 0.3),
                          4.0, 0, {1, 2}, 6, 30.0, pose_stamp=30.0),
            TrackedObject(Payload("B", 0, (0.3, 0.3), (0.5, 1.6, 1.57), (0.0, -0.4, 1.57)), Pose2D(2.0, 1.0, 0.0),
                          1.0, 1, {0}, 1, 31.0, pose_stamp=31.0)]
    kept = objects_to_markers(objs, "map", graph.node.get_clock().now().to_msg(), 0.25)
    pub = _latched(graph, "/executive/keep/objects", MarkerArray, kept, "executive")
    graph.subscribe("/objects", MarkerArray, LATCHED)
    node = NodeProcess("qr_perception", "perception", ros_domain, tmp_path, PLAIN)
    try:
        log = _wait_log(node, "perception up")
        assert "restarted: 2 recognized object(s) back from /executive/keep/objects: A, B" in log

        def published() -> dict[str, tuple[float, float]]:
            msg = graph.latest("/objects")
            return {} if msg is None else {m.text: (m.pose.position.x, m.pose.position.y)
                                           for m in msg.markers if m.ns == "objects"}

        # its first /objects is the kept set (never an empty one the others would take for objects gone)
        graph.wait_for(lambda: bool(published()), START_TIMEOUT, "perception's /objects")
        assert published() == {"A": pytest.approx((1.2, 0.6)), "B": pytest.approx((2.0, 1.0))}
        assert all(any(m.ns == "objects" for m in msg.markers) for msg in graph.messages["/objects"])
    finally:
        node.stop()
        del pub


def test_a_plain_explorer_takes_the_kept_start_and_coverage(graph: TopicProbe, ros_domain: int,
                                                            tmp_path: Path) -> None:
    from subgoal_ros.conversions import grid_msg, pose_stamped

    ny, nx = 40, 60
    values = np.full((ny, nx), 100, dtype=np.int8)
    values[:10, :20] = 0  # 200 cells sensed
    pubs = [_latched(graph, "/executive/keep/exploration/start_pose", PoseStamped,
                     pose_stamped(0.35, 0.45, 0.2, 0), "executive"),
            _latched(graph, "/executive/keep/exploration/coverage", OccupancyGrid, grid_msg(values, 0.05, 0),
                     "executive")]
    graph.subscribe("/exploration/start_pose", PoseStamped, LATCHED)
    node = NodeProcess("subgoal_planner", "explorer", ros_domain, tmp_path, PLAIN)
    try:
        log = _wait_log(node, "explorer up")
        radius = load_scenario(str(SCENARIO)).robot_radius
        assert f"robot radius {radius:g} m (the simulator's scenario" in log
        line = next(x for x in log.splitlines() if "restarted: start" in x)
        assert "(0.35, 0.45, 0.2" in line and "200 cells sensed before" in line, line
        # the start it took back is the one it publishes for the next restart (not the robot's pose now)
        graph.wait_for(lambda: graph.latest("/exploration/start_pose") is not None, START_TIMEOUT, "start pose")
        p = graph.latest("/exploration/start_pose").pose
        assert (p.position.x, p.position.y, _yaw(p.orientation)) == pytest.approx((0.35, 0.45, 0.2), abs=1e-6)
    finally:
        node.stop()
        del pubs


def test_a_plain_executive_takes_scenario_seed_and_library_and_keeps_the_others_state(
        graph: TopicProbe, ros_domain: int, tmp_path: Path) -> None:
    from subgoal_planner.core.library import build_library

    lib = tmp_path / "field2.npz"
    build_library(load_scenario(str(SCENARIO)), initial_states=20, seed=1).save(lib)
    tf = TransformStamped()
    tf.header.frame_id, tf.child_frame_id = "map", "odom"
    tf.transform.translation.x, tf.transform.rotation.w = 0.25, 1.0
    pubs = [_latched(graph, "/explorer/keep/executive/library", String, String(data=str(lib)), "explorer"),
            _latched(graph, "/driver/map_odom", TransformStamped, tf)]
    graph.subscribe("/executive/keep/driver/map_odom", TransformStamped, LATCHED)
    graph.subscribe("/executive/library", String, LATCHED)
    node = NodeProcess("subgoal_planner", "executive", ros_domain, tmp_path, PLAIN)
    try:
        log = _wait_log(node, "executive: scenario")
        assert f"from the graph: library {lib}, scenario {SCENARIO}, seed 7" in log
        assert f"library {lib}" in log.split("executive: scenario")[1]
        graph.wait_for(lambda: graph.latest("/executive/keep/driver/map_odom") is not None, START_TIMEOUT,
                       "the executive's copy of /driver/map_odom")
        assert graph.latest("/executive/keep/driver/map_odom").transform.translation.x == pytest.approx(0.25)
        graph.wait_for(lambda: graph.latest("/executive/library") is not None, START_TIMEOUT, "/executive/library")
        assert graph.latest("/executive/library").data == str(lib)
    finally:
        node.stop()
        del pubs
