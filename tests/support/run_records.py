"""Made-up runs and the messages of one, for the tests of the evaluation and of the bag analysis."""
from __future__ import annotations

import itertools
import math

from geometry_msgs.msg import PoseStamped
from subgoal_common.scenario import load_scenario
from subgoal_evaluation.summary import JsonRecord, ObjectsRecord, PoseRecord, RunRecords
from visualization_msgs.msg import Marker

SCEN = load_scenario("field3")
GOALS = {o.id: o.goal for o in SCEN.objects}
STARTS = {o.id: o.start for o in SCEN.objects}


def square(t0: float = 0.0, side: float = 1.0, n: int = 40) -> list[PoseRecord]:
    """A closed square path from the field3 start, n samples per side, 0.1 s apart."""
    x0, y0 = SCEN.robot_start[:2]
    corners = [(x0, y0), (x0 + side, y0), (x0 + side, y0 + side), (x0, y0 + side), (x0, y0)]
    out = []
    t = t0
    for (ax, ay), (bx, by) in itertools.pairwise(corners):
        for k in range(n):
            s = k / n
            out.append(PoseRecord(t, (ax + s * (bx - ax), ay + s * (by - ay), 0.0)))
            t += 0.1
    out.append(PoseRecord(t, (x0, y0, 0.0)))
    return out


def finished_run() -> RunRecords:
    """A made-up successful run: the objects move from start to goal, the robot drives a square."""
    path = square()
    return RunRecords(
        robot=path,
        sim_objects=[ObjectsRecord(0.0, dict(STARTS)), ObjectsRecord(path[-1].t, dict(GOALS))],
        recognized=[ObjectsRecord(0.5, {}), ObjectsRecord(3.0, {"A": STARTS["A"]}),
                    ObjectsRecord(6.0, {"A": STARTS["A"], "B": STARTS["B"]})],
        events=[
            JsonRecord(3.05, {"t": 3.0, "type": "discovered", "id": "A", "pose": list(STARTS["A"]),
                              "recognized": ["A"]}),
            JsonRecord(3.2, {"t": 3.1, "type": "task_started", "id": "A", "from": list(STARTS["A"]),
                             "to": list(GOALS["A"]), "purpose": "goal"}),
            JsonRecord(6.1, {"t": 6.0, "type": "discovered", "id": "B", "pose": list(STARTS["B"]),
                             "recognized": ["A", "B"]}),
            JsonRecord(6.2, {"t": 6.05, "type": "interrupted", "id": "A", "reason": "new object",
                             "dropped_at": None}),
            JsonRecord(6.3, {"t": 6.1, "type": "selected", "goal_set": ["A", "B"], "kind": "library", "series": 7,
                             "index": 2, "distance": 0.4, "remaining": 5}),
            JsonRecord(9.0, {"t": 8.9, "type": "task_done", "id": "A", "to": list(GOALS["A"]), "ok": True,
                             "message": ""}),
        ],
        exploration=[JsonRecord(0.2, {"state": "waiting", "coverage": 0.0}),
                     JsonRecord(0.5, {"state": "exploring", "coverage": 0.0}),
                     JsonRecord(2.0, {"state": "approaching", "coverage": 0.1, "candidate": [0.55, 1.4]}),
                     JsonRecord(2.5, {"state": "approaching", "coverage": 0.1, "candidate": [0.56, 1.41]}),
                     JsonRecord(5.0, {"state": "approaching", "coverage": 0.3, "candidate": [1.9, 1.0]}),
                     JsonRecord(10.0, {"state": "returning", "coverage": 1.0}),
                     JsonRecord(path[-1].t, {"state": "done", "coverage": 1.0})],
    )


def pose_msg(t: float, x: float, y: float, th: float) -> PoseStamped:
    m = PoseStamped()
    m.header.frame_id = "map"
    m.header.stamp.sec, m.header.stamp.nanosec = int(t), round((t - int(t)) * 1e9)
    m.pose.position.x, m.pose.position.y = x, y
    m.pose.orientation.z, m.pose.orientation.w = math.sin(th / 2), math.cos(th / 2)
    return m


def cube(ns: str, mid: int, text: str, x: float, y: float, th: float, t: float = 0.0) -> Marker:
    m = Marker()
    m.ns, m.id, m.type, m.action, m.text = ns, mid, Marker.CUBE, Marker.ADD, text
    m.header.stamp.sec = int(t)
    m.pose = pose_msg(0, x, y, th).pose
    m.scale.x, m.scale.y, m.scale.z = 0.4, 0.3, 0.25
    return m
