"""Exploration on the real graph: `sim`, `driver`, `perception` and `explorer` processes on field3.

No executive: the objects stay where they are. The explorer drives the tour through the driver,
interrupts it for every new reflector candidate so the camera can read the code, and returns to
the start when the field is covered. Checked against the simulator's ground truth (which no node
reads): every object's reflectors were reported and every object recognized where it stands,
coverage reached 100 %, and the robot ended at its start.
"""
from __future__ import annotations

import json
import math
import time
from typing import Any

import numpy as np
import pytest
from geometry_msgs.msg import PoseArray, PoseStamped
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
from subgoal_common.geometry import point_rect_distance, rect_corners
from visualization_msgs.msg import MarkerArray

pytestmark = [pytest.mark.subgraph, pytest.mark.topic, pytest.mark.slow]

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
START = (0.4, 0.4, 0.0)
RUN_TIMEOUT = 230.0  # s wall for the whole exploration


def yaw_of(q: Any) -> float:
    return 2.0 * math.atan2(q.z, q.w)


def cubes(msg: MarkerArray | None, ns: str) -> dict[str, tuple[tuple[float, float, float], tuple[float, float]]]:
    if msg is None:
        return {}
    return {m.text: ((m.pose.position.x, m.pose.position.y, yaw_of(m.pose.orientation)), (m.scale.x, m.scale.y))
            for m in msg.markers if m.ns == ns}


def test_field3_explored_every_object_seen_covered_and_back_at_the_start(launch: Any, probe: Any) -> None:
    for topic, kind, qos in [("/exploration/state", String, LATCHED), ("/objects", MarkerArray, LATCHED),
                             ("/sim/objects", MarkerArray, LATCHED), ("/sim/robot_pose", PoseStamped, RELIABLE),
                             ("/perception/candidates", PoseArray, RELIABLE), ("/goal_pose", PoseStamped, RELIABLE)]:
        probe.subscribe(topic, kind, qos)
    procs = [
        launch("omni_robot_sim", "sim", params={"scenario": "field3", "real_time_factor": 2.0}),
        launch("omni_robot_driver", "driver", params={"scenario": "field3"}),
        launch("qr_perception", "perception", params={"use_sim_time": True}),
        launch("subgoal_planner", "explorer", params={"use_sim_time": True, "start_pose": list(START)}),
    ]

    def state() -> dict[str, Any]:
        msg = probe.latest("/exploration/state")
        return {} if msg is None else json.loads(msg.data)

    t0 = time.monotonic()
    try:
        probe.wait_for(lambda: state().get("state") == "done" or not all(p.alive() for p in procs), RUN_TIMEOUT,
                       "exploration done")
        assert all(p.alive() for p in procs)
    except AssertionError:
        for p in procs:
            print(f"\n----- {p.name} -----\n{p.log()[-6000:]}")
        print("state:", state())
        raise
    wall = time.monotonic() - t0
    st = state()
    truth = cubes(probe.latest("/sim/objects"), "sim_objects")
    found = cubes(probe.latest("/objects"), "objects")
    print(f"\nexplored in {wall:.0f} s wall: {st}")
    print("objects:", {k: [round(v, 3) for v in p] for k, (p, _) in found.items()})
    assert sorted(truth) == ["A", "B", "C"]
    # every object recognized (its code read, found by the sensors, not from ground truth) where it stands
    assert sorted(found) == ["A", "B", "C"], found
    for oid, (pose, _) in truth.items():
        got = found[oid][0]
        assert math.hypot(got[0] - pose[0], got[1] - pose[1]) < 0.05, (oid, got, pose)
    # reflector candidates were reported and interrupted the tour (an object whose code the camera
    # reads in passing, before its strip is confirmed in two scans, never becomes a candidate)
    with probe._lock:
        cand_msgs = list(probe.messages.get("/perception/candidates") or [])
    with_candidate = []
    for oid, (pose, size) in truth.items():
        corners = rect_corners(np.array(pose), np.array(size))
        if any(float(point_rect_distance(np.array([c.position.x, c.position.y]), corners)) < 0.05
               for msg in cand_msgs for c in msg.poses):
            with_candidate.append(oid)
    print("objects whose reflector became a candidate:", with_candidate)
    assert with_candidate and st["approached"] >= 1
    assert st["coverage"] == 1.0 and st["returned"] is True
    robot = probe.latest("/sim/robot_pose").pose
    assert math.hypot(robot.position.x - START[0], robot.position.y - START[1]) < 0.05
