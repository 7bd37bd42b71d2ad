"""Perception on the real graph: `sim`, `driver` and `perception` processes on field3 (issue 5's topic-level bar).

The test drives the robot through the driver (`/goal_pose`, waiting for "reached" on `/driver/status`)
to approach poses 0.55-0.6 m in front of object faces (ROUTE), in turn, and watches `/objects` and
`/perception/stats`. The simulator runs a copy of field3 in which A's face 2 (the one facing the
robot's start) carries a corrupted code (`corrupt_faces: [2]`): it is driven to first, must be
rejected and counted (`rejected.not_json`) without recognizing A, and the node must then recognize
B from two faces (still one B), A from another face, and C. Every recognized object must appear
once (one CUBE per id in every `/objects` message) and lie within 5 cm / 5 deg of the ground
truth `/sim/objects` (read by the test only; no node reads `/sim/*`). The approach route keeps the
robot's disk off every object (checked on the ground-truth trajectory): the driver does not know
an object before perception reports it.
"""
from __future__ import annotations

import itertools
import json
import math
import time
from pathlib import Path
from typing import Any

import pytest
import yaml
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path as PathMsg
from qr_perception.geometry import Pose2D, angle_diff, box_distance, face_pose
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
from subgoal_common.scenario import load_scenario
from visualization_msgs.msg import MarkerArray

pytestmark = [pytest.mark.subgraph, pytest.mark.topic, pytest.mark.slow]

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
LATCHED_ALL = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
RTF = 2.0
START_TIMEOUT = 120.0  # s wall: three processes starting and discovering each other on a loaded machine
GOAL_TIMEOUT = 90.0  # s wall per goal
SEE_TIMEOUT = 60.0  # s wall for a code in view to be read
MAX_POS_ERR = 0.05
MAX_YAW_ERR = math.radians(5.0)
CORRUPT = ("A", 2)

# (object, face to look at, distance from the face (m), via points (x, y) driven through first), in
# order: every straight leg keeps the robot's centre >= 0.39 m from any object (its 0.2 m disk
# >= 19 cm off), known to the driver or not; a driver starved of CPU on a loaded machine leaves its
# legs by up to ~0.15 m (the simulator runs the last command for 0.5 s sim when none arrives)
ROUTE: list[tuple[str, int, float, list[tuple[float, float]]]] = [
    ("A", 2, 0.6, []),  # corrupted: A's south face, from (0.55, 0.8)
    ("B", 1, 0.6, []),  # B's south face, from (1.95, 0.45)
    ("B", 0, 0.6, [(1.25, 0.6)]),  # B's west face, from (1.15, 1.2): B seen from a second face
    ("A", 3, 0.6, []),  # A's east face, from (1.3, 1.6)
    ("C", 3, 0.55, []),  # C's south face, from (1.45, 1.6)
]


def yaw_of(q: Any) -> float:
    return 2.0 * math.atan2(q.z, q.w)


def cubes(msg: MarkerArray | None, ns: str) -> list[tuple[str, Pose2D]]:
    if msg is None:
        return []
    return [(m.text, Pose2D(m.pose.position.x, m.pose.position.y, yaw_of(m.pose.orientation)))
            for m in msg.markers if m.ns == ns and m.type == m.CUBE]


def infos(msg: MarkerArray | None) -> dict[str, dict[str, Any]]:
    if msg is None:
        return {}
    out = {}
    for m in msg.markers:
        if m.ns == "objects_info":
            d = json.loads(m.text)
            out[d["id"]] = d
    return out


class Graph:
    """sim + driver + perception processes, a goal publisher and the probe's subscriptions."""

    def __init__(self, launch: Any, probe: Any, scenario: Path) -> None:
        self.probe = probe
        for topic, kind, qos in [("/driver/status", String, LATCHED_ALL), ("/objects", MarkerArray, LATCHED_ALL),
                                 ("/perception/stats", String, LATCHED), ("/sim/objects", MarkerArray, LATCHED),
                                 ("/sim/robot_pose", PoseStamped, RELIABLE), ("/driver/path", PathMsg, LATCHED_ALL)]:
            probe.subscribe(topic, kind, qos)
        self.goal_pub = probe.node.create_publisher(PoseStamped, "/goal_pose", RELIABLE)
        self.procs = [
            launch("omni_robot_sim", "sim", params={"scenario": str(scenario), "real_time_factor": RTF}),
            launch("omni_robot_driver", "driver", params={"scenario": str(scenario), "use_sim_time": True}),
            launch("qr_perception", "perception", params={"use_sim_time": True}),
        ]
        self.sim, self.driver, self.perception = self.procs
        self.stamp = 100
        probe.wait_for(lambda: (self.stats() is not None and probe.latest("/sim/objects") is not None
                                and "planner ready" in self.driver.log()) or not self.alive(),
                       START_TIMEOUT, "the simulator's ground truth, the driver's planner and perception's stats")
        assert self.alive(), self.logs()

    def alive(self) -> bool:
        return all(p.alive() for p in self.procs)

    def logs(self) -> str:
        return "".join(f"\n----- {p.name} -----\n{p.log()[-5000:]}" for p in self.procs)

    def stats(self) -> dict[str, Any] | None:
        msg = self.probe.latest("/perception/stats")
        return None if msg is None else json.loads(msg.data)

    def objects(self) -> dict[str, dict[str, Any]]:
        return infos(self.probe.latest("/objects"))

    def truth(self) -> dict[str, Pose2D]:
        return dict(cubes(self.probe.latest("/sim/objects"), "sim_objects"))

    def go(self, x: float, y: float, theta: float) -> None:
        """Drive to (x, y, theta) and wait for "reached"."""
        self.stamp += 1
        msg = PoseStamped()
        msg.header.frame_id = "map"
        msg.header.stamp = Time(sec=self.stamp, nanosec=0)
        msg.pose.position.x, msg.pose.position.y = x, y
        msg.pose.orientation.z, msg.pose.orientation.w = math.sin(0.5 * theta), math.cos(0.5 * theta)
        key = f"{self.stamp}.000000000"
        self.probe.wait_for(lambda: self.goal_pub.get_subscription_count() > 0, 30.0, "the driver on /goal_pose")
        self.goal_pub.publish(msg)

        def mine() -> list[dict[str, Any]]:
            with self.probe._lock:
                msgs = list(self.probe.messages["/driver/status"])
            return [d for d in (json.loads(m.data) for m in msgs) if d["goal"] == key]

        self.probe.wait_for(lambda: (bool(mine()) and mine()[-1]["state"] != "active") or not self.alive(),
                            GOAL_TIMEOUT, f"goal ({x:.2f}, {y:.2f}) to end")
        assert self.alive(), self.logs()
        final = mine()[-1]
        assert final["state"] == "reached", (final, self.logs())


def samples(path: PathMsg, step: float = 0.01) -> list[tuple[float, float]]:
    """Points every `step` m along a path's straight segments."""
    pts = [(p.pose.position.x, p.pose.position.y) for p in path.poses]
    out = pts[:1]
    for (x0, y0), (x1, y1) in itertools.pairwise(pts):
        n = max(1, math.ceil(math.hypot(x1 - x0, y1 - y0) / step))
        out += [(x0 + (x1 - x0) * k / n, y0 + (y1 - y0) * k / n) for k in range(1, n + 1)]
    return out


def approach(obj: Pose2D, size: tuple[float, float], face: int, dist: float) -> Pose2D:
    """Robot pose `dist` m out along the face's normal, looking at the face's centre."""
    fp = face_pose(obj, face, size)
    x, y = fp.x + dist * math.cos(fp.yaw), fp.y + dist * math.sin(fp.yaw)
    return Pose2D(x, y, math.atan2(fp.y - y, fp.x - x))


def corrupted_field3(tmp_path: Path) -> Path:
    data = load_scenario("field3").to_dict()
    data["name"] = "field3_corrupt"
    for o in data["objects"]:
        if o["id"] == CORRUPT[0]:
            o["corrupt_faces"] = [CORRUPT[1]]
    path = tmp_path / "field3_corrupt.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


def test_field3_every_object_recognized_once_within_5_cm_and_a_corrupted_face_rejected(
        launch: Any, probe: Any, tmp_path: Path) -> None:
    t_start = time.monotonic()
    scenario_path = corrupted_field3(tmp_path)
    sc = load_scenario(scenario_path)
    assert sc.objects[0].corrupt_faces == (CORRUPT[1],)
    g = Graph(launch, probe, scenario_path)
    truth = g.truth()
    assert sorted(truth) == ["A", "B", "C"]
    sizes = {o.id: (float(o.size[0]), float(o.size[1])) for o in sc.objects}
    stats0 = g.stats()
    assert stats0 is not None and not g.objects()
    print(f"\nstarted in {time.monotonic() - t_start:.0f} s wall")

    after_reject: dict[str, Any] = {}
    try:
        for oid, face, dist, via in ROUTE:
            goal = approach(truth[oid], sizes[oid], face, dist)
            for x, y in via:
                g.go(x, y, goal.yaw)
            g.go(goal.x, goal.y, goal.yaw)
            t_reached = time.monotonic()
            if (oid, face) == CORRUPT:
                # the corrupted code is read, refused as not JSON and counted; A is not recognized from it
                probe.wait_for(lambda: (g.stats() or {}).get("rejected", {}).get("not_json", 0) >= 3,
                               SEE_TIMEOUT, "the corrupted code rejected 3 times")
                after_reject = g.stats() or {}
                print(f"corrupted face {oid}/{face} in view: stats {after_reject}")
                assert oid not in g.objects(), g.objects()
                assert set(after_reject["rejected"]) == {"not_json"}, after_reject["rejected"]
                assert g.perception.alive()
                probe.wait_for(lambda: "rejected/not_json" in g.perception.log(), 20.0, "the rejection's warning")
            else:
                probe.wait_for(lambda oid=oid, face=face: face in g.objects().get(oid, {}).get("faces", []),
                               SEE_TIMEOUT, f"{oid} recognized from face {face}")
                est = dict(cubes(probe.latest("/objects"), "objects"))[oid]
                t = truth[oid]
                print(f"{oid} face {face} read {time.monotonic() - t_reached:.1f} s after reaching "
                      f"({goal.x:.2f}, {goal.y:.2f}): error {math.hypot(est.x - t.x, est.y - t.y) * 100:.2f} cm "
                      f"{math.degrees(abs(angle_diff(est.yaw, t.yaw))):.2f} deg, {g.objects()[oid]}")
    except AssertionError:
        print(g.logs())
        print("stats:", g.stats())
        raise

    final_stats = g.stats() or {}
    print(f"final stats: {final_stats}")
    # every /objects message ever published: one CUBE per id, stable marker ids
    with probe._lock:
        history = list(probe.messages["/objects"])
    marker_ids: dict[str, int] = {}
    for msg in history:
        ids = [name for name, _ in cubes(msg, "objects")]
        assert len(ids) == len(set(ids)), ids
        for m in msg.markers:
            if m.ns == "objects":
                assert marker_ids.setdefault(m.text, m.id) == m.id, (m.text, m.id, marker_ids)
    found = cubes(history[-1], "objects")
    assert sorted(name for name, _ in found) == ["A", "B", "C"], found
    info = g.objects()
    assert 3 in info["A"]["faces"] and CORRUPT[1] not in info["A"]["faces"], info["A"]  # never the corrupted face
    assert {0, 1} <= set(info["B"]["faces"]), info["B"]  # seen from two faces: still one B
    truth = g.truth()  # nothing moved them
    print("pose errors (final /objects vs /sim/objects):")
    errors = {}
    for name, est in found:
        t = truth[name]
        pos, yaw = math.hypot(est.x - t.x, est.y - t.y), abs(angle_diff(est.yaw, t.yaw))
        errors[name] = (pos, yaw)
        print(f"  {name}: {pos * 100:.2f} cm, {math.degrees(yaw):.2f} deg (faces {info[name]['faces']}, "
              f"seen {info[name]['seen']}; estimate ({est.x:.4f}, {est.y:.4f}, {math.degrees(est.yaw):.2f} deg), "
              f"truth ({t.x:.4f}, {t.y:.4f}, {math.degrees(t.yaw):.2f} deg))")
    for name, (pos, yaw) in errors.items():
        assert pos <= MAX_POS_ERR and yaw <= MAX_YAW_ERR, (name, pos, math.degrees(yaw))
    # the payload text matches the scenario's
    for o in sc.objects:
        assert info[o.id]["target"] == pytest.approx(list(o.goal), abs=1e-6)
        assert info[o.id]["holding"] == pytest.approx(list(o.holding), abs=1e-6)
        assert info[o.id]["size"] == pytest.approx(list(o.size), abs=1e-6)
    # the node kept working after the rejection: more valid codes decoded, no internal errors
    assert final_stats["decoded"] > after_reject.get("decoded", 0)
    assert final_stats["objects"] == 3
    assert final_stats["rejected"]["not_json"] >= after_reject["rejected"]["not_json"]
    assert not any(k.startswith("internal") for k in final_stats["bad_inputs"]), final_stats["bad_inputs"]
    assert g.alive() and "Traceback" not in g.perception.log()
    # the robot's disk never touched an object (ground truth trajectory, once the probe has taken
    # every pose queued for it: more than its history depth arrived after this point)
    n = probe.count("/sim/robot_pose")
    probe.wait_for(lambda: probe.count("/sim/robot_pose") > n + RELIABLE.depth, 60.0, "the probe to catch up")
    with probe._lock:
        traj = [(m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec, m.pose.position.x, m.pose.position.y)
                for m in probe.messages["/sim/robot_pose"]]
        paths = list(probe.messages["/driver/path"])
    path_clear = [min(box_distance(truth[o.id], sizes[o.id], x, y) for o in sc.objects for x, y in samples(m))
                  for m in paths if m.poses]
    print("closest point of each planned path to an object (m):", [round(c, 3) for c in path_clear])
    clear = min((box_distance(truth[o.id], sizes[o.id], x, y), o.id, t, x, y) for o in sc.objects for t, x, y in traj)
    clearance, oid, t, x, y = clear
    print(f"closest approach of the robot's centre to an object: {clearance:.3f} m to {oid} at ({x:.3f}, {y:.3f}), "
          f"sim t = {t:.2f} s (radius {sc.robot_radius} m); "
          f"{time.monotonic() - t_start:.0f} s wall in all")
    assert clearance > sc.robot_radius + 0.01, (clear, g.logs())
